//! One candidate's results per query (each method's estimate, each Q-estimator's
//! spread, the combinations' weights on them) and the policy's value from those at the
//! initial-state queries.

use super::actions::EvaluatedActions;
use super::combined::{self, Combined};
use super::q_estimates::QEstimates;
use super::{Estimates, METHODS, QueryResult, WeightDistribution};
use crate::Scalar;
use crate::estimate::{Method, MethodMap, query_summaries};
use crate::states::QuerySet;

/// Every query's estimates from the Q-estimators' member predictions and their
/// combinations.
pub(super) fn query_results<C: EvaluatedActions>(
    all: &QuerySet<C>,
    q: &QEstimates<C>,
    combined: Option<&Combined>,
) -> Vec<QueryResult> {
    let summaries: Vec<(Method, Vec<Scalar>, Vec<Scalar>)> = q
        .ran
        .iter()
        .map(|o| {
            let (median, std) = query_summaries(&o.tuples);
            (o.method, median, std)
        })
        .collect();
    let medians: Vec<Vec<Scalar>> = summaries.iter().map(|(_, m, _)| m.clone()).collect();
    let avg = combined::average(&medians);
    (0..all.len())
        .map(|i| {
            let own = |m: Method| -> Option<Scalar> {
                let (_, median, _) = summaries.iter().find(|(k, _, _)| *k == m)?;
                Some(median[i])
            };
            let per_method = |w: Option<&Vec<Vec<Scalar>>>| -> MethodMap<Scalar> {
                w.map_or_else(MethodMap::new, |w| {
                    summaries
                        .iter()
                        .zip(w)
                        .map(|((m, _, _), w)| (*m, w[i]))
                        .collect()
                })
            };
            QueryResult {
                state: all.states.row(i).to_vec(),
                action: C::query_action(all, i),
                estimates: MethodMap::from_fn(&METHODS, |m| match m {
                    Method::Avg => avg.as_ref().map(|a| a[i]),
                    Method::Ssw => combined.map(|c| c.ssw[i]),
                    Method::Sswpr => combined.map(|c| c.sswpr[i]),
                    Method::Pssw => combined.map(|c| c.pssw[i]),
                    _ => own(m),
                }),
                spread: summaries.iter().map(|(m, _, s)| (*m, s[i])).collect(),
                weights: per_method(combined.map(|c| &c.weights)),
                pssw_weights: per_method(combined.map(|c| &c.pssw_weights)),
            }
        })
        .collect()
}

/// The policy's value per method, `sum_q w_q Q_q / episodes` over the initial-state
/// queries, and the mean member spreads there per Q-estimator.
pub(super) fn policy_value(
    initial: &[QueryResult],
    weights: &[Scalar],
    episodes: usize,
) -> (Estimates, MethodMap<Scalar>) {
    let weigh = |g: &dyn Fn(&QueryResult) -> Option<Scalar>| -> Option<Scalar> {
        let mut total = 0.0;
        for (q, w) in initial.iter().zip(weights) {
            total += w * g(q)?;
        }
        Some(total / episodes as Scalar)
    };
    let value = MethodMap::from_fn(&METHODS, |m| weigh(&|q| q.estimates[m]));
    let spread = per_q_estimator(initial, |q| &q.spread)
        .into_iter()
        .map(|(m, v)| (m, v.iter().sum::<Scalar>() / v.len().max(1) as Scalar))
        .collect();
    (value, spread)
}

/// Per Q-estimator in the first query's `field`, its values over `queries`.
fn per_q_estimator(
    queries: &[QueryResult],
    field: impl Fn(&QueryResult) -> &MethodMap<Scalar>,
) -> Vec<(Method, Vec<Scalar>)> {
    let Some(first) = queries.first() else {
        return Vec::new();
    };
    field(first)
        .iter()
        .map(|(m, _)| {
            let v = queries.iter().filter_map(|q| field(q).get(m).copied());
            (m, v.collect())
        })
        .collect()
}

/// The distribution of SSW's weight on each Q-estimator over some queries (empty without
/// a combination).
pub(super) fn weight_distributions(queries: &[QueryResult]) -> MethodMap<WeightDistribution> {
    per_q_estimator(queries, |q| &q.weights)
        .into_iter()
        .filter_map(|(m, w)| Some((m, WeightDistribution::of(&w)?)))
        .collect()
}
