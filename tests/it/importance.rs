//! The importance-sampling family on a small tabular MDP with known propensities: each
//! estimator against an independent direct computation on a fixed log, unbiasedness of IS
//! and PDIS over 500 logs, DR and WDR exact with the exact Q, and the weights' identities
//! as QuickCheck properties.

#![allow(clippy::needless_range_loop)] // parallel arrays indexed together read clearer

use quickcheck::TestResult;
use rand::{RngExt, SeedableRng};
use ssw::Scalar;
use ssw::ope::{DrTerms, IsEstimator, IsLog};

use crate::common;

const GAMMA: Scalar = 0.9;
/// Steps before the time limit.
const HORIZON: usize = 4;
const STATES: usize = 3;
/// State 2 is terminal.
const TERMINAL: usize = 2;

/// Deterministic dynamics: from state `s` action `a` leads to `NEXT[s][a]` and pays
/// `REWARD[s][a]`.
const NEXT: [[usize; 2]; 2] = [[1, 0], [2, 0]];
const REWARD: [[Scalar; 2]; 2] = [[1.0, 0.0], [5.0, -1.0]];
/// `pi(a = 1 | s)` of the behavior and the evaluated policy.
const BEHAVIOR: [Scalar; 2] = [0.5, 0.3];
const TARGET: [Scalar; 2] = [0.2, 0.8];

fn prob(p: &[Scalar; 2], s: usize, a: usize) -> Scalar {
    if a == 1 { p[s] } else { 1.0 - p[s] }
}

/// `Q_t(s, a)` of the evaluated policy with `HORIZON - t` steps left, by backward
/// induction (0 at the terminal state and past the horizon).
fn exact_q() -> Vec<[[Scalar; 2]; STATES]> {
    let mut q = vec![[[0.0; 2]; STATES]; HORIZON + 1];
    for t in (0..HORIZON).rev() {
        for s in 0..TERMINAL {
            for a in 0..2 {
                let s2 = NEXT[s][a];
                let v2 = if s2 == TERMINAL {
                    0.0
                } else {
                    (0..2).map(|b| prob(&TARGET, s2, b) * q[t + 1][s2][b]).sum()
                };
                q[t][s][a] = REWARD[s][a] + GAMMA * v2;
            }
        }
    }
    q
}

fn exact_v(q: &[[[Scalar; 2]; STATES]], t: usize, s: usize) -> Scalar {
    (0..2).map(|a| prob(&TARGET, s, a) * q[t][s][a]).sum()
}

/// One logged step: (t, state, action, reward).
type Step = (usize, usize, usize, Scalar);

/// `n` episodes of the behavior from state 0.
fn log(n: usize, seed: u64) -> Vec<Vec<Step>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let (mut s, mut steps) = (0, Vec::new());
            for t in 0..HORIZON {
                let a = usize::from(rng.random::<Scalar>() < BEHAVIOR[s]);
                steps.push((t, s, a, REWARD[s][a]));
                s = NEXT[s][a];
                if s == TERMINAL {
                    break;
                }
            }
            steps
        })
        .collect()
}

fn is_log(episodes: &[Vec<Step>]) -> IsLog {
    let (mut rewards, mut ratios, mut starts) = (Vec::new(), Vec::new(), Vec::new());
    for e in episodes {
        starts.push(rewards.len());
        for &(_, s, a, r) in e {
            rewards.push(r);
            ratios.push(prob(&TARGET, s, a) / prob(&BEHAVIOR, s, a));
        }
    }
    IsLog::new(rewards, ratios, &starts, GAMMA).unwrap()
}

/// Per step, the exact `Q_t(s_t, a_t)` and `V_t(s_t)`.
fn exact_terms(episodes: &[Vec<Step>]) -> (Vec<Scalar>, Vec<Scalar>) {
    let q = exact_q();
    let steps = episodes.iter().flatten();
    (
        steps.clone().map(|&(t, s, a, _)| q[t][s][a]).collect(),
        steps.map(|&(t, s, _, _)| exact_v(&q, t, s)).collect(),
    )
}

/// The product of episode `e`'s ratios over its steps `0..=t` (held past its end).
fn rho(e: &[Step], t: usize) -> Scalar {
    e.iter()
        .take(t + 1)
        .map(|&(_, s, a, _)| prob(&TARGET, s, a) / prob(&BEHAVIOR, s, a))
        .product()
}

/// Every estimator computed straight from its definition (docs/method.md §19), with
/// the exact Q for DR and WDR.
fn direct(episodes: &[Vec<Step>], which: IsEstimator) -> Scalar {
    let q = exact_q();
    let n = episodes.len() as Scalar;
    let ret =
        |e: &[Step]| -> Scalar { e.iter().map(|&(t, _, _, r)| GAMMA.powi(t as i32) * r).sum() };
    let last = |e: &[Step]| rho(e, e.len() - 1);
    match which {
        IsEstimator::Is => episodes.iter().map(|e| last(e) * ret(e)).sum::<Scalar>() / n,
        IsEstimator::Wis => {
            episodes.iter().map(|e| last(e) * ret(e)).sum::<Scalar>()
                / episodes.iter().map(|e| last(e)).sum::<Scalar>()
        }
        IsEstimator::Pdis => {
            episodes
                .iter()
                .map(|e| {
                    e.iter()
                        .map(|&(t, _, _, r)| GAMMA.powi(t as i32) * rho(e, t) * r)
                        .sum::<Scalar>()
                })
                .sum::<Scalar>()
                / n
        }
        IsEstimator::Wpdis | IsEstimator::Dr | IsEstimator::Wdr => {
            let weighted = which != IsEstimator::Dr;
            let dr = which != IsEstimator::Wpdis;
            let mut total = 0.0;
            for t in 0..HORIZON {
                let norm = |t: Option<usize>| -> Scalar {
                    match (weighted, t) {
                        (false, _) | (true, None) => n,
                        (true, Some(t)) => episodes.iter().map(|e| rho(e, t)).sum(),
                    }
                };
                let w = |e: &[Step], t: Option<usize>| t.map_or(1.0, |t| rho(e, t)) / norm(t);
                for e in episodes {
                    let Some(&(_, s, a, r)) = e.get(t) else {
                        continue;
                    };
                    let before = t.checked_sub(1);
                    let mut term = w(e, Some(t)) * r;
                    if dr {
                        term += -w(e, Some(t)) * q[t][s][a] + w(e, before) * exact_v(&q, t, s);
                    }
                    total += GAMMA.powi(t as i32) * term;
                }
            }
            total
        }
    }
}

#[test]
fn every_estimator_equals_its_direct_computation_on_a_fixed_log() {
    let episodes = log(60, 1);
    let l = is_log(&episodes);
    let (q, v) = exact_terms(&episodes);
    let terms = DrTerms { q: &q, v: &v };
    for which in IsEstimator::ALL {
        let got = l.estimate(which, Some(terms)).unwrap();
        let want = direct(&episodes, which);
        assert!(
            (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
            "{which:?}: {got} against {want}"
        );
    }
    let w: Vec<Scalar> = episodes.iter().map(|e| rho(e, e.len() - 1)).collect();
    let ess = w.iter().sum::<Scalar>().powi(2) / w.iter().map(|x| x * x).sum::<Scalar>();
    assert!((l.effective_sample_size() - ess).abs() < 1e-9);
    assert!(l.effective_sample_size() < 60.0 && l.effective_sample_size() > 1.0);
}

#[test]
fn is_and_pdis_are_unbiased_and_dr_with_the_exact_q_is_exact_on_every_log() {
    let truth = exact_v(&exact_q(), 0, 0);
    let mut values: Vec<[Scalar; 2]> = Vec::new();
    for seed in 0..500 {
        let episodes = log(20, 1000 + seed);
        let l = is_log(&episodes);
        let (q, v) = exact_terms(&episodes);
        let terms = Some(DrTerms { q: &q, v: &v });
        for which in [IsEstimator::Dr, IsEstimator::Wdr] {
            let got = l.estimate(which, terms).unwrap();
            assert!(
                (got - truth).abs() < 1e-12,
                "{which:?} on log {seed}: {got} against {truth}"
            );
        }
        values.push([
            l.estimate(IsEstimator::Is, None).unwrap(),
            l.estimate(IsEstimator::Pdis, None).unwrap(),
        ]);
    }
    for k in 0..2 {
        let xs: Vec<Scalar> = values.iter().map(|v| v[k]).collect();
        let mean = xs.iter().sum::<Scalar>() / 500.0;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<Scalar>() / 499.0).sqrt();
        let half = 2.576 * sd / 500f64.sqrt();
        assert!(
            (mean - truth).abs() <= half,
            "estimator {k}: {mean} +- {half} against {truth}"
        );
        // Not a vacuous interval: the estimates do vary from log to log.
        assert!(sd > 0.05, "{sd}");
    }
}

/// Random episodes from QuickCheck's numbers: lengths 1 to 4, rewards in [-5, 5], ratios
/// in (0, 4].
fn arbitrary_log(raw: &[(u8, i8, u8)]) -> Option<(Vec<Scalar>, Vec<Scalar>, Vec<usize>)> {
    if raw.is_empty() {
        return None;
    }
    let (mut rewards, mut ratios, mut starts) = (Vec::new(), Vec::new(), Vec::new());
    for (i, &(len, r, w)) in raw.iter().enumerate() {
        if i % 4 == 0 || starts.is_empty() {
            starts.push(rewards.len());
        }
        for k in 0..=(len % 2) {
            rewards.push(Scalar::from(r) / 25.6 + k as Scalar);
            ratios.push((Scalar::from(w) + 1.0) / 64.0);
        }
    }
    Some((rewards, ratios, starts))
}

fn prop_behavior_equal_to_target_is_the_mean_return(raw: Vec<(u8, i8, u8)>) -> TestResult {
    let Some((rewards, _, starts)) = arbitrary_log(&raw) else {
        return TestResult::discard();
    };
    let ones = vec![1.0; rewards.len()];
    let l = IsLog::new(rewards.clone(), ones, &starts, GAMMA).unwrap();
    let mut bounds = starts.clone();
    bounds.push(rewards.len());
    let mean = bounds
        .windows(2)
        .map(|b| {
            (b[0]..b[1])
                .map(|r| GAMMA.powi((r - b[0]) as i32) * rewards[r])
                .sum::<Scalar>()
        })
        .sum::<Scalar>()
        / starts.len() as Scalar;
    let all = [
        IsEstimator::Is,
        IsEstimator::Wis,
        IsEstimator::Pdis,
        IsEstimator::Wpdis,
    ];
    TestResult::from_bool(
        all.iter()
            .all(|&w| (l.estimate(w, None).unwrap() - mean).abs() < 1e-9 * (1.0 + mean.abs()))
            && (l.effective_sample_size() - starts.len() as Scalar).abs() < 1e-9,
    )
}

fn prop_weighting_ignores_a_common_scale(raw: Vec<(u8, i8, u8)>, scale: u8) -> TestResult {
    let Some((rewards, ratios, starts)) = arbitrary_log(&raw) else {
        return TestResult::discard();
    };
    let c = (Scalar::from(scale) + 1.0) / 16.0;
    // Every episode's first ratio times c: every cumulative weight times c.
    let mut scaled = ratios.clone();
    for &s in &starts {
        scaled[s] *= c;
    }
    let a = IsLog::new(rewards.clone(), ratios, &starts, GAMMA).unwrap();
    let b = IsLog::new(rewards, scaled, &starts, GAMMA).unwrap();
    let close = |x: Scalar, y: Scalar| (x - y).abs() <= 1e-9 * (1.0 + x.abs().max(y.abs()));
    let est = |l: &IsLog, w| l.estimate(w, None).unwrap();
    TestResult::from_bool(
        close(est(&a, IsEstimator::Wis), est(&b, IsEstimator::Wis))
            && close(est(&a, IsEstimator::Wpdis), est(&b, IsEstimator::Wpdis))
            && close(c * est(&a, IsEstimator::Is), est(&b, IsEstimator::Is))
            && close(c * est(&a, IsEstimator::Pdis), est(&b, IsEstimator::Pdis))
            && close(a.effective_sample_size(), b.effective_sample_size()),
    )
}

#[test]
fn the_weights_identities_hold() {
    common::qc(300).quickcheck(
        prop_behavior_equal_to_target_is_the_mean_return as fn(Vec<(u8, i8, u8)>) -> TestResult,
    );
    common::qc(300).quickcheck(
        prop_weighting_ignores_a_common_scale as fn(Vec<(u8, i8, u8)>, u8) -> TestResult,
    );
}

/// The behavior estimated instead of given (docs/method.md §20): a softmax behavior model
/// fitted to the fixed log's states (one-hot) and actions recovers the empirical action
/// frequencies, and the estimates with its propensities move from those with the true
/// ones by the amounts printed (`--nocapture`) and bounded here.
#[test]
fn an_estimated_behavior_moves_the_estimates_by_a_measured_amount() {
    use ssw::policy::behavior::{BehaviorConfig, BehaviorModel, LoggedActions};
    use ssw::states::States;
    let episodes = log(60, 1);
    let steps: Vec<Step> = episodes.iter().flatten().copied().collect();
    let onehot = |s: usize| {
        [
            Scalar::from(u8::from(s == 0)),
            Scalar::from(u8::from(s == 1)),
        ]
    };
    let states = States::from_flat(
        2,
        steps.iter().flat_map(|&(_, s, _, _)| onehot(s)).collect(),
    )
    .unwrap();
    let actions: Vec<usize> = steps.iter().map(|&(_, _, a, _)| a).collect();
    let scaler = ssw::scaling::FeatureScaler::new(vec![0.0; 2], vec![1.0; 2]).unwrap();
    let model = BehaviorModel::fit(
        scaler,
        (
            (&states, LoggedActions::Indices(&actions, 2)),
            (&states, LoggedActions::Indices(&actions, 2)),
        ),
        &BehaviorConfig::default(),
        &mut <ssw::seed::Rng as rand::SeedableRng>::seed_from_u64(3),
    )
    .unwrap();
    let lp = model
        .log_probs(&states, LoggedActions::Indices(&actions, 2))
        .unwrap();
    // The model's pi(a = 1 | s) against the log's frequency of a = 1 in s.
    for s in 0..TERMINAL {
        let rows: Vec<usize> = (0..steps.len()).filter(|&i| steps[i].1 == s).collect();
        let freq =
            rows.iter().filter(|&&i| actions[i] == 1).count() as Scalar / rows.len() as Scalar;
        let i = rows[0];
        let p1 = if actions[i] == 1 {
            lp[i].exp()
        } else {
            1.0 - lp[i].exp()
        };
        assert!(
            (p1 - freq).abs() < 0.02,
            "state {s}: model {p1} against frequency {freq}"
        );
    }
    let report = model.report();
    assert!(
        report.val_log_likelihood > report.baseline_log_likelihood - 1e-9,
        "{report:?}"
    );
    let (mut rewards, mut ratios, mut starts) = (Vec::new(), Vec::new(), Vec::new());
    let mut row = 0;
    for e in &episodes {
        starts.push(rewards.len());
        for &(_, s, a, r) in e {
            rewards.push(r);
            ratios.push(prob(&TARGET, s, a) / lp[row].exp());
            row += 1;
        }
    }
    let estimated = IsLog::new(rewards, ratios, &starts, GAMMA).unwrap();
    let given = is_log(&episodes);
    let (q, v) = exact_terms(&episodes);
    let terms = Some(DrTerms { q: &q, v: &v });
    for which in IsEstimator::ALL {
        let (a, b) = (
            given.estimate(which, terms).unwrap(),
            estimated.estimate(which, terms).unwrap(),
        );
        println!(
            "{which:?}: given {a:.4}, estimated {b:.4}, moved {:+.4}",
            b - a
        );
        assert!(
            (a - b).abs() < 0.25 * (1.0 + a.abs()),
            "{which:?}: {a} against {b}"
        );
    }
}
