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

/// The model-based side's predictions a refit reads, on every query.
pub(super) struct ModelRefits<'a> {
    /// The model-based members' predictions.
    pub(super) members: &'a Predictions,
    /// SSW's model-based weight per query.
    pub(super) alpha: &'a [Scalar],
    /// PSSW's model-based weight per query.
    pub(super) pssw_alpha: &'a [Scalar],
    /// Each refit's SSWPR per query.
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
/// fewer than two members): from FQE's member predictions `q_fqe` and the model-based
/// side's (`mb`: its member predictions, SSW's model-based weight per query and each
/// refit's SSWPR per query), all
/// on every query with the initial-state ones first (`at`), around the reported `value`
/// (and OPERA's); with each method's values on the refits, what its interval is from.
pub(super) fn value_intervals(
    config: &EvaluateConfig,
    at: &ValueQueryWeights<'_>,
    (q_fqe, mb): (&Predictions, Option<ModelRefits<'_>>),
    (value, opera): (&MethodMap<Option<Scalar>>, Option<&OperaReport>),
) -> (Option<ValueIntervals>, MethodMap<Vec<Scalar>>) {
    let refits = q_fqe.members();
    let mut on_refits = MethodMap::new();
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
    add(
        Method::Fqe,
        value[Method::Fqe],
        refit_values(&|b, q| q_fqe.get(b, q)),
    );
    if let Some(ModelRefits {
        members: q_mb,
        alpha,
        pssw_alpha,
        sswpr,
    }) = mb
    {
        let f = |b, q| q_fqe.get(b, q);
        let m = |b, q| q_mb.get(b, q);
        add(Method::Mb, value[Method::Mb], refit_values(&m));
        add(
            Method::Avg,
            value[Method::Avg],
            refit_values(&|b, q| 0.5 * (f(b, q) + m(b, q))),
        );
        add(
            Method::Ssw,
            value[Method::Ssw],
            refit_values(&|b, q| (1.0 - alpha[q]) * f(b, q) + alpha[q] * m(b, q)),
        );
        add(
            Method::Pssw,
            value[Method::Pssw],
            refit_values(&|b, q| (1.0 - pssw_alpha[q]) * f(b, q) + pssw_alpha[q] * m(b, q)),
        );
        add(
            Method::Sswpr,
            value[Method::Sswpr],
            refit_values(&|b, q| sswpr.get(b, q)),
        );
        if let Some(o) = opera {
            let (a_f, a_m) = o.weighting.alpha;
            let refits = refit_values(&|b, q| a_f * f(b, q) + a_m * m(b, q));
            add(Method::Opera, Some(o.weighting.value), refits);
        }
    }
    let intervals = ValueIntervals {
        level: config.interval_level,
        refits,
        methods,
    };
    (Some(intervals), on_refits)
}
