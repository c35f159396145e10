//! The per-environment pipeline on the tiny preset: every pair computed, errors finite,
//! a rerun reusing every fitted ensemble with identical results, and a changed
//! configuration reusing none.
#![cfg(feature = "json")]

use std::path::Path;

use ssw::env::EnvId;
use ssw::experiment::{ExperimentConfig, Preset, Silent, run_env};

#[test]
fn tiny_run_resumes_and_never_reuses_stale_fits() {
    let fixtures = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/policies"));
    let out = std::env::temp_dir().join(format!("ssw-exp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let config = ExperimentConfig::new(Preset::Tiny, EnvId::TwoDWorld);
    let first = run_env(EnvId::TwoDWorld, &config, fixtures, Some(&out), 1, &Silent).unwrap();
    assert_eq!(first.pairs.len(), 8);
    assert_eq!(first.reused, 0);
    let names: Vec<String> = first
        .pairs
        .iter()
        .map(|p| format!("{}/{}", p.behavior, p.policy))
        .collect();
    assert_eq!(
        names,
        [
            "b1/b1", "b1/e1", "b1/e2", "b1/e3", "b2/b2", "b2/e1", "b2/e2", "b2/e3"
        ]
    );
    for p in &first.pairs {
        assert_eq!(p.truth.len(), config.tuples);
        assert_eq!((p.fqe.len(), p.mb.len()), (config.members, config.members));
        for v in [p.mae.fqe, p.mae.mb, p.mae.avg, p.mae.ssw] {
            assert!(v.is_finite() && v >= 0.0);
        }
        // SSW lies between the two medians, so its error is at most the worse one's.
        assert!(p.mae.ssw <= p.mae.fqe.max(p.mae.mb) + 1e-9);
        // Values over reset states: finite; the true value of a 2DWorld policy lies between
        // "never reach the goal" (-95.1) and the goal's best case.
        let v = &p.values;
        assert!([v.fqe, v.mb, v.avg, v.ssw].iter().all(|x| x.is_finite()));
        assert!(v.truth >= -95.2 && v.truth < 10.0, "{}", v.truth);
    }
    // Rerun: every ensemble (2 model-based, 8 FQE) comes from disk; results identical.
    let second = run_env(EnvId::TwoDWorld, &config, fixtures, Some(&out), 1, &Silent).unwrap();
    assert_eq!(second.reused, 10);
    assert_eq!(second.pairs, first.pairs);
    // A changed configuration (or seed) refits everything it touches.
    let mut changed = config.clone();
    changed.fqe.lr = 2e-3;
    let third = run_env(EnvId::TwoDWorld, &changed, fixtures, Some(&out), 1, &Silent).unwrap();
    assert_eq!(
        third.reused, 2,
        "only the model-based fits are unaffected by FQE's lr"
    );
    let fourth = run_env(EnvId::TwoDWorld, &config, fixtures, Some(&out), 2, &Silent).unwrap();
    assert_eq!(fourth.reused, 0);
    std::fs::remove_dir_all(&out).unwrap();
}

/// Spearman by hand: identical order 1, reversed -1; with a tie, ranks a = (1.5, 1.5, 3, 4)
/// against b = (1, 2, 3, 4): cov 4.5, var_a 4.5, var_b 5, rho = 4.5 / sqrt(22.5) = 0.9487.
#[test]
fn spearman_by_hand() {
    use ssw::experiment::report::spearman;
    assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
    assert!((spearman(&[4.0, 3.0, 2.0, 1.0], &[10.0, 20.0, 30.0, 40.0]) + 1.0).abs() < 1e-12);
    let rho = spearman(&[1.0, 1.0, 2.0, 3.0], &[1.0, 2.0, 3.0, 4.0]);
    assert!((rho - 4.5 / 22.5_f64.sqrt()).abs() < 1e-12, "{rho}");
    assert!(spearman(&[1.0, 1.0], &[1.0, 2.0]).is_nan());
}
