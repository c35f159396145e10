//! Numeric-core benchmarks (`cargo bench --bench core`): one training step (forward,
//! backward, Adam) at batch 32 for each network, and batched / single-row forwards.
//!
//! Each step cycles through a pool of pre-drawn batches. The FQE and DQN steps include
//! the TD target's forward pass through a frozen copy, as in training. `peer_*` benches
//! use exactly the workloads of the PyTorch and JAX scripts in `benches/peers/` (W1:
//! 14 -> 50 -> 2 res -> 1; W2/W3: 14 -> 200^3 -> 5; W4 = the DQN step) so their figures
//! can be set side by side. Every bench runs in `f64` (its plain name) and in `f32`
//! (the name with `_f32`), on the same pre-drawn data rounded to `f32`.

use criterion::{Criterion, criterion_group, criterion_main};
use faer::Mat;
use rand::{RngExt, SeedableRng};
use ssw::Scalar;
use ssw::nn::{AdamConfig, Float, Loss, NetSpec, Network, Predictor, Tape, Trainer};
use ssw::seed::Rng;
use std::hint::black_box;

const POOL: usize = 64;
const BATCH: usize = 32;
const GAMMA: Scalar = 0.99;

fn batches<T: Float>(cols: usize, rng: &mut Rng) -> Vec<Mat<T>> {
    (0..POOL)
        .map(|_| Mat::from_fn(BATCH, cols, |_, _| T::from_f64(rng.random_range(-1.0..1.0))))
        .collect()
}

/// `name` for f64, `name_f32` for f32.
fn named<T: Float>(name: &str) -> String {
    match T::PRECISION {
        ssw::nn::Precision::F64 => name.to_string(),
        ssw::nn::Precision::F32 => format!("{name}_f32"),
    }
}

/// A Q-learning step: y = r + gamma * Q_target(s', a') (a' fixed per row, as FQE
/// precomputes pi_e(s'), or the max over actions for DQN), then a step on Q(s, a).
fn q_step_bench<T: Float>(
    c: &mut Criterion,
    name: &str,
    spec: NetSpec,
    max_target: bool,
    loss: Loss,
) {
    let mut rng = Rng::seed_from_u64(1);
    let d = spec.inputs();
    let n_act = spec.outputs();
    let mut net = Network::<T>::init_in(spec, &mut rng).unwrap();
    let target = net.clone();
    let mut trainer = Trainer::new(&net, &AdamConfig::default().check().unwrap());
    let mut target_tape = Tape::new();
    let s = batches::<T>(d, &mut rng);
    let s2 = batches::<T>(d, &mut rng);
    let acts: Vec<Vec<usize>> = (0..POOL)
        .map(|_| (0..BATCH).map(|_| rng.random_range(0..n_act)).collect())
        .collect();
    let next_acts = acts.clone();
    let r: Vec<Vec<T>> = (0..POOL)
        .map(|_| {
            (0..BATCH)
                .map(|_| T::from_f64(rng.random_range(-1.0..1.0)))
                .collect()
        })
        .collect();
    let gamma = T::from_f64(GAMMA);
    let mut y = vec![T::ZERO; BATCH];
    let mut i = 0;
    c.bench_function(&named::<T>(name), |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            let q = target.predict(&mut target_tape, s2[i].as_ref()).unwrap();
            for (row, v) in y.iter_mut().enumerate() {
                let next = if max_target {
                    (0..n_act).map(|a| q[(row, a)]).fold(-T::INFINITY, T::max)
                } else {
                    q[(row, next_acts[i][row])]
                };
                *v = r[i][row] + gamma * next;
            }
            black_box(
                trainer
                    .q_step(&mut net, s[i].as_ref(), &acts[i], &y, loss)
                    .unwrap(),
            )
        })
    });
}

fn regression_bench<T: Float>(c: &mut Criterion, name: &str, spec: NetSpec) {
    let mut rng = Rng::seed_from_u64(2);
    let (d, o) = (spec.inputs(), spec.outputs());
    let mut net = Network::<T>::init_in(spec, &mut rng).unwrap();
    let mut trainer = Trainer::new(&net, &AdamConfig::with_lr(5e-4).check().unwrap());
    let xs = batches::<T>(d, &mut rng);
    let ys = batches::<T>(o, &mut rng);
    let mut i = 0;
    c.bench_function(&named::<T>(name), |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(
                trainer
                    .regression_step(&mut net, xs[i].as_ref(), ys[i].as_ref())
                    .unwrap(),
            )
        })
    });
}

/// Inference through [`Predictor`] (blocks of 256 rows, as the estimators batch it).
fn forward_bench<T: Float>(c: &mut Criterion, name: &str, spec: NetSpec, rows: usize) {
    let mut rng = Rng::seed_from_u64(3);
    let d = spec.inputs();
    let net = Network::<T>::init_in(spec, &mut rng).unwrap();
    let x = Mat::from_fn(rows, d, |_, _| T::from_f64(rng.random_range(-1.0..1.0)));
    let mut pred = Predictor::new();
    c.bench_function(&named::<T>(name), |b| {
        b.iter(|| black_box(pred.predict(&net, x.as_ref()).unwrap()[(0, 0)]))
    });
}

fn core(c: &mut Criterion) {
    precision::<f64>(c);
    precision::<f32>(c);
}

/// Every bench in precision `T`.
fn precision<T: Float>(c: &mut Criterion) {
    q_step_bench::<T>(c, "fqe_step_d5_a9", NetSpec::fqe(5, 9), false, Loss::Mse);
    regression_bench::<T>(c, "mbe_step_14_4", NetSpec::mbe(14, 4));
    q_step_bench::<T>(
        c,
        "dqn_step_5_9",
        NetSpec::dqn(5, 9),
        true,
        Loss::Huber { delta: 1.0 },
    );
    forward_bench::<T>(c, "mbe_forward_2500", NetSpec::mbe(14, 4), 2500);
    forward_bench::<T>(c, "mbe_forward_1", NetSpec::mbe(14, 4), 1);
    q_step_bench::<T>(
        c,
        "peer_w1_fqe_step_14_1",
        NetSpec::residual(14, 50, 2, 1),
        false,
        Loss::Mse,
    );
    regression_bench::<T>(c, "peer_w2_mbe_step_14_5", NetSpec::mbe(14, 5));
    forward_bench::<T>(c, "peer_w3_forward_2500_14_5", NetSpec::mbe(14, 5), 2500);
}

criterion_group!(benches, core);
criterion_main!(benches);
