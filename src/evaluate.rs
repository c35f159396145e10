//! Evaluating a policy on a user's own logged data: FQE and model-based ensembles fitted
//! on the log, combined by SSW and SSWPR, reported at the log's initial states (the
//! policy's value) and at any given (state, action) queries.
//!
//! The task is a [`UserTask`] read from a spec; the log is a checked [`Log`]; the policy
//! is a network in the project's JSON format, or a table of the policy's action at each
//! logged state. A table is enough for FQE (its targets need the policy only at logged
//! next states) but not for the model-based method, whose rollouts visit new states:
//! with a table the model-based estimates (and so MB, AVG, SSW, SSWPR) are skipped and
//! [`Evaluation::skipped`] says why.
//!
//! An action table is a CSV file with the header `episode,t,action`: row `(e, t)` holds
//! the policy's action at state `t` of episode `e` of the log, that is, at the state of
//! transition `t` and at the next state of transition `t - 1`. Rows are needed for every
//! `t = 0` state (the initial states) and for the next state of every transition that is
//! not terminal (`t` up to an episode's last `t + 1`).

use std::collections::HashMap;

use faer::Mat;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::combine::ssw::summarize;
use crate::combine::stats::{median_sorted, quantile_sorted, sort};
use crate::data::Dataset;
use crate::data::log::{Log, utf8_text};
use crate::env::{Task, TaskSpec, UserTask};
use crate::experiment::Progress;
use crate::experiment::combination::{MethodMatrices, RolloutIndex, combination};
use crate::experiment::model_rollouts::{QuerySets, mat, mb_prediction_set, states_mat};
use crate::experiment::queries::draw;
use crate::ope::{
    FqeConfig, FqeData, FqeEnsemble, MbeConfig, MbeEnsemble, StopReason, fqe_split, mbe_split,
};
use crate::policy::fixtures::PolicyFixture;
use crate::policy::{Policy, PolicyScratch, QPolicy};
use crate::{Error, Result, Scalar};

fn parse_err(source: &str, location: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Parse {
        path: source.to_string(),
        location: location.into(),
        reason: reason.into(),
    }
}

fn read(path: &std::path::Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A policy known by its action at each logged state (see the [module
/// documentation](self)).
#[derive(Clone, Debug, PartialEq)]
pub struct ActionTable {
    actions: HashMap<(usize, usize), usize>,
    source: String,
}

impl ActionTable {
    /// Parses a table; `source` names it in errors.
    pub fn parse(bytes: &[u8], source: &str, n_actions: usize) -> Result<Self> {
        let text = utf8_text(bytes, source)?;
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, h)) if h.split(',').map(str::trim).eq(["episode", "t", "action"]) => {}
            Some((_, h)) if !h.trim().is_empty() => {
                return Err(parse_err(
                    source,
                    "line 1",
                    format!("header is {h:?}, expected \"episode,t,action\""),
                ));
            }
            _ => {
                return Err(parse_err(
                    source,
                    "line 1",
                    "empty file: expected the header episode,t,action",
                ));
            }
        }
        let mut actions = HashMap::new();
        for (ln, line) in lines {
            let at = format!("line {}", ln + 1);
            if line.trim().is_empty() {
                continue;
            }
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            if f.len() != 3 {
                return Err(parse_err(
                    source,
                    at,
                    format!("{} fields, expected 3 (episode,t,action)", f.len()),
                ));
            }
            let int = |j: usize, name: &str| {
                f[j].parse::<usize>().map_err(|_| {
                    parse_err(
                        source,
                        at.clone(),
                        format!(
                            "field {name}: expected a non-negative integer, got {:?}",
                            f[j]
                        ),
                    )
                })
            };
            let (e, t, a) = (int(0, "episode")?, int(1, "t")?, int(2, "action")?);
            if a >= n_actions {
                return Err(parse_err(
                    source,
                    at,
                    format!("field action: {a} is out of range 0..{n_actions}"),
                ));
            }
            if actions.insert((e, t), a).is_some() {
                return Err(parse_err(
                    source,
                    at,
                    format!("episode {e}, t = {t} appears twice"),
                ));
            }
        }
        if actions.is_empty() {
            return Err(parse_err(source, "line 2", "no rows after the header"));
        }
        Ok(ActionTable {
            actions,
            source: source.to_string(),
        })
    }

    /// The action at state `t` of episode `e` (original ids of the log).
    pub fn action_at(&self, episode: usize, t: usize) -> Option<usize> {
        self.actions.get(&(episode, t)).copied()
    }

    fn require(&self, episode: usize, t: usize, why: &str) -> Result<usize> {
        self.action_at(episode, t).ok_or_else(|| {
            parse_err(
                &self.source,
                format!("episode {episode}, t = {t}"),
                format!("no row: the policy's action there is needed ({why})"),
            )
        })
    }
}

/// How the policy to evaluate is given.
#[derive(Clone, Debug)]
pub enum EvalPolicy {
    /// A Q-network policy (greedy, or epsilon-greedy).
    Network(QPolicy),
    /// Actions at the logged states only.
    Table(ActionTable),
}

/// Reads a policy file: JSON (a policy fixture as in `fixtures/policies/`, or a bare
/// network policy) or an action table (CSV). The network must read the task's state
/// width and output one value per action.
pub fn load_policy(path: &std::path::Path, task: &dyn Task) -> Result<EvalPolicy> {
    let bytes = read(path)?;
    let source = path.display().to_string();
    parse_policy(&bytes, &source, task)
}

/// [`load_policy`] on bytes; `source` names them in errors.
pub fn parse_policy(bytes: &[u8], source: &str, task: &dyn Task) -> Result<EvalPolicy> {
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace()).copied();
    if first != Some(b'{') {
        return Ok(EvalPolicy::Table(ActionTable::parse(
            bytes,
            source,
            task.n_actions(),
        )?));
    }
    let json_err = |e: serde_json::Error| {
        parse_err(
            source,
            format!("line {}, column {}", e.line(), e.column()),
            e.to_string(),
        )
    };
    let value: serde_json::Value = serde_json::from_slice(bytes).map_err(json_err)?;
    let policy: QPolicy = if value.get("policy").is_some() {
        serde_json::from_value::<PolicyFixture>(value)
            .map_err(|e| parse_err(source, "policy fixture", e.to_string()))?
            .policy
    } else {
        serde_json::from_value(value)
            .map_err(|e| parse_err(source, "network policy", e.to_string()))?
    };
    let policy = QPolicy::new(policy.net, policy.scaler, policy.epsilon)
        .map_err(|e| parse_err(source, "network", e.to_string()))?;
    let (d, n) = (task.state_dim(), task.n_actions());
    if policy.net.inputs() != d {
        return Err(parse_err(
            source,
            "network input layer",
            format!(
                "reads {} state features, the task's states have {d}",
                policy.net.inputs()
            ),
        ));
    }
    if policy.net.outputs() != n {
        return Err(parse_err(
            source,
            "network output layer",
            format!("scores {} actions, the task has {n}", policy.net.outputs()),
        ));
    }
    Ok(EvalPolicy::Network(policy))
}

/// Query tuples from CSV: header `s0,...,s{d-1},action`, one (state, action) per line,
/// within the task's bounds.
pub fn parse_queries(
    bytes: &[u8],
    source: &str,
    task: &dyn Task,
) -> Result<Vec<(Vec<Scalar>, usize)>> {
    let text = utf8_text(bytes, source)?;
    let d = task.state_dim();
    let mut header: Vec<String> = (0..d).map(|j| format!("s{j}")).collect();
    header.push("action".into());
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h))
            if h.split(',')
                .map(str::trim)
                .eq(header.iter().map(String::as_str)) => {}
        _ => {
            return Err(parse_err(
                source,
                "line 1",
                format!("expected the header {:?}", header.join(",")),
            ));
        }
    }
    let (lo, hi) = (task.lower(), task.upper());
    let mut out = Vec::new();
    for (ln, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let at = format!("line {}", ln + 1);
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != d + 1 {
            return Err(parse_err(
                source,
                at,
                format!("{} fields, expected {}", f.len(), d + 1),
            ));
        }
        let mut s = Vec::with_capacity(d);
        for j in 0..d {
            match f[j].parse::<Scalar>() {
                Ok(v) if v.is_finite() && v >= lo[j] && v <= hi[j] => s.push(v),
                Ok(v) if v.is_finite() => {
                    return Err(parse_err(
                        source,
                        at,
                        format!(
                            "field s{j}: {v} lies outside the declared bounds [{}, {}]",
                            lo[j], hi[j]
                        ),
                    ));
                }
                _ => {
                    return Err(parse_err(
                        source,
                        at,
                        format!("field s{j}: expected a finite number, got {:?}", f[j]),
                    ));
                }
            }
        }
        let a = f[d]
            .parse::<usize>()
            .ok()
            .filter(|&a| a < task.n_actions())
            .ok_or_else(|| {
                parse_err(
                    source,
                    at.clone(),
                    format!(
                        "field action: expected an integer in 0..{}, got {:?}",
                        task.n_actions(),
                        f[d]
                    ),
                )
            })?;
        out.push((s, a));
    }
    if out.is_empty() {
        return Err(parse_err(source, "line 2", "no queries after the header"));
    }
    Ok(out)
}

/// Settings of an evaluation; `Default` is the paper's (SPEC 6-10) with 5 members.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluateConfig {
    /// Members per ensemble.
    pub members: usize,
    /// Master seed.
    pub seed: u64,
    /// FQE settings (its `gamma` is replaced by the task's).
    pub fqe: FqeConfig,
    /// Model-based settings.
    pub mbe: MbeConfig,
    /// Share of episodes held out for FQE's TD checks (the last ones).
    pub fqe_val_fraction: Scalar,
    /// Size of SSW's reference set.
    pub reference: usize,
    /// SSW's quantile level.
    pub c: Scalar,
    /// SSWPR's horizon.
    pub k: usize,
}

impl Default for EvaluateConfig {
    fn default() -> Self {
        EvaluateConfig {
            members: 5,
            seed: 0,
            fqe: FqeConfig::default(),
            mbe: MbeConfig::default(),
            fqe_val_fraction: 0.1,
            reference: 1000,
            c: 0.2,
            k: 5,
        }
    }
}

impl EvaluateConfig {
    /// Validates every field.
    pub fn check(&self) -> Result<()> {
        self.fqe.check()?;
        self.mbe.check()?;
        if self.members < 2 {
            return Err(Error::config(
                "members",
                "an ensemble needs at least 2 members",
            ));
        }
        if !(self.fqe_val_fraction > 0.0 && self.fqe_val_fraction < 1.0) {
            return Err(Error::config("fqe_val_fraction", "must lie in (0, 1)"));
        }
        if self.reference == 0 {
            return Err(Error::config("reference", "must be at least 1"));
        }
        if !(self.c > 0.0 && self.c < 0.5) {
            return Err(Error::config("c", "must lie in (0, 0.5)"));
        }
        if self.k == 0 {
            return Err(Error::config("k", "must be at least 1"));
        }
        Ok(())
    }
}

/// Estimates of one quantity by each method (`None` where the model-based method was
/// skipped).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimates {
    /// FQE ensemble median.
    pub fqe: Scalar,
    /// Model-based ensemble median.
    pub mb: Option<Scalar>,
    /// `(FQE + MB) / 2`.
    pub avg: Option<Scalar>,
    /// Soft stability weighting.
    pub ssw: Option<Scalar>,
    /// SSW via partial rollouts.
    pub sswpr: Option<Scalar>,
}

/// One query's estimates with the ensembles' spreads and SSW's model-based weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QueryResult {
    /// The state.
    pub state: Vec<Scalar>,
    /// The action.
    pub action: usize,
    /// Per method.
    pub estimates: Estimates,
    /// Standard deviation over the FQE members.
    pub fqe_std: Scalar,
    /// Standard deviation over the model-based members.
    pub mb_std: Option<Scalar>,
    /// SSW's weight on the model-based median (`alpha`).
    pub alpha: Option<Scalar>,
}

/// Quantiles of SSW's model-based weight `alpha` over the queries of a set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightDistribution {
    /// Smallest.
    pub min: Scalar,
    /// 25th percentile.
    pub q25: Scalar,
    /// Median.
    pub median: Scalar,
    /// 75th percentile.
    pub q75: Scalar,
    /// Largest.
    pub max: Scalar,
    /// Mean.
    pub mean: Scalar,
}

impl WeightDistribution {
    fn of(values: &[Scalar]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        sort(&mut v);
        Some(WeightDistribution {
            min: v[0],
            q25: quantile_sorted(&v, 0.25),
            median: median_sorted(&v),
            q75: quantile_sorted(&v, 0.75),
            max: v[v.len() - 1],
            mean: v.iter().sum::<Scalar>() / v.len() as Scalar,
        })
    }
}

/// Everything an evaluation reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The task.
    pub task: TaskSpec,
    /// The settings.
    pub config: EvaluateConfig,
    /// Logged transitions.
    pub transitions: usize,
    /// Logged episodes.
    pub episodes: usize,
    /// The policy's value: the mean over the episodes' initial states of
    /// `sum_a pi(a | s0) Q(s0, a)`, per method.
    pub value: Estimates,
    /// Mean member standard deviation over the initial-state queries, FQE and MB.
    pub value_spread: (Scalar, Option<Scalar>),
    /// SSW's model-based weight over the initial-state queries.
    pub value_weights: Option<WeightDistribution>,
    /// Per initial-state query (a state repeats once per action the policy can take).
    pub initial: Vec<QueryResult>,
    /// Per user query.
    pub queries: Vec<QueryResult>,
    /// SSW's model-based weight over the user queries.
    pub query_weights: Option<WeightDistribution>,
    /// Per FQE member: why and when it stopped.
    pub fqe_stops: Vec<(StopReason, usize)>,
    /// Per model-based member: share of predicted rewards clamped.
    pub mb_clamped_share: Vec<Scalar>,
    /// Why the model-based estimates are missing, if they are.
    pub skipped: Option<String>,
    /// Warnings about the inputs (e.g. clamped states).
    pub warnings: Vec<String>,
}

/// The model-based side of an evaluation, per query.
struct ModelBased {
    median: Vec<Scalar>,
    clamped_share: Vec<Scalar>,
    std: Vec<Scalar>,
    ssw: Vec<Scalar>,
    sswpr: Vec<Scalar>,
    alpha: Vec<Scalar>,
}

/// Per query (column), the median and spread of the members (rows).
fn per_member_stats(m: &Mat<Scalar>) -> (Vec<Scalar>, Vec<Scalar>) {
    let (mut col, mut buf) = (vec![0.0; m.nrows()], vec![0.0; m.nrows()]);
    (0..m.ncols())
        .map(|i| {
            for (k, c) in col.iter_mut().enumerate() {
                *c = m[(k, i)];
            }
            summarize(&col, &mut buf)
        })
        .unzip()
}

/// The model-based side of an evaluation: fit the members, roll them out (recording
/// SSWPR's partial rollouts) and combine with FQE's predictions `q_fqe` on the queries.
#[allow(clippy::too_many_arguments)]
fn model_based(
    task: &UserTask,
    data: &Dataset,
    p: &QPolicy,
    (all_s, all_a): (&[Vec<Scalar>], &[usize]),
    (ref_s, ref_a): (&[Vec<Scalar>], &[usize]),
    (fqe, q_fqe): (&FqeEnsemble, &Mat<Scalar>),
    config: &EvaluateConfig,
    progress: &dyn Progress,
) -> Result<ModelBased> {
    let (d, spec) = (task.state_dim(), task.spec());
    let (mtrain, mval) = mbe_split(data, config.mbe.val_fraction, config.seed)?;
    progress.stage("model-based fits (members)", config.members);
    let members = (0..config.members)
        .into_par_iter()
        .map(|m| {
            let f = MbeEnsemble::fit_member(
                &mtrain,
                &mval,
                task,
                &config.mbe,
                config.seed,
                "evaluate/mbe",
                m,
            );
            progress.advance();
            f
        })
        .collect::<Result<Vec<_>>>()?;
    let mbe = MbeEnsemble::from_members(members)?;
    progress.stage("model rollouts (members)", config.members);
    let empty: (&[Vec<Scalar>], &[usize]) = (&[], &[]);
    let set = mb_prediction_set(
        task,
        &mbe,
        p,
        QuerySets {
            tuples: (all_s, all_a),
            reference: (ref_s, ref_a),
            values: empty,
        },
        (spec.gamma, config.k),
        (config.seed, "evaluate/mb"),
        progress,
    )?;
    let index = RolloutIndex::new(&set.paths);
    let none = Mat::<Scalar>::zeros(config.members, 0);
    let fqe_m = MethodMatrices {
        tuples: q_fqe.clone(),
        reference: fqe.predict(states_mat(ref_s, d).as_ref(), ref_a)?,
        values: none.clone(),
        rollout: fqe.predict(states_mat(&index.states, d).as_ref(), &index.actions)?,
    };
    let mb_m = MethodMatrices {
        tuples: mat(&set.tuples),
        reference: mat(&set.reference),
        values: none,
        rollout: if index.is_empty() {
            Mat::zeros(config.members, 0)
        } else {
            mat(&set.rollout)
        },
    };
    let comb = combination(
        &fqe_m,
        &mb_m,
        &set.paths,
        &index,
        config.c,
        &[config.k],
        spec.gamma,
    )?;
    let (median, std) = per_member_stats(&mb_m.tuples);
    Ok(ModelBased {
        median,
        std,
        clamped_share: set.clamped_share,
        sswpr: comb.sswpr.into_iter().next().unwrap_or_default(),
        ssw: comb.ssw,
        alpha: comb.alpha,
    })
}

/// Evaluates `policy` on `log` (already [checked](Log::check) against `task`) at the
/// log's initial states and at `queries`. `warnings` are carried into the result.
pub fn evaluate(
    task: &UserTask,
    mut log: Log,
    policy: &EvalPolicy,
    queries: &[(Vec<Scalar>, usize)],
    config: &EvaluateConfig,
    warnings: Vec<String>,
    progress: &dyn Progress,
) -> Result<Evaluation> {
    config.check()?;
    let spec = task.spec();
    let (d, n_act) = (task.state_dim(), task.n_actions());
    let fqe_config = FqeConfig {
        gamma: spec.gamma,
        ..config.fqe.clone()
    };
    // Original episode ids (the action table is keyed by them), then renumber.
    let original: Vec<usize> = {
        let mut ids = log.data.episode.clone();
        ids.dedup();
        ids
    };
    let initial_rows = log.initial_rows();
    log.renumber_episodes();
    let data = &log.data;
    let episodes = initial_rows.len();
    if episodes < 2 {
        return Err(parse_err(
            &log.source,
            "whole file",
            format!("{episodes} episode(s): fitting needs at least 2 (training and validation)"),
        ));
    }
    let val_episodes =
        ((episodes as Scalar * config.fqe_val_fraction).round() as usize).clamp(1, episodes - 1);
    let (train, val) = fqe_split(data, val_episodes)?;
    let scaler = task.scaler();

    // Initial-state queries: each initial state with every action the policy can take.
    let (mut init_s, mut init_a, mut init_w) = (Vec::new(), Vec::new(), Vec::new());
    let starts: Vec<Vec<Scalar>> = initial_rows
        .iter()
        .map(|&r| data.state(r).to_vec())
        .collect();
    match policy {
        EvalPolicy::Network(p) => {
            let mut probs = vec![0.0; starts.len() * n_act];
            p.probabilities(
                states_mat(&starts, d).as_ref(),
                &mut PolicyScratch::default(),
                &mut probs,
            );
            for (i, s) in starts.iter().enumerate() {
                for a in 0..n_act {
                    if probs[i * n_act + a] > 0.0 {
                        init_s.push(s.clone());
                        init_a.push(a);
                        init_w.push(probs[i * n_act + a]);
                    }
                }
            }
        }
        EvalPolicy::Table(t) => {
            for (i, s) in starts.iter().enumerate() {
                init_s.push(s.clone());
                init_a.push(t.require(original[i], 0, "an initial state")?);
                init_w.push(1.0);
            }
        }
    }
    let n_init = init_s.len();
    let mut all_s = init_s.clone();
    all_s.extend(queries.iter().map(|(s, _)| s.clone()));
    let mut all_a = init_a.clone();
    all_a.extend(queries.iter().map(|(_, a)| *a));

    // FQE members.
    let fqe_data = |part: &Dataset| -> Result<FqeData> {
        match policy {
            EvalPolicy::Network(p) => FqeData::new(part, &scaler, p),
            EvalPolicy::Table(t) => {
                let mut probs = vec![0.0; part.len() * n_act];
                for r in 0..part.len() {
                    if !part.done[r] {
                        let a = t.require(
                            original[part.episode[r]],
                            part.t[r] + 1,
                            "the next state of a transition that is not terminal",
                        )?;
                        probs[r * n_act + a] = 1.0;
                    }
                }
                FqeData::with_next_probabilities(part, &scaler, n_act, probs)
            }
        }
    };
    let (fqe_train, fqe_val) = (fqe_data(&train)?, fqe_data(&val)?);
    progress.stage("FQE fits (members)", config.members);
    let fqe_members = (0..config.members)
        .into_par_iter()
        .map(|m| {
            let f = FqeEnsemble::fit_member(
                &fqe_train,
                &fqe_val,
                &fqe_config,
                config.seed,
                "evaluate/fqe",
                m,
            );
            progress.advance();
            f
        })
        .collect::<Result<Vec<_>>>()?;
    let fqe = FqeEnsemble::from_members(scaler.clone(), fqe_members)?;
    let (ref_s, ref_a) = draw(&train, config.reference, config.seed, "evaluate/reference");
    let q_fqe = fqe.predict(states_mat(&all_s, d).as_ref(), &all_a)?;
    let (fqe_med, fqe_std) = per_member_stats(&q_fqe);
    let fqe_stops = fqe
        .members
        .iter()
        .map(|m| (m.reason, m.stopped_at))
        .collect();

    let (result_mb, skipped) = match policy {
        EvalPolicy::Table(_) => (
            None,
            Some(
                "the policy is an action table: model-based rollouts visit states outside the \
                 log, where only a network policy can act; MB, AVG, SSW and SSWPR need a \
                 network policy"
                    .to_string(),
            ),
        ),
        EvalPolicy::Network(p) => (
            Some(model_based(
                task,
                data,
                p,
                (&all_s, &all_a),
                (&ref_s, &ref_a),
                (&fqe, &q_fqe),
                config,
                progress,
            )?),
            None,
        ),
    };
    let mb_clamped_share = result_mb
        .as_ref()
        .map_or_else(Vec::new, |m| m.clamped_share.clone());

    let query_result = |i: usize| -> QueryResult {
        let (mb, mb_std, avg, ssw, sswpr, alpha) = match &result_mb {
            Some(m) => (
                Some(m.median[i]),
                Some(m.std[i]),
                Some(0.5 * (fqe_med[i] + m.median[i])),
                Some(m.ssw[i]),
                Some(m.sswpr[i]),
                Some(m.alpha[i]),
            ),
            None => (None, None, None, None, None, None),
        };
        QueryResult {
            state: all_s[i].clone(),
            action: all_a[i],
            estimates: Estimates {
                fqe: fqe_med[i],
                mb,
                avg,
                ssw,
                sswpr,
            },
            fqe_std: fqe_std[i],
            mb_std,
            alpha,
        }
    };
    let initial: Vec<QueryResult> = (0..n_init).map(query_result).collect();
    let user: Vec<QueryResult> = (n_init..all_s.len()).map(query_result).collect();
    let weigh = |g: &dyn Fn(&QueryResult) -> Option<Scalar>| -> Option<Scalar> {
        let mut total = 0.0;
        for (q, w) in initial.iter().zip(&init_w) {
            total += w * g(q)?;
        }
        Some(total / episodes as Scalar)
    };
    let value = Estimates {
        fqe: weigh(&|q| Some(q.estimates.fqe)).unwrap_or(Scalar::NAN),
        mb: weigh(&|q| q.estimates.mb),
        avg: weigh(&|q| q.estimates.avg),
        ssw: weigh(&|q| q.estimates.ssw),
        sswpr: weigh(&|q| q.estimates.sswpr),
    };
    let mean = |v: &[Scalar]| v.iter().sum::<Scalar>() / v.len().max(1) as Scalar;
    let init_fqe_std: Vec<Scalar> = initial.iter().map(|q| q.fqe_std).collect();
    let init_mb_std: Option<Vec<Scalar>> = initial.iter().map(|q| q.mb_std).collect();
    let init_alpha: Option<Vec<Scalar>> = initial.iter().map(|q| q.alpha).collect();
    let user_alpha: Option<Vec<Scalar>> = user.iter().map(|q| q.alpha).collect();
    Ok(Evaluation {
        task: spec.clone(),
        config: EvaluateConfig {
            fqe: fqe_config,
            ..config.clone()
        },
        transitions: data.len(),
        episodes,
        value,
        value_spread: (mean(&init_fqe_std), init_mb_std.map(|v| mean(&v))),
        value_weights: init_alpha.as_deref().and_then(WeightDistribution::of),
        initial,
        query_weights: user_alpha.as_deref().and_then(WeightDistribution::of),
        queries: user,
        fqe_stops,
        mb_clamped_share,
        skipped,
        warnings,
    })
}
