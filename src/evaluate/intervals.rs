//! A policy value's interval per method from the ensembles' bootstrap refits
//! (docs/method.md §18). Under `perturbation` bootstrap every FQE and model-based member
//! is one refit on a resample of the training split's episodes; refit `b`'s value of a
//! method is that method's value with member `b` of each ensemble in place of the
//! medians (SSW, PSSW and OPERA keep the weights the full ensembles gave, SSWPR its step
//! weights on model `b`'s rollout and pair `b`), over a resample of
//! the initial states the value is over (drawn for refit `b` from its own stream). The
//! interval is the estimate plus or minus Student's t quantile times the refits' spread
//! ([`bootstrap_interval`]).

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::EvaluateConfig;
use crate::Scalar;
use crate::estimate::interval::{ValueInterval, bootstrap_interval};
use crate::estimate::opera::OperaReport;
use crate::estimate::{Method, MethodMap};
use crate::ope::Perturbation;
use crate::predictions::Predictions;
use crate::seed::Streams;

/// Each method's interval for a policy's value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueIntervals {
    /// Two-sided nominal level.
    pub level: Scalar,
    /// Refits: the members of each ensemble.
    pub refits: usize,
    /// Per method that ran (FQE, MB, AVG, SSW, SSWPR, PSSW, OPERA).
    pub methods: MethodMap<ValueInterval>,
}

impl ValueIntervals {
    /// Adds the interval of each method of `refits` from its values on the refits, around
    /// its estimate in `value` (none where the estimate or a refit is not finite).
    pub(super) fn add_refits(
        &mut self,
        value: &MethodMap<Option<Scalar>>,
        refits: Vec<(Method, Vec<Scalar>)>,
    ) {
        for (m, r) in refits {
            let estimate = value.get(m).copied().flatten();
            if let Some(i) = estimate.and_then(|e| bootstrap_interval(e, r, self.level)) {
                self.methods.insert(m, i);
            }
        }
    }
}

/// What a refit's value reads of the initial-state queries.
pub(super) struct ValueQueryWeights<'a> {
    /// Per query, its weight (its action's probability or share of draws).
    pub(super) weights: &'a [Scalar],
    /// Per query, its initial state's position among the `episodes` used.
    pub(super) starts: &'a [usize],
    /// Initial states the value is over.
    pub(super) episodes: usize,
}

/// What a refit reads of the Q-estimators and their combinations, on every query.
pub(super) struct QRefits<'a> {
    /// Each Q-estimator that ran with its members' predictions.
    pub(super) members: Vec<(Method, &'a Predictions)>,
    /// The combinations' weights and SSWPR's refits, where they ran.
    pub(super) combined: Option<CombinedRefits<'a>>,
}

/// The combinations' per-query weights (per Q-estimator, in `members`' order) and each
/// refit's SSWPR.
pub(super) struct CombinedRefits<'a> {
    pub(super) weights: &'a [Vec<Scalar>],
    pub(super) pssw_weights: &'a [Vec<Scalar>],
    pub(super) sswpr: &'a Predictions,
}

/// How often refit `b` counts each of `episodes` initial states: a resample of as many
/// with replacement, from the stream `(seed, "evaluate/interval/initial-states")`, item `b`.
fn multiplicities(episodes: usize, seed: u64, b: usize) -> Vec<Scalar> {
    let mut rng = Streams::new(seed, "evaluate/interval/initial-states").item(b);
    let mut counts = vec![0.0; episodes];
    for _ in 0..episodes {
        counts[rng.random_range(0..episodes)] += 1.0;
    }
    counts
}

/// Every method's interval under a bootstrap perturbation (`None` otherwise, or with
/// fewer than two members): from each Q-estimator's member predictions and the
/// combinations' weights and SSWPR refits (`q`), all on every query with the
/// initial-state ones first (`at`), around the reported `value` (and OPERA's); with each
/// method's values on the refits, what its interval is from.
pub(super) fn value_intervals(
    config: &EvaluateConfig,
    at: &ValueQueryWeights<'_>,
    q: &QRefits<'_>,
    (value, opera): (&MethodMap<Option<Scalar>>, Option<&OperaReport>),
) -> (Option<ValueIntervals>, MethodMap<Vec<Scalar>>) {
    let mut on_refits = MethodMap::new();
    let Some(refits) = q.members.first().map(|(_, p)| p.members()) else {
        return (None, on_refits);
    };
    if config.perturbation != Perturbation::Bootstrap || refits < 2 {
        return (None, on_refits);
    }
    let counts: Vec<Vec<Scalar>> = (0..refits)
        .map(|b| multiplicities(at.episodes, config.seed, b))
        .collect();
    let refit_values = |per_query: &dyn Fn(usize, usize) -> Scalar| -> Vec<Scalar> {
        (0..refits)
            .map(|b| {
                let total: Scalar = (0..at.weights.len())
                    .map(|q| counts[b][at.starts[q]] * at.weights[q] * per_query(b, q))
                    .sum();
                total / at.episodes as Scalar
            })
            .collect()
    };
    let mut methods = MethodMap::new();
    let mut add = |m: Method, estimate: Option<Scalar>, refits: Vec<Scalar>| {
        on_refits.insert(m, refits.clone());
        if let Some(i) = estimate.and_then(|e| bootstrap_interval(e, refits, config.interval_level))
        {
            methods.insert(m, i);
        }
    };
    let members = &q.members;
    for &(m, p) in members {
        add(m, value[m], refit_values(&|b, q| p.get(b, q)));
    }
    // A weighted sum of the estimators' members `b` at query `q`, weights per estimator.
    let weighted = |w: &dyn Fn(usize, usize) -> Scalar, b: usize, q: usize| -> Scalar {
        let terms = members.iter().enumerate();
        terms.map(|(j, (_, p))| w(j, q) * p.get(b, q)).sum()
    };
    if let Some(c) = &q.combined {
        let n = members.len() as Scalar;
        let mean = |b, q| members.iter().map(|(_, p)| p.get(b, q)).sum::<Scalar>() / n;
        add(Method::Avg, value[Method::Avg], refit_values(&mean));
        let ssw = |b, q| weighted(&|j, q| c.weights[j][q], b, q);
        add(Method::Ssw, value[Method::Ssw], refit_values(&ssw));
        let pssw = |b, q| weighted(&|j, q| c.pssw_weights[j][q], b, q);
        add(Method::Pssw, value[Method::Pssw], refit_values(&pssw));
        let sswpr = |b, q| c.sswpr.get(b, q);
        add(Method::Sswpr, value[Method::Sswpr], refit_values(&sswpr));
    }
    let of = |m: Method| members.iter().find(|(k, _)| *k == m).map(|(_, p)| *p);
    if let (Some(o), Some(f), Some(mb)) = (opera, of(Method::Fqe), of(Method::Mb)) {
        let (a_f, a_m) = o.weighting.alpha;
        let refits = refit_values(&|b, q| a_f * f.get(b, q) + a_m * mb.get(b, q));
        add(Method::Opera, Some(o.weighting.value), refits);
    }
    let intervals = ValueIntervals {
        level: config.interval_level,
        refits,
        methods,
    };
    (Some(intervals), on_refits)
}
