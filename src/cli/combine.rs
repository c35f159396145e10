//! `ssw combine`: SSW of any estimators' ensemble predictions, SSWPR from their partial
//! rollouts, and the peers AVG, OPERA and BVFT, JSON in, JSON out. The document and the
//! rules are the library's ([`ssw::estimate::document`]); this maps the arguments.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde::Serialize;
use ssw::estimate::document::{CombineInput, CombineRule, combine_document};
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

OTHER RULES (--rule; each reads only the fields it needs, "reference" is SSW's and PSSW's):
  pssw   SSW with every method's instability measured against all methods' reference
         spreads pooled (docs/method.md §9.1), so a method whose members disagree far
         more than the others' weighs less. Same input (no partial_rollouts) and output
         as SSW's; "lo" and "hi" are the pooled quantiles.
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

/// Arguments of `ssw combine`.
#[derive(Debug, Args)]
#[command(after_long_help = SCHEMA, after_help = "Run with --help for the JSON schema and an example.")]
pub struct CombineArgs {
    /// The input document; `-` or nothing reads standard input.
    file: Option<PathBuf>,
    /// The combination rule; each reads the fields it needs (see the schema below).
    #[arg(long, value_enum, default_value_t = CombineRule::Ssw)]
    rule: CombineRule,
    /// Override the document's `c` (quantile level, in (0, 0.5)).
    #[arg(long)]
    c: Option<Scalar>,
    /// Pretty-print the output.
    #[arg(long)]
    pretty: bool,
}

/// Reads, combines, writes.
pub fn run(args: CombineArgs) -> Result<ExitCode, Error> {
    let (source, text) = read_input(args.file.as_ref())?;
    let input: CombineInput = serde_json::from_str(&text).map_err(|e| Error::Parse {
        path: source.clone(),
        location: format!("line {}, column {}", e.line(), e.column()),
        reason: e.to_string(),
    })?;
    let output = combine_document(&input, args.rule, args.c)?;
    println!("{}", to_json(&output, args.pretty)?);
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
