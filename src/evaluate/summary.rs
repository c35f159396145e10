//! What `ssw evaluate` prints of an [`Evaluation`]: the summary, as text.

use std::fmt::Write as _;

use super::{EvalPolicy, Evaluation, METHODS};
use crate::estimate::Method;

/// The importance-sampling family's values and weights, when the log carried
/// propensities.
fn write_importance(out: &mut String, r: &Evaluation) {
    let Some(i) = &r.importance else {
        return;
    };
    if let Some(why) = &i.skipped {
        let _ = writeln!(out, "importance sampling skipped: {why}");
        return;
    }
    for m in Method::IMPORTANCE.into_iter().chain(Method::AGGREGATES) {
        if let Some(v) = r.value.get(m).copied().flatten() {
            let _ = writeln!(out, "{:<9}{v:>8.3}", m.name());
        }
    }
    let _ = writeln!(
        out,
        "importance weights (the behavior's propensities {}): effective sample size {:.1} of \
         {} episodes, largest weight {} of their sum, {} episode(s) of weight 0",
        if i.behavior == super::importance::ESTIMATED {
            "estimated by the model below".to_string()
        } else {
            format!("from the log's {}", i.behavior)
        },
        i.effective_sample_size.unwrap_or(0.0),
        i.episodes,
        i.max_weight_share
            .map_or("n/a".to_string(), |s| format!("{:.1}%", 100.0 * s)),
        i.zero_weight_episodes.unwrap_or(0)
    );
    if let Some(b) = &i.behavior_model {
        let _ = writeln!(
            out,
            "behavior model ({}, fitted to the log's {} training transitions): held-out \
             log-likelihood {:.3} per transition against {:.3} for a state-independent one{}",
            match b.model {
                crate::policy::behavior::BehaviorKind::Softmax => "a softmax network",
                crate::policy::behavior::BehaviorKind::Gaussian => "a Gaussian network",
            },
            b.transitions.0,
            b.val_log_likelihood,
            b.baseline_log_likelihood,
            b.calibration_error
                .map_or(String::new(), |c| format!(", calibration error {c:.3}"))
        );
    }
    if !i.failed.is_empty() {
        let names: Vec<&str> = i.failed.iter().map(|(m, _)| m.name()).collect();
        let _ = writeln!(
            out,
            "{}: no value (at some step every episode's weight is 0; evaluation.json's \
             importance.failed says where)",
            names.join(", ")
        );
    }
}

/// A policy program's batches and the time its answers took (`None` for a policy that is
/// not a program).
pub fn traffic(policy: &EvalPolicy) -> Option<String> {
    let EvalPolicy::Program(program) = policy else {
        return None;
    };
    let t = program.traffic();
    Some(format!(
        "\npolicy command: {} batches ({} states), {:.1} s waiting for its answers \
             ({:.3} ms per batch)",
        t.batches,
        t.states,
        t.waiting.as_secs_f64(),
        1e3 * t.waiting.as_secs_f64() / t.batches.max(1) as f64
    ))
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.3}"))
}

/// The summary `ssw evaluate` prints: the policy value by every method (and the peers
/// where they ran), the ensembles' spreads, SSW's weights, each query's estimates, the
/// model rollouts, the termination rule and every warning with its remedy.
pub fn summary(r: &Evaluation) -> String {
    let mut out = String::new();
    write_summary(&mut out, r);
    out
}

fn write_summary(out: &mut String, r: &Evaluation) {
    let over = match &r.value_states {
        None => format!("the {} initial states", r.episodes),
        Some(v) => format!(
            "{} of the {} initial states (a seeded subsample; FQE over all of them: {:.3}, \
             over the subsample: {:.3})",
            v.used, v.episodes, v.fqe_all, v.fqe_subsample
        ),
    };
    let _ = writeln!(
        out,
        "\npolicy value over {over} ({} transitions, {} members per method):",
        r.transitions, r.config.members
    );
    match &r.value_intervals {
        None => {
            let _ = writeln!(out, "method   estimate");
        }
        Some(v) => {
            let _ = writeln!(
                out,
                "method   estimate  {:.0}% interval ({} bootstrap refits, docs/method.md §18)",
                v.level * 100.0,
                v.refits
            );
        }
    }
    let fqe = r.value[Method::Fqe].unwrap_or(f64::NAN);
    let _ = writeln!(out, "FQE      {fqe:>8.3}{}", interval_cell(r, Method::Fqe));
    for m in METHODS.into_iter().filter(|&m| m != Method::Fqe) {
        let _ = writeln!(
            out,
            "{:<8} {:>8}{}",
            m.name(),
            opt(r.value.get(m).copied().flatten()),
            interval_cell(r, m)
        );
    }
    write_peers(out, r);
    write_importance(out, r);
    let spreads: Vec<String> = r
        .value_spread
        .iter()
        .map(|(m, s)| format!("{} {s:.3}", m.name()))
        .collect();
    let _ = writeln!(
        out,
        "ensemble spread (mean member std at the initial states): {}",
        spreads.join(", ")
    );
    for (what, weights) in [
        ("initial states", &r.value_weights),
        ("queries", &r.query_weights),
    ] {
        // The first Q-estimator's weight is the others' complement with two.
        for (m, w) in weights.iter().skip(1) {
            let _ = writeln!(
                out,
                "SSW weight on {} over the {what}: min {:.2}, q25 {:.2}, median {:.2}, q75 {:.2}, max {:.2} (mean {:.2})",
                m.name(),
                w.min,
                w.q25,
                w.median,
                w.q75,
                w.max,
                w.mean
            );
        }
    }
    write_queries(out, r);
    write_rollouts(out, r);
    if let Some(why) = &r.skipped {
        let _ = writeln!(out, "\nmodel-based estimates skipped: {why}");
    }
    write_termination(out, r);
    write_warnings(out, r);
}

/// Every warning with the methods it concerns and its remedy.
fn write_warnings(out: &mut String, r: &Evaluation) {
    if r.warnings.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "\nWARNINGS ({}): the result is likely wrong where they say so",
        r.warnings.len()
    );
    for w in &r.warnings {
        let _ = writeln!(out, "- [{}] {}", w.kind.key(), w.message);
        if !w.methods.is_empty() {
            let names: Vec<&str> = w.methods.iter().map(|m| m.name()).collect();
            let _ = writeln!(out, "  concerns: {}", names.join(", "));
        }
        if !w.remedy.is_empty() {
            let _ = writeln!(out, "  what to do: {}", w.remedy);
        }
    }
}

/// `  [lo, hi]` of method `m`'s value interval, or nothing without one.
fn interval_cell(r: &Evaluation, m: Method) -> String {
    r.value_intervals
        .as_ref()
        .and_then(|v| v.methods.get(m))
        .map_or_else(String::new, |i| format!("  [{:.3}, {:.3}]", i.lo, i.hi))
}

/// OPERA's and BVFT's policy values, where they ran.
fn write_peers(out: &mut String, r: &Evaluation) {
    if let Some(o) = &r.opera {
        let _ = writeln!(
            out,
            "OPERA    {:>8.3}{}  (weights FQE {:.3}, MB {:.3} from {} bootstrap members; estimated RMSE {:.3})",
            o.weighting.value,
            interval_cell(r, Method::Opera),
            o.weighting.alpha.0,
            o.weighting.alpha.1,
            r.config.members,
            o.weighting.combined_mse.sqrt()
        );
    }
    if let Some(b) = &r.bvft {
        let _ = writeln!(
            out,
            "BVFT     {:>8.3}  ({} selected from {} candidates on {} logged transitions)",
            b.value,
            b.selected,
            b.candidates.len(),
            b.transitions
        );
    }
}

/// Each user query's estimates.
fn write_queries(out: &mut String, r: &Evaluation) {
    if !r.queries.is_empty() {
        let _ = writeln!(out, "\nqueries:");
        // The action column fits the widest action (a vector's values), at least 6.
        let w = r
            .queries
            .iter()
            .map(|q| q.action.to_string().len())
            .max()
            .unwrap_or(0)
            .max(6);
        let _ = writeln!(
            out,
            "#   {:>w$}      FQE       MB      AVG      SSW    SSWPR     PSSW",
            "action"
        );
        for (i, q) in r.queries.iter().enumerate() {
            let e = &q.estimates;
            let _ = writeln!(
                out,
                "{i:<3} {:>w$} {:>8.3} {:>8} {:>8} {:>8} {:>8} {:>8}",
                q.action,
                e[Method::Fqe].unwrap_or(f64::NAN),
                opt(e[Method::Mb]),
                opt(e[Method::Avg]),
                opt(e[Method::Ssw]),
                opt(e[Method::Sswpr]),
                opt(e.get(Method::Pssw).copied().flatten())
            );
        }
    }
}

/// The model rollouts' diagnostics, averaged over the members.
fn write_rollouts(out: &mut String, r: &Evaluation) {
    if !r.mb_diagnostics.is_empty() {
        let n = r.mb_diagnostics.len() as f64;
        let mean = |g: &dyn Fn(&crate::ope::RolloutDiagnostics) -> f64| {
            r.mb_diagnostics.iter().map(g).sum::<f64>() / n
        };
        let bonuses: usize = r
            .mb_diagnostics
            .iter()
            .map(|d| d.bonus_without_termination)
            .sum();
        let _ = writeln!(
            out,
            "\nmodel rollouts ({} reward model, mean over members): {:.1} steps, {:.0}% end at the \
         horizon rather than by termination, {:.1}% of rewards clamped, {bonuses} bonus rewards \
         without termination",
            r.config.mbe.reward_model,
            mean(&|d| d.mean_length),
            100.0 * mean(&|d| d.horizon_share),
            100.0 * mean(&|d| d.clamped_share),
        );
    }
    if let Some(s) = &r.rollout_states {
        let _ = writeln!(
            out,
            "model rollout states: {} of {} checked ({:.0}%) lie farther from every logged \
             state than 95% of the logged states lie from another episode's ({:.3} of the \
             log's standard deviations)",
            s.outside,
            s.checked,
            100.0 * s.share(),
            s.threshold
        );
    }
    if let Some(c) = &r.model_checks {
        let _ = writeln!(
            out,
            "model fits: early stopping checked on {} of the {} held-out transitions (a seeded \
             subsample of whole episodes; --model-check-transitions)",
            c.used, c.of
        );
    }
}

/// The log's episode ends and the rollouts' termination rule, with the learned
/// classifiers' validation.
fn write_termination(out: &mut String, r: &Evaluation) {
    let _ = writeln!(
        out,
        "\nlogged episodes: {} terminated, {} truncated; rollout termination: {} ({})",
        r.log_ends.terminated, r.log_ends.truncated, r.termination.rule, r.termination.reason
    );
    let records: Vec<_> = r.termination.members.iter().flatten().collect();
    if records.is_empty() {
        return;
    }
    let pct = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.0}%", 100.0 * v));
    for (m, rec) in r.termination.members.iter().enumerate() {
        if let Some(rec) = rec {
            let _ = writeln!(
                out,
                "  member {m}: validation log loss {:.4} (base rate {:.4}), precision {}, recall {} \
                 ({} of {} validation steps terminated)",
                rec.val_log_loss,
                rec.base_log_loss,
                pct(rec.precision),
                pct(rec.recall),
                rec.val.1,
                rec.val.0
            );
        }
    }
}
