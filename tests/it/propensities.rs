//! The behavior's propensities in a user's log and the importance-sampling family in
//! `evaluate`: the three column names in CSV, JSON lines and `.npz`, each bad value an
//! error naming its row and column; an actor's density through its squash; and, where the
//! log's behavior is the candidate itself, every ratio 1: IS, WIS, PDIS and WPDIS equal
//! the logged episodes' mean discounted return and the effective sample size is the
//! number of episodes.

use faer::MatRef;
use ssw::Scalar;
use ssw::data::behavior::PropensityColumn;
use ssw::data::log::Log;
use ssw::env::{Task, UserTask};
use ssw::estimate::Method;
use ssw::evaluate::{EvalPolicy, EvaluateConfig, EvaluateInputs, Evaluation, evaluate};
use ssw::policy::{ActionDensity, ContinuousPolicy, PolicyScratch};
use ssw::progress::Silent;
use ssw::states::QuerySet;

use crate::common::tiny_evaluate_config;
use crate::common::{fixture, mountaincar_task as mc_task};

const HEADER: &str = "episode,t,s0,s1,s2,action,reward,next_s0,next_s1,next_s2,done";

/// A two-episode Mountain Car log whose rows end with `props` in column `column`.
fn log_with(column: &str, props: [&str; 3]) -> String {
    format!(
        "{HEADER},{column}\n\
         0,0,-0.5,0,0,2,-1,-0.499,0.001,1,false,{}\n\
         0,1,-0.499,0.001,1,2,-1,-0.497,0.002,2,true,{}\n\
         1,0,-0.45,0,0,0,-1,-0.451,-0.001,1,true,{}\n",
        props[0], props[1], props[2]
    )
}

fn checked(text: &str) -> ssw::Result<Log> {
    let mut log = Log::parse(text.as_bytes(), "log.csv", 3)?;
    log.check(&mc_task(), false)?;
    Ok(log)
}

#[test]
fn each_column_name_is_read_and_bad_values_name_row_and_column() {
    let log = checked(&log_with("behavior_prob", ["0.5", "1", "0.25"])).unwrap();
    let b = log.behavior.expect("propensities read");
    assert_eq!(b.column, PropensityColumn::Prob);
    assert_eq!(b.log_values(), vec![0.5f64.ln(), 0.0, 0.25f64.ln()]);
    let log = checked(&log_with("behavior_log_prob", ["-0.7", "0", "-2"])).unwrap();
    assert_eq!(log.behavior.unwrap().log_values(), vec![-0.7, 0.0, -2.0]);
    let log = checked(&log_with("pscore", ["0.5", "0.5", "0.5"])).unwrap();
    assert_eq!(log.behavior.unwrap().column, PropensityColumn::Pscore);
    assert!(
        checked(&(HEADER.to_string() + "\n0,0,-0.5,0,0,2,-1,-0.499,0.001,1,true\n"))
            .unwrap()
            .behavior
            .is_none()
    );
    for (column, bad, why) in [
        ("behavior_prob", "0", "not a probability in (0, 1]"),
        ("behavior_prob", "1.5", "not a probability in (0, 1]"),
        ("pscore", "-0.1", "not a probability in (0, 1]"),
        ("behavior_log_prob", "0.3", "above 1"),
    ] {
        let fine = if column == "behavior_log_prob" {
            "-0.5"
        } else {
            "0.5"
        };
        let e = checked(&log_with(column, [fine, bad, fine]))
            .unwrap_err()
            .to_string();
        for part in ["log.csv", "line 3", &format!("field {column}"), why] {
            assert!(e.contains(part), "{column}={bad}: {e:?} lacks {part:?}");
        }
    }
    let e = checked(&log_with("behavior_prob", ["0.5", "nan", "0.5"]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 3") && e.contains("behavior_prob"), "{e}");
}

#[test]
fn json_lines_need_one_propensity_field_on_every_record_or_none() {
    let rec = |t: usize, extra: &str| {
        format!(
            "{{\"episode\": 0, \"t\": {t}, \"state\": [-0.5, 0, {t}], \"action\": 1, \
             \"reward\": -1, \"next_state\": [-0.5, 0, {}], \"done\": {}{extra}}}",
            t + 1,
            t == 1
        )
    };
    let parse = |a: &str, b: &str| {
        let text = format!("{}\n{}\n", rec(0, a), rec(1, b));
        Log::parse(text.as_bytes(), "log.jsonl", 3).map(|l| l.behavior)
    };
    let b = parse(", \"pscore\": 0.5", ", \"pscore\": 0.25")
        .unwrap()
        .unwrap();
    assert_eq!(
        (b.column, b.values),
        (PropensityColumn::Pscore, vec![0.5, 0.25])
    );
    assert!(parse("", "").unwrap().is_none());
    let e = parse(", \"pscore\": 0.5", "").unwrap_err().to_string();
    assert!(
        e.contains("line 2") && e.contains("same propensity field"),
        "{e}"
    );
    let e = parse(", \"pscore\": 0.5, \"behavior_prob\": 0.5", "")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 1") && e.contains("not several"), "{e}");
}

#[cfg(feature = "npz")]
#[test]
fn npz_logs_carry_propensities_as_an_array_of_one_per_transition() {
    let bytes = std::fs::read(fixture("evaluate/mountaincar-b1-log.npz")).unwrap();
    let npz = ssw::data::npz::Npz::parse(&bytes, "log.npz").unwrap();
    let mut arrays = npz.log_arrays().unwrap();
    assert!(arrays.behavior.is_none());
    let n = arrays.rewards.len();
    let mut with = npz.clone();
    let prob = |v: Vec<Scalar>| ssw::data::npz::NpyArray {
        shape: vec![v.len()],
        values: ssw::data::npz::NpyValues::Float(v),
        dtype: "<f8".into(),
    };
    with.arrays
        .insert("behavior_prob".into(), prob(vec![0.5; n]));
    arrays = with.log_arrays().unwrap();
    let b = arrays.behavior.clone().unwrap();
    assert_eq!((b.column, b.values.len()), (PropensityColumn::Prob, n));
    let mut log = arrays.into_log("log.npz").unwrap();
    log.check(&mc_task(), false).unwrap();
    assert_eq!(log.behavior.as_ref().unwrap().values.len(), log.data.len());
    let mut short = with.clone();
    short
        .arrays
        .insert("behavior_prob".into(), prob(vec![0.5; n - 1]));
    let e = short.log_arrays().unwrap_err().to_string();
    assert!(e.contains("behavior_prob"), "{e}");
    let mut two = with.clone();
    two.arrays.insert("pscore".into(), prob(vec![0.5; n]));
    let e = two.log_arrays().unwrap_err().to_string();
    assert!(e.contains("not several"), "{e}");
    let mut bad = with;
    let mut v = vec![0.5; n];
    v[7] = 0.0;
    bad.arrays.insert("behavior_prob".into(), prob(v));
    let mut log = bad.log_arrays().unwrap().into_log("log.npz").unwrap();
    let e = log.check(&mc_task(), false).unwrap_err().to_string();
    assert!(
        e.contains("behavior_prob[7]") && e.contains("(0, 1]"),
        "{e}"
    );
}

/// A tanh-squashed Gaussian's density integrates to 1 over the box; a clipped
/// Gaussian's to at most 1 inside it, and it has none at an action on a bound; a
/// deterministic actor has none at all.
#[test]
fn actor_densities_integrate_through_the_squash() {
    let sac = crate::common::pendulum_actor("sac");
    let ppo = crate::common::pendulum_actor("ppo");
    let td3 = crate::common::pendulum_actor("td3");
    let state = [0.3, -0.8, 1.1, 0.0];
    let x = MatRef::from_column_major_slice(&state, 1, 4);
    let n = 40_000;
    let grid: Vec<Scalar> = (0..n)
        .map(|i| -2.0 + 4.0 * (i as Scalar + 0.5) / n as Scalar)
        .collect();
    let integral = |a: &dyn ContinuousPolicy| {
        let mut total = 0.0;
        for &g in &grid {
            let ActionDensity::Values(v) = a
                .log_density(x, &[g], &mut PolicyScratch::default())
                .unwrap()
            else {
                panic!("a Gaussian actor has a density inside the box");
            };
            total += v[0].exp() * 4.0 / n as Scalar;
        }
        total
    };
    let s = integral(&sac);
    assert!((s - 1.0).abs() < 2e-3, "tanh Gaussian integrates to {s}");
    let p = integral(&ppo);
    assert!(
        p > 0.0 && p <= 1.0 + 1e-6,
        "clipped Gaussian inside the box: {p}"
    );
    let at_bound = ppo
        .log_density(x, &[2.0], &mut PolicyScratch::default())
        .unwrap();
    assert!(
        matches!(at_bound, ActionDensity::Unavailable(ref w) if w.contains("atom") && !w.contains("  "))
    );
    let det = td3
        .log_density(x, &[0.5], &mut PolicyScratch::default())
        .unwrap();
    assert!(
        matches!(det, ActionDensity::Unavailable(ref w) if w.contains("deterministic") && !w.contains("  "))
    );
}

fn run<C: ssw::evaluate::EvaluatedActions>(
    task: &UserTask,
    log: Log<C>,
    policy: &EvalPolicy,
) -> Evaluation {
    run_with(task, log, policy, tiny_evaluate_config())
}

fn run_with<C: ssw::evaluate::EvaluatedActions>(
    task: &UserTask,
    log: Log<C>,
    policy: &EvalPolicy,
    config: EvaluateConfig,
) -> Evaluation {
    let queries = QuerySet {
        states: ssw::states::States::new(task.state_dim()),
        actions: log.data.actions.empty_like(),
    };
    evaluate(
        EvaluateInputs {
            task,
            log,
            policy,
            queries: &queries,
            warnings: Vec::new(),
        },
        &config.check().unwrap(),
        &Silent,
    )
    .unwrap()
}

/// The logged episodes' mean discounted return.
fn mean_return<A: ssw::data::ActionColumn>(data: &ssw::data::Dataset<A>, gamma: Scalar) -> Scalar {
    let (mut total, mut disc, mut episodes) = (0.0, 1.0, 0);
    for i in 0..data.len() {
        if data.t[i] == 0 {
            disc = 1.0;
            episodes += 1;
        }
        total += disc * data.rewards[i];
        disc *= gamma;
    }
    total / episodes as Scalar
}

/// Every ratio 1: IS, WIS, PDIS, WPDIS are the mean return, the ESS every episode.
fn assert_on_policy(e: &Evaluation, want: Scalar, episodes: usize) {
    let report = e.importance.as_ref().expect("the log has propensities");
    assert!(report.skipped.is_none(), "{report:?}");
    let ess = report.effective_sample_size.unwrap();
    assert!((ess - episodes as Scalar).abs() < 1e-9, "{ess}");
    for m in [Method::Is, Method::Wis, Method::Pdis, Method::Wpdis] {
        let v = e.value[m].unwrap();
        assert!(
            (v - want).abs() < 1e-9 * want.abs().max(1.0),
            "{m}: {v} vs {want}"
        );
    }
    for m in [Method::Dr, Method::Wdr] {
        assert!(e.value[m].unwrap().is_finite(), "{m}");
    }
    assert!(!e.warnings.iter().any(|w| w.methods.contains(&Method::Is)));
    let text = ssw::evaluate::summary::summary(e);
    assert!(text.contains("effective sample size"), "{text}");
}

/// The Mountain Car fixture's log with b1's own probabilities of its actions as
/// `behavior_prob`, checked; and b1.
fn mc_log_with_b1_propensities(task: &UserTask) -> (Log, EvalPolicy) {
    let text = std::fs::read_to_string(fixture("evaluate/mountaincar-b1-log.csv")).unwrap();
    let plain = Log::parse(text.as_bytes(), "log.csv", 3).unwrap();
    let b1 = ssw::data::policy_file::load_policy(&fixture("policies/mountaincar/b1.json"), task)
        .unwrap();
    let acting = b1.acting().unwrap();
    let mut probs = vec![0.0; plain.data.len() * 3];
    acting
        .probabilities(
            plain.data.states.view(),
            &mut PolicyScratch::default(),
            &mut probs,
        )
        .unwrap();
    let mut lines = text.lines();
    let mut with = format!("{},behavior_prob\n", lines.next().unwrap());
    for (i, line) in lines.filter(|l| !l.trim().is_empty()).enumerate() {
        let p = probs[i * 3 + plain.data.actions[i]];
        with.push_str(&format!("{line},{p:?}\n"));
    }
    let mut log = Log::parse(with.as_bytes(), "log.csv", 3).unwrap();
    log.check(task, false).unwrap();
    (log, b1)
}

#[test]
fn a_discrete_candidate_that_is_the_behavior_has_unit_ratios() {
    let task = mc_task();
    let (log, b1) = mc_log_with_b1_propensities(&task);
    let text = std::fs::read_to_string(fixture("evaluate/mountaincar-b1-log.csv")).unwrap();
    let plain = Log::parse(text.as_bytes(), "log.csv", 3).unwrap();
    let (want, episodes) = (mean_return(&log.data, 0.99), 20);
    let on = run(&task, log.clone(), &b1);
    assert_on_policy(&on, want, episodes);
    // Another candidate: weights below 1 somewhere, the same FQE as without propensities.
    let e1 = ssw::data::policy_file::load_policy(&fixture("policies/mountaincar/e1.json"), &task)
        .unwrap();
    let off = run(&task, log, &e1);
    let mut plain_log = plain;
    plain_log.check(&task, false).unwrap();
    let log_only = EvaluateConfig {
        behavior: ssw::policy::behavior::BehaviorSource::LogOnly,
        ..tiny_evaluate_config()
    };
    let without = run_with(&task, plain_log.clone(), &e1, log_only);
    assert!(without.importance.is_none());
    assert!(!without.value.contains(Method::Is));
    assert_eq!(off.value[Method::Fqe], without.value[Method::Fqe]);
    // By default a log without propensities gets a fitted behavior model, which beats
    // the state-independent one on held-out transitions; FQE is the same.
    let estimated = run(&task, plain_log, &e1);
    let report = estimated
        .importance
        .clone()
        .expect("the behavior is estimated");
    assert_eq!(report.behavior, "estimated");
    let model = report.behavior_model.expect("the model's report");
    assert!(
        model.val_log_likelihood > model.baseline_log_likelihood,
        "{model:?}"
    );
    assert!(model.calibration_error.unwrap() < 0.2, "{model:?}");
    assert_eq!(estimated.value[Method::Fqe], without.value[Method::Fqe]);
    assert!(estimated.value.contains(Method::Pdis));
    let report = off.importance.clone().unwrap();
    let ess = report.effective_sample_size.unwrap();
    assert!(ess < episodes as Scalar);
    // Below 10% of the episodes, the warning names the family (and only it).
    let warned = off
        .warnings
        .iter()
        .find(|w| w.kind == ssw::evaluate::WarningKind::LowEffectiveSampleSize);
    assert_eq!(warned.is_some(), ess < 0.1 * episodes as Scalar, "{ess}");
    if let Some(w) = warned {
        // The four weighted ones, the doubly robust ones the weights move off FQE, and
        // the aggregates over every estimator.
        assert_eq!(w.methods[..4], Method::IMPORTANCE[..4]);
        assert!(w.methods[4..].iter().all(|m| matches!(
            m,
            Method::Dr | Method::Wdr | Method::AvgAll | Method::OperaAll
        )));
    }
    assert!(Method::IMPORTANCE.iter().all(|&m| {
        off.value
            .get(m)
            .copied()
            .flatten()
            .is_some_and(Scalar::is_finite)
            || report.failed.iter().any(|(f, _)| *f == m)
    }));
}

#[test]
fn a_gaussian_actor_that_is_the_behavior_has_unit_ratios() {
    let task = crate::common::pendulum_spec();
    let sac = crate::common::pendulum_actor("sac");
    let text = std::fs::read_to_string(fixture("evaluate/pendulum/log.csv")).unwrap();
    let plain = Log::parse_continuous(text.as_bytes(), "log.csv", 1).unwrap();
    let ActionDensity::Values(dens) = sac
        .log_density(
            plain.data.states.view(),
            plain.data.actions.as_slice(),
            &mut PolicyScratch::default(),
        )
        .unwrap()
    else {
        panic!("SAC's actor has a density");
    };
    let mut lines = text.lines();
    let mut with = format!("{},behavior_log_prob\n", lines.next().unwrap());
    for (line, d) in lines.filter(|l| !l.trim().is_empty()).zip(&dens) {
        with.push_str(&format!("{line},{d:?}\n"));
    }
    let mut log = Log::parse_continuous(with.as_bytes(), "log.csv", 1).unwrap();
    log.check(&task, false).unwrap();
    // A box's propensity is a density: `behavior_prob` is refused, naming the column.
    let as_prob = with.replacen("behavior_log_prob", "behavior_prob", 1);
    let mut wrong = Log::parse_continuous(as_prob.as_bytes(), "log.csv", 1).unwrap();
    let e = wrong.check(&task, false).unwrap_err().to_string();
    assert!(
        e.contains("line 2") && e.contains("behavior_log_prob"),
        "{e}"
    );
    let episodes = log.data.episode_count();
    let want = mean_return(&log.data, task.spec().gamma);
    let sac = EvalPolicy::Actor(sac);
    let e = run(&task, log, &sac);
    assert_on_policy(&e, want, episodes);
    // Without the column a Gaussian behavior model is fitted to the log's actions.
    let mut plain = plain;
    plain.check(&task, false).unwrap();
    let e = run(&task, plain, &sac);
    let report = e.importance.expect("estimated");
    let model = report.behavior_model.expect("the model's report");
    assert_eq!(model.model, ssw::policy::behavior::BehaviorKind::Gaussian);
    assert!(model.val_log_likelihood.is_finite() && model.calibration_error.is_none());
    assert!(
        e.value
            .get(Method::Pdis)
            .copied()
            .flatten()
            .is_some_and(Scalar::is_finite)
    );
}

/// Under a bootstrap perturbation each of the family gets an interval from the refits
/// (episode resamples of the log, the doubly robust pair with FQE member `b`'s Q), around
/// its estimate, seeded: the same run gives the same intervals.
#[test]
fn bootstrap_refits_give_the_family_intervals() {
    let task = mc_task();
    let (log, _) = mc_log_with_b1_propensities(&task);
    let e1 = ssw::data::policy_file::load_policy(&fixture("policies/mountaincar/e1.json"), &task)
        .unwrap();
    let config = EvaluateConfig {
        members: 3,
        perturbation: ssw::ope::Perturbation::Bootstrap,
        ..tiny_evaluate_config()
    };
    let e = run_with(&task, log.clone(), &e1, config.clone());
    let intervals = e.value_intervals.as_ref().expect("bootstrap intervals");
    // e1 never takes every action of a whole logged episode: IS is 0 on every resample
    // (an interval of width 0) and WIS has no value; the per-decision ones vary.
    let mut widths = Vec::new();
    for m in Method::IMPORTANCE {
        let (Some(v), Some(i)) = (e.value.get(m).copied().flatten(), intervals.methods.get(m))
        else {
            continue;
        };
        assert_eq!(i.refits.len(), 3, "{m}");
        assert!(i.lo <= v && v <= i.hi, "{m}: {v} in {i:?}");
        widths.push((m, i.hi - i.lo));
    }
    for m in [Method::Pdis, Method::Dr] {
        assert!(
            widths.iter().any(|&(w, x)| w == m && x > 0.0),
            "{m}: {widths:?}"
        );
    }
    let again = run_with(&task, log, &e1, config);
    assert_eq!(again.value_intervals, e.value_intervals);
}

/// `importance_clip` caps every ratio: with a cap of 1 the steps above it are counted and
/// the estimates move; a cap that is not a positive ratio is refused.
#[test]
fn clipping_caps_the_ratios_and_counts_them() {
    let task = mc_task();
    let (log, _) = mc_log_with_b1_propensities(&task);
    let e2 = ssw::data::policy_file::load_policy(&fixture("policies/mountaincar/e2.json"), &task)
        .unwrap();
    let clipped = EvaluateConfig {
        importance_clip: Some(1.0),
        ..tiny_evaluate_config()
    };
    let a = run_with(&task, log.clone(), &e2, tiny_evaluate_config());
    let b = run_with(&task, log, &e2, clipped);
    let (ra, rb) = (a.importance.unwrap(), b.importance.unwrap());
    assert!(ra.clipped_steps.is_none());
    assert!(rb.clipped_steps.unwrap() > 0, "{rb:?}");
    // Clipped ratios change the per-decision estimate.
    let (is_a, is_b) = (
        a.value[Method::Pdis].unwrap(),
        b.value[Method::Pdis].unwrap(),
    );
    assert_ne!(is_a, is_b);
    for bad in [0.0, -1.0, Scalar::NAN, Scalar::INFINITY] {
        let cfg = EvaluateConfig {
            importance_clip: Some(bad),
            ..tiny_evaluate_config()
        };
        let e = cfg.check().unwrap_err().to_string();
        assert!(e.contains("importance_clip"), "{e}");
    }
}
