//! The peers SSW is compared with: OPERA's weights equal the closed form on hand-worked
//! two- and three-estimator cases, are invariant to a duplicate estimator (the paper's
//! property) and to the resample scale, and put everything on an estimator that never
//! moves; bad shapes and values are errors. BVFT picks the true Q among wrong ones on a
//! tabular chain where it is exactly representable, wherever it is listed.
// The chain's tables are indexed by state and action, as in the equations.
#![allow(clippy::needless_range_loop)]

use ssw::combine::opera::{OperaSolve, opera_weights, solve_weights};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn opera_two_estimators_match_the_closed_form() {
    // A = [[a, c], [c, b]]: alpha_0 = (b - c) / (a + b - 2c).
    for (a, b, c) in [
        (4.0, 1.0, 0.0),
        (2.0, 3.0, 1.0),
        (1.0, 1.0, -0.5),
        (5.0, 2.0, 2.5),
    ] {
        let (alpha, solve) = solve_weights(&[a, c, c, b], 2).unwrap();
        let want = (b - c) / (a + b - 2.0 * c);
        assert!(
            close(alpha[0], want) && close(alpha[1], 1.0 - want),
            "{a} {b} {c}: {alpha:?}"
        );
        assert_eq!(solve, OperaSolve::Inverse);
    }
    // c > b: the weight on the first estimator is negative (signs are unconstrained).
    let (alpha, _) = solve_weights(&[5.0, 2.5, 2.5, 2.0], 2).unwrap();
    assert!(alpha[0] < 0.0 && close(alpha[0] + alpha[1], 1.0));
}

#[test]
fn opera_three_estimators_match_the_closed_form() {
    // A = [[2, 1, 0], [1, 2, 1], [0, 1, 2]]: A^-1 = [[3, -2, 1], [-2, 4, -2], [1, -2, 3]] / 4,
    // A^-1 1 = (2, 0, 2) / 4, so alpha = (1/2, 0, 1/2).
    let (alpha, _) = solve_weights(&[2.0, 1.0, 0.0, 1.0, 2.0, 1.0, 0.0, 1.0, 2.0], 3).unwrap();
    for (got, want) in alpha.iter().zip([0.5, 0.0, 0.5]) {
        assert!(close(*got, want), "{alpha:?}");
    }
    // From bootstrap estimates with orthogonal deviations: A = diag(1, 2, 4), so alpha is
    // proportional to (1, 1/2, 1/4) = (4, 2, 1) / 7.
    let r = 2f64.sqrt();
    let full = [10.0, 20.0, 30.0];
    let boot = vec![
        vec![11.0, 9.0, 11.0, 9.0],
        vec![20.0 + r, 20.0 + r, 20.0 - r, 20.0 - r],
        vec![32.0, 28.0, 28.0, 32.0],
    ];
    let w = opera_weights(&full, &boot, 1.0).unwrap();
    for (got, want) in w.alpha.iter().zip([4.0 / 7.0, 2.0 / 7.0, 1.0 / 7.0]) {
        assert!(close(*got, want), "{:?}", w.alpha);
    }
    assert!(close(w.mse[0], 1.0) && close(w.mse[4], 2.0) && close(w.mse[8], 4.0));
    assert!(close(w.apply(&full), (40.0 + 40.0 + 30.0) / 7.0));
    // alpha^T A alpha = 1 / (1^T A^-1 1) = 1 / (1 + 1/2 + 1/4).
    assert!(close(w.combined_mse, 4.0 / 7.0));
    // A smaller resample scales A, not the weights.
    let half = opera_weights(&full, &boot, 0.5).unwrap();
    assert_eq!(half.alpha.len(), 3);
    for (a, b) in half.alpha.iter().zip(&w.alpha) {
        assert!(close(*a, *b));
    }
    assert!(close(half.combined_mse, 0.5 * w.combined_mse));
}

#[test]
fn opera_is_invariant_to_a_duplicate_estimator() {
    let full = vec![1.0, 4.0, -2.0];
    let boot = vec![
        vec![1.5, 0.2, 1.1, 0.7, 1.9],
        vec![4.9, 3.1, 4.4, 3.0, 4.2],
        vec![-2.0, -1.2, -2.9, -2.2, -1.0],
    ];
    let base = opera_weights(&full, &boot, 1.0).unwrap();
    let value = base.apply(&full);
    for dup in 0..3 {
        let mut f2 = full.clone();
        let mut b2 = boot.clone();
        f2.push(full[dup]);
        b2.push(boot[dup].clone());
        let w = opera_weights(&f2, &b2, 1.0).unwrap();
        assert_eq!(w.solve, OperaSolve::PseudoInverse);
        assert!(close(w.apply(&f2), value), "duplicate of {dup}");
        assert!(close(w.alpha[dup] + w.alpha[3], base.alpha[dup]));
        assert!(close(w.combined_mse, base.combined_mse));
    }
}

#[test]
fn opera_puts_everything_on_an_estimator_that_never_moves() {
    let w = opera_weights(
        &[3.0, 5.0],
        &[vec![3.0, 3.0, 3.0], vec![4.0, 6.0, 5.5]],
        1.0,
    )
    .unwrap();
    assert_eq!(w.solve, OperaSolve::NullSpace);
    assert!(
        close(w.alpha[0], 1.0) && close(w.alpha[1], 0.0),
        "{:?}",
        w.alpha
    );
    assert!(close(w.combined_mse, 0.0));
    // Nothing moves at all: equal weights.
    let w = opera_weights(&[1.0, 2.0], &[vec![1.0], vec![2.0]], 1.0).unwrap();
    assert!(close(w.alpha[0], 0.5) && close(w.alpha[1], 0.5));
}

#[test]
fn opera_rejects_bad_shapes_and_values() {
    let ok = vec![vec![1.0, 2.0], vec![3.0, 4.0]];
    let msg = |r: ssw::Result<ssw::combine::OperaWeights>| r.unwrap_err().to_string();
    assert!(msg(opera_weights(&[], &[], 1.0)).contains("no estimator"));
    assert!(msg(opera_weights(&[1.0], &ok, 1.0)).contains("1 estimators"));
    assert!(msg(opera_weights(&[1.0, 2.0], &[vec![], vec![]], 1.0)).contains("no bootstrap"));
    assert!(
        msg(opera_weights(
            &[1.0, 2.0],
            &[vec![1.0, 2.0], vec![3.0]],
            1.0
        ))
        .contains("estimator 1")
    );
    assert!(
        msg(opera_weights(
            &[1.0, 2.0],
            &[vec![1.0, f64::NAN], vec![3.0, 4.0]],
            1.0
        ))
        .contains("bootstrap estimate 1 of estimator 0")
    );
    assert!(msg(opera_weights(&[f64::INFINITY, 2.0], &ok, 1.0)).contains("full-data"));
    assert!(msg(opera_weights(&[1.0, 2.0], &ok, 0.0)).contains("resample_fraction"));
    assert!(solve_weights(&[1.0, 2.0, 3.0], 2).is_err());
}

use quickcheck::TestResult;
use rand::RngExt;
use ssw::combine::{BvftConfig, BvftData, bvft};

use crate::common;

/// A six-state chain: action 0 moves right, action 1 stays; entering state 5 pays 1 and
/// ends the episode. The evaluated policy moves right with probability 0.7.
const GAMMA: f64 = 0.9;
const RIGHT: f64 = 0.7;

/// Every (state, action) of states 0..5 once: (s, a, reward, next state, done).
fn chain_data() -> Vec<(usize, usize, f64, usize, bool)> {
    let mut data = Vec::new();
    for s in 0..5 {
        for a in 0..2 {
            let next = if a == 0 { s + 1 } else { s };
            data.push((s, a, if next == 5 { 1.0 } else { 0.0 }, next, next == 5));
        }
    }
    data
}

/// Q^pi of the chain (`q[s][a]`), by iterating its Bellman equation to a fixed point.
fn chain_q(gamma: f64) -> Vec<[f64; 2]> {
    let mut q = vec![[0.0; 2]; 6];
    for _ in 0..2000 {
        let v: Vec<f64> = q
            .iter()
            .map(|r| RIGHT * r[0] + (1.0 - RIGHT) * r[1])
            .collect();
        for s in 0..5 {
            for a in 0..2 {
                let next = if a == 0 { s + 1 } else { s };
                q[s][a] = if next == 5 { 1.0 } else { gamma * v[next] };
            }
        }
    }
    q
}

/// Each candidate's values on the chain's data: `(q, next value)` rows.
fn candidate_rows(candidates: &[Vec<[f64; 2]>]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let data = chain_data();
    let q = candidates
        .iter()
        .map(|c| data.iter().map(|&(s, a, ..)| c[s][a]).collect())
        .collect();
    let next = candidates
        .iter()
        .map(|c| {
            data.iter()
                .map(|&(_, _, _, n, _)| RIGHT * c[n][0] + (1.0 - RIGHT) * c[n][1])
                .collect()
        })
        .collect();
    (q, next)
}

fn select(candidates: &[Vec<[f64; 2]>]) -> ssw::combine::BvftSelection {
    let data = chain_data();
    let (q, next) = candidate_rows(candidates);
    let rewards: Vec<f64> = data.iter().map(|t| t.2).collect();
    let done: Vec<bool> = data.iter().map(|t| t.4).collect();
    let input = BvftData {
        q: &q,
        next_value: &next,
        rewards: &rewards,
        done: &done,
        gamma: GAMMA,
    };
    bvft(&input, &BvftConfig::default().check().unwrap()).unwrap()
}

#[test]
fn bvft_picks_the_true_q_on_a_tabular_chain() {
    let truth = chain_q(GAMMA);
    let mut bumped = truth.clone();
    bumped[2][0] += 0.3;
    let scaled: Vec<[f64; 2]> = truth.iter().map(|r| [1.1 * r[0], 1.1 * r[1]]).collect();
    let wrong_gamma = chain_q(0.8);
    let constant = vec![[0.5; 2]; 6];
    // A max-backup Q (what a control variant would target) is not this policy's Q.
    let greedy = {
        let mut q = vec![[0.0f64; 2]; 6];
        for _ in 0..2000 {
            for s in (0..5).rev() {
                for a in 0..2 {
                    let next = if a == 0 { s + 1 } else { s };
                    q[s][a] = if next == 5 {
                        1.0
                    } else {
                        GAMMA * q[next][0].max(q[next][1])
                    };
                }
            }
        }
        q
    };
    for place in 0..6 {
        let mut candidates = vec![
            bumped.clone(),
            scaled.clone(),
            wrong_gamma.clone(),
            constant.clone(),
            greedy.clone(),
        ];
        candidates.insert(place, truth.clone());
        let pick = select(&candidates);
        assert_eq!(pick.selected, place, "scores {:?}", pick.scores);
        assert_eq!(pick.scores.len(), 6);
    }
}

fn bvft_random_property(seed: u64, place: u8, sigma: u8) -> TestResult {
    let truth = chain_q(GAMMA);
    let mut rng = ssw::seed::stream(seed, "bvft-chain");
    let sigma = 0.05 + 0.01 * (sigma % 20) as f64;
    let mut candidates: Vec<Vec<[f64; 2]>> = (0..4)
        .map(|_| {
            truth
                .iter()
                .map(|r| {
                    let mut noisy = *r;
                    for v in &mut noisy {
                        *v += sigma * (2.0 * rng.random::<f64>() - 1.0) * 1.7;
                    }
                    noisy
                })
                .collect()
        })
        .collect();
    let place = place as usize % 5;
    candidates.insert(place, truth);
    let pick = select(&candidates);
    if pick.selected == place {
        TestResult::passed()
    } else {
        TestResult::error(format!(
            "seed {seed}: picked {} over {place}: {:?}",
            pick.selected, pick.scores
        ))
    }
}

#[test]
fn bvft_picks_the_true_q_among_random_perturbations() {
    common::qc(200).quickcheck(bvft_random_property as fn(u64, u8, u8) -> TestResult);
}

#[test]
fn bvft_rejects_bad_shapes_and_settings() {
    let q = vec![vec![1.0, 2.0]];
    let next = vec![vec![1.0, 2.0]];
    let rewards = [0.0, 1.0];
    let done = [false, true];
    let data = |q: &[Vec<f64>], next: &[Vec<f64>], r: &[f64], d: &[bool], gamma: f64| {
        let input = BvftData {
            q,
            next_value: next,
            rewards: r,
            done: d,
            gamma,
        };
        bvft(&input, &BvftConfig::default().check().unwrap())
            .map(|s| s.selected)
            .unwrap_err()
            .to_string()
    };
    assert!(data(&[], &[], &rewards, &done, 0.9).contains("at least one candidate"));
    assert!(data(&q, &[], &rewards, &done, 0.9).contains("next values"));
    assert!(data(&q, &next, &rewards, &[false], 0.9).contains("done"));
    assert!(data(&[vec![1.0]], &next, &rewards, &done, 0.9).contains("q of candidate 0"));
    assert!(data(&[vec![1.0, f64::NAN]], &next, &rewards, &done, 0.9).contains("transition 1"));
    assert!(data(&q, &next, &[0.0, f64::INFINITY], &done, 0.9).contains("reward of transition 1"));
    assert!(data(&q, &next, &rewards, &done, 1.5).contains("gamma"));
    for bad in [
        BvftConfig {
            resolutions: vec![],
            penalty: 1.0,
        },
        BvftConfig {
            resolutions: vec![0.0],
            penalty: 1.0,
        },
        BvftConfig {
            resolutions: vec![0.1],
            penalty: -1.0,
        },
    ] {
        assert!(bad.check().is_err());
    }
    // One candidate, constant: selected, no panic.
    let flat = vec![vec![0.5, 0.5]];
    let input = BvftData {
        q: &flat,
        next_value: &flat,
        rewards: &rewards,
        done: &done,
        gamma: 0.9,
    };
    assert_eq!(
        bvft(&input, &BvftConfig::default().check().unwrap())
            .unwrap()
            .selected,
        0
    );
}
