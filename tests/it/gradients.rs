//! Finite-difference gradient checks, in f64, of every tape op and of the whole loss of
//! each of the project's three networks; plus forward values against naive references.
//!
//! The checks run through the library's public [`ssw::nn::GradCheck`]. Error measure:
//! `|analytic - numeric| / max(|analytic|, |numeric|, 1e-3)`, i.e.
//! relative for gradients above 1e-3 in magnitude and absolute (at 1e-9 for the 1e-6
//! bound) below. Numeric gradients are central differences with step `H = 1e-5`: their
//! truncation error is O(H^2) = 1e-10 and their rounding noise about 1e-16 * |loss| / H,
//! 1e-10 for losses of O(10). ReLU inputs are kept at least `MARGIN = 1e-3` (100 steps)
//! away from the kink, seeds being redrawn until they are, so no perturbation crosses one.

#![allow(clippy::needless_range_loop)] // parallel arrays indexed together read clearer

use faer::Mat;
use quickcheck::TestResult;

use crate::common;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use ssw::Scalar;
use ssw::nn::{GradCheck, NetSpec, Network, ParamId, ParamLayout, Params, Recorder, Tape, Var};
use ssw::seed::Rng;

const H: Scalar = 1e-5;
const MARGIN: Scalar = 1e-3;
const TOL: Scalar = 1e-6;

/// Max error over `indices` (all parameters when `None`) of the analytic gradient of
/// `build`'s loss, by the library's own [`GradCheck`]; `None` if the recording is too
/// close to a ReLU kink (fused ReLUs included).
fn max_grad_error<F>(params: &Params, build: F, indices: Option<&[usize]>) -> Option<Scalar>
where
    F: Fn(&mut Recorder<'_>) -> Var,
{
    let check = GradCheck {
        step: H,
        floor: 1e-3,
        kink_margin: MARGIN,
    };
    let report = check.run(params, indices, build);
    report.kink_free().then_some(report.worst_error)
}

fn normal_params(shapes: &[(usize, usize)], rng: &mut Rng) -> (Params, Vec<ParamId>) {
    let mut layout = ParamLayout::new();
    let ids: Vec<ParamId> = shapes.iter().map(|&(r, c)| layout.push(r, c)).collect();
    let mut p = Params::zeros(layout);
    for v in p.as_mut_slice() {
        *v = StandardNormal.sample(rng);
    }
    (p, ids)
}

fn normal_mat(rows: usize, cols: usize, rng: &mut Rng) -> Mat<Scalar> {
    Mat::from_fn(rows, cols, |_, _| StandardNormal.sample(rng))
}

/// Wraps a non-scalar op output in an MSE against a fixed random target, so every
/// output entry gets a generic upstream gradient.
fn mse_against(rec: &mut Recorder<'_>, out: Var, target: &Mat<Scalar>) -> Var {
    let t = rec.input(target.as_ref());
    rec.mse(out, t)
}

fn shape_of(r: usize, c: usize, t: bool) -> (usize, usize) {
    if t { (c, r) } else { (r, c) }
}

#[test]
fn matmul_all_transposes() {
    let mut rng = Rng::seed_from_u64(1);
    for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
        let (m, k, n) = (4, 3, 5);
        let (p, ids) = normal_params(&[shape_of(m, k, ta), shape_of(k, n, tb)], &mut rng);
        let target = normal_mat(m, n, &mut rng);
        let err = max_grad_error(
            &p,
            |rec| {
                let a = rec.param(ids[0]);
                let b = rec.param(ids[1]);
                let c = rec.matmul_t(a, ta, b, tb);
                mse_against(rec, c, &target)
            },
            None,
        )
        .expect("no relu");
        assert!(err < TOL, "matmul ta={ta} tb={tb}: {err}");
    }
}

/// Every op, on random shapes and seeds.
fn op_property(seed: u64, r: u8, c: u8, which: u8) -> TestResult {
    let (rows, cols) = (1 + r as usize % 6, 1 + c as usize % 6);
    let mut rng = Rng::seed_from_u64(seed);
    let (p, ids) = normal_params(&[(rows, cols), (rows, cols), (1, cols)], &mut rng);
    let target = normal_mat(rows, cols, &mut rng);
    let target_col = normal_mat(rows, 1, &mut rng);
    let idx: Vec<usize> = (0..rows).map(|_| rng.random_range(0..cols)).collect();
    let scale_c: Scalar = StandardNormal.sample(&mut rng);
    let op = which % 14;
    // Huber: keep |pred - target| away from delta, where the second derivative jumps.
    let delta = 0.7;
    if op == 6 {
        let xs = p.slice(ids[0]);
        let ts = p.slice(ids[1]);
        if xs
            .iter()
            .zip(ts)
            .any(|(a, b)| ((a - b).abs() - delta).abs() < 1e-3)
        {
            return TestResult::discard();
        }
    }
    let build = |rec: &mut Recorder<'_>| -> Var {
        let x = rec.param(ids[0]);
        let y = rec.param(ids[1]);
        let b = rec.param(ids[2]);
        match op {
            0 => {
                let o = rec.add_bias(x, b);
                mse_against(rec, o, &target)
            }
            1 => {
                let o = rec.add(x, y);
                mse_against(rec, o, &target)
            }
            2 => {
                let o = rec.relu(x);
                mse_against(rec, o, &target)
            }
            3 => {
                let o = rec.gather(x, &idx);
                mse_against(rec, o, &target_col)
            }
            4 => {
                let o = rec.scale(x, scale_c);
                mse_against(rec, o, &target)
            }
            // Losses and reductions, differentiated in both arguments where they have two.
            5 => rec.mse(x, y),
            6 => rec.huber(x, y, delta),
            7 => {
                let o = rec.add(x, y);
                let o = rec.relu(o);
                rec.sum(o)
            }
            8 => {
                let o = rec.scale(x, 1.5);
                rec.mean(o)
            }
            // Fused ops, with a cols x cols weight built from the operands (so gradients
            // flow into every argument) and scaled by 1 / rows to keep the loss O(1),
            // where finite differences are accurate.
            9 => {
                let w = rec.matmul_t(x, true, y, false);
                let w = rec.scale(w, 1.0 / rows as Scalar);
                let o = rec.affine(x, w, b);
                mse_against(rec, o, &target)
            }
            10 => {
                let w = rec.matmul_t(y, true, x, false);
                let w = rec.scale(w, 1.0 / rows as Scalar);
                let o = rec.affine_relu(x, w, b);
                mse_against(rec, o, &target)
            }
            // Binary cross-entropy of logits, in the logits and the targets.
            12 => rec.bce_logits(x, y),
            13 => {
                let o = rec.add(x, y);
                let o = rec.tanh(o);
                mse_against(rec, o, &target)
            }
            _ => {
                let w = rec.matmul_t(x, true, x, false);
                let w = rec.scale(w, 1.0 / rows as Scalar);
                let h = rec.affine_relu(y, w, b);
                let o = rec.residual_relu(x, h, w, b);
                mse_against(rec, o, &target)
            }
        }
    };
    match max_grad_error(&p, build, None) {
        None => TestResult::discard(),
        Some(e) if e < TOL => TestResult::passed(),
        Some(e) => TestResult::error(format!("op {op} {rows}x{cols} seed {seed}: {e}")),
    }
}

#[test]
fn every_op_on_random_shapes() {
    common::qc(400).quickcheck(op_property as fn(u64, u8, u8, u8) -> TestResult);
}

fn matmul_property(seed: u64, m: u8, k: u8, n: u8, t: u8) -> TestResult {
    let (m, k, n) = (1 + m as usize % 7, 1 + k as usize % 7, 1 + n as usize % 7);
    let (ta, tb) = (t & 1 == 1, t & 2 == 2);
    let mut rng = Rng::seed_from_u64(seed);
    let (p, ids) = normal_params(&[shape_of(m, k, ta), shape_of(k, n, tb)], &mut rng);
    let target = normal_mat(m, n, &mut rng);
    let err = max_grad_error(
        &p,
        |rec| {
            let a = rec.param(ids[0]);
            let b = rec.param(ids[1]);
            let c = rec.matmul_t(a, ta, b, tb);
            mse_against(rec, c, &target)
        },
        None,
    );
    match err {
        Some(e) if e < TOL => TestResult::passed(),
        other => TestResult::error(format!("{m}x{k}x{n} ta={ta} tb={tb}: {other:?}")),
    }
}

#[test]
fn matmul_on_random_shapes() {
    common::qc(200).quickcheck(matmul_property as fn(u64, u8, u8, u8, u8) -> TestResult);
}

/// A parameter used twice in one recording accumulates both contributions.
#[test]
fn shared_parameter_accumulates() {
    let mut rng = Rng::seed_from_u64(5);
    let (p, ids) = normal_params(&[(3, 3)], &mut rng);
    let target = normal_mat(3, 3, &mut rng);
    let err = max_grad_error(
        &p,
        |rec| {
            let a = rec.param(ids[0]);
            let a2 = rec.param(ids[0]);
            let c = rec.matmul_t(a, false, a2, true);
            let d = rec.add(c, a);
            mse_against(rec, d, &target)
        },
        None,
    )
    .expect("no relu");
    assert!(err < TOL, "{err}");
}

/// Fused ops against their unfused compositions, values and gradients.
#[test]
fn fused_ops_equal_their_compositions() {
    let mut rng = Rng::seed_from_u64(13);
    let (p, ids) = normal_params(&[(6, 4), (4, 5), (1, 5), (6, 5)], &mut rng);
    let target = normal_mat(6, 5, &mut rng);
    let fused = |rec: &mut Recorder<'_>| {
        let (x, w, b, s) = (
            rec.param(ids[0]),
            rec.param(ids[1]),
            rec.param(ids[2]),
            rec.param(ids[3]),
        );
        let h = rec.residual_relu(s, x, w, b);
        let h2 = rec.affine_relu(x, w, b);
        let h3 = rec.affine(x, w, b);
        let t = rec.add(h, h2);
        let t = rec.add(t, h3);
        mse_against(rec, t, &target)
    };
    let plain = |rec: &mut Recorder<'_>| {
        let (x, w, b, s) = (
            rec.param(ids[0]),
            rec.param(ids[1]),
            rec.param(ids[2]),
            rec.param(ids[3]),
        );
        let z = rec.matmul(x, w);
        let z = rec.add_bias(z, b);
        let r = rec.add(s, z);
        let h = rec.relu(r);
        let h2 = rec.relu(z);
        let t = rec.add(h, h2);
        let t = rec.add(t, z);
        mse_against(rec, t, &target)
    };
    let run = |f: &dyn Fn(&mut Recorder<'_>) -> Var| {
        let mut tape = Tape::new();
        let mut g = p.zeros_like();
        let mut rec = tape.record(&p);
        let l = f(&mut rec);
        let v = rec.value(l)[(0, 0)];
        rec.backward(l, &mut g);
        (v, g)
    };
    let (vf, gf) = run(&fused);
    let (vp, gp) = run(&plain);
    assert!((vf - vp).abs() < 1e-12);
    for (a, b) in gf.as_slice().iter().zip(gp.as_slice()) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

/// Gradient buffers are reused across recordings: a parameter the second loss does not
/// read, and a node off the loss path, must come back as zero, not stale values.
#[test]
fn reused_buffers_do_not_leak_stale_gradients() {
    let mut rng = Rng::seed_from_u64(17);
    let (p, ids) = normal_params(&[(3, 3), (3, 3)], &mut rng);
    let target = normal_mat(3, 3, &mut rng);
    let mut tape = Tape::new();
    let mut g = p.zeros_like();
    {
        let mut rec = tape.record(&p);
        let (a, b) = (rec.param(ids[0]), rec.param(ids[1]));
        let c = rec.matmul(a, b);
        let l = mse_against(&mut rec, c, &target);
        rec.backward(l, &mut g);
    }
    assert!(g.slice(ids[1]).iter().any(|&v| v != 0.0));
    let mut rec = tape.record(&p);
    let (a, b) = (rec.param(ids[0]), rec.param(ids[1]));
    let side = rec.matmul(a, b); // same node slot as before, now off the loss path
    let c = rec.scale(a, 2.0);
    let l = mse_against(&mut rec, c, &target);
    rec.backward(l, &mut g);
    assert!(
        g.slice(ids[1]).iter().all(|&v| v == 0.0),
        "stale gradient for b"
    );
    let gs = rec.grad(side).expect("needs grad");
    assert!(
        (0..3).all(|i| (0..3).all(|j| gs[(i, j)] == 0.0)),
        "stale node gradient"
    );
    // a's gradient is exactly the second loss's: 2 * 2 (2a - t) / 9.
    let want: Vec<Scalar> = p
        .slice(ids[0])
        .iter()
        .zip(
            (0..3)
                .flat_map(|j| (0..3).map(move |i| (i, j)))
                .map(|(i, j)| target[(i, j)]),
        )
        .map(|(a, t)| 4.0 * (2.0 * a - t) / 9.0)
        .collect();
    for (x, y) in g.slice(ids[0]).iter().zip(&want) {
        assert!((x - y).abs() < 1e-14);
    }
}

/// Blocked prediction equals one forward pass over all rows.
#[test]
fn predictor_blocks_match_a_single_pass() {
    let mut rng = Rng::seed_from_u64(19);
    let net = Network::init(NetSpec::mbe(14, 4), &mut rng).unwrap();
    let rows = 2 * ssw::nn::PREDICT_BLOCK_ROWS + 37;
    let x = Mat::from_fn(rows, 14, |_, _| rng.random_range(-1.0..1.0));
    let mut tape = Tape::new();
    let whole = net.predict(&mut tape, x.as_ref()).unwrap().to_owned();
    let mut pred = ssw::nn::Predictor::new();
    let blocked = pred.predict(&net, x.as_ref()).unwrap();
    for i in 0..rows {
        for j in 0..4 {
            assert!((whole[(i, j)] - blocked[(i, j)]).abs() < 1e-12);
        }
    }
    assert!(
        pred.predict(&net, Mat::<Scalar>::zeros(0, 3).as_ref())
            .is_err()
    );
    assert!(
        pred.predict(&net, Mat::<Scalar>::zeros(5, 3).as_ref())
            .is_err()
    );
}

/// Draws a network and a batch until the recording stays clear of ReLU kinks, then
/// checks the gradient of the whole loss (at `indices`, or all parameters).
fn check_network<F>(name: &str, spec: NetSpec, rows: usize, loss: F, per_tensor: Option<usize>)
where
    F: Fn(&mut Recorder<'_>, &Network, &Mat<Scalar>) -> Var,
{
    for seed in 0..200u64 {
        let mut rng = Rng::seed_from_u64(seed);
        let net = Network::init(spec.clone(), &mut rng).unwrap();
        // Non-zero biases, so their gradients are exercised at a generic point.
        let mut net = net;
        let layout = net.params().layout().clone();
        for t in 0..layout.len() {
            if layout.shape(ParamId(t)).0 == 1 {
                for v in net.params_mut().slice_mut(ParamId(t)) {
                    *v = 0.1 * Distribution::<Scalar>::sample(&StandardNormal, &mut rng);
                }
            }
        }
        let x = Mat::from_fn(rows, spec.inputs(), |_, _| rng.random_range(-1.0..1.0));
        let indices: Option<Vec<usize>> = per_tensor.map(|n| {
            let mut idx = Vec::new();
            let mut offset = 0;
            for t in 0..layout.len() {
                let (r, c) = layout.shape(ParamId(t));
                let size = r * c;
                for _ in 0..n.min(size) {
                    idx.push(offset + rng.random_range(0..size));
                }
                offset += size;
            }
            idx
        });
        let build = |rec: &mut Recorder<'_>| loss(rec, &net, &x);
        if let Some(err) = max_grad_error(net.params(), build, indices.as_deref()) {
            eprintln!("{name}: first kink-free seed {seed}, max error {err:.1e}");
            assert!(err < TOL, "seed {seed}: max relative error {err}");
            return;
        }
    }
    panic!("no seed kept the recording clear of ReLU kinks");
}

#[test]
fn dqn_loss_gradient() {
    // Huber TD loss on Q(s, a), as DQN trains it.
    let target = Mat::from_fn(8, 1, |i, _| (i as Scalar * 0.37).sin() * 3.0);
    let actions: Vec<usize> = (0..8).map(|i| (i * 5) % 9).collect();
    check_network(
        "DQN net",
        NetSpec::dqn(5, 9),
        8,
        |rec, net, x| {
            let xv = rec.input(x.as_ref());
            let q = net.forward(rec, xv);
            let qa = rec.gather(q, &actions);
            let t = rec.input(target.as_ref());
            rec.huber(qa, t, 1.0)
        },
        None,
    );
}

#[test]
fn fqe_loss_gradient() {
    let target = Mat::from_fn(8, 1, |i, _| (i as Scalar * 0.71).cos());
    let actions: Vec<usize> = (0..8).map(|i| (i * 2) % 9).collect();
    check_network(
        "FQE net",
        NetSpec::fqe(5, 9),
        8,
        |rec, net, x| {
            let xv = rec.input(x.as_ref());
            let q = net.forward(rec, xv);
            let qa = rec.gather(q, &actions);
            let t = rec.input(target.as_ref());
            rec.mse(qa, t)
        },
        None,
    );
}

#[test]
fn mbe_loss_gradient() {
    // 83k parameters: check 40 random entries of every tensor (all 8 tensors).
    let target = Mat::from_fn(4, 4, |i, j| ((i * 4 + j) as Scalar * 0.3).sin());
    check_network(
        "MBE net",
        NetSpec::mbe(14, 4),
        4,
        |rec, net, x| {
            let xv = rec.input(x.as_ref());
            let out = net.forward(rec, xv);
            let t = rec.input(target.as_ref());
            rec.mse(out, t)
        },
        Some(40),
    );
}

/// Forward values of every op against naive loops.
#[test]
fn forward_matches_naive_reference() {
    let mut rng = Rng::seed_from_u64(9);
    let (m, k, n) = (5, 4, 3);
    let (p, ids) = normal_params(&[(m, k), (k, n), (1, n), (m, n)], &mut rng);
    let mut tape = Tape::new();
    let mut rec = tape.record(&p);
    let a = rec.param(ids[0]);
    let b = rec.param(ids[1]);
    let bias = rec.param(ids[2]);
    let other = rec.param(ids[3]);
    let c = rec.matmul(a, b);
    let cb = rec.add_bias(c, bias);
    let s = rec.add(cb, other);
    let r = rec.relu(s);
    let idx = [2usize, 0, 1, 1, 2];
    let g = rec.gather(r, &idx);
    let (av, bv, biasv, ov) = (
        p.view(ids[0]),
        p.view(ids[1]),
        p.view(ids[2]),
        p.view(ids[3]),
    );
    for i in 0..m {
        for j in 0..n {
            let mut dot = 0.0;
            for l in 0..k {
                dot += av[(i, l)] * bv[(l, j)];
            }
            assert!((rec.value(c)[(i, j)] - dot).abs() < 1e-12);
            let want = (dot + biasv[(0, j)] + ov[(i, j)]).max(0.0);
            assert!((rec.value(r)[(i, j)] - want).abs() < 1e-12);
        }
        assert_eq!(rec.value(g)[(i, 0)], rec.value(r)[(i, idx[i])]);
    }
    let target = rec.param(ids[3]);
    let mse = rec.mse(s, target);
    let naive: Scalar = (0..m)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .map(|(i, j)| (rec.value(s)[(i, j)] - ov[(i, j)]).powi(2))
        .sum::<Scalar>()
        / (m * n) as Scalar;
    assert!((rec.value(mse)[(0, 0)] - naive).abs() < 1e-12);
    let hub = rec.huber(s, target, 0.5);
    let naive_h: Scalar = (0..m)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .map(|(i, j)| {
            let e = (rec.value(s)[(i, j)] - ov[(i, j)]).abs();
            if e <= 0.5 {
                0.5 * e * e
            } else {
                0.5 * (e - 0.25)
            }
        })
        .sum::<Scalar>()
        / (m * n) as Scalar;
    assert!((rec.value(hub)[(0, 0)] - naive_h).abs() < 1e-12);
}

/// The kink guard sees every ReLU, fused or not: a pre-activation placed exactly on the
/// kink gives a margin of 0 for `relu`, `affine_relu` and `residual_relu`, and a check of
/// such a recording is reported as not kink-free.
#[test]
fn kink_guard_sees_fused_relus() {
    // x = [1, 2], w = [1, -0.5]^T, b = 0: x w = 0, right on the kink.
    let mut layout = ParamLayout::new();
    let (x, w, b, skip) = (
        layout.push(1, 2),
        layout.push(2, 1),
        layout.push(1, 1),
        layout.push(1, 1),
    );
    let mut p = Params::zeros(layout);
    p.slice_mut(x).copy_from_slice(&[1.0, 2.0]);
    p.slice_mut(w).copy_from_slice(&[1.0, -0.5]);
    p.slice_mut(skip).copy_from_slice(&[0.25]);
    let margin = |which: u8| {
        let mut tape = Tape::new();
        let mut rec = tape.record(&p);
        let (xv, wv, bv, sv) = (rec.param(x), rec.param(w), rec.param(b), rec.param(skip));
        let _ = match which {
            0 => {
                let z = rec.affine(xv, wv, bv);
                rec.relu(z)
            }
            1 => rec.affine_relu(xv, wv, bv),
            _ => rec.residual_relu(sv, xv, wv, bv),
        };
        rec.relu_margin()
    };
    assert_eq!(margin(0), 0.0, "unfused ReLU");
    assert_eq!(margin(1), 0.0, "affine_relu");
    // With the skip: 0.25 + 0 = 0.25 from the kink.
    assert_eq!(margin(2), 0.25, "residual_relu reads its skip");
    let report = GradCheck::default().run(&p, None, |rec| {
        let (xv, wv, bv) = (rec.param(x), rec.param(w), rec.param(b));
        let h = rec.affine_relu(xv, wv, bv);
        rec.sum(h)
    });
    assert!(!report.kink_free(), "{report:?}");
}

/// The report names the worst entry by tensor, row and column (tensors are
/// column-major), and a check over chosen entries reads only those.
#[test]
fn grad_check_reports_the_worst_entry() {
    let mut rng = Rng::seed_from_u64(23);
    let (p, ids) = normal_params(&[(2, 2), (3, 2)], &mut rng);
    let target = normal_mat(2, 2, &mut rng);
    let build = |rec: &mut Recorder<'_>| {
        let a = rec.param(ids[0]);
        let b = rec.param(ids[1]);
        let aa = rec.matmul_t(a, false, a, true);
        let c = rec.matmul_t(aa, false, b, true);
        let c = rec.matmul(c, b);
        mse_against(rec, c, &target)
    };
    // Flat entry 4 + 5 = 9 is tensor 1 (3 x 2), local index 5: row 2, column 1.
    let report = GradCheck::default().run(&p, Some(&[9]), build);
    assert_eq!(report.checked, 1);
    let worst = report.worst.expect("one entry checked");
    assert_eq!(
        (worst.tensor, worst.row, worst.col, worst.flat),
        (ids[1], 2, 1, 9)
    );
    assert!(report.worst_error < TOL, "{report:?}");
    assert!(report.kink_free());
    let all = GradCheck::default().run(&p, None, build);
    assert_eq!(all.checked, p.as_slice().len());
    assert!(all.worst_error < TOL, "{all:?}");
}

/// The binary cross-entropy of logits matches its definition, stays finite for large
/// logits and has the gradient `(sigmoid(z) - y) / n` checked by finite differences.
#[test]
fn bce_logits_value_and_gradient() {
    let mut rng = Rng::seed_from_u64(7);
    let (mut p, ids) = normal_params(&[(5, 1), (5, 1)], &mut rng);
    p.slice_mut(ids[1])
        .copy_from_slice(&[0.0, 1.0, 0.25, 1.0, 0.0]);
    let logits = p.slice(ids[0]).to_vec();
    let targets = p.slice(ids[1]).to_vec();
    let want: Scalar = logits
        .iter()
        .zip(&targets)
        .map(|(&z, &y)| {
            let q = 1.0 / (1.0 + (-z).exp());
            -(y * q.ln() + (1.0 - y) * (1.0 - q).ln())
        })
        .sum::<Scalar>()
        / 5.0;
    let mut tape = Tape::new();
    let got = {
        let mut rec = tape.record(&p);
        let z = rec.param(ids[0]);
        let y = rec.param(ids[1]);
        let l = rec.bce_logits(z, y);
        rec.value(l)[(0, 0)]
    };
    assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    let err = max_grad_error(
        &p,
        |rec| {
            let z = rec.param(ids[0]);
            let y = rec.param(ids[1]);
            rec.bce_logits(z, y)
        },
        None,
    )
    .expect("no relu");
    assert!(err < TOL, "bce gradient: {err}");
    // Large logits: no overflow, loss ~ |z| on the wrong side, ~0 on the right one.
    p.slice_mut(ids[0])
        .copy_from_slice(&[800.0, -800.0, 0.0, 800.0, -800.0]);
    let mut rec = tape.record(&p);
    let z = rec.param(ids[0]);
    let y = rec.param(ids[1]);
    let l = rec.bce_logits(z, y);
    let v = rec.value(l)[(0, 0)];
    assert!(v.is_finite(), "{v}");
}

/// The softmax cross-entropy of logits matches its definition, stays finite for large
/// logits and has the gradient `(softmax(z) - onehot(a)) / m` by finite differences.
#[test]
fn softmax_xent_value_and_gradient() {
    let mut rng = Rng::seed_from_u64(11);
    let (mut p, ids) = normal_params(&[(6, 3)], &mut rng);
    let actions = [0, 2, 1, 1, 0, 2];
    let z = p.slice(ids[0]).to_vec();
    let want: Scalar = actions
        .iter()
        .enumerate()
        .map(|(r, &a)| {
            let row: Vec<Scalar> = (0..3).map(|j| z[r + j * 6]).collect();
            let norm: Scalar = row.iter().map(|v| v.exp()).sum();
            -(row[a].exp() / norm).ln()
        })
        .sum::<Scalar>()
        / 6.0;
    let mut tape = Tape::new();
    let got = {
        let mut rec = tape.record(&p);
        let zv = rec.param(ids[0]);
        let l = rec.softmax_xent(zv, &actions);
        rec.value(l)[(0, 0)]
    };
    assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    let build = |rec: &mut Recorder<'_>| {
        let zv = rec.param(ids[0]);
        rec.softmax_xent(zv, &actions)
    };
    let err = max_grad_error(&p, build, None).expect("no relu");
    assert!(err < TOL, "softmax cross-entropy gradient: {err}");
    p.slice_mut(ids[0]).iter_mut().for_each(|v| *v *= 1000.0);
    let mut rec = tape.record(&p);
    let zv = rec.param(ids[0]);
    let l = rec.softmax_xent(zv, &actions);
    assert!(rec.value(l)[(0, 0)].is_finite());
}

/// The Gaussian negative log-likelihood matches its definition, has the gradients in
/// the means, the log-stds and the targets by finite differences, and none through a
/// log-std the clamp holds.
#[test]
fn gaussian_nll_value_and_gradient() {
    let mut rng = Rng::seed_from_u64(12);
    let (mut p, ids) = normal_params(&[(5, 4), (5, 2)], &mut rng);
    let (lo, hi) = (-3.0, 1.5);
    let out = p.slice(ids[0]).to_vec();
    let y = p.slice(ids[1]).to_vec();
    let want: Scalar = (0..5)
        .map(|r| {
            (0..2)
                .map(|j| {
                    let (mean, ls) = (out[r + j * 5], out[r + (2 + j) * 5].clamp(lo, hi));
                    let sd = ls.exp();
                    0.5 * ((y[r + j * 5] - mean) / sd).powi(2)
                        + ls
                        + 0.5 * (2.0 * std::f64::consts::PI).ln()
                })
                .sum::<Scalar>()
        })
        .sum::<Scalar>()
        / 5.0;
    let mut tape = Tape::new();
    let got = {
        let mut rec = tape.record(&p);
        let (o, t) = (rec.param(ids[0]), rec.param(ids[1]));
        let l = rec.gaussian_nll(o, t, (lo, hi));
        rec.value(l)[(0, 0)]
    };
    assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    let build = |rec: &mut Recorder<'_>| {
        let (o, t) = (rec.param(ids[0]), rec.param(ids[1]));
        rec.gaussian_nll(o, t, (lo, hi))
    };
    let err = max_grad_error(&p, build, None).expect("no relu");
    assert!(err < TOL, "Gaussian NLL gradient: {err}");
    // A log-std beyond the clamp gets no gradient.
    p.slice_mut(ids[0])[2 * 5] = 4.0;
    let mut grads = p.zeros_like();
    let mut rec = tape.record(&p);
    let (o, t) = (rec.param(ids[0]), rec.param(ids[1]));
    let l = rec.gaussian_nll(o, t, (lo, hi));
    rec.backward(l, &mut grads);
    assert_eq!(grads.slice(ids[0])[2 * 5], 0.0);
}
