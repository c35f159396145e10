//! AVG-ALL and OPERA-ALL (docs/method.md §20): the mean, and OPERA's weights, over every
//! value estimator an evaluation has, FQE, MB and the importance-sampling family; beside
//! AVG and OPERA over FQE and MB. Reported only where the family gave a value (otherwise
//! they are AVG and OPERA). OPERA-ALL's bootstrap estimates are each estimator's values
//! on the interval's refits; with more estimators than refits can determine OPERA's MSE
//! matrix, the matrix is shrunk towards its diagonal
//! ([`crate::combine::opera::shrunk_opera_weights`]).

use serde::{Deserialize, Serialize};

use super::Warning;
use super::intervals::ValueIntervals;
use crate::combine::opera::{OperaSolve, shrunk_opera_weights};
use crate::estimate::interval::bootstrap_interval;
use crate::estimate::{Method, MethodKind, MethodMap};
use crate::{Result, Scalar};

/// OPERA-ALL's weights and what they rest on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AggregateReport {
    /// The estimators aggregated, in table order.
    pub methods: Vec<Method>,
    /// OPERA's weight on each, summing to 1 (none without refits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opera_weights: Option<Vec<Scalar>>,
    /// Each estimator's bootstrap MSE (the diagonal of OPERA's matrix).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opera_mse: Option<Vec<Scalar>>,
    /// The off-diagonal's shrinkage towards 0, in `[0, 1]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shrinkage: Option<Scalar>,
    /// How the shrunk matrix was solved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solve: Option<OperaSolve>,
    /// Why OPERA-ALL has no value, if it has none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opera_skipped: Option<String>,
}

/// Whether `m` is a value estimator the aggregates take.
fn aggregated(m: Method) -> bool {
    matches!(m.kind(), MethodKind::Estimator | MethodKind::Importance)
}

/// AVG-ALL and OPERA-ALL into `value` (and their intervals into `intervals`), from every
/// value estimator's value and its values on the refits `on_refits`; `None` (and nothing
/// added) where the importance-sampling family gave no value.
///
/// # Errors
/// If OPERA's matrix has no eigendecomposition.
pub(super) fn aggregate(
    value: &mut MethodMap<Option<Scalar>>,
    on_refits: &MethodMap<Vec<Scalar>>,
    intervals: Option<&mut ValueIntervals>,
) -> Result<Option<AggregateReport>> {
    let included: Vec<(Method, Scalar)> = value
        .iter()
        .filter_map(|(m, v)| v.filter(|v| aggregated(m) && v.is_finite()).map(|v| (m, v)))
        .collect();
    if !included
        .iter()
        .any(|(m, _)| m.kind() == MethodKind::Importance)
    {
        return Ok(None);
    }
    let methods: Vec<Method> = included.iter().map(|&(m, _)| m).collect();
    let full: Vec<Scalar> = included.iter().map(|&(_, v)| v).collect();
    let avg = full.iter().sum::<Scalar>() / full.len() as Scalar;
    value.insert(Method::AvgAll, Some(avg));
    let mut report = AggregateReport {
        methods: methods.clone(),
        opera_weights: None,
        opera_mse: None,
        shrinkage: None,
        solve: None,
        opera_skipped: None,
    };
    let refits: Option<Vec<Vec<Scalar>>> = methods
        .iter()
        .map(|&m| {
            on_refits
                .get(m)
                .filter(|r| r.len() > 1 && r.iter().all(|x| x.is_finite()))
                .cloned()
        })
        .collect();
    let refits = match refits {
        Some(r) if r.iter().all(|x| x.len() == r[0].len()) => r,
        _ => {
            report.opera_skipped = Some(
                "OPERA-ALL needs every estimator's values on two or more bootstrap refits \
                 (--perturbation bootstrap)"
                    .into(),
            );
            return Ok(Some(report));
        }
    };
    let (w, lambda) = shrunk_opera_weights(&full, &refits, 1.0)?;
    let k = full.len();
    let opera = w.apply(&full);
    value.insert(Method::OperaAll, Some(opera));
    if let Some(iv) = intervals {
        let b = refits[0].len();
        let mean_of = |weights: &[Scalar]| -> Vec<Scalar> {
            (0..b)
                .map(|r| weights.iter().zip(&refits).map(|(a, x)| a * x[r]).sum())
                .collect()
        };
        let equal = vec![1.0 / k as Scalar; k];
        for (m, estimate, weights) in [
            (Method::AvgAll, avg, &equal),
            (Method::OperaAll, opera, &w.alpha),
        ] {
            if let Some(i) = bootstrap_interval(estimate, mean_of(weights), iv.level) {
                iv.methods.insert(m, i);
            }
        }
    }
    report.opera_mse = Some((0..k).map(|i| w.mse[i * k + i]).collect());
    report.opera_weights = Some(w.alpha);
    report.shrinkage = Some(lambda);
    report.solve = Some(w.solve);
    Ok(Some(report))
}

/// Each warning that concerns one of the estimators an aggregate takes concerns the
/// aggregates too (those `value` has).
pub(super) fn concern(warnings: &mut [Warning], value: &MethodMap<Option<Scalar>>) {
    let present: Vec<Method> = Method::AGGREGATES
        .into_iter()
        .filter(|&m| value.get(m).copied().flatten().is_some())
        .collect();
    for w in warnings {
        if w.methods.iter().any(|&m| aggregated(m)) {
            for &m in &present {
                if !w.methods.contains(&m) {
                    w.methods.push(m);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::WarningKind;

    fn values(with_is: bool) -> MethodMap<Option<Scalar>> {
        let mut v: MethodMap<Option<Scalar>> = [
            (Method::Fqe, Some(10.0)),
            (Method::Mb, Some(12.0)),
            (Method::Ssw, Some(11.0)),
        ]
        .into_iter()
        .collect();
        if with_is {
            v.insert(Method::Is, Some(20.0));
            v.insert(Method::Wis, None);
        }
        v
    }

    fn refits() -> MethodMap<Vec<Scalar>> {
        [
            (Method::Fqe, vec![9.0, 11.0, 10.5, 9.5]),
            (Method::Mb, vec![10.0, 14.0, 13.0, 11.0]),
            (Method::Ssw, vec![0.0; 4]),
            (Method::Is, vec![25.0, 15.0, 30.0, 12.0]),
        ]
        .into_iter()
        .collect()
    }

    fn intervals() -> ValueIntervals {
        ValueIntervals {
            level: 0.9,
            refits: 4,
            methods: MethodMap::new(),
        }
    }

    #[test]
    fn the_aggregates_weigh_the_value_estimators_only_beside_the_family() {
        let mut v = values(false);
        assert_eq!(aggregate(&mut v, &refits(), None).unwrap(), None);
        assert_eq!(v, values(false), "nothing added without the family");
        let (mut v, mut iv) = (values(true), intervals());
        let r = aggregate(&mut v, &refits(), Some(&mut iv))
            .unwrap()
            .unwrap();
        // SSW is a combination and WIS has no value: neither is aggregated.
        assert_eq!(r.methods, vec![Method::Fqe, Method::Mb, Method::Is]);
        assert_eq!(v[Method::AvgAll], Some(14.0));
        let w = r.opera_weights.unwrap();
        assert!((w.iter().sum::<Scalar>() - 1.0).abs() < 1e-12);
        let want: Scalar = w.iter().zip([10.0, 12.0, 20.0]).map(|(a, x)| a * x).sum();
        assert!((v[Method::OperaAll].unwrap() - want).abs() < 1e-12);
        // FQE's refits scatter least: it gets the largest weight.
        assert!(w[0] > w[1] && w[0] > w[2], "{w:?}");
        let avg = &iv.methods[Method::AvgAll];
        assert!((avg.refits[0] - (9.0 + 10.0 + 25.0) / 3.0).abs() < 1e-12);
        assert!(avg.covers(14.0) && iv.methods.contains(Method::OperaAll));
    }

    #[test]
    fn without_refits_opera_all_says_why_and_avg_all_stays() {
        let mut v = values(true);
        let r = aggregate(&mut v, &MethodMap::new(), None).unwrap().unwrap();
        assert!(r.opera_skipped.unwrap().contains("bootstrap"));
        assert_eq!(v[Method::AvgAll], Some(14.0));
        assert!(!v.contains(Method::OperaAll));
    }

    #[test]
    fn a_warning_about_an_input_concerns_the_aggregates() {
        let mut v = values(true);
        v.insert(Method::AvgAll, Some(14.0));
        let warning = |methods: Vec<Method>| Warning {
            kind: WarningKind::LowEffectiveSampleSize,
            methods,
            message: String::new(),
            remedy: String::new(),
        };
        let mut w = vec![warning(vec![Method::Is]), warning(vec![Method::Ssw])];
        concern(&mut w, &v);
        assert_eq!(w[0].methods, vec![Method::Is, Method::AvgAll]);
        assert_eq!(w[1].methods, vec![Method::Ssw]);
    }
}
