//! PSSW (docs/method.md §9.1): SSW with every method's instability measured against the
//! methods' pooled reference spreads. A hand-computed example, the invariants it keeps
//! (and the one of SSW's it gives up on purpose), and the blind spot it sees.

use quickcheck::TestResult;
use ssw::Scalar;
use ssw::combine::{
    Combined, MethodPredictions, SpreadReference, SswConfig, combine, combine_with,
};

use crate::common;

fn close(a: Scalar, b: Scalar) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

fn spread(a: Scalar, d: Scalar) -> Vec<Scalar> {
    vec![a - d, a, a + d]
}

fn method(
    name: &str,
    reference: &[Scalar],
    query: &[Scalar],
    (r, q): (Scalar, Scalar),
) -> MethodPredictions {
    let rows = |ds: &[Scalar], at: Scalar| -> Vec<Vec<Scalar>> {
        ds.iter().map(|&d| spread(at, d)).collect()
    };
    MethodPredictions::from_rows(name, &rows(reference, r), &rows(query, q)).unwrap()
}

fn pooled(methods: &[MethodPredictions], c: Scalar) -> Combined {
    combine_with(
        methods,
        &SswConfig { c }.check().unwrap(),
        SpreadReference::Pooled,
    )
    .unwrap()
}

/// The worked example of tests/it/combine.rs, pooled, c = 0.25. The pooled reference
/// spreads are {0.5, 1, 1, 1.5, 2, 2, 3, 4, 5} (FQE's 1..5 and MB's 0.5..2): lo = q(0.25)
/// = 1 (h = 2), hi = q(0.75) = 3 (h = 6), for both methods.
///
/// | query | sigma_F | u_F | sigma_MB | u_MB | alpha | PSSW |
/// |-------|---------|-----|----------|------|-------|------|
/// | 0     | 1       | 0   | 1        | 0    | 1/2   | 11   |
/// | 1     | 3       | 1   | 1.5      | 1/4  | 4/5   | 11.6 |
/// | 2     | 6       | 1   | 0        | 0    | 1     | 12   |
/// | 3     | 6       | 1   | 4        | 1    | 1/2   | 11   |
/// | 4     | 0       | 0   | 0        | 0    | 1/2   | 11   |
#[test]
fn pooled_worked_example_by_hand() {
    let methods = [
        method(
            "fqe",
            &[1.0, 2.0, 3.0, 4.0, 5.0],
            &[1.0, 3.0, 6.0, 6.0, 0.0],
            (0.0, 10.0),
        ),
        method(
            "mb",
            &[2.0, 0.5, 1.5, 1.0],
            &[1.0, 1.5, 0.0, 4.0, 0.0],
            (3.0, 12.0),
        ),
    ];
    let out = pooled(&methods, 0.25);
    for m in &out.methods {
        assert_eq!((m.quantiles.lo, m.quantiles.hi), (1.0, 3.0), "{}", m.name);
    }
    let want_uf = [0.0, 1.0, 1.0, 1.0, 0.0];
    let want_um = [0.0, 0.25, 0.0, 1.0, 0.0];
    let want_alpha = [0.5, 0.8, 1.0, 0.5, 0.5];
    let want = [11.0, 11.6, 12.0, 11.0, 11.0];
    for i in 0..5 {
        assert!(close(out.methods[0].instability[i], want_uf[i]), "u_F[{i}]");
        assert!(
            close(out.methods[1].instability[i], want_um[i]),
            "u_MB[{i}]"
        );
        assert!(close(out.methods[1].weight[i], want_alpha[i]), "alpha[{i}]");
        assert!(close(out.estimate[i], want[i]), "PSSW[{i}]");
    }
}

/// Methods whose reference spreads are the same set: pooling changes no quantile, so
/// PSSW is SSW bit for bit.
#[test]
fn equal_reference_spreads_give_ssw() {
    let r = [0.3, 1.0, 2.0, 0.7, 5.0];
    let methods = [
        method("fqe", &r, &[0.1, 0.9, 4.0, 2.5], (0.0, 1.0)),
        method(
            "mb",
            &[5.0, 0.7, 2.0, 1.0, 0.3],
            &[3.0, 0.2, 0.8, 2.5],
            (1.0, 2.0),
        ),
    ];
    let ssw = combine(&methods, &SswConfig::default().check().unwrap()).unwrap();
    assert_eq!(pooled(&methods, 0.2), ssw);
}

/// The blind spot (docs/method.md §9.1): FQE's spreads are twenty times MB's everywhere,
/// reference and queries alike. Against its own reference each method is as unstable as
/// usual, so SSW weighs them evenly; against the pooled one FQE is unstable and MB
/// nearly stable, so PSSW leans on MB's median.
#[test]
fn a_method_unstable_everywhere_loses_its_weight() {
    let mb_ref = [0.1, 0.2, 0.3, 0.4, 0.5];
    let fqe_ref = mb_ref.map(|d| 20.0 * d);
    let mb_q = [0.3, 0.45];
    let fqe_q = mb_q.map(|d| 20.0 * d);
    let methods = [
        method("fqe", &fqe_ref, &fqe_q, (0.0, -20.0)),
        method("mb", &mb_ref, &mb_q, (0.0, -10.0)),
    ];
    let ssw = combine(&methods, &SswConfig::default().check().unwrap()).unwrap();
    let p = pooled(&methods, 0.2);
    // Pooled: lo = q(0.2) = 0.28 and hi = q(0.8) = 6.4 of {0.1, .., 0.5, 2, .., 10}:
    // FQE's u is (6 - 0.28) / 6.12 and 1 (9 > hi), MB's (0.3 - 0.28) / 6.12 and
    // (0.45 - 0.28) / 6.12.
    let u_fqe = [5.72 / 6.12, 1.0];
    let u_mb = [0.02 / 6.12, 0.17 / 6.12];
    for i in 0..2 {
        assert!(close(ssw.methods[1].weight[i], 0.5), "SSW alpha[{i}]");
        assert!(
            close(p.methods[0].instability[i], u_fqe[i]),
            "PSSW u_F[{i}]"
        );
        assert!(
            close(p.methods[1].instability[i], u_mb[i]),
            "PSSW u_MB[{i}]"
        );
        let alpha = u_fqe[i] / (u_fqe[i] + u_mb[i]);
        assert!(close(p.methods[1].weight[i], alpha), "PSSW alpha[{i}]");
        assert!(
            p.estimate[i] > -10.3,
            "PSSW near MB's median, got {}",
            p.estimate[i]
        );
    }
}

/// Invariants: scaling every prediction of both methods by `a > 0` leaves PSSW's
/// weights unchanged (one method alone does not: that is the point), adding `b` to every
/// prediction adds `b`, and swapping the methods swaps the weights. (`a` is a power of two
/// and the values are multiples of 1/16, so both transformations are exact in floating
/// point and a spread at a quantile stays exactly there.)
fn prop_pooled_invariants(ds: Vec<(u8, u8)>, a: u16, b: i16) -> TestResult {
    if ds.len() < 3 {
        return TestResult::discard();
    }
    let f: Vec<Scalar> = ds.iter().map(|&(x, _)| Scalar::from(x) / 8.0).collect();
    let m: Vec<Scalar> = ds.iter().map(|&(_, y)| Scalar::from(y) / 16.0).collect();
    let (half_f, half_m) = (&f[..f.len() / 2], &m[..m.len() / 2]);
    let (a, b) = (
        Scalar::powi(2.0, i32::from(a % 9) - 4),
        Scalar::from(b) / 8.0,
    );
    let build = |scale: Scalar, shift: Scalar| {
        let map = |x: &[Scalar]| x.iter().map(|v| v * scale).collect::<Vec<_>>();
        [
            method("fqe", &map(&f), &map(half_f), (shift, 1.0 * scale + shift)),
            method("mb", &map(&m), &map(half_m), (shift, 3.0 * scale + shift)),
        ]
    };
    let base = pooled(&build(1.0, 0.0), 0.2);
    let scaled = pooled(&build(a, 0.0), 0.2);
    let shifted = pooled(&build(1.0, b), 0.2);
    let mut swapped_in = build(1.0, 0.0);
    swapped_in.reverse();
    let swapped = pooled(&swapped_in, 0.2);
    let ok = (0..base.estimate.len()).all(|i| {
        let w = base.methods[1].weight[i];
        scaled.methods[1].weight[i] == w
            && (shifted.estimate[i] - base.estimate[i] - b).abs() < 1e-9
            && (swapped.methods[0].weight[i] - w).abs() < 1e-12
            && (0.0..=1.0).contains(&w)
    });
    TestResult::from_bool(ok)
}

#[test]
fn pooled_properties() {
    common::qc(300).quickcheck(prop_pooled_invariants as fn(Vec<(u8, u8)>, u16, i16) -> TestResult);
}
