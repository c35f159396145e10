//! `ssw combine`'s document: the input schema ([`CombineInput`]: per method its ensemble
//! predictions and whatever each rule reads) and each rule's output, computed by
//! [`combine_document`]. The command parses JSON into these types and writes the output
//! back; everything between is here, testable without the binary.
//!
//! ```
//! use ssw::estimate::document::{CombineInput, CombineOutput, CombineRule, InputMethod, combine_document};
//!
//! let method = |name: &str, query: Vec<Vec<f64>>| InputMethod {
//!     name: name.into(),
//!     reference: Some(vec![vec![1.0, 1.2, 0.9], vec![0.5, 0.7, 0.6]]),
//!     query,
//!     value: None,
//!     bootstrap_values: None,
//!     transition_q: None,
//!     next_value: None,
//! };
//! let input = CombineInput {
//!     c: None,
//!     methods: vec![method("fqe", vec![vec![2.0, 2.1, 1.9]]), method("mb", vec![vec![2.5, 3.5, 1.0]])],
//!     partial_rollouts: None,
//!     resample_fraction: None,
//!     transitions: None,
//! };
//! let CombineOutput::Avg(avg) = combine_document(&input, CombineRule::Avg, None)? else { unreachable!() };
//! assert!((avg.estimate[0] - 2.25).abs() < 1e-12);
//! # Ok::<(), ssw::Error>(())
//! ```

use serde::{Deserialize, Serialize};

use super::bvft::{BvftCandidates, CandidateScore};
use super::combination::ssw_of;
use super::opera::{weigh, weighted_medians};
use super::partial_rollouts::{RolloutSpan, SswprRequest};
pub use super::rule::CombineRule;
use crate::combine::stats::query_medians;
use crate::combine::{
    Ensemble, MethodPredictions, OperaSolve, SpreadReference, SswConfig, combine_with, sswpr,
};
use crate::predictions::Predictions;
use crate::{Error, Result, Scalar};

/// One rule's output.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum CombineOutput {
    /// SSW (and SSWPR).
    Ssw(SswOutput),
    /// AVG.
    Avg(AvgOutput),
    /// OPERA.
    Opera(OperaOutput),
    /// BVFT.
    Bvft(BvftOutput),
}

/// Applies `rule` to `input`; `c` overrides the document's quantile level for SSW.
///
/// # Errors
/// [`Error::InvalidInput`] naming the field (the method and row) when the document lacks
/// what the rule reads or holds a malformed value; as the rule's combiner otherwise.
pub fn combine_document(
    input: &CombineInput,
    rule: CombineRule,
    c: Option<Scalar>,
) -> Result<CombineOutput> {
    Ok(match rule {
        CombineRule::Ssw => CombineOutput::Ssw(ssw_rule(input, c, SpreadReference::Own)?),
        CombineRule::Pssw => CombineOutput::Ssw(ssw_rule(input, c, SpreadReference::Pooled)?),
        CombineRule::Avg => CombineOutput::Avg(avg(input)?),
        CombineRule::Opera => CombineOutput::Opera(opera(input)?),
        CombineRule::Bvft => CombineOutput::Bvft(bvft_rule(input)?),
    })
}

/// The input document (see the [module documentation](self)).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CombineInput {
    /// SSW's quantile level (default 0.2).
    pub c: Option<Scalar>,
    /// The methods, at least two.
    pub methods: Vec<InputMethod>,
    /// SSWPR: partial rollouts of the query tuples (exactly two methods).
    pub partial_rollouts: Option<InputRollouts>,
    /// OPERA: the share of the data each bootstrap resample holds (default 1).
    pub resample_fraction: Option<Scalar>,
    /// BVFT: the logged transitions.
    pub transitions: Option<InputTransitions>,
}

/// The logged transitions BVFT scores candidates on.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputTransitions {
    /// The discount.
    pub gamma: Scalar,
    /// Each transition's reward.
    pub rewards: Vec<Scalar>,
    /// Whether each transition's next state is terminal.
    pub done: Vec<bool>,
}

/// Partial rollouts of the query tuples, one per dynamics model, for SSWPR.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputRollouts {
    /// The discount.
    pub gamma: Scalar,
    /// The horizon (default: the shortest recorded rollout).
    pub k: Option<usize>,
    /// Per query tuple, its rollouts.
    pub queries: Vec<Vec<InputRollout>>,
}

/// One partial rollout of a query tuple.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputRollout {
    /// `CR_t = sum_{u<t} gamma^u r_u` for `t = 1..k_max`.
    pub discounted_rewards: Vec<Scalar>,
    /// The step (1-based) at which the rollout reached a terminal state, if it did.
    pub ended_at: Option<usize>,
    /// Per method, its member predictions at the rollout's recorded states (one row per
    /// state, one column per member).
    pub predictions: std::collections::BTreeMap<String, Vec<Vec<Scalar>>>,
}

/// One method's predictions (and what OPERA and BVFT read of it).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputMethod {
    /// Its name, used in errors and output.
    pub name: String,
    /// SSW: its member predictions on its reference set (one row per tuple).
    #[serde(default)]
    pub reference: Option<Vec<Vec<Scalar>>>,
    /// Its member predictions on the query tuples (one row per tuple).
    #[serde(default)]
    pub query: Vec<Vec<Scalar>>,
    /// OPERA: the method's estimate on the full data.
    pub value: Option<Scalar>,
    /// OPERA: its estimate on each bootstrap resample.
    pub bootstrap_values: Option<Vec<Scalar>>,
    /// BVFT: member values at each logged transition.
    pub transition_q: Option<Vec<Vec<Scalar>>>,
    /// BVFT: member values E_pi Q at each transition's next state.
    pub next_value: Option<Vec<Vec<Scalar>>>,
}

/// SSW's output (and SSWPR's, with partial rollouts); PSSW's has the same shape, its
/// `lo` and `hi` the pooled quantiles.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SswOutput {
    /// Per query tuple, `sum over methods of weight * median`.
    pub estimate: Vec<Scalar>,
    /// Per method, in input order.
    pub methods: Vec<OutputMethod>,
    /// SSWPR, when the input has partial rollouts.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sswpr: Option<OutputSswpr>,
}

/// SSWPR per query tuple.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutputSswpr {
    /// The horizon.
    pub k: usize,
    /// SSWPR's estimate per query.
    pub estimate: Vec<Scalar>,
    /// Per query, the step weights `w_1..w_k`.
    pub weights: Vec<Vec<Scalar>>,
    /// Per query, the per-step medians.
    pub medians: Vec<Vec<Scalar>>,
    /// Per query, the per-step spreads.
    pub stds: Vec<Vec<Scalar>>,
}

/// One method's part in SSW.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutputMethod {
    /// Its name.
    pub name: String,
    /// The reference spreads' lower quantile `q(c)`.
    pub lo: Scalar,
    /// Their upper quantile `q(1 - c)`.
    pub hi: Scalar,
    /// Per query, the members' median.
    pub median: Vec<Scalar>,
    /// Per query, the members' standard deviation.
    pub std: Vec<Scalar>,
    /// Per query, the instability `u`.
    pub instability: Vec<Scalar>,
    /// Per query, SSW's weight on the method.
    pub weight: Vec<Scalar>,
}

/// SSW (and SSWPR with partial rollouts) of the input's methods; PSSW when pooled.
fn ssw_rule(
    input: &CombineInput,
    c: Option<Scalar>,
    reference: SpreadReference,
) -> Result<SswOutput> {
    if reference == SpreadReference::Pooled && input.partial_rollouts.is_some() {
        return Err(Error::input(
            "partial_rollouts",
            "SSWPR weighs its steps by SSW's own-reference rule; PSSW has no partial-rollout \
             form: drop partial_rollouts, or use --rule ssw",
        ));
    }
    let c = c.or(input.c).unwrap_or(SswConfig::default().c);
    let methods = input
        .methods
        .iter()
        .map(|m| {
            let reference = m.reference.as_ref().ok_or_else(|| {
                Error::input(
                    format!("method \"{}\".reference", m.name),
                    "missing: SSW needs each method's predictions on its reference set",
                )
            })?;
            MethodPredictions::from_rows(&m.name, reference, &m.query)
        })
        .collect::<Result<Vec<_>>>()?;
    let combined = combine_with(&methods, &SswConfig { c }.check()?, reference)?;
    let out = SswOutput {
        sswpr: (input.partial_rollouts.as_ref())
            .map(|r| partial_rollouts(&methods, r, c))
            .transpose()?,
        estimate: combined.estimate,
        methods: combined
            .methods
            .into_iter()
            .map(|m| OutputMethod {
                name: m.name,
                lo: m.quantiles.lo,
                hi: m.quantiles.hi,
                median: m.median,
                std: m.std,
                instability: m.instability,
                weight: m.weight,
            })
            .collect(),
    };
    Ok(out)
}

/// SSWPR of the query tuples from the user's partial rollouts (see the schema).
fn partial_rollouts(
    methods: &[MethodPredictions],
    input: &InputRollouts,
    c: Scalar,
) -> Result<OutputSswpr> {
    let [first, second] = paired_methods(methods, input)?;
    let pairs = first.reference.members();
    let flat = FlatRollouts::new(input, [&first.name, &second.name], pairs)?;
    let k_max = input
        .queries
        .iter()
        .flatten()
        .map(|r| r.discounted_rewards.len())
        .min()
        .unwrap_or(0);
    let k = input.k.unwrap_or(k_max);
    flat.check_horizon(input, k)?;
    // alpha at every rollout state, from the methods' reference quantiles.
    let alpha = if flat.states == 0 {
        Vec::new()
    } else {
        let weights = ssw_of(
            &[
                (
                    &first.name,
                    first.reference.predictions(),
                    &flat.predictions[0],
                ),
                (
                    &second.name,
                    second.reference.predictions(),
                    &flat.predictions[1],
                ),
            ],
            c,
        )?;
        weights.methods[1].weight.clone()
    };
    let spans = flat.spans(input);
    let request = SswprRequest {
        spans: &spans,
        first: &flat.predictions[0],
        second: &flat.predictions[1],
        alpha: &alpha,
        gamma: input.gamma,
    };
    let queries = spans.len();
    let mut out = OutputSswpr {
        k,
        estimate: Vec::with_capacity(queries),
        weights: Vec::with_capacity(queries),
        medians: Vec::with_capacity(queries),
        stds: Vec::with_capacity(queries),
    };
    for q in 0..queries {
        let e = sswpr(&request.rollouts(q)?, pairs, input.gamma, k)
            .map_err(|e| Error::input(format!("partial_rollouts.queries[{q}]"), e.to_string()))?;
        out.estimate.push(e.estimate);
        out.weights.push(e.weights);
        out.medians.push(e.medians);
        out.stds.push(e.stds);
    }
    Ok(out)
}

/// The two methods SSWPR pairs, checked against the rollouts: as many queries, as many
/// members.
fn paired_methods<'m>(
    methods: &'m [MethodPredictions],
    input: &InputRollouts,
) -> Result<[&'m MethodPredictions; 2]> {
    let [first, second] = methods else {
        return Err(Error::input(
            "partial_rollouts",
            format!(
                "SSWPR pairs the members of exactly 2 methods; {} given",
                methods.len()
            ),
        ));
    };
    let queries = first.query.tuples();
    if input.queries.len() != queries {
        return Err(Error::input(
            "partial_rollouts.queries",
            format!(
                "{} queries, but the methods predict {queries} query tuples",
                input.queries.len()
            ),
        ));
    }
    let pairs = first.reference.members();
    if second.reference.members() != pairs {
        return Err(Error::input(
            "partial_rollouts",
            format!(
                "method \"{}\" has {pairs} members and \"{}\" {}: SSWPR pairs member j \
                 of one with member j of the other",
                first.name,
                second.name,
                second.reference.members()
            ),
        ));
    }
    Ok([first, second])
}

/// Both methods' predictions at every rollout state, flattened in (query, rollout,
/// step) order, with the number of states each rollout contributes.
struct FlatRollouts {
    predictions: [Predictions; 2],
    /// Per query, per rollout: recorded states.
    recorded: Vec<Vec<usize>>,
    states: usize,
}

impl FlatRollouts {
    fn new(input: &InputRollouts, names: [&str; 2], pairs: usize) -> Result<Self> {
        let mut values: [Vec<Scalar>; 2] = [Vec::new(), Vec::new()];
        let mut recorded = Vec::with_capacity(input.queries.len());
        for (q, rollouts) in input.queries.iter().enumerate() {
            if rollouts.is_empty() {
                return Err(Error::input(
                    format!("partial_rollouts.queries[{q}]"),
                    "no rollouts: SSWPR needs at least one per query",
                ));
            }
            let per_query = rollouts
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let rows = rollout_rows(r, names, pairs, (q, i))?;
                    for (m, method_rows) in rows.iter().enumerate() {
                        values[m].extend(method_rows.iter().flatten());
                    }
                    Ok(rows[0].len())
                })
                .collect::<Result<Vec<usize>>>()?;
            recorded.push(per_query);
        }
        let states = recorded.iter().flatten().sum();
        let [a, b] = values;
        Ok(FlatRollouts {
            predictions: [
                Predictions::from_query_major(pairs, a)?,
                Predictions::from_query_major(pairs, b)?,
            ],
            recorded,
            states,
        })
    }

    /// Errors unless every step SSWPR reads at horizon `k` (each step before a rollout
    /// ended) has the members' predictions at its state.
    fn check_horizon(&self, input: &InputRollouts, k: usize) -> Result<()> {
        for (q, (rollouts, recorded)) in input.queries.iter().zip(&self.recorded).enumerate() {
            for (i, (r, &n)) in rollouts.iter().zip(recorded).enumerate() {
                let needed = r.ended_at.map_or(k, |tau| tau.saturating_sub(1).min(k));
                if n < needed {
                    return Err(Error::input(
                        format!("partial_rollouts.queries[{q}][{i}].predictions"),
                        format!(
                            "{n} rollout states, but horizon k = {k} reads {needed} (every \
                             step before the rollout ended)"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Per query, its rollouts as SSWPR reads them.
    fn spans<'a>(&self, input: &'a InputRollouts) -> Vec<Vec<RolloutSpan<'a>>> {
        let mut offset = 0;
        input
            .queries
            .iter()
            .zip(&self.recorded)
            .map(|(rollouts, recorded)| {
                rollouts
                    .iter()
                    .zip(recorded)
                    .map(|(r, &n)| {
                        let span = RolloutSpan {
                            discounted_rewards: &r.discounted_rewards,
                            ended_at: r.ended_at,
                            offset,
                            recorded: n,
                        };
                        offset += n;
                        span
                    })
                    .collect()
            })
            .collect()
    }
}

/// Rollout `i` of query `q`'s prediction rows of both methods, checked: both methods
/// present (and no other), as many states each, `pairs` finite values per state.
fn rollout_rows<'r>(
    r: &'r InputRollout,
    names: [&str; 2],
    pairs: usize,
    (q, i): (usize, usize),
) -> Result<[&'r Vec<Vec<Scalar>>; 2]> {
    let at = format!("partial_rollouts.queries[{q}][{i}]");
    if let Some(unknown) = r.predictions.keys().find(|n| !names.contains(&n.as_str())) {
        return Err(Error::input(
            format!("{at}.predictions"),
            format!("method \"{unknown}\" is not one of the methods"),
        ));
    }
    let get = |n: &str| {
        r.predictions.get(n).ok_or_else(|| {
            Error::input(
                format!("{at}.predictions"),
                format!("no predictions of method \"{n}\""),
            )
        })
    };
    let rows = [get(names[0])?, get(names[1])?];
    if rows[0].len() != rows[1].len() {
        return Err(Error::input(
            format!("{at}.predictions"),
            format!(
                "method \"{}\" has {} rollout states and \"{}\" {}",
                names[0],
                rows[0].len(),
                names[1],
                rows[1].len()
            ),
        ));
    }
    for (m, method_rows) in rows.iter().enumerate() {
        for (t, row) in method_rows.iter().enumerate() {
            let place = format!(
                "{at}.predictions.{name}[{t}] (method \"{name}\", query {q}, step {})",
                t + 1,
                name = names[m],
            );
            if row.len() != pairs {
                return Err(Error::input(
                    place,
                    format!("{} member predictions, expected {pairs}", row.len()),
                ));
            }
            if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                return Err(Error::input(
                    format!("{place}, member {j}"),
                    format!("prediction {} is not finite", row[j]),
                ));
            }
        }
    }
    Ok(rows)
}

/// AVG: the mean of the methods' medians per query tuple.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AvgOutput {
    /// `"avg"`.
    pub rule: &'static str,
    /// Per query tuple.
    pub estimate: Vec<Scalar>,
    /// Each method's medians and weight.
    pub methods: Vec<NamedMedians>,
}

/// A method's medians over its members per query tuple, and its weight.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NamedMedians {
    /// The method.
    pub name: String,
    /// Per query tuple.
    pub median: Vec<Scalar>,
    /// Its weight in the estimate.
    pub weight: Scalar,
}

/// OPERA: global weights from the methods' bootstrap values.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OperaOutput {
    /// `"opera"`.
    pub rule: &'static str,
    /// The weighted full-data value.
    pub value: Scalar,
    /// Per query tuple, the weighted medians.
    pub estimate: Vec<Scalar>,
    /// The bootstrap MSE matrix.
    pub mse: Vec<Vec<Scalar>>,
    /// The bootstrap estimate of the weighted value's MSE.
    pub combined_mse: Scalar,
    /// How the weights were solved for.
    pub solve: OperaSolve,
    /// Each method's medians and weight.
    pub methods: Vec<NamedMedians>,
}

/// BVFT: the selected candidate and every candidate's score.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BvftOutput {
    /// `"bvft"`.
    pub rule: &'static str,
    /// The selected candidate's name.
    pub selected: String,
    /// Its predictions on the query tuples.
    pub estimate: Vec<Scalar>,
    /// Every candidate's score and resolution.
    pub candidates: Vec<CandidateScore>,
}

fn medians(m: &InputMethod) -> Result<Vec<Scalar>> {
    if m.query.is_empty() {
        return Ok(Vec::new());
    }
    let ensemble = Ensemble::from_rows(&format!("method \"{}\" query", m.name), &m.query)?;
    Ok(query_medians(ensemble.predictions()))
}

/// Each method's medians with its weight, and the weighted sum per query tuple.
fn weighted(
    methods: &[InputMethod],
    weights: &[Scalar],
) -> Result<(Vec<NamedMedians>, Vec<Scalar>)> {
    let named: Vec<NamedMedians> = methods
        .iter()
        .zip(weights)
        .map(|(m, &weight)| {
            Ok(NamedMedians {
                name: m.name.clone(),
                median: medians(m)?,
                weight,
            })
        })
        .collect::<Result<_>>()?;
    let rows: Vec<&[Scalar]> = named.iter().map(|m| m.median.as_slice()).collect();
    let estimate = weighted_medians(weights, &rows);
    Ok((named, estimate))
}

fn same_query_count(methods: &[InputMethod]) -> Result<()> {
    let n = methods.first().map_or(0, |m| m.query.len());
    if let Some(m) = methods.iter().find(|m| m.query.len() != n) {
        return Err(Error::input(
            format!("method \"{}\" query", m.name),
            format!("{} rows, but the first method has {n}", m.query.len()),
        ));
    }
    Ok(())
}

/// AVG of the input's methods.
fn avg(input: &CombineInput) -> Result<AvgOutput> {
    if input.methods.len() < 2 {
        return Err(Error::input("methods", "AVG needs at least 2 methods"));
    }
    same_query_count(&input.methods)?;
    let equal = vec![1.0 / input.methods.len() as Scalar; input.methods.len()];
    let (methods, estimate) = weighted(&input.methods, &equal)?;
    Ok(AvgOutput {
        rule: "avg",
        estimate,
        methods,
    })
}

/// OPERA over the input's methods: each needs `value` and `bootstrap_values`.
fn opera(input: &CombineInput) -> Result<OperaOutput> {
    if input.methods.len() < 2 {
        return Err(Error::input("methods", "OPERA needs at least 2 methods"));
    }
    same_query_count(&input.methods)?;
    let mut full = Vec::new();
    let mut bootstrap = Vec::new();
    for m in &input.methods {
        let missing = |field: &str| {
            Error::input(
                format!("method \"{}\".{field}", m.name),
                "missing: OPERA needs each method's full-data value and its value on each \
                 bootstrap resample",
            )
        };
        full.push(m.value.ok_or_else(|| missing("value"))?);
        bootstrap.push(
            m.bootstrap_values
                .clone()
                .ok_or_else(|| missing("bootstrap_values"))?,
        );
    }
    let weights = weigh(&full, &bootstrap, input.resample_fraction.unwrap_or(1.0))?;
    let (methods, estimate) = weighted(&input.methods, &weights.alpha)?;
    let k = full.len();
    Ok(OperaOutput {
        rule: "opera",
        value: weights.apply(&full),
        estimate,
        mse: weights.mse.chunks(k).map(<[Scalar]>::to_vec).collect(),
        combined_mse: weights.combined_mse,
        solve: weights.solve,
        methods,
    })
}

/// Rows (one per transition or query, one column per member) as one column per member
/// plus their median, checked for `members` finite values each.
fn columns(rows: &[Vec<Scalar>], members: usize, at: &str) -> Result<Vec<Vec<Scalar>>> {
    for (i, row) in rows.iter().enumerate() {
        if row.len() != members {
            return Err(Error::input(
                format!("{at}[{i}]"),
                format!("{} member values, expected {members}", row.len()),
            ));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                format!("{at}[{i}], member {j}"),
                "not a finite number",
            ));
        }
    }
    let p = Predictions::from_query_major(members, rows.concat())?;
    let mut cols: Vec<Vec<Scalar>> = (0..members).map(|k| p.member(k).collect()).collect();
    cols.push(query_medians(&p));
    Ok(cols)
}

/// Every method's members and median as BVFT candidates, with each candidate's query
/// predictions.
fn candidates(
    input: &CombineInput,
    transitions: usize,
) -> Result<(BvftCandidates, Vec<Vec<Scalar>>)> {
    let mut c = BvftCandidates::new();
    let mut query_columns = Vec::new();
    for m in &input.methods {
        let missing = |field: &str| {
            Error::input(
                format!("method \"{}\".{field}", m.name),
                "missing: BVFT needs each method's member values at the logged transitions \
                 (transition_q) and at their next states (next_value)",
            )
        };
        let tq = m
            .transition_q
            .as_ref()
            .ok_or_else(|| missing("transition_q"))?;
        let nv = m.next_value.as_ref().ok_or_else(|| missing("next_value"))?;
        for (field, rows) in [("transition_q", tq), ("next_value", nv)] {
            if rows.len() != transitions {
                return Err(Error::input(
                    format!("method \"{}\".{field}", m.name),
                    format!(
                        "{} rows, but transitions.rewards has {transitions}",
                        rows.len()
                    ),
                ));
            }
        }
        let members = tq.first().map_or(0, Vec::len);
        if members == 0 {
            return Err(missing("transition_q"));
        }
        let at = |f: &str| format!("method \"{}\".{f}", m.name);
        let q = columns(tq, members, &at("transition_q"))?;
        let next = columns(nv, members, &at("next_value"))?;
        query_columns.extend(columns(&m.query, members, &at("query"))?);
        // Columns 0..members are the members, the last the median.
        let column = |j: Option<usize>| j.unwrap_or(members);
        c.push_method(&m.name, members, |j| {
            (q[column(j)].clone(), next[column(j)].clone())
        });
    }
    Ok((c, query_columns))
}

/// BVFT among every member and median of the input's methods.
fn bvft_rule(input: &CombineInput) -> Result<BvftOutput> {
    let t = input.transitions.as_ref().ok_or_else(|| {
        Error::input(
            "transitions",
            "missing: BVFT needs the logged transitions' rewards, done flags and gamma",
        )
    })?;
    if t.done.len() != t.rewards.len() {
        return Err(Error::input(
            "transitions.done",
            format!(
                "{} flags, but rewards has {}",
                t.done.len(),
                t.rewards.len()
            ),
        ));
    }
    same_query_count(&input.methods)?;
    let (c, query) = candidates(input, t.rewards.len())?;
    let choice = c.select(&t.rewards, &t.done, t.gamma)?;
    let pick = &choice.selection;
    Ok(BvftOutput {
        rule: "bvft",
        selected: choice.selected().name(),
        estimate: query[pick.selected].clone(),
        candidates: choice
            .candidates
            .iter()
            .zip(&pick.scores)
            .zip(&pick.resolution)
            .map(|((c, &score), &resolution)| CandidateScore {
                name: c.name(),
                score,
                value: None,
                resolution: Some(resolution),
            })
            .collect(),
    })
}
