//! `ssw combine`: SSW of any estimators' ensemble predictions, and SSWPR from their
//! partial rollouts, JSON in, JSON out.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};
use ssw::combine::{MethodPredictions, SswConfig, combine, sswpr};
use ssw::estimate::{RolloutSpan, SswprRequest, ssw_of};
use ssw::predictions::Predictions;
use ssw::{Error, Scalar};

const SCHEMA: &str = r#"INPUT (a JSON document, from FILE or standard input):
  {"c": 0.2,
   "methods": [
     {"name": "fqe", "reference": [[1.0, 1.2, 0.9], [0.5, 0.7, 0.6]],
                     "query":     [[2.0, 2.1, 1.9]]},
     {"name": "mb",  "reference": [[0.8, 1.6, 1.1], [0.2, 0.9, 0.4]],
                     "query":     [[2.5, 3.5, 1.0]]}]}

  Each row is one (state, action) tuple, each column one ensemble member (at least 2).
  "reference": the method's predictions on its reference set, whose spreads give the
  quantiles q(c) and q(1 - c); "query": its predictions on the tuples to estimate.
  "c" is optional (default 0.2, must lie in (0, 0.5)). At least 2 methods; reference row
  counts may differ between methods, query row counts may not.

OUTPUT (JSON on standard output, methods in input order):
  {"estimate": [...],
   "methods": [{"name": "fqe", "lo": ..., "hi": ..., "median": [...], "std": [...],
                "instability": [...], "weight": [...]}, ...]}

  estimate[i] = sum over methods of weight[i] * median[i]; the weights of a tuple sum
  to 1. Errors go to standard error with a non-zero exit status.

SSWPR (optional, exactly 2 methods): add partial rollouts of the same query tuples,
  one per dynamics model, to the input:
  "partial_rollouts": {"gamma": 0.99, "k": 2, "queries": [
     [{"discounted_rewards": [-1.0, -1.99], "ended_at": null,
       "predictions": {"fqe": [[-9.1, -9.3, -9.0], [-8.2, -8.0, -8.4]],
                       "mb":  [[-9.6, -9.2, -9.9], [-8.8, -8.1, -8.5]]}},
      {"discounted_rewards": [-1.0, -1.0], "ended_at": 2,
       "predictions": {"fqe": [[-9.0, -9.1, -9.2]], "mb": [[-9.4, -9.5, -9.3]]}}]]}

  "queries" holds, per query tuple (as many as "query" rows), its rollouts: for each,
  CR_t = sum_{u<t} gamma^u r_u for t = 1..k_max ("discounted_rewards"), the step at which
  the rollout reached a terminal state ("ended_at", 1-based, or null), and each method's
  member predictions Q(s_t, a_t) at its recorded states s_1, s_2, ... (one row per
  state, one column per member; only the steps before ended_at are read). Member j of
  the first method is paired with member j of the second, so both need the same member
  count. "k" (default: k_max) is the horizon, "gamma" the discount. SSW's weight alpha
  at every rollout state uses the methods' reference quantiles above.
  The output gains "sswpr": {"k": ..., "estimate": [...], "weights": [[w_1..w_k], ...],
  "medians": [[...], ...], "stds": [[...], ...]} (per query).

OTHER RULES (--rule; each reads only the fields it needs, "reference" is SSW's alone):
  avg    the mean of the methods' medians per query tuple (at least 2 methods).
         Output: {"rule": "avg", "estimate": [...], "methods": [{"name", "median",
         "weight"}, ...]}.
  opera  OPERA's global weights (docs/method.md §15). Each method adds
           "value": 12.3,                      its estimate on the full data
           "bootstrap_values": [11.9, 12.8, ...]  its estimate on each resample
         (as many resamples for every method); optional top-level "resample_fraction"
         (m / n of each resample, default 1). The weights minimise the bootstrap MSE of
         the weighted value and apply to the query medians too. Output: {"rule":
         "opera", "value", "estimate": [...], "mse": [[...]], "combined_mse", "solve",
         "methods": [{"name", "median", "weight"}, ...]}.
  bvft   BVFT's selection (docs/method.md §16) among every member and each method's
         median. Add the logged transitions and each method's member values there:
           "transitions": {"gamma": 0.99, "rewards": [r_0, ...], "done": [false, ...]},
           per method "transition_q": [[Q(s_i, a_i) of each member], ...] and
                      "next_value":   [[E_pi Q(s'_i, .) of each member], ...]
         (one row per transition, one column per member). Output: {"rule": "bvft",
         "selected": "fqe member 2", "estimate": the selected candidate's query
         predictions, "candidates": [{"name", "score", "resolution"}, ...]}."#;

/// How `ssw combine` combines the methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Rule {
    /// Soft stability weighting per tuple (and SSWPR with partial_rollouts).
    Ssw,
    /// The mean of the methods' medians.
    Avg,
    /// OPERA's global weights from each method's bootstrap values.
    Opera,
    /// BVFT's selection of one member or median from the logged transitions.
    Bvft,
}

/// Arguments of `ssw combine`.
#[derive(Debug, Args)]
#[command(after_long_help = SCHEMA, after_help = "Run with --help for the JSON schema and an example.")]
pub struct CombineArgs {
    /// The input document; `-` or nothing reads standard input.
    file: Option<PathBuf>,
    /// The combination rule; each reads the fields it needs (see the schema below).
    #[arg(long, value_enum, default_value_t = Rule::Ssw)]
    rule: Rule,
    /// Override the document's `c` (quantile level, in (0, 0.5)).
    #[arg(long)]
    c: Option<Scalar>,
    /// Pretty-print the output.
    #[arg(long)]
    pretty: bool,
}

/// The input document.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Input {
    c: Option<Scalar>,
    pub(super) methods: Vec<InputMethod>,
    partial_rollouts: Option<InputRollouts>,
    /// OPERA: the share of the data each bootstrap resample holds (default 1).
    pub(super) resample_fraction: Option<Scalar>,
    /// BVFT: the logged transitions.
    pub(super) transitions: Option<InputTransitions>,
}

/// The logged transitions BVFT scores candidates on.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct InputTransitions {
    pub(super) gamma: Scalar,
    pub(super) rewards: Vec<Scalar>,
    pub(super) done: Vec<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InputRollouts {
    gamma: Scalar,
    k: Option<usize>,
    queries: Vec<Vec<InputRollout>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InputRollout {
    discounted_rewards: Vec<Scalar>,
    ended_at: Option<usize>,
    predictions: std::collections::BTreeMap<String, Vec<Vec<Scalar>>>,
}

/// One method's predictions.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct InputMethod {
    pub(super) name: String,
    #[serde(default)]
    reference: Option<Vec<Vec<Scalar>>>,
    #[serde(default)]
    pub(super) query: Vec<Vec<Scalar>>,
    /// OPERA: the method's estimate on the full data.
    pub(super) value: Option<Scalar>,
    /// OPERA: its estimate on each bootstrap resample.
    pub(super) bootstrap_values: Option<Vec<Scalar>>,
    /// BVFT: member values at each logged transition.
    pub(super) transition_q: Option<Vec<Vec<Scalar>>>,
    /// BVFT: member values E_pi Q at each transition's next state.
    pub(super) next_value: Option<Vec<Vec<Scalar>>>,
}

#[derive(Serialize)]
struct Output {
    estimate: Vec<Scalar>,
    methods: Vec<OutputMethod>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sswpr: Option<OutputSswpr>,
}

#[derive(Serialize)]
struct OutputSswpr {
    k: usize,
    estimate: Vec<Scalar>,
    weights: Vec<Vec<Scalar>>,
    medians: Vec<Vec<Scalar>>,
    stds: Vec<Vec<Scalar>>,
}

#[derive(Serialize)]
struct OutputMethod {
    name: String,
    lo: Scalar,
    hi: Scalar,
    median: Vec<Scalar>,
    std: Vec<Scalar>,
    instability: Vec<Scalar>,
    weight: Vec<Scalar>,
}

/// Reads, combines, writes.
pub fn run(args: CombineArgs) -> Result<ExitCode, Error> {
    let (source, text) = read_input(args.file.as_ref())?;
    let input: Input = serde_json::from_str(&text).map_err(|e| Error::Parse {
        path: source.clone(),
        location: format!("line {}, column {}", e.line(), e.column()),
        reason: e.to_string(),
    })?;
    let text = match args.rule {
        Rule::Ssw => to_json(&ssw_rule(&input, args.c)?, args.pretty)?,
        Rule::Avg => to_json(&super::combine_rules::avg(&input)?, args.pretty)?,
        Rule::Opera => to_json(&super::combine_rules::opera(&input)?, args.pretty)?,
        Rule::Bvft => to_json(&super::combine_rules::bvft_rule(&input)?, args.pretty)?,
    };
    println!("{text}");
    Ok(ExitCode::SUCCESS)
}

fn to_json(out: &impl Serialize, pretty: bool) -> Result<String, Error> {
    if pretty {
        serde_json::to_string_pretty(out)
    } else {
        serde_json::to_string(out)
    }
    .map_err(|e| Error::input("output", e.to_string()))
}

/// SSW (and SSWPR with partial rollouts) of the input's methods.
fn ssw_rule(input: &Input, c: Option<Scalar>) -> Result<Output, Error> {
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
        .collect::<Result<Vec<_>, _>>()?;
    let combined = combine(&methods, &SswConfig { c }.check()?)?;
    let sswpr = match &input.partial_rollouts {
        Some(r) => Some(partial_rollouts(&methods, r, c)?),
        None => None,
    };
    let out = Output {
        sswpr,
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
) -> Result<OutputSswpr, Error> {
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
) -> Result<[&'m MethodPredictions; 2], Error> {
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
    fn new(input: &InputRollouts, names: [&str; 2], pairs: usize) -> Result<Self, Error> {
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
                .collect::<Result<Vec<usize>, Error>>()?;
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
    fn check_horizon(&self, input: &InputRollouts, k: usize) -> Result<(), Error> {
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
) -> Result<[&'r Vec<Vec<Scalar>>; 2], Error> {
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

fn read_input(file: Option<&PathBuf>) -> Result<(String, String), Error> {
    match file {
        Some(p) if p.as_os_str() != "-" => {
            let text = std::fs::read_to_string(p).map_err(|source| Error::Io {
                path: p.clone(),
                source,
            })?;
            Ok((p.display().to_string(), text))
        }
        _ => {
            let mut text = String::new();
            std::io::stdin()
                .read_to_string(&mut text)
                .map_err(|source| Error::Io {
                    path: "<stdin>".into(),
                    source,
                })?;
            Ok(("<stdin>".into(), text))
        }
    }
}
