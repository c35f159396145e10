//! The numeric core in both precisions: `f32` training follows the `f64` curve on a
//! small regression, from the same initialization (rounded) and the same batches.

use faer::Mat;
use rand::{RngExt, SeedableRng};
use ssw::nn::{AdamConfig, Float, NetSpec, Network, Predictor, Trainer};
use ssw::seed::Rng;

/// Losses of 400 Adam steps regressing `y = sin(2 x0) + x1 x2` with a 3 -> 32 -> 32 -> 1
/// net, batch 32, in precision `T`; the data are drawn in f64 and rounded.
fn curve<T: Float>() -> (Vec<f64>, Network<T>) {
    let mut rng = Rng::seed_from_u64(7);
    let mut net = Network::<T>::init_in(NetSpec::plain(3, &[32, 32], 1), &mut rng).unwrap();
    let mut trainer = Trainer::new(&net, &AdamConfig::with_lr(3e-3).check().unwrap());
    let mut losses = Vec::new();
    for _ in 0..400 {
        let raw: Vec<[f64; 3]> = (0..32)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
            .collect();
        let x = Mat::from_fn(32, 3, |i, j| T::from_f64(raw[i][j]));
        let y = Mat::from_fn(32, 1, |i, _| {
            let [a, b, c] = raw[i];
            T::from_f64((2.0 * a).sin() + b * c)
        });
        let loss = trainer
            .regression_step(&mut net, x.as_ref(), y.as_ref())
            .unwrap();
        losses.push(loss.to_f64());
    }
    (losses, net)
}

#[test]
fn f32_training_follows_the_f64_curve() {
    let (l64, n64) = curve::<f64>();
    let (l32, n32) = curve::<f32>();
    // The task is learnable: the loss falls by more than half (so the comparison below
    // is about a real training curve, not a flat one).
    let head: f64 = l64[..20].iter().sum::<f64>() / 20.0;
    let tail: f64 = l64[380..].iter().sum::<f64>() / 20.0;
    assert!(tail < 0.5 * head, "f64 loss {head} -> {tail}");
    // Step by step, the two curves agree to well under a percent of the loss.
    let worst = l64
        .iter()
        .zip(&l32)
        .map(|(a, b)| (a - b).abs() / a.abs().max(1e-3))
        .fold(0.0, f64::max);
    assert!(worst < 1e-2, "worst relative loss gap {worst}");
    // And so do the trained nets' predictions on fresh inputs.
    let x64 = Mat::from_fn(64, 3, |i, j| ((i * 3 + j) as f64 * 0.37).sin());
    let x32 = Mat::from_fn(64, 3, |i, j| x64[(i, j)] as f32);
    let mut p64 = Predictor::new();
    let mut p32 = Predictor::new();
    let a = p64.predict(&n64, x64.as_ref()).unwrap().to_owned();
    let b = p32.predict(&n32, x32.as_ref()).unwrap().to_owned();
    for i in 0..64 {
        let gap = (a[(i, 0)] - b[(i, 0)] as f64).abs();
        assert!(
            gap < 1e-2,
            "row {i}: f64 {} vs f32 {}",
            a[(i, 0)],
            b[(i, 0)]
        );
    }
}

#[test]
fn f32_networks_round_trip_through_json_exactly() {
    let mut rng = Rng::seed_from_u64(3);
    let net = Network::<f32>::init_in(NetSpec::fqe(4, 3), &mut rng).unwrap();
    let text = net.to_json().unwrap();
    let back = Network::<f32>::from_json_in(&text).unwrap();
    assert_eq!(back, net);
    // An f32 net is its f64 initialization rounded: the same stream, the same weights.
    let mut rng = Rng::seed_from_u64(3);
    let wide = Network::init(NetSpec::fqe(4, 3), &mut rng).unwrap();
    for (w, n) in wide.params().as_slice().iter().zip(net.params().as_slice()) {
        assert_eq!(*w as f32, *n);
    }
}

/// A tiny Mountain Car run with f32 estimators: identical for 1 and 2 threads, its own
/// artifact keys (nothing of an f64 run in the same directory is reused), close to the
/// f64 run, and an f64 configuration serializes as before (no precision field).
#[cfg(feature = "json")]
#[test]
fn f32_runs_are_thread_independent_and_keyed_apart_from_f64() {
    use ssw::env::EnvId;
    use ssw::experiment::{ExperimentConfig, Preset, run_env};
    use ssw::nn::Precision;
    use ssw::progress::Silent;
    use std::path::Path;

    let fixtures = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/policies"));
    let out = std::env::temp_dir().join(format!("ssw-f32-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut wide = ExperimentConfig::new(Preset::Tiny, EnvId::MountainCar);
    wide.ablation_fqe_no_rule = false;
    wide.ablation_reward_models.clear();
    let narrow = ExperimentConfig {
        precision: Precision::F32,
        ..wide.clone()
    };
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let run = |c: &ExperimentConfig, dir: Option<&Path>| {
        run_env(
            EnvId::MountainCar,
            &c.check().unwrap(),
            fixtures,
            dir,
            4,
            &Silent,
        )
        .unwrap()
    };
    let (a, b) = (
        pool(1).install(|| run(&narrow, None)),
        pool(2).install(|| run(&narrow, None)),
    );
    assert_eq!(a.pairs, b.pairs, "f32 results depend on the thread count");
    let first = run(&wide, Some(&out));
    let other = run(&narrow, Some(&out));
    // Shared with the f64 run: the logged data (2) and each policy's tuples with ground
    // truth (5), which do not involve the estimators; every member and prediction set
    // is the f32 run's own.
    assert_eq!(other.reused, 7);
    assert_eq!(other.computed, first.computed - 7);
    assert_eq!(other.pairs, a.pairs);
    // Same data, same streams: the f32 estimates are the f64 ones up to rounding
    // carried through training, not another experiment.
    for (p64, p32) in first.pairs.iter().zip(&other.pairs) {
        assert_ne!(
            p64.estimates.fqe, p32.estimates.fqe,
            "the precision changes the members"
        );
        let (x, y) = (
            p64.estimates.mae[ssw::estimate::Method::Avg],
            p32.estimates.mae[ssw::estimate::Method::Avg],
        );
        assert!(
            (x - y).abs() <= 0.25 * x.abs().max(1.0),
            "{}/{}: AVG MAE {x} (f64) vs {y} (f32)",
            p64.behavior,
            p64.policy
        );
    }
    let text = serde_json::to_string(&wide).unwrap();
    assert!(!text.contains("precision"), "{text}");
    assert!(
        serde_json::to_string(&narrow)
            .unwrap()
            .contains("\"precision\":\"f32\"")
    );
    let _ = std::fs::remove_dir_all(&out);
}
