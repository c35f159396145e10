//! The report of a run, rendered as Markdown and CSV: per-pair errors (paper Tables 1,
//! 9), summaries (Tables 2, 3), data statistics (Table 4), partition errors (Tables 5, 6),
//! stability-error agreement (Table 7), ablations (Table 8), SSWPR's step weights, policy
//! values and their rank correlations, and diagnostics. The numbers come from
//! [`super::analysis`].

use std::fmt::Write as _;

use super::analysis::{
    PairEstimates, agreement, claims, estimates, partitions, summarize, variant_estimates,
};
use super::bvft::BvftPick;
use super::pair::{ERROR_METHODS, PolicyValues, VALUE_METHODS};
use super::results::EnvRun;
use super::table::Table;
use crate::Scalar;
use crate::env::EnvId;
use crate::estimate::selection::{regret_at, spearman};
use crate::estimate::{Method, MethodMap};
use crate::ope::{RewardModel, RolloutDiagnostics, StopReason};
use crate::policy::Role;

fn f(v: Scalar) -> String {
    if v.is_nan() {
        "-".into()
    } else {
        format!("{v:.3}")
    }
}

/// Table 8: mean MAE of each method under each variant, and how often the combinations
/// beat AVG and both FQE and MB.
fn ablation_table(run: &EnvRun) -> Table {
    let mut t = Table::new(
        "ablations",
        "Ablations (Table 8): mean MAE over pairs; counts over pairs",
        &[
            "variant",
            "FQE",
            "MB",
            "AVG",
            "SSW",
            "SSWPR",
            "SSW < AVG",
            "SSWPR < AVG",
            "SSW beats both",
            "SSWPR beats both",
        ],
    );
    let mut variants: Vec<(String, Vec<&MethodMap<Scalar>>)> = vec![(
        main_label(run),
        run.pairs.iter().map(|p| &p.estimates.mae).collect(),
    )];
    if let Some(first) = run.pairs.first() {
        for a in &first.estimates.ablations {
            variants.push((
                a.kind.to_string(),
                run.pairs
                    .iter()
                    .filter_map(|p| p.estimates.ablation(a.kind).map(|a| &a.mae))
                    .collect(),
            ));
        }
    }
    for (name, errs) in variants {
        let n = errs.len().max(1) as Scalar;
        let mean = |m: Method| f(errs.iter().map(|e| e[m]).sum::<Scalar>() / n);
        let count = |g: &dyn Fn(&MethodMap<Scalar>) -> bool| {
            errs.iter().filter(|e| g(e)).count().to_string()
        };
        let below_avg = |m: Method| move |e: &MethodMap<Scalar>| e[m] < e[Method::Avg];
        let beats_both =
            |m: Method| move |e: &MethodMap<Scalar>| e[m] < e[Method::Fqe].min(e[Method::Mb]);
        let mut row = vec![name];
        row.extend(ERROR_METHODS.map(mean));
        row.extend([
            count(&below_avg(Method::Ssw)),
            count(&below_avg(Method::Sswpr)),
            count(&beats_both(Method::Ssw)),
            count(&beats_both(Method::Sswpr)),
        ]);
        t.rows.push(row);
    }
    t
}

fn main_label(run: &EnvRun) -> String {
    format!("main (c = {}, k = {})", run.config.c, run.config.sswpr_k)
}

/// Every table of one environment's run, in report order.
pub fn tables(run: &EnvRun) -> Vec<Table> {
    let est: Vec<PairEstimates> = run.pairs.iter().map(estimates).collect();
    vec![
        mae_table(&est),
        summary_table(&est),
        partition_table(run, &est),
        agreement_table(run, &est),
        ablation_table(run),
        reward_model_table(run),
        reward_model_summary_table(run),
        claims_table(run),
        bvft_table(run, &est),
        sswpr_weight_table(run),
        value_table(run),
        rank_correlation_table(run),
        regret_table(run),
        diagnostics_table(run),
        data_table(run),
    ]
}

/// Tables 1, 9: every method's MAE per pair.
fn mae_table(est: &[PairEstimates]) -> Table {
    let mut header = vec!["pair"];
    header.extend(Method::PAPER.map(Method::name));
    let mut t = Table::new("mae", "MAE per pair (Tables 1, 9)", &header);
    for e in est {
        let mut row = vec![e.pair.clone()];
        row.extend(Method::PAPER.map(|m| f(e.mae[m])));
        t.rows.push(row);
    }
    t
}

/// Tables 2, 3: mean MAE, best / worst counts and "beats both" per method.
fn summary_table(est: &[PairEstimates]) -> Table {
    let mut t = Table::new(
        "summary",
        "Summary (Tables 2, 3): best / worst among FQE, MB, AVG, SSW, SSWPR",
        &["method", "mean MAE", "# best", "# worst", "# beats both"],
    );
    for (_, s) in summarize(est).iter() {
        let count = |c: usize| {
            if s.method.competes() {
                c.to_string()
            } else {
                "-".into()
            }
        };
        t.rows.push(vec![
            s.method.to_string(),
            f(s.mean_mae),
            count(s.best),
            count(s.worst),
            s.beats_both.map_or("-".into(), |b| b.to_string()),
        ]);
    }
    t
}

/// Tables 5, 6: errors on the tuples where FQE errs less (A) and where MB does (B).
fn partition_table(run: &EnvRun, est: &[PairEstimates]) -> Table {
    let mut header = vec!["pair".to_string(), "share A".to_string()];
    for part in ["A", "B"] {
        header.extend(Method::COMPETING.iter().map(|m| format!("{m} {part}")));
    }
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut t = Table::new(
        "partitions",
        "Partitions (Tables 5, 6): A = tuples where FQE errs less, B = where MB does",
        &header,
    );
    for (p, e) in run.pairs.iter().zip(est) {
        let q = partitions(p, e);
        let mut row = vec![q.pair, f(q.share_a)];
        row.extend(q.mae_a.iter().chain(q.mae_b.iter()).map(|(_, &v)| f(v)));
        t.rows.push(row);
    }
    t
}

/// Table 7: stability-error agreement, ties and saturation of `u`.
fn agreement_table(run: &EnvRun, est: &[PairEstimates]) -> Table {
    let mut t = Table::new(
        "agreement",
        "Stability-error agreement (Table 7): share of untied tuples where the larger u goes with the larger error; saturation of u",
        &[
            "pair",
            "agreement",
            "tied (left out)",
            "FQE u=0",
            "FQE u=1",
            "MB u=0",
            "MB u=1",
        ],
    );
    for (p, e) in run.pairs.iter().zip(est) {
        let a = agreement(p, e);
        t.rows.push(vec![
            a.pair,
            f(a.agreement),
            f(a.tied),
            f(a.saturated[0][0]),
            f(a.saturated[0][1]),
            f(a.saturated[1][0]),
            f(a.saturated[1][1]),
        ]);
    }
    t
}

/// SSWPR's step weights, mean over each pair's tuples.
fn sswpr_weight_table(run: &EnvRun) -> Table {
    let k = run
        .pairs
        .first()
        .map_or(0, |p| p.estimates.sswpr_weights.len());
    let header: Vec<String> = std::iter::once("pair".to_string())
        .chain((1..=k).map(|t| format!("w_{t}")))
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut t = Table::new(
        "sswpr_weights",
        "SSWPR step weights softmax(-std_t), mean over tuples",
        &header,
    );
    for p in &run.pairs {
        let mut row = vec![p.name()];
        row.extend(p.estimates.sswpr_weights.iter().map(|&w| f(w)));
        t.rows.push(row);
    }
    t
}

/// Policy values per pair and method.
fn value_table(run: &EnvRun) -> Table {
    let mut t = Table::new(
        "values",
        "Policy values v(pi_e) over reset states (beyond the paper)",
        &["pair", "true", "FQE", "MB", "AVG", "SSW"],
    );
    for p in &run.pairs {
        let v = &p.estimates.values;
        let mut row = vec![p.name(), f(v.truth)];
        row.extend(VALUE_METHODS.map(|m| f(v.methods[m])));
        t.rows.push(row);
    }
    t
}

/// Per data set, Spearman's rank correlation of each method's policy values with the
/// true ones.
fn rank_correlation_table(run: &EnvRun) -> Table {
    let t = Table::new(
        "rank_correlation",
        "Rank correlation (Spearman) of each data set's four estimated policy values with the true ones",
        &["data", "FQE", "MB", "AVG", "SSW"],
    );
    per_data_set(run, t, spearman)
}

/// Per data set, the normalised regret@1 of each method's pick among the evaluation
/// policies (docs/method.md §19): the best true value less the true value of the policy
/// the method ranks first, over the range of the true values.
fn regret_table(run: &EnvRun) -> Table {
    let t = Table::new(
        "regret_at_1",
        "Normalised regret@1 (DOPE, docs/method.md §19) of each data set's pick among its policies by each method: (best true value - true value of the pick) / range of true values",
        &["data", "FQE", "MB", "AVG", "SSW"],
    );
    per_data_set(run, t, |v, truth| {
        regret_at(v, truth, 1).unwrap_or(Scalar::NAN)
    })
}

/// `t` with a row per data set: `metric(estimates, true values)` over its pairs, per
/// method of [`VALUE_METHODS`].
fn per_data_set(
    run: &EnvRun,
    mut t: Table,
    metric: impl Fn(&[Scalar], &[Scalar]) -> Scalar,
) -> Table {
    for b in Role::BEHAVIORS {
        let ps: Vec<_> = run.pairs.iter().filter(|p| p.behavior == b).collect();
        let truth: Vec<Scalar> = ps.iter().map(|p| p.estimates.values.truth).collect();
        let col = |m: Method| {
            let v: Vec<Scalar> = ps.iter().map(|p| p.estimates.values.methods[m]).collect();
            f(metric(&v, &truth))
        };
        let mut row = vec![b.to_string()];
        row.extend(VALUE_METHODS.map(col));
        t.rows.push(row);
    }
    t
}

/// Each reward model's per-pair MAE of MB, AVG, SSW and SSWPR with its rollouts'
/// diagnostics (means over members; bonuses summed).
fn reward_model_table(run: &EnvRun) -> Table {
    let mut t = Table::new(
        "reward_models",
        "Reward models (docs/method.md §7): MAE and model rollouts per pair; horizon share = rollouts ending at the horizon, not a goal; bonuses = rewards above the data's largest non-goal reward on non-terminal steps",
        &[
            "pair",
            "reward model",
            "MB",
            "AVG",
            "SSW",
            "SSWPR",
            "MB horizon share",
            "MB bonuses",
            "MB mean length",
            "true mean length",
        ],
    );
    for p in &run.pairs {
        let main = (
            p.estimates.reward_model,
            &p.estimates.mae,
            &p.diagnostics.mb_diagnostics,
        );
        let variants = p
            .reward_variants
            .iter()
            .map(|v| (v.reward_model, &v.mae, &v.mb_diagnostics));
        for (model, mae, diag) in std::iter::once(main).chain(variants) {
            let (horizon, bonuses, length) = rollout_means(diag);
            t.rows.push(vec![
                p.name(),
                model.to_string(),
                f(mae[Method::Mb]),
                f(mae[Method::Avg]),
                f(mae[Method::Ssw]),
                f(mae[Method::Sswpr]),
                f(horizon),
                bonuses.to_string(),
                format!("{length:.1}"),
                format!("{:.1}", p.truth.mean_steps),
            ]);
        }
    }
    t
}

/// Means over members of the horizon share and rollout length, and the bonuses summed.
fn rollout_means(diag: &[RolloutDiagnostics]) -> (Scalar, usize, Scalar) {
    let n = diag.len().max(1) as Scalar;
    (
        diag.iter().map(|d| d.horizon_share).sum::<Scalar>() / n,
        diag.iter().map(|d| d.bonus_without_termination).sum(),
        diag.iter().map(|d| d.mean_length).sum::<Scalar>() / n,
    )
}

/// The pairs' estimates with each reward model: the main one's, then the others'.
fn estimates_per_reward_model(run: &EnvRun) -> Vec<(RewardModel, Vec<PairEstimates>)> {
    let Some(first) = run.pairs.first() else {
        return Vec::new();
    };
    let mut out = vec![(
        first.estimates.reward_model,
        run.pairs.iter().map(estimates).collect::<Vec<_>>(),
    )];
    for (v, variant) in first.reward_variants.iter().enumerate() {
        let est = run
            .pairs
            .iter()
            .filter_map(|p| p.reward_variants.get(v).map(|x| variant_estimates(p, x)))
            .collect();
        out.push((variant.reward_model, est));
    }
    out
}

/// Tables 2, 3 for each reward model.
fn reward_model_summary_table(run: &EnvRun) -> Table {
    let mut t = Table::new(
        "reward_model_summary",
        "Summary per reward model: mean MAE over pairs; best / worst among FQE, MB, AVG, SSW, SSWPR",
        &[
            "reward model",
            "method",
            "mean MAE",
            "# best",
            "# worst",
            "# beats both",
        ],
    );
    for (model, est) in estimates_per_reward_model(run) {
        let summaries = summarize(&est);
        for s in Method::COMPETING.map(|m| &summaries[m]) {
            t.rows.push(vec![
                model.to_string(),
                s.method.to_string(),
                f(s.mean_mae),
                s.best.to_string(),
                s.worst.to_string(),
                s.beats_both.map_or("-".into(), |b| b.to_string()),
            ]);
        }
    }
    t
}

/// The paper's three claims, checked with each reward model.
fn claims_table(run: &EnvRun) -> Table {
    let mut t = Table::new(
        "claims",
        "The paper's claims (docs/method.md §11), per reward model",
        &["reward model", "claim", "verdict", "evidence"],
    );
    for (model, est) in estimates_per_reward_model(run) {
        let summaries = summarize(&est);
        let c = claims(&summaries, est.len());
        let names = [
            "SSW and SSWPR below AVG on mean MAE",
            "SSW and SSWPR never the worst",
            "SSW and SSWPR beat both FQE and MB in at least half the pairs",
        ];
        let verdicts = [c.below_avg, c.never_worst, c.beats_both_half];
        for ((name, holds), evidence) in names.iter().zip(verdicts).zip(&c.evidence) {
            t.rows.push(vec![
                model.to_string(),
                name.to_string(),
                if holds { "holds" } else { "does not hold" }.to_string(),
                evidence.clone(),
            ]);
        }
        let mean = |m: Method| summaries[m].mean_mae;
        let ssw = mean(Method::Ssw);
        for (peer, claim) in [
            (
                Method::Opera,
                "SSW below OPERA on mean MAE (beyond the paper)",
            ),
            (
                Method::Bvft,
                "SSW below BVFT's pick on mean MAE (beyond the paper)",
            ),
        ] {
            let theirs = mean(peer);
            if !theirs.is_nan() {
                t.rows.push(vec![
                    model.to_string(),
                    claim.into(),
                    if ssw < theirs {
                        "holds"
                    } else {
                        "does not hold"
                    }
                    .into(),
                    format!("SSW {ssw:.3}, {peer} {theirs:.3}"),
                ]);
            }
        }
    }
    t
}

/// BVFT's pick per pair (docs/method.md §16): the candidate chosen on each subsample, its
/// MAE beside SSW's and PICK's, and its policy value (no rows without BVFT).
fn bvft_table(run: &EnvRun, est: &[PairEstimates]) -> Table {
    let mut t = Table::new(
        "bvft",
        "BVFT's pick per pair: chosen on the first subsample of logged transitions, again on a second for stability",
        &[
            "pair",
            "transitions",
            "pick",
            "pick on second subsample",
            "BVFT MAE",
            "SSW MAE",
            "PICK MAE",
            "v BVFT",
            "v true",
        ],
    );
    for (p, e) in run.pairs.iter().zip(est) {
        let Some(b) = &p.estimates.bvft else {
            continue;
        };
        let v = &p.estimates.values;
        t.rows.push(vec![
            p.name(),
            b.transitions.to_string(),
            b.selected.name(),
            b.selected_second.name(),
            f(e.mae[Method::Bvft]),
            f(e.mae[Method::Ssw]),
            f(e.mae[Method::Pick]),
            f(bvft_value(b, v)),
            f(v.truth),
        ]);
    }
    let stable = run
        .pairs
        .iter()
        .filter_map(|p| p.estimates.bvft.as_ref())
        .map(|b| usize::from(b.stable()))
        .collect::<Vec<_>>();
    if !stable.is_empty() {
        t.title = format!(
            "{} (the same pick on both in {} of {} pairs)",
            t.title,
            stable.iter().sum::<usize>(),
            stable.len()
        );
    }
    t
}

/// The policy value of BVFT's pick (NaN if the values lack its member).
fn bvft_value(b: &BvftPick, v: &PolicyValues) -> Scalar {
    let (members, median) = match b.selected.method.parse() {
        Ok(Method::Fqe) => (&v.fqe_members, v.methods[Method::Fqe]),
        _ => (&v.mb_members, v.methods[Method::Mb]),
    };
    match b.selected.member {
        None => median,
        Some(k) => members.get(k).copied().unwrap_or(Scalar::NAN),
    }
}

/// FQE members by stopping reason and the model-based clamped-reward share, per pair.
fn diagnostics_table(run: &EnvRun) -> Table {
    let mut t = Table::new(
        "diagnostics",
        "Diagnostics: FQE members by stopping reason, model-based clamped-reward share",
        &[
            "pair",
            "FQE converged",
            "FQE diverged",
            "FQE capped",
            "MB clamped share",
        ],
    );
    for p in &run.pairs {
        let c = |r| {
            p.diagnostics
                .fqe_stops
                .iter()
                .filter(|(s, _)| *s == r)
                .count()
                .to_string()
        };
        let clamped = p
            .diagnostics
            .mb_diagnostics
            .iter()
            .map(|d| d.clamped_share)
            .sum::<Scalar>()
            / p.diagnostics.mb_diagnostics.len().max(1) as Scalar;
        t.rows.push(vec![
            p.name(),
            c(StopReason::Converged),
            c(StopReason::Diverged),
            c(StopReason::Capped),
            f(clamped),
        ]);
    }
    t
}

/// Table 4: the logged data sets.
fn data_table(run: &EnvRun) -> Table {
    let mut t = Table::new(
        "data",
        "Logged data (Table 4)",
        &[
            "data",
            "transitions",
            "mean steps",
            "mean return",
            "reward shares",
        ],
    );
    for (b, d) in &run.data {
        let shares: Vec<String> = d
            .reward_shares
            .iter()
            .map(|(r, s)| format!("{r}: {:.2}%", 100.0 * s))
            .collect();
        t.rows.push(vec![
            b.to_string(),
            d.transitions.to_string(),
            format!("{:.1}", d.mean_steps),
            format!("{:.2}", d.mean_return),
            shares.join("; "),
        ]);
    }
    t
}

/// The Markdown report of one or more environments' runs. `figures` lists the figure
/// files (relative to the report) to link under each environment.
pub fn markdown(runs: &[EnvRun], figures: &[(EnvId, Vec<String>)]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# SSW reproduction report\n");
    let _ = writeln!(
        out,
        "Every number below is computed by this run; `results.json` holds the per-tuple \
         predictions behind them and the CSV files the same tables.\n"
    );
    for run in runs {
        let _ = writeln!(
            out,
            "## {} (preset {:?}, seed {}, {} members, {} perturbation, {})\n",
            run.env,
            run.config.preset,
            run.seed,
            run.config.members,
            run.config.perturbation.name(),
            run.config.precision.name()
        );
        for t in tables(run) {
            let _ = writeln!(out, "### {}\n\n{}", t.title, t.markdown());
        }
        if let Some((_, files)) = figures.iter().find(|(e, _)| *e == run.env) {
            let _ = writeln!(out, "### Figures\n");
            for file in files {
                let _ = writeln!(out, "- [{file}]({file})");
            }
            let _ = writeln!(out);
        }
        let _ = writeln!(out, "### Time per stage\n");
        for (stage, secs) in &run.timings {
            let _ = writeln!(out, "- {stage}: {secs:.1} s");
        }
        let _ = writeln!(out);
    }
    out
}

/// Each table of every run as CSV (`(file stem, text)`), with `env` as first column.
pub fn csv_tables(runs: &[EnvRun]) -> Vec<(String, String)> {
    let mut files: Vec<(String, String)> = Vec::new();
    for run in runs {
        for t in tables(run) {
            let i = match files.iter().position(|(n, _)| n == t.name) {
                Some(i) => i,
                None => {
                    files.push((t.name.to_string(), t.csv_header(&["env"])));
                    files.len() - 1
                }
            };
            t.csv_rows(&[run.env.name()], &mut files[i].1);
        }
    }
    files
}

/// Per pair, every method's MAE and how the FQE members stopped: what `ssw
/// fit-estimators` prints.
pub fn estimator_errors(run: &EnvRun) -> String {
    let mut out = String::from(
        "pair      MAE: FQE      MB     AVG     SSW   SSWPR   FQE stops (converged/diverged/capped)\n",
    );
    for p in &run.pairs {
        let count = |r| {
            p.diagnostics
                .fqe_stops
                .iter()
                .filter(|(s, _)| *s == r)
                .count()
        };
        let e = &p.estimates.mae;
        let _ = writeln!(
            out,
            "{}/{}  {:>10.3} {:>7.3} {:>7.3} {:>7.3} {:>7.3}   {}/{}/{}",
            p.behavior,
            p.policy,
            e[Method::Fqe],
            e[Method::Mb],
            e[Method::Avg],
            e[Method::Ssw],
            e[Method::Sswpr],
            count(StopReason::Converged),
            count(StopReason::Diverged),
            count(StopReason::Capped)
        );
    }
    out
}

/// One environment's summary table and stage times: what `ssw reproduce` prints after a
/// run.
pub fn console_summary(run: &EnvRun) -> String {
    let est: Vec<_> = run.pairs.iter().map(estimates).collect();
    let mut out = format!("\n{} : mean MAE over {} pairs\n", run.env, est.len());
    out.push_str("method   mean MAE  #best  #worst  #beats both\n");
    for (_, s) in summarize(&est).iter() {
        if s.mean_mae.is_nan() {
            // A method the run did not compute (BVFT with no subsample).
            continue;
        }
        let both = s.beats_both.map_or("-".to_string(), |b| b.to_string());
        let (best, worst) = if s.method.competes() {
            (s.best.to_string(), s.worst.to_string())
        } else {
            ("-".to_string(), "-".to_string())
        };
        let _ = writeln!(
            out,
            "{:<8} {:>9.3}  {:>5}  {:>6}  {:>6}",
            s.method.name(),
            s.mean_mae,
            best,
            worst,
            both
        );
    }
    let reused = if run.reused > 0 {
        format!(
            " ({} artifacts reused, {} computed)",
            run.reused, run.computed
        )
    } else {
        String::new()
    };
    let stages: Vec<String> = run
        .timings
        .iter()
        .map(|(s, t)| format!("{s} {t:.0} s"))
        .collect();
    let _ = writeln!(out, "time{reused}: {}", stages.join(", "));
    out
}
