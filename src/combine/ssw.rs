//! Soft stability weighting (docs/method.md §9): per query tuple, weight each method's ensemble
//! median by how stable its ensemble is there, relative to its own spread on a reference
//! set.
//!
//! For method `m` with ensemble spread `sigma_m` (sample std over members) at a tuple:
//! `lo_m, hi_m` are the `c` and `1 - c` quantiles of `sigma_m` over the reference set;
//! `u_m = clamp((sigma_m - lo_m) / (hi_m - lo_m), 0, 1)` is its instability (where
//! `hi_m == lo_m`: 0 if `sigma_m <= lo_m`, else 1). Two methods weigh the second by
//! `alpha = sigmoid(log(u_1 / u_2)) = u_1 / (u_1 + u_2)` (1/2 when both are 0);
//! M methods by `softmax(-log u)`, i.e. proportional to `1 / u_m`, where methods with
//! `u = 0` share all the weight. The estimate is the weighted sum of medians.
//!
//! [`SpreadReference::Pooled`] is a variant beyond the paper (docs/method.md §9.1, PSSW):
//! every method's `lo, hi` are the quantiles of all methods' reference spreads pooled, so
//! instabilities share one scale and a method whose spread is far above the others' is
//! unstable even where it is as unstable as usual for itself.

use super::ensemble::Ensemble;
use super::stats::{quantile_sorted, sort, summarize};
use crate::checked::Checked;
use crate::{Error, Result, Scalar};

/// SSW's one hyperparameter. Default `c = 0.2` (docs/method.md §9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SswConfig {
    /// Quantile level of the reference spreads: `lo = q(c)`, `hi = q(1 - c)`; in (0, 1/2).
    pub c: Scalar,
}

impl Default for SswConfig {
    fn default() -> Self {
        SswConfig { c: 0.2 }
    }
}

impl SswConfig {
    /// Validates `c`.
    ///
    /// # Errors
    /// If `c` lies outside `(0, 0.5)`.
    pub fn check(&self) -> Result<Checked<SswConfig>> {
        if !(self.c > 0.0 && self.c < 0.5) {
            return Err(Error::config(
                "c",
                format!("must lie strictly between 0 and 0.5, got {}", self.c),
            ));
        }
        Ok(Checked::after_check(*self))
    }
}

/// Whose reference spreads a method's instability is measured against.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SpreadReference {
    /// Its own reference spreads: the paper's SSW.
    #[default]
    Own,
    /// Every method's reference spreads pooled (PSSW, docs/method.md §9.1).
    Pooled,
}

/// One method's ensemble predictions on the reference set and on the query tuples.
#[derive(Clone, Debug)]
pub struct MethodPredictions {
    /// The method's name, used in errors and output.
    pub name: String,
    /// Predictions on the reference set (its spreads give the quantiles).
    pub reference: Ensemble,
    /// Predictions on the query tuples.
    pub query: Ensemble,
}

impl MethodPredictions {
    /// Validates and bundles one method's predictions given as rows (one per tuple, one
    /// column per member).
    ///
    /// # Errors
    /// As [`Ensemble::from_rows`] for either set, or if the two sets' member counts differ.
    pub fn from_rows<R: AsRef<[Scalar]>>(name: &str, reference: &[R], query: &[R]) -> Result<Self> {
        let reference = Ensemble::from_rows(&format!("method \"{name}\" reference"), reference)?;
        let query = Ensemble::from_rows(&format!("method \"{name}\" query"), query)?;
        Ok(MethodPredictions {
            name: name.to_string(),
            reference,
            query,
        })
    }
}

/// A method's reference quantiles of its spread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpreadQuantiles {
    /// `q(c)` of the reference spreads.
    pub lo: Scalar,
    /// `q(1 - c)` of the reference spreads.
    pub hi: Scalar,
}

impl SpreadQuantiles {
    /// The quantiles of `reference`'s per-tuple spreads at `c` and `1 - c`.
    ///
    /// # Panics
    /// If `reference` has no tuples (callers check) or `c` is outside `[0, 1]`.
    #[track_caller]
    pub fn of(reference: &Ensemble, c: Scalar) -> Self {
        Self::pooled(&[reference], c)
    }

    /// The quantiles at `c` and `1 - c` of every tuple's spread in all of `references`
    /// pooled (one reference: [`of`](Self::of)).
    ///
    /// # Panics
    /// If the references have no tuples (callers check) or `c` is outside `[0, 1]`.
    #[track_caller]
    pub fn pooled(references: &[&Ensemble], c: Scalar) -> Self {
        let mut spreads = Vec::new();
        for reference in references {
            let mut buf = vec![0.0; reference.members()];
            spreads
                .extend((0..reference.tuples()).map(|i| summarize(reference.tuple(i), &mut buf).1));
        }
        sort(&mut spreads);
        SpreadQuantiles {
            lo: quantile_sorted(&spreads, c),
            hi: quantile_sorted(&spreads, 1.0 - c),
        }
    }

    /// The instability `u` of a spread (docs/method.md §9), in `[0, 1]`.
    pub fn instability(&self, sigma: Scalar) -> Scalar {
        if self.hi > self.lo {
            ((sigma - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0)
        } else if sigma <= self.lo {
            0.0
        } else {
            1.0
        }
    }
}

/// The two-method weight of the second method: `sigmoid(log(u1 / u2)) = u1 / (u1 + u2)`,
/// and 1/2 when both are 0. The first method gets `1 - alpha`.
pub fn two_method_alpha(u1: Scalar, u2: Scalar) -> Scalar {
    if u1 == 0.0 && u2 == 0.0 {
        0.5
    } else {
        u1 / (u1 + u2)
    }
}

/// The M-method weights `softmax(-log u)`, proportional to `1 / u_m`; methods with
/// `u_m = 0` share the weight equally and the rest get none. Written into `out`.
///
/// Computed as `(u_min / u_m) / sum_k (u_min / u_k)`, which cannot overflow.
///
/// # Panics
/// If `u` and `out` differ in length or are empty.
#[track_caller]
pub fn softmax_weights(u: &[Scalar], out: &mut [Scalar]) {
    assert_eq!(u.len(), out.len(), "softmax_weights: length mismatch");
    assert!(!u.is_empty(), "softmax_weights: no methods");
    let zeros = u.iter().filter(|&&v| v == 0.0).count();
    if zeros > 0 {
        let share = 1.0 / zeros as Scalar;
        for (o, &v) in out.iter_mut().zip(u) {
            *o = if v == 0.0 { share } else { 0.0 };
        }
        return;
    }
    let umin = u.iter().copied().fold(Scalar::INFINITY, Scalar::min);
    let mut total = 0.0;
    for (o, &v) in out.iter_mut().zip(u) {
        *o = umin / v;
        total += *o;
    }
    for o in out.iter_mut() {
        *o /= total;
    }
}

/// Per-method outputs of [`combine`], one entry per query tuple.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodSummary {
    /// The method's name.
    pub name: String,
    /// Reference quantiles of its spread.
    pub quantiles: SpreadQuantiles,
    /// Ensemble median per query.
    pub median: Vec<Scalar>,
    /// Ensemble sample standard deviation per query.
    pub std: Vec<Scalar>,
    /// Instability `u` per query.
    pub instability: Vec<Scalar>,
    /// SSW weight per query (the weights of all methods sum to 1).
    pub weight: Vec<Scalar>,
}

/// The output of [`combine`].
#[derive(Clone, Debug, PartialEq)]
pub struct Combined {
    /// The SSW estimate per query.
    pub estimate: Vec<Scalar>,
    /// Per-method details, in input order.
    pub methods: Vec<MethodSummary>,
}

/// Combines two or more methods' ensembles by soft stability weighting (docs/method.md §9).
///
/// Two methods use the sigmoid-of-log-ratio form ([`two_method_alpha`]); more use the
/// softmax form ([`softmax_weights`]); the two agree for two methods. The estimate is
/// clamped to the range of the medians, which only ever removes rounding.
///
/// # Errors
/// fewer than two methods, an invalid `c`, an empty reference set, or query
/// counts that differ between methods. (Member counts, ragged rows and non-finite values
/// are checked when each [`Ensemble`] is built.)
///
/// ```
/// use ssw::combine::{MethodPredictions, SswConfig, combine};
/// let fqe = MethodPredictions::from_rows(
///     "fqe",
///     &[vec![1.0, 1.1], vec![1.0, 1.4], vec![1.0, 2.0]],
///     &[vec![2.0, 2.1]],
/// ).unwrap();
/// let mb = MethodPredictions::from_rows(
///     "mb",
///     &[vec![0.0, 0.5], vec![0.0, 1.0], vec![0.0, 2.0]],
///     &[vec![4.0, 6.0]],
/// ).unwrap();
/// let out = combine(&[fqe, mb], &SswConfig::default().check().unwrap()).unwrap();
/// // FQE's spread (0.07) is below its reference range: u = 0, so SSW is FQE's median.
/// assert_eq!(out.estimate, vec![2.05]);
/// ```
pub fn combine(methods: &[MethodPredictions], config: &Checked<SswConfig>) -> Result<Combined> {
    combine_with(methods, config, SpreadReference::Own)
}

/// [`combine`] with each method's instability measured against `reference`'s spreads:
/// [`SpreadReference::Own`] is the paper's SSW, [`SpreadReference::Pooled`] PSSW
/// (docs/method.md §9.1).
///
/// # Errors
/// As [`combine`].
///
/// ```
/// use ssw::combine::{MethodPredictions, SpreadReference, SswConfig, combine_with};
/// // FQE's spreads are ten times MB's everywhere, and each query spread is its method's
/// // median reference spread: against their own references both are as unstable as
/// // usual (u = 1/2, even weights); against the pooled one FQE is unstable, MB stable.
/// let fqe = MethodPredictions::from_rows(
///     "fqe",
///     &[vec![0.0, 1.0], vec![0.0, 2.0], vec![0.0, 3.0]],
///     &[vec![0.0, 2.0]],
/// ).unwrap();
/// let mb = MethodPredictions::from_rows(
///     "mb",
///     &[vec![0.0, 0.1], vec![0.0, 0.2], vec![0.0, 0.3]],
///     &[vec![1.0, 1.2]],
/// ).unwrap();
/// let config = SswConfig::default().check().unwrap();
/// let own = combine_with(&[fqe.clone(), mb.clone()], &config, SpreadReference::Own).unwrap();
/// let pooled = combine_with(&[fqe, mb], &config, SpreadReference::Pooled).unwrap();
/// assert!((own.methods[1].weight[0] - 0.5).abs() < 1e-12);
/// assert!(pooled.methods[1].weight[0] > 0.8);
/// ```
pub fn combine_with(
    methods: &[MethodPredictions],
    config: &Checked<SswConfig>,
    reference: SpreadReference,
) -> Result<Combined> {
    check_methods(methods)?;
    let queries = methods[0].query.tuples();
    let pooled = match reference {
        SpreadReference::Own => None,
        SpreadReference::Pooled => {
            let all: Vec<&Ensemble> = methods.iter().map(|m| &m.reference).collect();
            Some(SpreadQuantiles::pooled(&all, config.c))
        }
    };
    let mut summaries: Vec<MethodSummary> = methods
        .iter()
        .map(|m| {
            let quantiles = pooled.unwrap_or_else(|| SpreadQuantiles::of(&m.reference, config.c));
            MethodSummary::of(m, quantiles)
        })
        .collect();
    let mut estimate = Vec::with_capacity(queries);
    let mut u = vec![0.0; methods.len()];
    let mut w = vec![0.0; methods.len()];
    for i in 0..queries {
        if methods.len() == 2 {
            let alpha = two_method_alpha(summaries[0].instability[i], summaries[1].instability[i]);
            w[0] = 1.0 - alpha;
            w[1] = alpha;
        } else {
            for (uk, s) in u.iter_mut().zip(&summaries) {
                *uk = s.instability[i];
            }
            softmax_weights(&u, &mut w);
        }
        let (mut lo, mut hi, mut est) = (Scalar::INFINITY, Scalar::NEG_INFINITY, 0.0);
        for (s, &wk) in summaries.iter_mut().zip(&w) {
            s.weight[i] = wk;
            let med = s.median[i];
            est += wk * med;
            lo = lo.min(med);
            hi = hi.max(med);
        }
        estimate.push(est.clamp(lo, hi));
    }
    Ok(Combined {
        estimate,
        methods: summaries,
    })
}

/// At least two methods, each with a reference set, all predicting the same tuples with
/// the members of their reference sets.
fn check_methods(methods: &[MethodPredictions]) -> Result<()> {
    if methods.len() < 2 {
        return Err(Error::input(
            "methods",
            format!("{} method(s) given: SSW combines at least 2", methods.len()),
        ));
    }
    let queries = methods[0].query.tuples();
    for m in methods {
        if m.reference.tuples() == 0 {
            return Err(Error::input(
                format!("method \"{}\" reference", m.name),
                "the reference set is empty: its spreads define the quantiles",
            ));
        }
        if m.query.tuples() != queries {
            return Err(Error::input(
                format!("method \"{}\" query", m.name),
                format!(
                    "{} query tuples, but method \"{}\" has {queries}: every method must \
                     predict the same tuples",
                    m.query.tuples(),
                    methods[0].name
                ),
            ));
        }
        if m.query.tuples() > 0 && m.query.members() != m.reference.members() {
            return Err(Error::input(
                format!("method \"{}\"", m.name),
                format!(
                    "{} members on the query tuples but {} on the reference set",
                    m.query.members(),
                    m.reference.members()
                ),
            ));
        }
    }
    Ok(())
}

impl MethodSummary {
    /// A method's per-query median, spread and instability against `quantiles` (weights
    /// are filled in by [`combine_with`]).
    fn of(m: &MethodPredictions, quantiles: SpreadQuantiles) -> Self {
        let queries = m.query.tuples();
        let mut buf = vec![0.0; m.query.members()];
        let mut median = Vec::with_capacity(queries);
        let mut std = Vec::with_capacity(queries);
        let mut instability = Vec::with_capacity(queries);
        for i in 0..queries {
            let (med, sd) = summarize(m.query.tuple(i), &mut buf);
            median.push(med);
            std.push(sd);
            instability.push(quantiles.instability(sd));
        }
        MethodSummary {
            name: m.name.clone(),
            quantiles,
            median,
            std,
            instability,
            weight: vec![0.0; queries],
        }
    }
}
