//! `ssw combine --rule avg|opera|bvft`: the peers of SSW on the same JSON input, each
//! reading the fields it needs (see `SCHEMA` in [`super::combine`]).

use serde::Serialize;
use ssw::combine::stats::query_medians;
use ssw::combine::{BvftConfig, BvftData, Ensemble, OperaSolve, bvft, opera_weights};
use ssw::predictions::Predictions;
use ssw::{Error, Scalar};

use super::combine::{Input, InputMethod};

/// AVG: the mean of the methods' medians per query tuple.
#[derive(Serialize)]
pub struct AvgOutput {
    rule: &'static str,
    estimate: Vec<Scalar>,
    methods: Vec<NamedMedians>,
}

/// A method's medians over its members per query tuple, and its weight.
#[derive(Serialize)]
pub struct NamedMedians {
    name: String,
    median: Vec<Scalar>,
    weight: Scalar,
}

/// OPERA: global weights from the methods' bootstrap values.
#[derive(Serialize)]
pub struct OperaOutput {
    rule: &'static str,
    value: Scalar,
    estimate: Vec<Scalar>,
    mse: Vec<Vec<Scalar>>,
    combined_mse: Scalar,
    solve: OperaSolve,
    methods: Vec<NamedMedians>,
}

/// BVFT: the selected candidate and every candidate's score.
#[derive(Serialize)]
pub struct BvftOutput {
    rule: &'static str,
    selected: String,
    estimate: Vec<Scalar>,
    candidates: Vec<BvftCandidate>,
}

/// One BVFT candidate.
#[derive(Serialize)]
pub struct BvftCandidate {
    name: String,
    score: Scalar,
    resolution: Scalar,
}

fn medians(m: &InputMethod) -> Result<Vec<Scalar>, Error> {
    if m.query.is_empty() {
        return Ok(Vec::new());
    }
    let ensemble = Ensemble::from_rows(&format!("method \"{}\" query", m.name), &m.query)?;
    Ok(query_medians(ensemble.predictions()))
}

/// Each method's medians with its weight, and the weighted sum per query tuple.
fn weighted_medians(
    methods: &[InputMethod],
    weights: &[Scalar],
) -> Result<(Vec<NamedMedians>, Vec<Scalar>), Error> {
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
        .collect::<Result<_, Error>>()?;
    let n = named.first().map_or(0, |m| m.median.len());
    let estimate = (0..n)
        .map(|i| named.iter().map(|m| m.weight * m.median[i]).sum())
        .collect();
    Ok((named, estimate))
}

fn same_query_count(methods: &[InputMethod]) -> Result<(), Error> {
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
pub fn avg(input: &Input) -> Result<AvgOutput, Error> {
    if input.methods.len() < 2 {
        return Err(Error::input("methods", "AVG needs at least 2 methods"));
    }
    same_query_count(&input.methods)?;
    let equal = vec![1.0 / input.methods.len() as Scalar; input.methods.len()];
    let (methods, estimate) = weighted_medians(&input.methods, &equal)?;
    Ok(AvgOutput {
        rule: "avg",
        estimate,
        methods,
    })
}

/// OPERA over the input's methods: each needs `value` and `bootstrap_values`.
pub fn opera(input: &Input) -> Result<OperaOutput, Error> {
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
    let weights = opera_weights(&full, &bootstrap, input.resample_fraction.unwrap_or(1.0))?;
    let (methods, estimate) = weighted_medians(&input.methods, &weights.alpha)?;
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

/// One candidate per member of every method and one per method's median: its values at
/// the transitions, its next values and its query predictions.
struct Candidates {
    names: Vec<String>,
    q: Vec<Vec<Scalar>>,
    next: Vec<Vec<Scalar>>,
    query: Vec<Vec<Scalar>>,
}

/// Rows (one per transition or query, one column per member) as one column per member
/// plus their median, checked for `members` finite values each.
fn columns(rows: &[Vec<Scalar>], members: usize, at: &str) -> Result<Vec<Vec<Scalar>>, Error> {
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

fn candidates(input: &Input, transitions: usize) -> Result<Candidates, Error> {
    let mut c = Candidates {
        names: Vec::new(),
        q: Vec::new(),
        next: Vec::new(),
        query: Vec::new(),
    };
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
        let query = columns(&m.query, members, &at("query"))?;
        for j in 0..=members {
            c.names.push(if j < members {
                format!("{} member {j}", m.name)
            } else {
                format!("{} median", m.name)
            });
        }
        c.q.extend(q);
        c.next.extend(next);
        c.query.extend(query);
    }
    Ok(c)
}

/// BVFT among every member and median of the input's methods.
pub fn bvft_rule(input: &Input) -> Result<BvftOutput, Error> {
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
    let c = candidates(input, t.rewards.len())?;
    let data = BvftData {
        q: &c.q,
        next_value: &c.next,
        rewards: &t.rewards,
        done: &t.done,
        gamma: t.gamma,
    };
    let pick = bvft(&data, &BvftConfig::default().check()?)?;
    Ok(BvftOutput {
        rule: "bvft",
        selected: c.names[pick.selected].clone(),
        estimate: c.query[pick.selected].clone(),
        candidates: c
            .names
            .iter()
            .zip(&pick.scores)
            .zip(&pick.resolution)
            .map(|((name, &score), &resolution)| BvftCandidate {
                name: name.clone(),
                score,
                resolution,
            })
            .collect(),
    })
}
