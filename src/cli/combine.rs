//! `ssw combine`: SSW of any estimators' ensemble predictions, JSON in, JSON out.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde::{Deserialize, Serialize};
use ssw::combine::{MethodPredictions, SswConfig, combine};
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
  to 1. Errors go to standard error with a non-zero exit status."#;

/// Arguments of `ssw combine`.
#[derive(Debug, Args)]
#[command(after_long_help = SCHEMA, after_help = "Run with --help for the JSON schema and an example.")]
pub struct CombineArgs {
    /// The input document; `-` or nothing reads standard input.
    file: Option<PathBuf>,
    /// Override the document's `c` (quantile level, in (0, 0.5)).
    #[arg(long)]
    c: Option<Scalar>,
    /// Pretty-print the output.
    #[arg(long)]
    pretty: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    c: Option<Scalar>,
    methods: Vec<InputMethod>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InputMethod {
    name: String,
    reference: Vec<Vec<Scalar>>,
    query: Vec<Vec<Scalar>>,
}

#[derive(Serialize)]
struct Output {
    estimate: Vec<Scalar>,
    methods: Vec<OutputMethod>,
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
    let c = args.c.or(input.c).unwrap_or(SswConfig::default().c);
    let methods = input
        .methods
        .iter()
        .map(|m| MethodPredictions::from_rows(&m.name, &m.reference, &m.query))
        .collect::<Result<Vec<_>, _>>()?;
    let combined = combine(&methods, &SswConfig { c })?;
    let out = Output {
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
    let text = if args.pretty {
        serde_json::to_string_pretty(&out)
    } else {
        serde_json::to_string(&out)
    }
    .map_err(|e| Error::input("output", e.to_string()))?;
    println!("{text}");
    Ok(ExitCode::SUCCESS)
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
