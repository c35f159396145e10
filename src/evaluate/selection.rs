//! Choosing among candidate policies evaluated on one log: every method's value per
//! policy with its interval, each method's ranking, SSW's pick by its estimate and by
//! its interval's lower bound, and, when the policies' true values are known, the DOPE
//! benchmark's metrics per method ([`crate::estimate::selection`]). Written as
//! `selection.json` and `selection.csv` by `ssw evaluate` with several policies.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use super::{EvaluateConfig, Evaluation, InputRecord, METHODS, WarningKind};
use crate::Scalar;
use crate::estimate::selection::{PolicyResampling, SelectionMetrics, ranking, selection_metrics};
use crate::estimate::{Method, MethodMap};

/// The methods that read FQE's or the models' estimates: those of [`METHODS`], then the
/// peers OPERA and BVFT (what the warnings about fits and rollouts concern).
pub const DIRECT_METHODS: [Method; 8] = {
    let mut all = [Method::Bvft; 8];
    let mut i = 0;
    while i < METHODS.len() {
        all[i] = METHODS[i];
        i += 1;
    }
    all[METHODS.len()] = Method::Opera;
    all
};

/// The methods a selection table reports, in column order, where they ran: the
/// [`DIRECT_METHODS`], then the importance-sampling family (where the candidate has
/// probabilities) and the aggregates over every value estimator.
pub const SELECTION_METHODS: [Method; 16] = {
    let mut all = [Method::OperaAll; 16];
    let mut i = 0;
    while i < DIRECT_METHODS.len() {
        all[i] = DIRECT_METHODS[i];
        i += 1;
    }
    let mut j = 0;
    while j < Method::IMPORTANCE.len() {
        all[DIRECT_METHODS.len() + j] = Method::IMPORTANCE[j];
        j += 1;
    }
    let mut k = 0;
    while k < Method::AGGREGATES.len() {
        all[DIRECT_METHODS.len() + Method::IMPORTANCE.len() + k] = Method::AGGREGATES[k];
        k += 1;
    }
    all
};

/// The methods the picks are by, in order of preference, where no method is asked for:
/// the first with a value for every policy. Chosen on the benchmark (docs/benchmark.md):
/// OPERA had the lowest mean normalised absolute error of the methods with intervals and
/// the lowest regret@1 (tied); PSSW was next, and runs where OPERA does not (OPERA needs
/// bootstrap members); then SSW, then FQE, which always runs.
pub const PICK_ORDER: [Method; 4] = [Method::Opera, Method::Pssw, Method::Ssw, Method::Fqe];

/// The interval recommended for the pick method's value: its own interval widened to
/// hold FQE's and MB's (those the row has), so it widens by how far the two disagree;
/// `None` without the pick method's own interval.
pub fn recommended_interval(row: &CandidateRow, pick: Method) -> Option<(Scalar, Scalar)> {
    let own = *row.intervals.get(pick)?;
    Some(
        [Method::Fqe, Method::Mb]
            .iter()
            .filter_map(|&m| row.intervals.get(m))
            .fold(own, |(lo, hi), &(l, h)| (lo.min(l), hi.max(h))),
    )
}

/// The pick method: `asked` when it has a value for every policy, else the first of
/// [`PICK_ORDER`] that does, with a note saying why `asked` was passed over.
fn choose_pick(methods: &[Method], asked: Option<Method>) -> (Option<Method>, Option<String>) {
    let default = PICK_ORDER.into_iter().find(|m| methods.contains(m));
    match asked {
        Some(m) if methods.contains(&m) => (Some(m), None),
        Some(m) => (
            default,
            Some(format!(
                "--pick-method {}: {} has no value for every policy (OPERA needs \
                 --perturbation bootstrap, BVFT --bvft-transitions above 0 and the model \
                 side); picked by {}",
                m.key(),
                m.name(),
                default.map_or("no method", Method::name)
            )),
        ),
        None => (default, None),
    }
}

/// One candidate policy's row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateRow {
    /// The policy's name.
    pub name: String,
    /// Its value per method that ran.
    pub values: MethodMap<Scalar>,
    /// Its value's interval per method that has one, `(lo, hi)`.
    pub intervals: MethodMap<(Scalar, Scalar)>,
    /// Its true value, when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<Scalar>,
    /// The inputs its evaluation read, each with its SHA-256.
    pub inputs: Vec<InputRecord>,
    /// Its evaluation's warnings: each one's kind and the methods it concerns (the
    /// messages are in the evaluation).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<WarningNote>,
    /// The recommended interval: the pick method's interval widened to hold FQE's and
    /// MB's ([`recommended_interval`]), where the pick method has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recommended_interval: Option<(Scalar, Scalar)>,
}

/// A warning as the selection table names it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WarningNote {
    /// Its kind.
    pub kind: WarningKind,
    /// The methods whose estimates it concerns.
    pub methods: Vec<Method>,
}

/// The candidates compared.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelectionTable {
    /// The methods with a value for every policy, in column order.
    pub methods: Vec<Method>,
    /// One row per policy, in the order given.
    pub policies: Vec<CandidateRow>,
    /// Per method, the policies' names from the highest value to the lowest.
    pub rankings: MethodMap<Vec<String>>,
    /// The policy with the pick method's highest value.
    pub pick: Option<String>,
    /// The policy with the highest lower bound of its recommended interval (where every
    /// policy has one).
    pub pick_by_lower_bound: Option<String>,
    /// The method the picks are by: the one asked for (`--pick-method`), else the first
    /// of [`PICK_ORDER`] with a value for every policy.
    pub pick_method: Option<Method>,
    /// Why the pick is not by the method asked for, when it is not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pick_note: Option<String>,
    /// The nominal level of the intervals, when there are any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval_level: Option<Scalar>,
    /// Per method, DOPE's metrics against the true values, when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metrics: Option<MethodMap<SelectionMetrics>>,
    /// The file the true values came from, with its SHA-256 (set by the caller that read
    /// it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth_input: Option<InputRecord>,
    /// The settings every policy was evaluated with (budgets, seed; set by the caller).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<EvaluateConfig>,
}

/// Every method's policy value in `e`: FQE, MB, AVG, SSW, SSWPR, and OPERA and BVFT
/// where they ran.
pub fn method_values(e: &Evaluation) -> MethodMap<Scalar> {
    let mut values: MethodMap<Scalar> = e
        .value
        .iter()
        .filter_map(|(m, v)| v.map(|v| (m, v)))
        .collect();
    if let Some(o) = &e.opera {
        values.insert(Method::Opera, o.weighting.value);
    }
    if let Some(b) = &e.bvft {
        values.insert(Method::Bvft, b.value);
    }
    values
}

/// What a selection table is built from: each policy's name, evaluation and inputs.
pub struct Candidate<'a> {
    /// The policy's name.
    pub name: &'a str,
    /// Its evaluation.
    pub evaluation: &'a Evaluation,
    /// The inputs that evaluation read.
    pub inputs: &'a [InputRecord],
}

/// The selection table of `candidates`, with DOPE's metrics when `truth` holds a true
/// value per candidate (same order); `k` for regret@k, `resampling` for the metrics'
/// intervals, and the pick by the method `asked` for (else by [`PICK_ORDER`]).
pub fn selection_table(
    candidates: &[Candidate<'_>],
    truth: Option<&[Scalar]>,
    (k, asked): (usize, Option<Method>),
    resampling: PolicyResampling<'_>,
) -> SelectionTable {
    let mut policies: Vec<CandidateRow> = candidates
        .iter()
        .enumerate()
        .map(|(i, c)| CandidateRow {
            name: c.name.to_string(),
            values: method_values(c.evaluation),
            intervals: c
                .evaluation
                .value_intervals
                .as_ref()
                .map_or_else(MethodMap::new, |v| v.methods.map(|_, i| (i.lo, i.hi))),
            truth: truth.map(|t| t[i]),
            inputs: c.inputs.to_vec(),
            warnings: c
                .evaluation
                .warnings
                .iter()
                .map(|w| WarningNote {
                    kind: w.kind,
                    methods: w.methods.clone(),
                })
                .collect(),
            recommended_interval: None,
        })
        .collect();
    let methods: Vec<Method> = SELECTION_METHODS
        .into_iter()
        .filter(|&m| !policies.is_empty() && policies.iter().all(|p| p.values.contains(m)))
        .collect();
    let (pick_method, pick_note) = choose_pick(&methods, asked);
    if let Some(m) = pick_method {
        for p in &mut policies {
            p.recommended_interval = recommended_interval(p, m);
        }
    }
    let column = |m: Method| -> Vec<Scalar> { policies.iter().map(|p| p.values[m]).collect() };
    let rankings: MethodMap<Vec<String>> = MethodMap::from_fn(&methods, |m| {
        ranking(&column(m))
            .into_iter()
            .map(|i| policies[i].name.clone())
            .collect()
    });
    let pick = pick_method.and_then(|m| rankings[m].first().cloned());
    let lower: Option<Vec<Scalar>> = policies
        .iter()
        .map(|p| p.recommended_interval.map(|i| i.0))
        .collect();
    let pick_by_lower_bound =
        lower.and_then(|l| ranking(&l).first().map(|&i| policies[i].name.clone()));
    let metrics = truth.map(|t| {
        MethodMap::from_fn(&methods, |m| {
            selection_metrics(&column(m), t, k, resampling)
        })
    });
    let interval_level = candidates
        .iter()
        .find_map(|c| c.evaluation.value_intervals.as_ref().map(|v| v.level));
    SelectionTable {
        methods,
        policies,
        rankings,
        pick,
        pick_by_lower_bound,
        pick_method,
        pick_note,
        interval_level,
        metrics,
        truth_input: None,
        config: None,
    }
}

impl SelectionTable {
    /// The table as CSV: one row per policy, `policy,truth,` then per method its
    /// value, lower and upper bound and rank (1 the highest), then the recommended
    /// interval (`recommended_lo,recommended_hi`) and its warnings' kinds
    /// (`;`-separated); empty cells where absent.
    pub fn to_csv(&self) -> String {
        let mut out = String::from("policy,truth");
        for m in &self.methods {
            let k = m.key();
            let _ = write!(out, ",{k},{k}_lo,{k}_hi,{k}_rank");
        }
        out.push_str(",recommended_lo,recommended_hi,warnings\n");
        let cell = |v: Option<Scalar>| v.map_or_else(String::new, |v| format!("{v}"));
        for p in &self.policies {
            let _ = write!(out, "{},{}", p.name, cell(p.truth));
            for &m in &self.methods {
                let i = p.intervals.get(m);
                let rank = self.rankings[m].iter().position(|n| *n == p.name);
                let _ = write!(
                    out,
                    ",{},{},{},{}",
                    cell(p.values.get(m).copied()),
                    cell(i.map(|i| i.0)),
                    cell(i.map(|i| i.1)),
                    rank.map_or_else(String::new, |r| (r + 1).to_string()),
                );
            }
            let r = p.recommended_interval;
            let _ = write!(out, ",{},{}", cell(r.map(|i| i.0)), cell(r.map(|i| i.1)));
            let kinds: Vec<String> = p.warnings.iter().map(|w| w.kind.key()).collect();
            let _ = writeln!(out, ",{}", kinds.join(";"));
        }
        out
    }

    /// The table as printed: every policy's value per method (with the recommended
    /// interval), the picks and, with true values, each method's metrics.
    pub fn render(&self) -> String {
        let mut out = String::new();
        let _ = write!(out, "{:<16}", "policy");
        if self.policies.iter().any(|p| p.truth.is_some()) {
            let _ = write!(out, " {:>10}", "truth");
        }
        for m in &self.methods {
            let _ = write!(out, " {:>10}", m.name());
        }
        if let Some(m) = self.pick_method.filter(|_| self.interval_level.is_some()) {
            let level = self.interval_level.unwrap_or_default() * 100.0;
            let _ = write!(
                out,
                "  {} {level:.0}% interval widened to FQE's and MB's",
                m.name()
            );
        }
        out.push('\n');
        for p in &self.policies {
            let _ = write!(out, "{:<16}", p.name);
            if let Some(t) = p.truth {
                let _ = write!(out, " {t:>10.3}");
            }
            for m in &self.methods {
                let _ = write!(out, " {:>10.3}", p.values[*m]);
            }
            if let Some((lo, hi)) = p.recommended_interval {
                let _ = write!(out, "  [{lo:.3}, {hi:.3}]");
            }
            out.push('\n');
        }
        if let Some(note) = &self.pick_note {
            let _ = writeln!(out, "\n{note}");
        }
        if let (Some(m), Some(pick)) = (self.pick_method, &self.pick) {
            let _ = writeln!(out, "\npick by {}: {pick}", m.name());
        }
        if let (Some(m), Some(pick)) = (self.pick_method, &self.pick_by_lower_bound) {
            let _ = writeln!(
                out,
                "pick by the lower bound of {}'s widened interval: {pick}",
                m.name()
            );
        }
        if let Some(metrics) = &self.metrics {
            out.push_str(&render_metrics(metrics));
        }
        out
    }
}

/// DOPE's metrics per method as printed, each with its interval over policies.
fn render_metrics(metrics: &MethodMap<SelectionMetrics>) -> String {
    let k = metrics.iter().next().map_or(1, |(_, s)| s.k);
    let mut out = format!(
        "\nagainst the true values (intervals over resampled policies):\n{:<8} {:>24} {:>24} {:>24} {:>24}\n",
        "method",
        "normalised abs error",
        "Spearman",
        "regret@1",
        format!("regret@{k}")
    );
    let cell = |m: &crate::estimate::selection::MetricInterval| match (m.value, m.interval) {
        (Some(v), Some((lo, hi))) => format!("{v:.3} [{lo:.3}, {hi:.3}]"),
        (Some(v), None) => format!("{v:.3}"),
        _ => "-".to_string(),
    };
    for (m, s) in metrics.iter() {
        let _ = writeln!(
            out,
            "{:<8} {:>24} {:>24} {:>24} {:>24}",
            m.name(),
            cell(&s.normalized_abs_error),
            cell(&s.spearman),
            cell(&s.regret_at_1),
            cell(&s.regret_at_k)
        );
    }
    out
}
