//! The per-environment pipeline on the tiny preset: every pair and ablation computed,
//! errors finite, a rerun reusing every artifact with identical results, an interrupted
//! run recomputing only what is missing, and a changed configuration reusing nothing
//! it affects.
#![cfg(feature = "json")]

use std::path::Path;

use ssw::combine::stats::query_medians;
use ssw::env::EnvId;
use ssw::estimate::Method;
use ssw::experiment::analysis::estimates;
use ssw::experiment::bvft::candidate_estimates;
use ssw::experiment::{AblationKind, ExperimentConfig, Preset, run_env};
use ssw::ope::RewardModel;
use ssw::progress::Silent;

/// Artifacts of one tiny 2DWorld run: 2 data sets; 2 x 2 model-based members, each a
/// transition model and two reward models (termination-aware, and the literal one
/// reported beside it); 8 pairs x 2 FQE members (each with and without the stopping
/// rule); 5 query sets; 8 model-based prediction sets per reward model; and the
/// learned-termination ablation's 2 x 2 classifiers and 8 prediction sets; and 8 sets of
/// model-based predictions on BVFT's subsamples.
const TINY_ARTIFACTS: usize = 2 + 4 + 8 + 16 + 5 + 16 + 4 + 8 + 8;

#[test]
fn tiny_run_resumes_and_never_reuses_stale_artifacts() {
    let fixtures = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/policies"));
    let out = std::env::temp_dir().join(format!("ssw-exp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let config = ExperimentConfig::new(Preset::Tiny, EnvId::TwoDWorld);
    let first = run_env(
        EnvId::TwoDWorld,
        &config.check().unwrap(),
        fixtures,
        Some(&out),
        1,
        &Silent,
    )
    .unwrap();
    assert_eq!(first.pairs.len(), 8);
    assert_eq!((first.reused, first.computed), (0, TINY_ARTIFACTS));
    let names: Vec<String> = first.pairs.iter().map(|p| p.name()).collect();
    assert_eq!(
        names,
        [
            "b1/b1", "b1/e1", "b1/e2", "b1/e3", "b2/b2", "b2/e1", "b2/e2", "b2/e3"
        ]
    );
    for p in &first.pairs {
        assert_eq!(p.truth.q.len(), config.tuples);
        assert_eq!(
            (p.estimates.fqe.members(), p.estimates.mb.members()),
            (config.members, config.members)
        );
        assert_eq!(p.estimates.sswpr.len(), config.tuples);
        let mae = &p.estimates.mae;
        assert_eq!(mae.methods().collect::<Vec<_>>(), Method::COMPETING);
        for (_, &v) in mae.iter() {
            assert!(v.is_finite() && v >= 0.0);
        }
        // SSW lies between the two medians, so its error is at most the worse one's.
        assert!(mae[Method::Ssw] <= mae[Method::Fqe].max(mae[Method::Mb]) + 1e-9);
        // SSWPR's step weights: k of them, a distribution.
        assert_eq!(p.estimates.sswpr_weights.len(), config.sswpr_k);
        assert!((p.estimates.sswpr_weights.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        // Ablations: two c, two k, FQE without its rule, FQE keeping its lowest-TD
        // network, MB with its termination learned; the k ablations keep SSW, the rule ablation changes FQE (its members run
        // the whole budget).
        let names: Vec<String> = p
            .estimates
            .ablations
            .iter()
            .map(|a| a.kind.to_string())
            .collect();
        assert_eq!(
            names,
            [
                "c = 0.15",
                "c = 0.25",
                "k = 3",
                "k = 7",
                "FQE rule none",
                "FQE keep lowest_td",
                "MB termination learned"
            ]
        );
        let ablation = |kind| p.estimates.ablation(kind).expect("the tiny preset runs it");
        for kind in [AblationKind::K(3), AblationKind::K(7)] {
            let a = ablation(kind);
            assert_eq!(a.ssw, p.estimates.ssw);
            assert_eq!(a.mae[Method::Fqe], mae[Method::Fqe]);
        }
        // Without the rule a member keeps its best-TD network of the whole budget, which
        // can be the one the rule kept: nothing to assert beyond finite errors here
        // (the fqe tests check the two-rule fit against separate fits).
        let no_rule = ablation(AblationKind::FqeNoRule);
        assert!(no_rule.mae[Method::Fqe].is_finite() && no_rule.mae[Method::Sswpr].is_finite());
        // The learned termination changes MB (and so everything downstream), not FQE; its
        // row carries its MB medians, the other rows none.
        let learned = ablation(AblationKind::MbTerminationLearned);
        assert_eq!(learned.mae[Method::Fqe], mae[Method::Fqe]);
        assert_eq!(learned.mb.as_ref().map(Vec::len), Some(config.tuples));
        assert!(learned.mae[Method::Mb].is_finite() && learned.mae[Method::Ssw].is_finite());
        assert!(
            p.estimates
                .ablations
                .iter()
                .all(|a| a.mb.is_some() == a.kind.changes_mb())
        );
        // Values over reset states: finite; the true value of a 2DWorld policy lies between
        // "never reach the goal" (-95.1) and the goal's best case.
        let v = &p.estimates.values;
        assert!(v.methods.iter().all(|(_, x)| x.is_finite()) && v.methods.len() == 4);
        assert!(v.truth >= -95.2 && v.truth < 10.0, "{}", v.truth);
        // The literal reward model beside the main one, with its own MB, SSW, SSWPR.
        assert_eq!(p.estimates.reward_model, RewardModel::TerminationAware);
        let literal = &p.reward_variants[0];
        assert_eq!(literal.reward_model, RewardModel::StateAction);
        assert_eq!(literal.mae[Method::Fqe], mae[Method::Fqe], "FQE is shared");
        assert_eq!(literal.ssw.len(), config.tuples);
        for d in p
            .diagnostics
            .mb_diagnostics
            .iter()
            .chain(&literal.mb_diagnostics)
        {
            assert!((0.0..=1.0).contains(&d.horizon_share) && d.mean_length >= 1.0);
        }
        assert!(p.truth.mean_steps >= 1.0);
        // BVFT's pick: one of the 2 x (members + 1) candidates, scored on a subsample of
        // the configured size; its row in the analysis is that candidate's estimates.
        let b = p
            .estimates
            .bvft
            .as_ref()
            .expect("the tiny preset runs BVFT");
        assert_eq!(b.transitions, config.bvft_transitions);
        assert_eq!(b.scores.len(), 2 * (config.members + 1));
        let picked = candidate_estimates(&b.selected, &p.estimates.fqe, &p.estimates.mb)
            .expect("the pick names a member the pair has");
        let row = &estimates(p).estimates[Method::Bvft];
        assert_eq!(row, &picked);
        let median = |e: &ssw::predictions::Predictions| query_medians(e);
        match (b.selected.method.as_str(), b.selected.member) {
            ("FQE", None) => assert_eq!(row, &median(&p.estimates.fqe)),
            ("MB", None) => assert_eq!(row, &median(&p.estimates.mb)),
            ("FQE", Some(k)) => assert_eq!(row, &p.estimates.fqe.member(k).collect::<Vec<_>>()),
            ("MB", Some(k)) => assert_eq!(row, &p.estimates.mb.member(k).collect::<Vec<_>>()),
            other => panic!("unknown candidate {other:?}"),
        }
    }
    // Rerun: every artifact comes from disk; results identical.
    let second = run_env(
        EnvId::TwoDWorld,
        &config.check().unwrap(),
        fixtures,
        Some(&out),
        1,
        &Silent,
    )
    .unwrap();
    assert_eq!((second.reused, second.computed), (TINY_ARTIFACTS, 0));
    assert_eq!(second.pairs, first.pairs);
    // An interrupted run leaves some artifacts missing (and, at worst, an unreadable
    // one): exactly those are recomputed, to the same values.
    let dir = out.join("2dworld");
    std::fs::remove_file(dir.join("mbe-transition-b2-m1.json")).unwrap();
    std::fs::remove_file(dir.join("mb-predictions-termination_aware-b1-e2.json")).unwrap();
    std::fs::write(dir.join("fqe-b2-e3-m0.json"), b"{\"key\": \"trunc").unwrap();
    let resumed = run_env(
        EnvId::TwoDWorld,
        &config.check().unwrap(),
        fixtures,
        Some(&out),
        1,
        &Silent,
    )
    .unwrap();
    assert_eq!((resumed.reused, resumed.computed), (TINY_ARTIFACTS - 3, 3));
    assert_eq!(resumed.pairs, first.pairs);
    // A changed configuration (or seed) recomputes everything it touches, and only that.
    let mut changed = config.clone();
    changed.sswpr_k = 4;
    let fourth = run_env(
        EnvId::TwoDWorld,
        &changed.check().unwrap(),
        fixtures,
        Some(&out),
        1,
        &Silent,
    )
    .unwrap();
    assert_eq!(
        fourth.computed, 0,
        "a horizon within the recorded rollouts reuses them"
    );
    changed.ablation_k = vec![3, 8];
    let fifth = run_env(
        EnvId::TwoDWorld,
        &changed.check().unwrap(),
        fixtures,
        Some(&out),
        1,
        &Silent,
    )
    .unwrap();
    assert_eq!(
        fifth.computed, 24,
        "longer rollouts redo the model-based predictions (both reward models and the \
         learned termination's)"
    );
    // Back to the configured horizon: those 24 are stale again.
    let back = run_env(
        EnvId::TwoDWorld,
        &config.check().unwrap(),
        fixtures,
        Some(&out),
        1,
        &Silent,
    )
    .unwrap();
    assert_eq!(back.computed, 24);
    assert_eq!(back.pairs, first.pairs);
    let mut changed = config.clone();
    changed.fqe.lr = 2e-3;
    let third = run_env(
        EnvId::TwoDWorld,
        &changed.check().unwrap(),
        fixtures,
        Some(&out),
        1,
        &Silent,
    )
    .unwrap();
    assert_eq!(
        (third.reused, third.computed),
        (TINY_ARTIFACTS - 16, 16),
        "only the FQE members depend on FQE's lr"
    );
    // Another seed reuses nothing: a run of seed 2 into the same directory, on the main
    // estimates alone (without the literal reward model and BVFT), then with both:
    // adding them fits only the literal model's 4 reward models and its 8 prediction
    // sets (the transition nets are shared) and rolls out on BVFT's 8 subsample pairs;
    // nothing is refitted for BVFT.
    let mut main_only = config.clone();
    main_only.ablation_reward_models.clear();
    main_only.bvft_transitions = 0;
    let fresh = run_env(
        EnvId::TwoDWorld,
        &main_only.check().unwrap(),
        fixtures,
        Some(&out),
        2,
        &Silent,
    )
    .unwrap();
    assert_eq!(fresh.reused, 0, "another seed reuses nothing");
    let added = run_env(
        EnvId::TwoDWorld,
        &config.check().unwrap(),
        fixtures,
        Some(&out),
        2,
        &Silent,
    )
    .unwrap();
    assert!(fresh.pairs.iter().all(|p| p.reward_variants.is_empty()));
    assert!(fresh.pairs.iter().all(|p| p.estimates.bvft.is_none()));
    assert_eq!((fresh.computed, added.computed), (TINY_ARTIFACTS - 20, 20));
    for (a, f) in added.pairs.iter().zip(&fresh.pairs) {
        assert_eq!(
            a.estimates.mae, f.estimates.mae,
            "the main estimates do not depend on the variant"
        );
        assert_eq!(a.reward_variants.len(), 1);
    }
    std::fs::remove_dir_all(&out).unwrap();
}

/// Spearman by hand: identical order 1, reversed -1; with a tie, ranks a = (1.5, 1.5, 3, 4)
/// against b = (1, 2, 3, 4): cov 4.5, var_a 4.5, var_b 5, rho = 4.5 / sqrt(22.5) = 0.9487.
#[test]
fn spearman_by_hand() {
    use ssw::estimate::selection::spearman;
    assert!((spearman(&[1.0, 2.0, 3.0, 4.0], &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
    assert!((spearman(&[4.0, 3.0, 2.0, 1.0], &[10.0, 20.0, 30.0, 40.0]) + 1.0).abs() < 1e-12);
    let rho = spearman(&[1.0, 1.0, 2.0, 3.0], &[1.0, 2.0, 3.0, 4.0]);
    assert!((rho - 4.5 / 22.5_f64.sqrt()).abs() < 1e-12, "{rho}");
    assert!(spearman(&[1.0, 1.0], &[1.0, 2.0]).is_nan());
}
