//! SSW and SSWPR: a hand-computed worked example, numpy-checked quantiles, every invariant
//! of docs/method.md §13 as a QuickCheck property, and every invalid-input error.

#![allow(clippy::needless_range_loop)] // parallel arrays indexed together read clearer

use quickcheck::{Arbitrary, Gen, TestResult};
use ssw::Scalar;
use ssw::combine::stats::{median_sorted, quantile_sorted, sort, std_sorted};
use ssw::combine::{
    Combined, MethodPredictions, PartialRollout, SswConfig, combine, softmax_weights, sswpr,
    two_method_alpha,
};

use crate::common;

fn close(a: Scalar, b: Scalar, tol: Scalar) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Expected values from numpy 2 (`np.quantile(a, p)`, default method "linear"):
/// ```python
/// import numpy as np
/// for a, p in cases: print(a, p, repr(float(np.quantile(a, p))))
/// ```
#[test]
fn quantile_matches_numpy_linear() {
    let cases: &[(&[Scalar], Scalar, Scalar)] = &[
        (&[1.0, 2.0, 4.0, 8.0], 0.2, 1.6),
        (&[3.0, 1.0, 2.0], 0.5, 2.0),
        (&[0.0, 10.0], 0.25, 2.5),
        (&[1., 2., 3., 4., 5., 6., 7., 8., 9., 10.], 0.8, 8.2),
        (&[5.0], 0.3, 5.0),
        (&[0.5, 1.0, 1.5, 2.0], 0.25, 0.875),
        (&[0.5, 1.0, 1.5, 2.0], 0.75, 1.625),
        (&[2.5, -1.0, 7.0, 7.0, 0.1, 3.0], 0.15, -0.17500000000000002),
        (&[2.5, -1.0, 7.0, 7.0, 0.1, 3.0], 0.85, 7.0),
    ];
    for &(a, p, want) in cases {
        let mut v = a.to_vec();
        sort(&mut v);
        let got = quantile_sorted(&v, p);
        assert!((got - want).abs() < 1e-15, "{a:?} at {p}: {got} vs {want}");
    }
    // Even-count median and sample std, also from numpy.
    assert_eq!(median_sorted(&[1.0, 2.0, 3.0, 4.0]), 2.5);
    assert_eq!(std_sorted(&[9.0, 10.0, 11.0]), 1.0);
    assert_eq!(std_sorted(&[10.5, 12.0, 13.5]), 1.5);
}

/// A fully hand-computed example, c = 0.25, three members per method.
///
/// FQE reference rows `[a - d, a, a + d]` have spread `d` in {1, 2, 3, 4, 5}:
/// lo = q(0.25) = 2 (h = 4 * 0.25 = 1), hi = q(0.75) = 4 (h = 3).
/// MB reference spreads {0.5, 1, 1.5, 2}: lo = 0.5 + 0.75 * 0.5 = 0.875 (h = 0.75),
/// hi = 1.5 + 0.25 * 0.5 = 1.625 (h = 2.25). FQE medians are all 10, MB's 12.
///
/// | query | sigma_F | u_F             | sigma_MB | u_MB                      | alpha | SSW   |
/// |-------|---------|-----------------|----------|---------------------------|-------|-------|
/// | 0     | 1       | (1-2)/2 -> 0    | 1        | (1-0.875)/0.75 = 1/6      | 0     | 10    |
/// | 1     | 3       | (3-2)/2 = 0.5   | 1.5      | (1.5-0.875)/0.75 = 5/6    | 3/8   | 10.75 |
/// | 2     | 6       | 2 -> 1          | 0        | 0                         | 1     | 12    |
/// | 3     | 6       | 1               | 4        | 1                         | 1/2   | 11    |
/// | 4     | 0       | 0               | 0        | 0                         | 1/2   | 11    |
///
/// (alpha = u_F / (u_F + u_MB); SSW = (1 - alpha) 10 + alpha 12.)
fn worked_example() -> Vec<MethodPredictions> {
    let spread = |a: Scalar, d: Scalar| vec![a - d, a, a + d];
    let fqe_ref: Vec<_> = [1.0, 2.0, 3.0, 4.0, 5.0].map(|d| spread(0.0, d)).to_vec();
    let mb_ref: Vec<_> = [2.0, 0.5, 1.5, 1.0].map(|d| spread(3.0, d)).to_vec();
    let fqe_q: Vec<_> = [1.0, 3.0, 6.0, 6.0, 0.0].map(|d| spread(10.0, d)).to_vec();
    let mb_q: Vec<_> = [1.0, 1.5, 0.0, 4.0, 0.0].map(|d| spread(12.0, d)).to_vec();
    vec![
        MethodPredictions::from_rows("fqe", &fqe_ref, &fqe_q).unwrap(),
        MethodPredictions::from_rows("mb", &mb_ref, &mb_q).unwrap(),
    ]
}

#[test]
fn worked_example_by_hand() {
    let out = combine(&worked_example(), &SswConfig { c: 0.25 }.check().unwrap()).unwrap();
    let (f, m) = (&out.methods[0], &out.methods[1]);
    assert_eq!((f.quantiles.lo, f.quantiles.hi), (2.0, 4.0));
    assert_eq!((m.quantiles.lo, m.quantiles.hi), (0.875, 1.625));
    let want_uf = [0.0, 0.5, 1.0, 1.0, 0.0];
    let want_um = [1.0 / 6.0, 5.0 / 6.0, 0.0, 1.0, 0.0];
    let want_alpha = [0.0, 0.375, 1.0, 0.5, 0.5];
    let want_ssw = [10.0, 10.75, 12.0, 11.0, 11.0];
    for i in 0..5 {
        assert!(close(f.instability[i], want_uf[i], 1e-14), "u_F[{i}]");
        assert!(close(m.instability[i], want_um[i], 1e-14), "u_MB[{i}]");
        assert!(close(m.weight[i], want_alpha[i], 1e-14), "alpha[{i}]");
        assert!(close(f.weight[i], 1.0 - want_alpha[i], 1e-14));
        assert!(close(out.estimate[i], want_ssw[i], 1e-14), "SSW[{i}]");
        assert_eq!(f.median[i], 10.0);
        assert_eq!(m.median[i], 12.0);
    }
}

/// Zero inter-quantile range: u is 0 at or below the common value, 1 above.
#[test]
fn zero_interquantile_range() {
    let flat_ref = vec![vec![1.0, 2.0, 3.0]; 4]; // every spread 1
    let f = MethodPredictions::from_rows(
        "fqe",
        &flat_ref,
        &[
            vec![0.0, 0.5, 1.0],
            vec![1.0, 2.0, 3.0],
            vec![0.0, 2.0, 4.0],
        ],
    )
    .unwrap();
    let m = MethodPredictions::from_rows(
        "mb",
        &[vec![0.0, 1.0], vec![0.0, 2.0]],
        &[vec![0.0, 1.0], vec![0.0, 1.0], vec![0.0, 1.0]],
    )
    .unwrap();
    let out = combine(&[f, m], &SswConfig::default().check().unwrap()).unwrap();
    assert_eq!(out.methods[0].quantiles.lo, out.methods[0].quantiles.hi);
    assert_eq!(out.methods[0].instability, vec![0.0, 0.0, 1.0]);
}

// ---------------------------------------------------------------- properties

/// Two methods' predictions on random reference and query sets: sometimes coarse
/// integers (ties, zero spreads, saturated u), sometimes fine values.
#[derive(Clone, Debug)]
struct Case {
    reference: [Vec<Vec<Scalar>>; 2],
    query: [Vec<Vec<Scalar>>; 2],
}

fn draw_rows(g: &mut Gen, rows: usize, members: usize, coarse: bool) -> Vec<Vec<Scalar>> {
    let centre = (i16::arbitrary(g) % 100) as Scalar;
    (0..rows)
        .map(|_| {
            (0..members)
                .map(|_| {
                    if coarse {
                        centre + (i8::arbitrary(g) % 4) as Scalar
                    } else {
                        centre + (i32::arbitrary(g) % 100_000) as Scalar / 10_000.0
                    }
                })
                .collect()
        })
        .collect()
}

impl Arbitrary for Case {
    fn arbitrary(g: &mut Gen) -> Self {
        let queries = 1 + usize::arbitrary(g) % 12;
        let mut reference: [Vec<Vec<Scalar>>; 2] = Default::default();
        let mut query: [Vec<Vec<Scalar>>; 2] = Default::default();
        for k in 0..2 {
            let members = 2 + usize::arbitrary(g) % 5;
            let coarse = bool::arbitrary(g);
            let refs = 1 + usize::arbitrary(g) % 20;
            reference[k] = draw_rows(g, refs, members, coarse);
            query[k] = draw_rows(g, queries, members, coarse);
        }
        Case { reference, query }
    }
}

impl Case {
    fn methods(&self, order: [usize; 2]) -> Vec<MethodPredictions> {
        let names = ["fqe", "mb"];
        order
            .iter()
            .map(|&k| MethodPredictions::from_rows(names[k], &self.reference[k], &self.query[k]))
            .collect::<Result<_, _>>()
            .unwrap()
    }

    fn run(&self) -> Combined {
        combine(
            &self.methods([0, 1]),
            &SswConfig::default().check().unwrap(),
        )
        .unwrap()
    }

    fn map(&self, k: usize, f: impl Fn(Scalar) -> Scalar) -> Case {
        let mut c = self.clone();
        for rows in [&mut c.reference[k], &mut c.query[k]] {
            for v in rows.iter_mut().flatten() {
                *v = f(*v);
            }
        }
        c
    }
}

fn prop_alpha_in_unit_and_ssw_between_medians(c: Case) -> bool {
    let out = c.run();
    (0..out.estimate.len()).all(|i| {
        let alpha = out.methods[1].weight[i];
        let (a, b) = (out.methods[0].median[i], out.methods[1].median[i]);
        (0.0..=1.0).contains(&alpha) && out.estimate[i] >= a.min(b) && out.estimate[i] <= a.max(b)
    })
}

fn prop_swap_methods(c: Case) -> bool {
    let out = c.run();
    let swapped = combine(&c.methods([1, 0]), &SswConfig::default().check().unwrap()).unwrap();
    (0..out.estimate.len()).all(|i| {
        close(
            swapped.methods[1].weight[i],
            1.0 - out.methods[1].weight[i],
            1e-12,
        ) && close(swapped.estimate[i], out.estimate[i], 1e-12)
    })
}

fn prop_scaling_spreads_keeps_u(c: Case, k: bool, e: i8, a: u16) -> TestResult {
    let k = usize::from(k);
    let out = c.run();
    // A power of two scales every spread and quantile exactly: u is bit-identical.
    let pow2 = (2.0 as Scalar).powi(i32::from(e % 20));
    let exact = combine(
        &c.map(k, |v| v * pow2).methods([0, 1]),
        &SswConfig::default().check().unwrap(),
    )
    .unwrap();
    if exact.methods[k].instability != out.methods[k].instability {
        return TestResult::error("power-of-two scaling changed u");
    }
    // Any other a > 0: equal up to rounding, except where u is ill-conditioned: an
    // inter-quantile range at the rounding level, or (hi == lo, where u steps from 0 to
    // 1) a spread that ties lo and may land one ulp either side after scaling.
    let a = 0.01 + Scalar::from(a) / 100.0;
    let q = out.methods[k].quantiles;
    let range = q.hi - q.lo;
    if range > 0.0 && range < 1e-9 * q.hi.abs().max(1.0) {
        return TestResult::discard();
    }
    let scaled = combine(
        &c.map(k, |v| v * a).methods([0, 1]),
        &SswConfig::default().check().unwrap(),
    )
    .unwrap();
    for (i, (x, y)) in scaled.methods[k]
        .instability
        .iter()
        .zip(&out.methods[k].instability)
        .enumerate()
    {
        let tie = range == 0.0 && close(out.methods[k].std[i], q.lo, 1e-12);
        if !tie && (x - y).abs() > 1e-6 {
            return TestResult::error(format!("tuple {i}: u {y} became {x} after scaling by {a}"));
        }
    }
    TestResult::passed()
}

fn prop_shift_adds_to_ssw(c: Case, b: i16) -> TestResult {
    // A shift by a power-of-two multiple small against the values keeps the spreads
    // (nearly) exact; compare within rounding.
    let b = Scalar::from(b) / 8.0;
    let out = c.run();
    let shifted = c.map(0, |v| v + b).map(1, |v| v + b);
    let s = shifted.run();
    for i in 0..out.estimate.len() {
        // The shift moves spreads by rounding only; skip tuples whose u sits on a
        // saturation boundary or the hi == lo edge, where rounding can flip it.
        let flips = (0..2).any(|k| {
            let q = out.methods[k].quantiles;
            let sd = out.methods[k].std[i];
            let near = |x: Scalar| (sd - x).abs() < 1e-9 * (1.0 + x.abs());
            near(q.lo) || near(q.hi)
        });
        if flips {
            continue;
        }
        if !close(s.estimate[i], out.estimate[i] + b, 1e-9) {
            return TestResult::error(format!(
                "tuple {i}: {} vs {} + {b}",
                s.estimate[i], out.estimate[i]
            ));
        }
    }
    TestResult::passed()
}

fn prop_member_order_is_irrelevant(c: Case, rot: u8) -> bool {
    let out = c.run();
    let mut r = c.clone();
    for k in 0..2 {
        for rows in [&mut r.reference[k], &mut r.query[k]] {
            for (i, row) in rows.iter_mut().enumerate() {
                let n = row.len();
                row.rotate_left((rot as usize + i) % n);
                if i % 2 == 1 {
                    row.reverse();
                }
            }
        }
    }
    r.run() == out
}

fn prop_zero_instability_takes_all_weight(c: Case) -> bool {
    let out = c.run();
    (0..out.estimate.len()).all(|i| {
        let (uf, um) = (out.methods[0].instability[i], out.methods[1].instability[i]);
        if uf == 0.0 && um > 0.0 {
            out.estimate[i] == out.methods[0].median[i]
        } else if um == 0.0 && uf > 0.0 {
            out.estimate[i] == out.methods[1].median[i]
        } else {
            true
        }
    })
}

fn prop_m_method_rule_matches_two_method_rule(u1: u16, u2: u16, zero: u8) -> bool {
    let mut u = [Scalar::from(u1) / 65535.0, Scalar::from(u2) / 65535.0];
    match zero % 4 {
        0 => u[0] = 0.0,
        1 => u[1] = 0.0,
        2 => u = [0.0, 0.0],
        _ => {}
    }
    let alpha = two_method_alpha(u[0], u[1]);
    let mut w = [0.0; 2];
    softmax_weights(&u, &mut w);
    close(w[0], 1.0 - alpha, 1e-15) && close(w[1], alpha, 1e-15)
}

fn prop_combine_m2_equals_softmax_path(c: Case) -> bool {
    // `combine` takes the sigmoid path for two methods; its weights must equal the
    // softmax rule applied to the same instabilities.
    let out = c.run();
    (0..out.estimate.len()).all(|i| {
        let u = [out.methods[0].instability[i], out.methods[1].instability[i]];
        let mut w = [0.0; 2];
        softmax_weights(&u, &mut w);
        close(w[0], out.methods[0].weight[i], 1e-12) && close(w[1], out.methods[1].weight[i], 1e-12)
    })
}

#[test]
fn ssw_properties() {
    common::qc(300).quickcheck(prop_alpha_in_unit_and_ssw_between_medians as fn(Case) -> bool);
    common::qc(300).quickcheck(prop_swap_methods as fn(Case) -> bool);
    common::qc(300)
        .quickcheck(prop_scaling_spreads_keeps_u as fn(Case, bool, i8, u16) -> TestResult);
    common::qc(300).quickcheck(prop_shift_adds_to_ssw as fn(Case, i16) -> TestResult);
    common::qc(300).quickcheck(prop_member_order_is_irrelevant as fn(Case, u8) -> bool);
    common::qc(300).quickcheck(prop_zero_instability_takes_all_weight as fn(Case) -> bool);
    common::qc(500)
        .quickcheck(prop_m_method_rule_matches_two_method_rule as fn(u16, u16, u8) -> bool);
    common::qc(300).quickcheck(prop_combine_m2_equals_softmax_path as fn(Case) -> bool);
}

#[test]
fn three_methods_use_inverse_instability() {
    let spread = |a: Scalar, d: Scalar| vec![a - d, a, a + d];
    let refs: Vec<_> = [0.0, 1.0, 2.0].map(|d| spread(0.0, d)).to_vec();
    // c = 0.25 over spreads {0, 1, 2}: lo = 0.5, hi = 1.5; spreads 0.75, 1.0, 1.25 give
    // u = 0.25, 0.5, 0.75, so weights are proportional to 4, 2, 4/3 (sum 22/3).
    let ms: Vec<_> = [(0.75, 1.0), (1.0, 2.0), (1.25, 3.0)]
        .iter()
        .enumerate()
        .map(|(k, &(d, med))| {
            MethodPredictions::from_rows(&format!("m{k}"), &refs, &[spread(med, d)]).unwrap()
        })
        .collect();
    let out = combine(&ms, &SswConfig { c: 0.25 }.check().unwrap()).unwrap();
    let want = [12.0 / 22.0, 6.0 / 22.0, 4.0 / 22.0];
    for k in 0..3 {
        assert!(
            close(out.methods[k].weight[0], want[k], 1e-14),
            "weight {k}"
        );
    }
    assert!(close(out.estimate[0], (12.0 + 12.0 + 12.0) / 22.0, 1e-14));
}

// ---------------------------------------------------------------- SSWPR

#[derive(Clone, Debug)]
struct RolloutCase {
    rollouts: Vec<PartialRollout>,
    pairs: usize,
    k: usize,
}

impl Arbitrary for RolloutCase {
    fn arbitrary(g: &mut Gen) -> Self {
        let n = 1 + usize::arbitrary(g) % 5;
        let pairs = 2 + usize::arbitrary(g) % 4;
        let kmax = 1 + usize::arbitrary(g) % 7;
        let val = |g: &mut Gen| (i32::arbitrary(g) % 20_000) as Scalar / 100.0;
        let rollouts = (0..n)
            .map(|_| {
                let mut cr = 0.0;
                let discounted_rewards = (0..kmax)
                    .map(|_| {
                        cr += val(g) / 10.0;
                        cr
                    })
                    .collect();
                let ended_at = if bool::arbitrary(g) {
                    Some(1 + usize::arbitrary(g) % kmax)
                } else {
                    None
                };
                let alpha = (0..kmax)
                    .map(|_| (u16::arbitrary(g) as Scalar) / 65535.0)
                    .collect();
                let fqe = (0..kmax * pairs).map(|_| val(g)).collect();
                let mb = (0..kmax * pairs).map(|_| val(g)).collect();
                PartialRollout {
                    discounted_rewards,
                    ended_at,
                    alpha,
                    fqe,
                    mb,
                }
            })
            .collect();
        RolloutCase {
            rollouts,
            pairs,
            k: 1 + usize::arbitrary(g) % kmax,
        }
    }
}

fn prop_sswpr_weights_and_bounds(c: RolloutCase, gamma: u8) -> bool {
    let gamma = 0.5 + Scalar::from(gamma) / 510.0;
    let e = sswpr(&c.rollouts, c.pairs, gamma, c.k).unwrap();
    let lo = e
        .medians
        .iter()
        .copied()
        .fold(Scalar::INFINITY, Scalar::min);
    let hi = e
        .medians
        .iter()
        .copied()
        .fold(Scalar::NEG_INFINITY, Scalar::max);
    e.weights.len() == c.k
        && e.weights.iter().all(|&w| w >= 0.0)
        && (e.weights.iter().sum::<Scalar>() - 1.0).abs() < 1e-12
        && e.estimate >= lo
        && e.estimate <= hi
}

/// Shorter horizons read the same rollouts: SSWPR at k equals the first k steps' values.
fn prop_sswpr_prefix_horizons(c: RolloutCase) -> bool {
    let kmax = c.rollouts[0].steps();
    let full = sswpr(&c.rollouts, c.pairs, 0.99, kmax).unwrap();
    let part = sswpr(&c.rollouts, c.pairs, 0.99, c.k).unwrap();
    part.medians[..] == full.medians[..c.k] && part.stds[..] == full.stds[..c.k]
}

/// Reordering rollouts or pairs changes nothing (bit for bit).
fn prop_sswpr_order_is_irrelevant(c: RolloutCase) -> bool {
    let e = sswpr(&c.rollouts, c.pairs, 0.97, c.k).unwrap();
    let mut r = c.rollouts.clone();
    r.reverse();
    for ro in &mut r {
        for t in 0..ro.steps() {
            ro.fqe[t * c.pairs..(t + 1) * c.pairs].reverse();
            ro.mb[t * c.pairs..(t + 1) * c.pairs].reverse();
        }
    }
    sswpr(&r, c.pairs, 0.97, c.k).unwrap() == e
}

/// Translation: with every Q prediction moved by b and every reward sum CR_t by
/// b (1 - gamma^t) (the consistent shift of a value function), rollouts that do not
/// end move the estimate by exactly b. With gamma = 1 it reduces to "adding b to every
/// prediction adds b to SSWPR" (docs/method.md §13, §14).
fn prop_sswpr_translation(c: RolloutCase, b: i16, unit: bool) -> bool {
    let gamma: Scalar = if unit { 1.0 } else { 0.9 };
    let b = Scalar::from(b) / 16.0;
    let mut base = c.rollouts.clone();
    for r in &mut base {
        r.ended_at = None;
    }
    let mut moved = base.clone();
    for r in &mut moved {
        for (t, cr) in r.discounted_rewards.iter_mut().enumerate() {
            *cr += b * (1.0 - gamma.powi(t as i32 + 1));
        }
        r.fqe
            .iter_mut()
            .chain(r.mb.iter_mut())
            .for_each(|v| *v += b);
    }
    let e0 = sswpr(&base, c.pairs, gamma, c.k).unwrap();
    let e1 = sswpr(&moved, c.pairs, gamma, c.k).unwrap();
    close(e1.estimate, e0.estimate + b, 1e-9)
}

/// When every rollout and pair agree, each refit's SSWPR (one rollout, one pair, the
/// full estimate's step weights) is the estimate itself.
fn prop_sswpr_refits_of_agreeing_members_are_the_estimate(c: RolloutCase) -> bool {
    let mut one = c.rollouts[0].clone();
    for t in 0..one.steps() {
        let (f, m) = (one.fqe[t * c.pairs], one.mb[t * c.pairs]);
        one.fqe[t * c.pairs..(t + 1) * c.pairs].fill(f);
        one.mb[t * c.pairs..(t + 1) * c.pairs].fill(m);
    }
    let rollouts = vec![one; c.pairs];
    let e = sswpr(&rollouts, c.pairs, 0.95, c.k).unwrap();
    (0..c.pairs).all(|b| {
        let refit = ssw::combine::sswpr_refit(&rollouts, c.pairs, 0.95, &e.weights, b);
        close(refit, e.estimate, 1e-9)
    })
}

#[test]
fn sswpr_properties() {
    common::qc(300).quickcheck(
        prop_sswpr_refits_of_agreeing_members_are_the_estimate as fn(RolloutCase) -> bool,
    );
    common::qc(300).quickcheck(prop_sswpr_weights_and_bounds as fn(RolloutCase, u8) -> bool);
    common::qc(300).quickcheck(prop_sswpr_prefix_horizons as fn(RolloutCase) -> bool);
    common::qc(300).quickcheck(prop_sswpr_order_is_irrelevant as fn(RolloutCase) -> bool);
    common::qc(300).quickcheck(prop_sswpr_translation as fn(RolloutCase, i16, bool) -> bool);
}

/// SSWPR by hand: two rollouts, two pairs, gamma 0.5, k = 2.
/// Step 1: rollout 0 (CR 1, alpha 0.5): SSW_j = (1, 3) averaged with (3, 5) -> (2, 4),
/// v = 1 + 0.5 * (2, 4) = (2, 3); rollout 1 ended at step 1 with CR 4: v = (4, 4).
/// Values {2, 3, 4, 4}: median 3.5, std = sqrt(((-1.25)^2 + 0.25^2 + 0.75^2 * 2) / 3)
/// = sqrt(2.75 / 3). Step 2: rollout 0 (CR 1.5, alpha 0): SSW = (2, 2), v = 1.5 + 0.25 * 2
/// = (2, 2); rollout 1 stays (4, 4). Values {2, 2, 4, 4}: median 3, std sqrt(4/3).
#[test]
fn sswpr_by_hand() {
    let r0 = PartialRollout {
        discounted_rewards: vec![1.0, 1.5],
        ended_at: None,
        alpha: vec![0.5, 0.0],
        fqe: vec![1.0, 3.0, 2.0, 2.0],
        mb: vec![3.0, 5.0, 9.0, 9.0],
    };
    let r1 = PartialRollout {
        discounted_rewards: vec![4.0, 4.0],
        ended_at: Some(1),
        alpha: vec![0.3, Scalar::NAN],
        fqe: vec![0.0, 0.0, Scalar::NAN, 0.0],
        mb: vec![0.0, 0.0, 0.0, 0.0],
    };
    let e = sswpr(&[r0, r1], 2, 0.5, 2).unwrap();
    assert_eq!(e.medians, vec![3.5, 3.0]);
    let s1 = (2.75 as Scalar / 3.0).sqrt();
    let s2 = (4.0 as Scalar / 3.0).sqrt();
    assert!(close(e.stds[0], s1, 1e-15) && close(e.stds[1], s2, 1e-15));
    let w1 = (-s1).exp() / ((-s1).exp() + (-s2).exp());
    assert!(close(e.weights[0], w1, 1e-14));
    assert!(close(e.estimate, w1 * 3.5 + (1.0 - w1) * 3.0, 1e-14));
}

// ---------------------------------------------------------------- errors

fn err_of(r: ssw::Result<impl std::fmt::Debug>) -> String {
    r.unwrap_err().to_string()
}

#[test]
fn invalid_input_is_an_error_naming_the_place() {
    let ok = vec![vec![1.0, 2.0]; 3];
    // Fewer than two members.
    let e = err_of(MethodPredictions::from_rows(
        "fqe",
        &[vec![1.0]],
        &[vec![1.0]],
    ));
    assert!(e.contains("fqe") && e.contains("at least 2"), "{e}");
    // Non-finite prediction: names method, tuple and member.
    let bad = vec![vec![1.0, 2.0], vec![1.0, Scalar::NAN]];
    let e = err_of(MethodPredictions::from_rows("mb", &ok, &bad));
    assert!(
        e.contains("\"mb\" query, tuple 1, member 1") && e.contains("NaN"),
        "{e}"
    );
    let bad = vec![vec![Scalar::INFINITY, 2.0]];
    let e = err_of(MethodPredictions::from_rows("mb", &bad, &ok));
    assert!(e.contains("reference, tuple 0, member 0"), "{e}");
    // Ragged rows.
    let ragged = vec![vec![1.0, 2.0], vec![1.0, 2.0, 3.0]];
    let e = err_of(MethodPredictions::from_rows("fqe", &ok, &ragged));
    assert!(e.contains("tuple 1") && e.contains("ragged"), "{e}");
    // c outside (0, 0.5).
    for c in [0.0, 0.5, -0.1, 0.7, Scalar::NAN] {
        let e = err_of(SswConfig { c }.check());
        assert!(e.contains("`c`"), "{e}");
    }
    // Query counts differ between methods.
    let a = MethodPredictions::from_rows("fqe", &ok, &ok).unwrap();
    let b = MethodPredictions::from_rows("mb", &ok, &ok[..2]).unwrap();
    let e = err_of(combine(
        &[a.clone(), b],
        &SswConfig::default().check().unwrap(),
    ));
    assert!(e.contains("\"mb\"") && e.contains("2 query tuples"), "{e}");
    // Empty reference set.
    let empty: Vec<Vec<Scalar>> = vec![];
    let c = MethodPredictions::from_rows("mb", &empty, &ok).unwrap();
    let e = err_of(combine(
        &[a.clone(), c],
        &SswConfig::default().check().unwrap(),
    ));
    assert!(e.contains("reference set is empty"), "{e}");
    // One method.
    let e = err_of(combine(
        std::slice::from_ref(&a),
        &SswConfig::default().check().unwrap(),
    ));
    assert!(e.contains("at least 2"), "{e}");
    // Member counts differing between a method's reference and query sets.
    let three = vec![vec![1.0, 2.0, 3.0]; 3];
    let d = MethodPredictions::from_rows("mb", &three, &ok).unwrap();
    let e = err_of(combine(&[a, d], &SswConfig::default().check().unwrap()));
    assert!(e.contains("members"), "{e}");
}

#[test]
fn invalid_rollouts_are_errors() {
    let good = PartialRollout {
        discounted_rewards: vec![1.0, 2.0],
        ended_at: None,
        alpha: vec![0.5, 0.5],
        fqe: vec![1.0, 2.0, 3.0, 4.0],
        mb: vec![1.0, 2.0, 3.0, 4.0],
    };
    assert!(sswpr(std::slice::from_ref(&good), 2, 0.99, 2).is_ok());
    assert!(err_of(sswpr(&[], 2, 0.99, 2)).contains("no rollouts"));
    assert!(err_of(sswpr(std::slice::from_ref(&good), 2, 0.99, 3)).contains("horizon"));
    assert!(err_of(sswpr(std::slice::from_ref(&good), 2, 0.99, 0)).contains("`k`"));
    assert!(err_of(sswpr(std::slice::from_ref(&good), 2, 1.5, 1)).contains("`gamma`"));
    assert!(err_of(sswpr(std::slice::from_ref(&good), 1, 0.99, 1)).contains("at least 2"));
    let mut nan = good.clone();
    nan.mb[3] = Scalar::NAN;
    let e = err_of(sswpr(&[good.clone(), nan], 2, 0.99, 2));
    assert!(
        e.contains("rollout 1, step 2, pair 1") && e.contains("mb"),
        "{e}"
    );
    let mut alpha = good.clone();
    alpha.alpha[0] = 1.5;
    assert!(err_of(sswpr(&[alpha], 2, 0.99, 1)).contains("alpha"));
    let mut ragged = good.clone();
    ragged.fqe.pop();
    assert!(err_of(sswpr(&[ragged], 2, 0.99, 1)).contains("length"));
    let mut ended = good;
    ended.ended_at = Some(3);
    assert!(err_of(sswpr(&[ended], 2, 0.99, 1)).contains("ended_at"));
}

/// The shared QuickCheck runner refuses a property whose every case is discarded: such
/// a property has tested nothing.
#[test]
#[should_panic(expected = "not discarded")]
fn quickcheck_runner_needs_passed_cases() {
    fn always_discarded(_: u8) -> TestResult {
        TestResult::discard()
    }
    common::qc(50).quickcheck(always_discarded as fn(u8) -> TestResult);
}
