//! Episodes that end where the log says: Gymnasium's `terminated` / `truncated` in logs,
//! declared termination regions in specs, the learned termination model (a known region
//! boundary is recovered; truncations never become terminal labels), and the warnings of
//! an evaluation (each fires on the failure it names, none on a log the estimators
//! handle).
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use ssw::Scalar;
use ssw::data::log::{EndFlags, Log};
use ssw::data::{Dataset, Transition};
use ssw::env::{Task, TaskSpec, UserTask};
use ssw::estimate::Method;
use ssw::evaluate::{
    EvalPolicy, EvaluateConfig, EvaluateInputs, Evaluation, WarningKind, evaluate, load_policy,
};
use ssw::nn::{Predictor, cast_mat};
use ssw::ope::mbe::{fit_termination, logged_termination};
use ssw::ope::{FqeConfig, LearnedTermination, MbeConfig, Termination};
use ssw::progress::Silent;
use ssw::seed::Rng;
use ssw::states::QuerySet;

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

/// A 2-feature task on `[-1, 1]^2`, horizon 50, without a time feature.
fn square(extra: &str) -> UserTask {
    let text = format!(
        r#"{{"gamma": 0.99, "horizon": 50, "n_actions": 2, "lower": [-1, -1], "upper": [1, 1]{extra}}}"#
    );
    UserTask::new(TaskSpec::parse(text.as_bytes(), "spec").unwrap(), "spec").unwrap()
}

// ---------------------------------------------------------------- logs

const TT_HEADER: &str = "episode,t,s0,s1,action,reward,next_s0,next_s1,terminated,truncated";

fn tt_log(rows: &[&str]) -> ssw::Result<Log> {
    let text = format!("{TT_HEADER}\n{}\n", rows.join("\n"));
    let mut log = Log::parse(text.as_bytes(), "log.csv", 2)?;
    log.check(&square(""), false)?;
    Ok(log)
}

#[test]
fn terminated_and_truncated_columns_parse_and_set_the_end_of_each_episode() {
    let log = tt_log(&[
        "0,0,0,0,1,1,0.1,0,false,false",
        "0,1,0.1,0,1,1,0.2,0,true,false",
        "1,0,0,0,0,1,-0.1,0,false,false",
        "1,1,-0.1,0,0,1,-0.2,0,false,true",
        // Both flags: terminated (Gymnasium sets truncated at the limit regardless).
        "2,0,0,0,0,1,-0.1,0,True,1",
    ])
    .unwrap();
    assert_eq!(log.flags, EndFlags::TerminatedTruncated);
    // `done` is "terminated": FQE stops there and bootstraps through the cut.
    assert_eq!(log.data.terminated, vec![false, true, false, false, true]);
    assert_eq!(log.ends.terminated, 2);
    assert_eq!(log.ends.truncated, 1);
    let task = square("");
    let labels: Vec<bool> = (0..log.data.len())
        .map(|i| logged_termination(&log.data.transition(i), &task))
        .collect();
    assert_eq!(labels, vec![false, true, false, false, true]);
}

#[test]
fn an_episode_continuing_after_its_cut_names_the_line() {
    let msg = tt_log(&[
        "0,0,0,0,1,1,0.1,0,false,true",
        "0,1,0.1,0,1,1,0.2,0,false,false",
    ])
    .unwrap_err()
    .to_string();
    assert!(
        msg.contains("line 3") && msg.contains("truncated = true at line 2"),
        "{msg}"
    );
    let msg = Log::parse(
        format!("{TT_HEADER}\n0,0,0,0,1,1,0.1,0,maybe,false\n").as_bytes(),
        "log.csv",
        2,
    )
    .unwrap_err()
    .to_string();
    assert!(msg.contains("terminated") && msg.contains("maybe"), "{msg}");
}

#[test]
fn json_lines_take_either_form_of_end_flags_but_not_both() {
    let line = |flags: &str| {
        format!(
            r#"{{"episode": 0, "t": 0, "state": [0, 0], "action": 1, "reward": 1, "next_state": [0.1, 0], {flags}}}"#
        )
    };
    let log = Log::parse(
        line(r#""terminated": false, "truncated": true"#).as_bytes(),
        "log.jsonl",
        2,
    )
    .unwrap();
    assert_eq!(log.flags, EndFlags::TerminatedTruncated);
    assert_eq!(log.truncated, vec![true]);
    assert!(!log.data.terminated[0]);
    for (flags, want) in [
        (
            r#""done": true, "terminated": true, "truncated": false"#,
            "not both",
        ),
        (r#""terminated": true"#, "go together"),
        (r#""reward2": 1"#, "unknown field"),
    ] {
        let msg = Log::parse(line(flags).as_bytes(), "log.jsonl", 2)
            .unwrap_err()
            .to_string();
        assert!(msg.contains(want), "{flags}: {msg}");
    }
    let mixed = format!(
        "{}\n{}\n",
        line(r#""done": false"#),
        line(r#""terminated": false, "truncated": false"#).replace("\"t\": 0", "\"t\": 1")
    );
    let msg = Log::parse(mixed.as_bytes(), "log.jsonl", 2)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("line 2") && msg.contains("change form"),
        "{msg}"
    );
}

#[test]
fn done_at_a_featureless_horizon_is_read_as_a_cut_and_elsewhere_as_a_termination() {
    // Horizon 2 without a time feature: done on the step reaching t + 1 = 2 is the cut.
    let spec =
        r#"{"gamma": 0.9, "horizon": 2, "n_actions": 2, "lower": [-1, -1], "upper": [1, 1]}"#;
    let task = UserTask::new(TaskSpec::parse(spec.as_bytes(), "s").unwrap(), "s").unwrap();
    let text = "episode,t,s0,s1,action,reward,next_s0,next_s1,done\n\
                0,0,0,0,1,1,0.1,0,false\n0,1,0.1,0,1,1,0.2,0,true\n\
                1,0,0,0,1,1,0.1,0,true\n";
    let mut log = Log::parse(text.as_bytes(), "log.csv", 2).unwrap();
    let report = log.check(&task, false).unwrap();
    assert_eq!(log.data.terminated, vec![false, false, true]);
    assert_eq!(report.ends.done_at_horizon_read_as_truncated, 1);
    assert_eq!((report.ends.terminated, report.ends.truncated), (1, 1));
    // With a time feature the state says the horizon is reached: done stays terminal.
    let spec = r#"{"gamma": 0.9, "horizon": 2, "n_actions": 2, "lower": [-1, 0], "upper": [1, 2], "time_feature": 1}"#;
    let task = UserTask::new(TaskSpec::parse(spec.as_bytes(), "s").unwrap(), "s").unwrap();
    let text = "episode,t,s0,s1,action,reward,next_s0,next_s1,done\n\
                0,0,0,0,1,1,0.1,1,false\n0,1,0.1,1,1,1,0.2,2,true\n";
    let mut log = Log::parse(text.as_bytes(), "log.csv", 2).unwrap();
    log.check(&task, false).unwrap();
    assert_eq!(log.data.terminated, vec![false, true]);
    // ... and the learned rule's labels leave the horizon's end out.
    assert!(!logged_termination(&log.data.transition(1), &task));
}

// ---------------------------------------------------------------- specs

#[test]
fn declared_regions_end_episodes_on_leaving_and_on_entering() {
    let task = square(
        r#", "terminate_outside": {"lower": [-0.5, null], "upper": [0.5, null]},
             "terminate_inside": [{"lower": [null, 0.8], "upper": [null, null]},
                                  {"lower": [0.1, -0.1], "upper": [0.2, 0.1]}]"#,
    );
    assert!(task.spec().declares_termination());
    for (s, end) in [
        ([0.0, 0.0], false),
        ([0.6, 0.0], true),   // left the region
        ([-0.5, 0.0], false), // bounds are inclusive
        ([0.0, 0.9], true),   // entered the first box
        ([0.15, 0.0], true),  // entered the second
        ([0.15, 0.5], false),
    ] {
        assert_eq!(task.is_terminal(&s), end, "{s:?}");
    }
    assert!(!square("").spec().declares_termination());
    let msg = TaskSpec::parse(
        br#"{"gamma": 0.9, "horizon": 5, "n_actions": 2, "lower": [0, 0], "upper": [1, 1],
            "terminate_inside": [{"lower": [0], "upper": [null, null]}]}"#,
        "spec.json",
    )
    .unwrap_err()
    .to_string();
    assert!(msg.contains("terminate_inside[0].lower"), "{msg}");
}

// ---------------------------------------------------------------- the classifier

/// Episodes of a random walk on `[-1, 1]^2` that terminate on entering `x > 0.4`; every
/// `cut_every`-th episode is instead cut (truncated) on a step into that region, and all
/// others are truncated at the horizon.
fn region_data(episodes: usize, cut_every: usize, seed: u64) -> Dataset {
    let mut rng = Rng::seed_from_u64(seed);
    let mut data = Dataset::new(2);
    for e in 0..episodes {
        let mut s: [Scalar; 2] = [rng.random_range(-0.9..0.0), rng.random_range(-0.9..0.9)];
        for t in 0..50 {
            let a = rng.random_range(0..2usize);
            let next = [
                (s[0] + rng.random_range(-0.05..0.12_f64)).clamp(-1.0, 1.0),
                (s[1] + rng.random_range(-0.1..0.1_f64)).clamp(-1.0, 1.0),
            ];
            let inside = next[0] > 0.4;
            let cut = inside && cut_every > 0 && e % cut_every == 0;
            data.push(Transition {
                episode: e,
                t,
                state: &s,
                action: a,
                reward: 1.0,
                next_state: &next,
                terminated: inside && !cut,
            });
            s = next;
            if inside {
                break;
            }
        }
    }
    data
}

fn quick_mbe() -> MbeConfig {
    MbeConfig {
        max_steps: 3000,
        check_every: 250,
        patience: 4,
        lr: 2e-3,
        ..MbeConfig::default()
    }
}

/// The classifier's probabilities at `states`.
fn probabilities(
    rule: &LearnedTermination,
    task: &dyn Task,
    states: &[[Scalar; 2]],
) -> Vec<Scalar> {
    let LearnedTermination::Net(net) = rule else {
        panic!("expected a classifier, got {rule:?}");
    };
    let scaler = task.scaler().unwrap();
    let x = faer::Mat::from_fn(states.len(), 2, |i, j| scaler.scale(j, states[i][j]));
    let mut pred = Predictor::new();
    let z = pred
        .predict(&net.net, cast_mat(x.as_ref()).as_ref())
        .unwrap();
    (0..states.len())
        .map(|i| 1.0 / (1.0 + (-(z[(i, 0)] + net.logit_offset)).exp()))
        .collect()
}

#[test]
fn the_learned_rule_recovers_a_region_boundary() {
    let task = square("");
    let (train, val) = (region_data(300, 0, 1), region_data(60, 0, 2));
    let rule: LearnedTermination = fit_termination(
        (&train, &val),
        &task,
        &quick_mbe(),
        &mut Rng::seed_from_u64(3),
        "test",
    )
    .unwrap();
    let record = rule.record().unwrap();
    assert!(
        record.val_log_loss < 0.5 * record.base_log_loss,
        "{record:?}"
    );
    assert!(
        record.precision.unwrap() > 0.9 && record.recall.unwrap() > 0.9,
        "{record:?}"
    );
    // On a grid away from the boundary (|x - 0.4| > 0.1): the right side of it.
    let mut grid = Vec::new();
    for i in 0..21 {
        for j in 0..21 {
            let s = [-1.0 + 0.1 * i as Scalar, -1.0 + 0.1 * j as Scalar];
            if (s[0] - 0.4).abs() > 0.1 {
                grid.push(s);
            }
        }
    }
    let p = probabilities(&rule, &task, &grid);
    let wrong = grid
        .iter()
        .zip(&p)
        .filter(|(s, p)| (s[0] > 0.4) != (**p >= 0.5))
        .count();
    assert!(
        wrong * 20 <= grid.len(),
        "{wrong} of {} grid states on the wrong side",
        grid.len()
    );
}

#[test]
fn truncations_never_become_terminal_labels() {
    let task = square("");
    // Every episode is cut on entering the region: not one termination to learn.
    let (train, val) = (region_data(100, 1, 4), region_data(20, 1, 5));
    assert!(train.terminated.iter().all(|&d| !d));
    let rule: LearnedTermination = fit_termination(
        (&train, &val),
        &task,
        &quick_mbe(),
        &mut Rng::seed_from_u64(6),
        "test",
    )
    .unwrap();
    assert!(matches!(rule, LearnedTermination::Never { .. }), "{rule:?}");
    // Half cut, half terminated in the same region: the labels count only the latter.
    let mixed = region_data(200, 2, 7);
    let labels = (0..mixed.len())
        .filter(|&i| logged_termination(&mixed.transition(i), &task))
        .count();
    let entered = (0..mixed.len())
        .filter(|&i| mixed.next_state(i)[0] > 0.4)
        .count();
    assert_eq!(labels, mixed.terminated.iter().filter(|&&d| d).count());
    assert!(labels > 0 && labels < entered, "{labels} of {entered}");
}

// ---------------------------------------------------------------- evaluations

fn balance_truth() -> (Scalar, Scalar) {
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(fixture("evaluate/balance-truth.json")).unwrap())
            .unwrap();
    (
        v["value"].as_f64().unwrap(),
        v["mean_steps"].as_f64().unwrap(),
    )
}

fn small_config(termination: Option<Termination>) -> EvaluateConfig {
    EvaluateConfig {
        members: 3,
        fqe: FqeConfig {
            max_steps: 4000,
            ..FqeConfig::default()
        },
        mbe: MbeConfig {
            max_steps: 3000,
            ..MbeConfig::default()
        },
        termination,
        // BVFT reads none of what these tests check, and its rollouts from 500 logged
        // transitions (to the horizon where rollouts cannot end) cost more than the rest.
        bvft_transitions: 0,
        // SSW's reference set and the value's initial states are rollouts too: 200 of
        // each (of the default 1000 and the log's 500) show what these tests check.
        reference: 200,
        value_states: 200,
        ..EvaluateConfig::default()
    }
}

fn evaluate_fixture(spec: &str, log: &str, policy: &str, config: &EvaluateConfig) -> Evaluation {
    let spec = TaskSpec::load(&fixture(spec)).unwrap();
    let task = UserTask::new(spec, "spec").unwrap();
    let mut log = Log::load(&fixture(log), task.n_actions()).unwrap();
    let report = log.check(&task, false).unwrap();
    let policy = load_policy(&fixture(policy), &task).unwrap();
    assert!(matches!(policy, EvalPolicy::Network(_)));
    evaluate(
        EvaluateInputs {
            task: &task,
            log,
            policy: &policy,
            queries: &QuerySet::new(task.state_dim()),
            warnings: report.warnings,
        },
        &config.check().unwrap(),
        &Silent,
    )
    .unwrap()
}

fn kinds(e: &Evaluation) -> Vec<WarningKind> {
    e.warnings.iter().map(|w| w.kind).collect()
}

fn balance(spec: &str, termination: Option<Termination>) -> Evaluation {
    evaluate_fixture(
        spec,
        "evaluate/balance-log.csv",
        "evaluate/balance-policy.json",
        &small_config(termination),
    )
}

#[test]
fn the_learned_rule_ends_model_rollouts_near_the_true_episode_lengths() {
    let (value, steps) = balance_truth();
    let e = balance("evaluate/balance-spec.json", None);
    assert_eq!(
        e.termination.rule,
        Termination::Learned,
        "{}",
        e.termination.reason
    );
    assert_eq!(e.config.termination, Some(Termination::Learned));
    assert_eq!((e.log_ends.terminated, e.log_ends.truncated), (457, 43));
    let lengths = &e.termination.rollout_mean_steps;
    assert_eq!(lengths.len(), 3);
    for &l in lengths {
        assert!(
            (l - steps).abs() < 0.25 * steps,
            "rollouts {l:.1} vs {steps:.1} steps"
        );
    }
    assert!(e.termination.members.iter().all(Option::is_some));
    let mb = e.value[Method::Mb].unwrap();
    assert!((mb - value).abs() < 0.15 * value, "MB {mb} vs {value}");
    budget_warnings_only(&e);
    // The declared rule gives the same kind of answer, chosen because the spec has it.
    let d = balance("evaluate/balance-spec-declared.json", None);
    assert_eq!(d.termination.rule, Termination::Declared);
    assert!(d.termination.members.iter().all(Option::is_none));
    let mb = d.value[Method::Mb].unwrap();
    assert!(
        (mb - value).abs() < 0.15 * value,
        "declared MB {mb} vs {value}"
    );
    budget_warnings_only(&d);
}

/// At these tests' budgets (4,000 FQE steps, 40 target syncs, against episodes of about
/// 60 steps) FQE stops before it propagates: the warnings say so, and say that FQE and MB
/// then disagree without favouring FQE, whose members agree on a shrunk value; no
/// warning about the rollouts' ending fires.
fn budget_warnings_only(e: &Evaluation) {
    let k = kinds(e);
    assert!(
        k.contains(&WarningKind::FqeUnderPropagated),
        "{:?}",
        e.warnings
    );
    for w in &e.warnings {
        match w.kind {
            WarningKind::FqeUnderPropagated => {
                assert!(w.message.contains("40 target syncs"), "{}", w.message)
            }
            WarningKind::MethodsDisagree => {
                assert!(w.methods.contains(&Method::Fqe), "{w:?}")
            }
            // The estimated behavior's weights: about the importance-sampling family only.
            WarningKind::LowEffectiveSampleSize => {
                assert_eq!(w.methods[..4], Method::IMPORTANCE[..4], "{w:?}")
            }
            other => panic!("{other:?}: {w:?}"),
        }
    }
}

#[test]
fn rollouts_that_cannot_end_are_warned_about_with_their_numbers() {
    // Rollouts that cannot end all run the 200-step horizon: 100 of the 500 initial
    // states show it as well as all of them.
    let e = evaluate_fixture(
        "evaluate/balance-spec.json",
        "evaluate/balance-log.csv",
        "evaluate/balance-policy.json",
        &EvaluateConfig {
            value_states: 100,
            ..small_config(Some(Termination::None))
        },
    );
    assert_eq!(e.value_states.as_ref().map(|v| v.used), Some(100));
    let k = kinds(&e);
    for want in [
        WarningKind::RolloutsCannotEnd,
        WarningKind::DegenerateSpread,
    ] {
        assert!(k.contains(&want), "{want:?} missing from {:?}", e.warnings);
    }
    let cannot = &e.warnings[0];
    assert!(
        cannot.message.contains("457 of 500") && cannot.remedy.contains("--termination learned"),
        "{cannot:?}"
    );
    // Every member's rollouts run the whole horizon, so they agree on the policy's
    // episode length: `rollout_length` reads the members against each other, not
    // against the logged episodes, and the cause is named by `rollouts_cannot_end`.
    assert!(!k.contains(&WarningKind::RolloutLength), "{:?}", e.warnings);
    // Each names the methods it concerns: the rollouts' MB and what is built on it, not
    // FQE; a degenerate spread the spread-weighted combinations.
    use ssw::estimate::Method;
    assert!(cannot.methods.contains(&Method::Mb) && cannot.methods.contains(&Method::Ssw));
    assert!(
        !cannot.methods.contains(&Method::Fqe),
        "{:?}",
        cannot.methods
    );
    let degenerate = e
        .warnings
        .iter()
        .find(|w| w.kind == WarningKind::DegenerateSpread)
        .unwrap();
    assert_eq!(
        degenerate.methods,
        [Method::Ssw, Method::Sswpr, Method::Pssw]
    );
    assert!(ssw::evaluate::summary::summary(&e).contains("concerns: MB, AVG, SSW"));
    // Asking for a rule the inputs cannot give is an error, not a silent fallback.
    let spec = TaskSpec::load(&fixture("evaluate/balance-spec.json")).unwrap();
    let task = UserTask::new(spec, "spec").unwrap();
    let mut log = Log::load(&fixture("evaluate/balance-log.csv"), 3).unwrap();
    log.check(&task, false).unwrap();
    let policy = load_policy(&fixture("evaluate/balance-policy.json"), &task).unwrap();
    let msg = evaluate(
        EvaluateInputs {
            task: &task,
            log,
            policy: &policy,
            queries: &QuerySet::new(2),
            warnings: Vec::new(),
        },
        &small_config(Some(Termination::Declared)).check().unwrap(),
        &Silent,
    )
    .unwrap_err()
    .to_string();
    assert!(msg.contains("declares no rule"), "{msg}");
}

#[test]
fn only_the_budget_warning_fires_on_the_readme_example() {
    let config = EvaluateConfig {
        members: 3,
        fqe: FqeConfig {
            max_steps: 10_000,
            ..FqeConfig::default()
        },
        mbe: MbeConfig {
            max_steps: 5000,
            ..MbeConfig::default()
        },
        // The README's FQE and MB do not depend on BVFT's rollouts (their own streams).
        bvft_transitions: 0,
        ..EvaluateConfig::default()
    };
    let e = evaluate_fixture(
        "evaluate/mountaincar-spec.json",
        "evaluate/mountaincar-b1-log.csv",
        "policies/mountaincar/e1.json",
        &config,
    );
    assert_eq!(e.termination.rule, Termination::Declared);
    // The rollouts' states against the log's: a diagnostic on every evaluation with
    // models, over up to 2000 of the kept states.
    let states = e.rollout_states.as_ref().unwrap();
    assert!(states.checked > 0 && states.checked <= 2000, "{states:?}");
    assert!(states.outside <= states.checked && states.threshold > 0.0);
    assert!(ssw::evaluate::summary::summary(&e).contains("model rollout states:"));
    // Its small budget (10,000 FQE steps, 100 syncs) against episodes of 117 steps: the
    // one warning about FQE and MB, and it says to train longer. The importance weights
    // (the behavior estimated: the log has no propensities) rest on no episode: in every
    // episode e1 (greedy) differs from the logged action within the first two steps, and
    // that warning concerns the importance-sampling family (with the aggregates).
    assert_eq!(
        kinds(&e),
        [
            WarningKind::FqeUnderPropagated,
            WarningKind::LowEffectiveSampleSize
        ],
        "{:?}",
        e.warnings
    );
    // ... and AVG-ALL, the mean over every estimator, which takes the family in (no
    // OPERA-ALL without bootstrap refits).
    let mut family = Method::IMPORTANCE[..4].to_vec();
    family.push(Method::AvgAll);
    assert_eq!(e.warnings[1].methods, family);
    let importance = e.importance.as_ref().unwrap();
    assert_eq!(importance.zero_weight_episodes, Some(20));
    assert!(
        e.warnings[0].message.contains("100 target syncs")
            && e.warnings[0].message.contains("117 steps")
            && e.warnings[0]
                .remedy
                .contains("at least 11700 steps (--fqe-steps"),
        "{:?}",
        e.warnings[0]
    );
    // The README's numbers (its FQE and MB at these budgets).
    assert!(
        (e.value[Method::Fqe].unwrap() - -62.517).abs() < 5e-4,
        "{}",
        e.value[Method::Fqe].unwrap()
    );
    assert!(
        (e.value[Method::Mb].unwrap() - -65.756).abs() < 5e-4,
        "{:?}",
        e.value[Method::Mb]
    );
}
