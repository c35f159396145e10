//! Numeric-core tests: initialization, Adam, training, serialization, seeds, scaling.

#![allow(clippy::needless_range_loop)] // parallel arrays indexed together read clearer

use faer::Mat;
use rand::{Rng as _, RngExt, SeedableRng};
use ssw::Scalar;
use ssw::nn::init::{TRUNCATED_STD, standard_truncated, weight};
use ssw::nn::{
    Adam, AdamConfig, Layer, Loss, NetSpec, Network, ParamLayout, Params, Tape, Trainer,
};
use ssw::scaling::FeatureScaler;
use ssw::seed::{Rng, derive_seed, stream};

#[test]
fn truncated_normal_support_and_variance() {
    let mut rng = Rng::seed_from_u64(11);
    let n = 100_000;
    let zs: Vec<Scalar> = (0..n).map(|_| standard_truncated(&mut rng)).collect();
    assert!(zs.iter().all(|z| z.abs() <= 2.0), "a draw beyond 2 sd");
    // The truncated distribution's standard deviation is the documented constant.
    let var_z = zs.iter().map(|z| z * z).sum::<Scalar>() / n as Scalar;
    assert!(
        (var_z.sqrt() / TRUNCATED_STD - 1.0).abs() < 0.01,
        "sd {}",
        var_z.sqrt()
    );
    for fan_in in [5usize, 50, 200] {
        let ws: Vec<Scalar> = (0..n).map(|_| weight(&mut rng, fan_in)).collect();
        let mean = ws.iter().sum::<Scalar>() / n as Scalar;
        let var = ws.iter().map(|w| (w - mean).powi(2)).sum::<Scalar>() / (n - 1) as Scalar;
        let want = 1.0 / fan_in as Scalar;
        assert!(
            (var / want - 1.0).abs() < 0.02,
            "fan_in {fan_in}: var {var} vs {want}"
        );
        let bound = 2.0 * want.sqrt() / TRUNCATED_STD;
        assert!(ws.iter().all(|w| w.abs() <= bound * (1.0 + 1e-12)));
    }
}

#[test]
fn network_init_uses_fan_in_and_zero_biases() {
    let mut rng = Rng::seed_from_u64(2);
    let net = Network::init(NetSpec::mbe(14, 4), &mut rng).unwrap();
    let p = net.params();
    // Tensor 2 is the 200x200 weight of the second layer, tensor 3 its bias.
    let w = p.slice(ssw::nn::ParamId(2));
    let var = w.iter().map(|x| x * x).sum::<Scalar>() / w.len() as Scalar;
    assert!((var * 200.0 - 1.0).abs() < 0.03, "var {var}");
    assert!(p.slice(ssw::nn::ParamId(3)).iter().all(|&b| b == 0.0));
}

/// Adam's first two steps against the closed form, written out:
/// step 1: m = 0.1 g, v = 0.001 g^2, mhat = g, vhat = g^2, p1 = p0 - lr g / (|g| + eps);
/// step 2 with gradient h: m = 0.09 g + 0.1 h, v = 0.000999 g^2 + 0.001 h^2,
/// mhat = m / 0.19, vhat = v / 0.001999, p2 = p1 - lr mhat / (sqrt(vhat) + eps).
#[test]
fn adam_steps_match_closed_form() {
    let mut layout = ParamLayout::new();
    layout.push(1, 3);
    let mut p = Params::from_data(layout.clone(), vec![1.0, -2.0, 0.5]).unwrap();
    let g = Params::from_data(layout.clone(), vec![0.3, -4.0, 1e-9]).unwrap();
    let h = Params::from_data(layout, vec![-0.2, 1.0, 2.0]).unwrap();
    let cfg = AdamConfig::with_lr(0.01);
    let mut adam = Adam::new(&cfg.check().unwrap(), &p);
    let p0 = p.as_slice().to_vec();
    adam.step(&mut p, &g);
    let mut p1 = Vec::new();
    for i in 0..3 {
        let gi = g.as_slice()[i];
        let want = p0[i] - 0.01 * gi / (gi.abs() + 1e-8);
        assert!((p.as_slice()[i] - want).abs() < 1e-15, "step 1 [{i}]");
        p1.push(p.as_slice()[i]);
    }
    adam.step(&mut p, &h);
    for i in 0..3 {
        let (gi, hi) = (g.as_slice()[i], h.as_slice()[i]);
        let m = 0.09 * gi + 0.1 * hi;
        let v = 0.999 * 0.001 * gi * gi + 0.001 * hi * hi;
        let mhat = m / (1.0 - 0.81);
        let vhat = v / (1.0 - 0.999 * 0.999);
        let want = p1[i] - 0.01 * mhat / (vhat.sqrt() + 1e-8);
        assert!((p.as_slice()[i] - want).abs() < 1e-14, "step 2 [{i}]");
    }
    assert_eq!(adam.steps(), 2);
}

#[test]
fn adam_config_is_checked() {
    for bad in [
        AdamConfig::with_lr(0.0),
        AdamConfig::with_lr(Scalar::NAN),
        AdamConfig {
            beta1: 1.0,
            ..AdamConfig::default()
        },
        AdamConfig {
            eps: -1.0,
            ..AdamConfig::default()
        },
    ] {
        assert!(bad.check().is_err(), "{bad:?}");
    }
    assert!(AdamConfig::default().check().is_ok());
}

/// The smooth function the FQE-shaped net fits: one output per action.
fn smooth(x: &[Scalar], a: usize) -> Scalar {
    (2.0 * x[0]).sin() + x[1] * x[2] + 0.5 * (3.0 * x[3]).cos() + 0.2 * a as Scalar * x[4]
}

/// The FQE-shaped net (d = 5, 9 actions) fits a smooth function of the state and action:
/// 4000 Adam steps (lr 1e-3, batch 32) bring the held-out MSE on 1000 points from 1.34
/// to 0.0041 (measured with `cargo test --test core fqe_net -- --nocapture`); the bound
/// is 0.01.
#[test]
fn fqe_net_fits_a_smooth_function() {
    let mut rng = Rng::seed_from_u64(21);
    let mut net = Network::init(NetSpec::fqe(5, 9), &mut rng).unwrap();
    let mut trainer = Trainer::new(&net, &AdamConfig::default().check().unwrap());
    let sample = |rng: &mut Rng, n: usize| {
        let x = Mat::from_fn(n, 5, |_, _| rng.random_range(-1.0..1.0));
        let a: Vec<usize> = (0..n).map(|_| rng.random_range(0..9)).collect();
        let y: Vec<Scalar> = (0..n)
            .map(|i| smooth(&(0..5).map(|j| x[(i, j)]).collect::<Vec<_>>(), a[i]))
            .collect();
        (x, a, y)
    };
    let (tx, ta, ty) = sample(&mut rng, 1000);
    let held_out = |net: &Network| {
        let mut tape = Tape::new();
        let q = net.predict(&mut tape, tx.as_ref()).unwrap();
        (0..1000)
            .map(|i| (q[(i, ta[i])] - ty[i]).powi(2))
            .sum::<Scalar>()
            / 1000.0
    };
    let start = held_out(&net);
    for _ in 0..4000 {
        let (x, a, y) = sample(&mut rng, 32);
        trainer
            .q_step(&mut net, x.as_ref(), &a, &y, Loss::Mse)
            .unwrap();
    }
    let end = held_out(&net);
    eprintln!("held-out MSE: {start:.4} -> {end:.5}");
    assert!(start > 0.3, "the untrained net already fits ({start})");
    assert!(
        end < 0.01,
        "held-out MSE {end} after training (from {start})"
    );
}

#[test]
fn network_json_round_trip_is_bit_exact() {
    let mut rng = Rng::seed_from_u64(8);
    for spec in [NetSpec::dqn(5, 9), NetSpec::fqe(3, 3), NetSpec::mbe(14, 4)] {
        let mut net = Network::init(spec, &mut rng).unwrap();
        // Awkward values: subnormal, tiny, huge, negative zero.
        let p = net.params_mut().as_mut_slice();
        p[0] = 5e-324;
        p[1] = -0.0;
        p[2] = 1.0 / 3.0;
        p[3] = 1.234_567_890_123_456_7e300;
        let text = net.to_json().unwrap();
        let back = Network::from_json(&text).unwrap();
        let a: Vec<u64> = net
            .params()
            .as_slice()
            .iter()
            .map(|v| v.to_bits())
            .collect();
        let b: Vec<u64> = back
            .params()
            .as_slice()
            .iter()
            .map(|v| v.to_bits())
            .collect();
        assert_eq!(a, b);
        assert_eq!(net.spec(), back.spec());
    }
}

#[test]
fn loading_a_mismatched_network_is_an_error() {
    let mut rng = Rng::seed_from_u64(8);
    let net = Network::init(NetSpec::dqn(5, 9), &mut rng).unwrap();
    let text = net.to_json().unwrap();
    // Claim a different architecture for the same parameters.
    let tampered = text.replacen("\"inputs\":5", "\"inputs\":6", 1);
    let err = Network::from_json(&tampered).unwrap_err().to_string();
    assert!(err.contains("network parameters"), "{err}");
    assert!(Network::from_json("{").is_err());
    assert!(Network::from_json("").is_err());
    let bad_spec = NetSpec::new(vec![
        Layer::Affine {
            inputs: 3,
            outputs: 4,
        },
        Layer::Affine {
            inputs: 5,
            outputs: 1,
        },
    ]);
    assert!(bad_spec.is_err());
}

#[test]
fn predict_rejects_the_wrong_width() {
    let mut rng = Rng::seed_from_u64(8);
    let net = Network::init(NetSpec::dqn(5, 9), &mut rng).unwrap();
    let mut tape = Tape::new();
    let x = Mat::<Scalar>::zeros(3, 4);
    let err = net.predict(&mut tape, x.as_ref()).unwrap_err().to_string();
    assert!(err.contains("expected 5 columns"), "{err}");
}

#[test]
fn non_finite_loss_is_an_error_and_leaves_parameters() {
    let mut rng = Rng::seed_from_u64(8);
    let mut net = Network::init(NetSpec::dqn(2, 3), &mut rng).unwrap();
    let before = net.clone();
    let mut trainer = Trainer::new(&net, &AdamConfig::default().check().unwrap());
    let x = Mat::from_fn(4, 2, |_, _| 0.5);
    let y = [1.0, Scalar::NAN, 0.0, 0.0];
    let err = trainer
        .q_step(&mut net, x.as_ref(), &[0, 1, 2, 0], &y, Loss::Mse)
        .unwrap_err();
    assert!(err.to_string().contains("step 1"), "{err}");
    assert_eq!(net, before);
    let err = trainer.q_step(&mut net, x.as_ref(), &[0, 1, 3, 0], &[0.0; 4], Loss::Mse);
    assert!(err.unwrap_err().to_string().contains("action 3"));
}

/// The first outputs of a seeded ChaCha8Rng and of the crate's seed derivation, pinned:
/// a dependency bump that changes random streams (and so every seeded result) fails here.
#[test]
fn random_streams_are_pinned() {
    let mut rng = Rng::seed_from_u64(42);
    let first: Vec<u64> = (0..3).map(|_| rng.next_u64()).collect();
    assert_eq!(
        first, PINNED_CHACHA8_SEED42,
        "ChaCha8Rng::seed_from_u64(42) changed"
    );
    assert_eq!(
        derive_seed(0, "fqe/member0"),
        PINNED_DERIVED,
        "derive_seed changed"
    );
    let mut s = stream(7, "data/b1");
    let x: Scalar = s.random_range(0.0..1.0);
    assert_eq!(
        x.to_bits(),
        PINNED_STREAM_UNIFORM,
        "stream or random_range changed"
    );
}

const PINNED_CHACHA8_SEED42: [u64; 3] = [
    12578764544318200737,
    17529487244874322312,
    7886285670807131020,
];
const PINNED_DERIVED: u64 = 15699670677767008712;
const PINNED_STREAM_UNIFORM: u64 = 4605044477972031738;

#[test]
fn feature_scaler_maps_bounds_to_unit_interval() {
    let s = FeatureScaler::new(vec![0.0, -0.1, 0.0], vec![5.0, 0.1, 300.0]).unwrap();
    let mut out = [0.0; 3];
    s.scale_into(&[0.0, 0.1, 150.0], &mut out);
    assert_eq!(out, [-1.0, 1.0, 0.0]);
    for i in 0..3 {
        let x = s.unscale(i, 0.3);
        assert!((s.scale(i, x) - 0.3).abs() < 1e-15);
    }
    assert!(FeatureScaler::new(vec![1.0], vec![1.0]).is_err());
    assert!(FeatureScaler::new(vec![0.0], vec![Scalar::INFINITY]).is_err());
    assert!(FeatureScaler::new(vec![0.0, 1.0], vec![1.0]).is_err());
}

/// A probe of faer's sequential products on the machine it runs on, not a contract of
/// this crate: does a row's prediction depend on the batch it rides in? Each of 1200 rows
/// is predicted first beside one other row, then inside 300 batches of random size and
/// random rows (repeats allowed). Rows in blocks of at least 2 rows must give the same
/// bits; rows in a one-row block (a batch of 1, or the last row of a batch of 256 j + 1
/// under [`PREDICT_BLOCK_ROWS`](ssw::nn::PREDICT_BLOCK_ROWS)) take faer's matrix-vector
/// path and are only counted. docs/performance.md says what this means for sharing
/// rollouts between passes.
#[test]
#[ignore = "a probe of the matrix kernels on this machine: cargo test --test it batch_probe -- --ignored --nocapture"]
fn batch_probe_a_rows_prediction_depends_on_its_batch_only_through_one_row_blocks() {
    use ssw::nn::{PREDICT_BLOCK_ROWS, Predictor};
    for (spec, name) in [
        (NetSpec::mbe(14, 4), "MBE 14 -> 4"),
        (NetSpec::mbe(20, 17), "MBE 20 -> 17"),
        (NetSpec::fqe(5, 9), "FQE 5 -> 9"),
        (NetSpec::dqn(4, 2), "DQN 4 -> 2"),
    ] {
        let mut rng = Rng::seed_from_u64(1);
        let net = Network::init(spec, &mut rng).unwrap();
        let (n, d, outs) = (1200, net.inputs(), net.outputs());
        let x = Mat::from_fn(n, d, |i, j| ((i * d + j) as Scalar * 0.37).sin());
        let mut pred = Predictor::new();
        let bits = |o: faer::MatRef<'_, Scalar>, r: usize| -> Vec<u64> {
            (0..outs).map(|j| o[(r, j)].to_bits()).collect()
        };
        let alone: Vec<Vec<u64>> = (0..n)
            .map(|i| {
                let pair = Mat::from_fn(2, d, |r, j| x[(if r == 0 { i } else { 0 }, j)]);
                bits(pred.predict(&net, pair.as_ref()).unwrap(), 0)
            })
            .collect();
        let (mut single, mut single_differ, mut rows) = (0, 0, 0);
        for trial in 0..300 {
            let m: usize = if trial < 20 {
                trial + 1
            } else {
                rng.random_range(2..=n)
            };
            let pick: Vec<usize> = (0..m).map(|_| rng.random_range(0..n)).collect();
            let batch = Mat::from_fn(m, d, |r, j| x[(pick[r], j)]);
            let o = pred.predict(&net, batch.as_ref()).unwrap();
            for (r, &i) in pick.iter().enumerate() {
                let one_row_block = m % PREDICT_BLOCK_ROWS == 1 && r == m - 1;
                if one_row_block {
                    single += 1;
                    single_differ += usize::from(bits(o, r) != alone[i]);
                } else {
                    rows += 1;
                    assert_eq!(bits(o, r), alone[i], "{name}: row {i} in a batch of {m}");
                }
            }
        }
        eprintln!(
            "{name}: {rows} rows in blocks of 2 or more, all equal bit for bit; \
             {single_differ} of {single} rows in one-row blocks differ"
        );
    }
}
