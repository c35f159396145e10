//! FQE (docs/method.md §6): the stopping rule on constructed TD sequences, closed-form Q on a toy
//! chain, a behavior policy's value on its own data, and thread-count invariance.

use rand::{RngExt, SeedableRng};
use ssw::Scalar;
use ssw::data::{Dataset, Transition, collect};
use ssw::env::EnvId;
use ssw::ope::FqeFit;
use ssw::ope::{
    Decision, FqeConfig, FqeData, FqeEnsemble, FqeRule, KeepRule, StopReason, StopRule,
    StoppingRule, fqe_split,
};
use ssw::policy::fixtures::PolicyFixture;
use ssw::policy::rollout::mc_value;
use ssw::policy::{Policy, PolicyScratch, UniformRandom};
use ssw::scaling::FeatureScaler;
use ssw::seed::Rng;
use ssw::states::{Queries, States};

fn feed(rule: &mut StoppingRule, tds: &[Scalar]) -> Vec<Decision> {
    tds.iter().map(|&t| rule.observe(t)).collect()
}

#[test]
fn stopping_rule_on_constructed_sequences() {
    use Decision::{Continue as C, Stop};
    // Moving means of five: m5 = 1.0 (checks 1-5 all 1.0), m6 = 1.0 -> |diff| = 0 < tol:
    // the rule fires at check 6, the first it may.
    let mut r = StoppingRule::new(StopRule::Paper, 0.001, 100.0, 0.0);
    assert_eq!(
        feed(&mut r, &[1.0; 6]),
        vec![C, C, C, C, C, Stop(StopReason::Converged)]
    );
    // Falling TD: m5 = 3, m6 = 2 (diff 1), m7 = 1 ... never within tol while falling by 1.
    let mut r = StoppingRule::new(StopRule::Paper, 0.5, 100.0, 0.0);
    let falling = [5.0, 4.0, 3.0, 2.0, 1.0, 0.0, -1.0];
    assert!(feed(&mut r, &falling).iter().all(|d| *d == C));
    // A plateau after the fall: checks 8..12 equal; m12 - m11 = (0.5 - x) / 5 ...
    let mut r = StoppingRule::new(StopRule::Paper, 0.01, 100.0, 0.0);
    let seq = [3.0, 2.0, 1.0, 0.9, 0.8, 0.75, 0.74, 0.74, 0.74, 0.74];
    let d = feed(&mut r, &seq);
    // m9 = (0.8+0.75+0.74+0.74+0.74)/5 = 0.754, m8 = (0.9+0.8+0.75+0.74+0.74)/5 = 0.786,
    // m10 = (0.75+0.74*4)/5 = 0.742: |m10 - m9| = 0.012 >= 0.01, so still running at 10.
    assert!(d.iter().all(|x| *x == C), "{d:?}");
    assert_eq!(r.observe(0.74), Stop(StopReason::Converged)); // m11 = 0.74, diff 0.002
    assert_eq!(r.best_check(), Some(6)); // first 0.74 (strictly lower than later ties)
    // Divergence: non-finite, or above 100x the best so far, stops at once.
    let mut r = StoppingRule::new(StopRule::Paper, 0.001, 100.0, 0.0);
    assert_eq!(
        feed(&mut r, &[1.0, 0.5, 49.0, 50.1]),
        vec![C, C, C, Stop(StopReason::Diverged)]
    );
    let mut r = StoppingRule::new(StopRule::None, 0.001, 100.0, 0.0);
    assert_eq!(r.observe(Scalar::NAN), Stop(StopReason::Diverged));
    // The floor: from a best TD of 1e-4, a TD of 0.5 is noise under a 0.01 floor
    // (limit 100 x 0.01 = 1) but divergence without it (limit 0.01).
    let mut r = StoppingRule::new(StopRule::None, 0.001, 100.0, 0.01);
    assert_eq!(
        feed(&mut r, &[1e-4, 0.5, 1.01]),
        vec![C, C, Stop(StopReason::Diverged)]
    );
    let mut r = StoppingRule::new(StopRule::None, 0.001, 100.0, 0.0);
    assert_eq!(
        feed(&mut r, &[1e-4, 0.5]),
        vec![C, Stop(StopReason::Diverged)]
    );
    // Rule `none` never converges.
    let mut r = StoppingRule::new(StopRule::None, 0.001, 100.0, 0.0);
    assert!(feed(&mut r, &[1.0; 50]).iter().all(|d| *d == C));
}

/// A 10-step chain: state t in [0, 10], every action moves to t + 1 with reward -1, the
/// step into t = 10 is terminal. Q(t, a) = -(1 - gamma^(10 - t)) / (1 - gamma).
fn chain(episodes: usize) -> Dataset {
    let len = 10;
    let mut d = Dataset::new(1);
    for e in 0..episodes {
        for t in 0..len {
            let a = (e + t) % 2;
            d.push(Transition {
                episode: e,
                t,
                state: &[t as Scalar],
                action: a,
                reward: -1.0,
                next_state: &[(t + 1) as Scalar],
                terminated: t == len - 1,
            });
        }
    }
    d
}

#[test]
fn fqe_recovers_closed_form_q_on_a_chain() {
    let scaler = FeatureScaler::new(vec![0.0], vec![10.0]).unwrap();
    let policy = UniformRandom { n_actions: 2 };
    let data = chain(40);
    let (train, val) = fqe_split(&data, 5).unwrap();
    let (train, val) = (
        FqeData::new(&train, &scaler, &policy).unwrap(),
        FqeData::new(&val, &scaler, &policy).unwrap(),
    );
    let cfg = FqeConfig {
        max_steps: 8000,
        rule: StopRule::None,
        ..FqeConfig::default()
    };
    let ens = FqeEnsemble::fit(
        &FqeFit {
            train: &train,
            val: &val,
            config: &cfg.check().unwrap(),
            seed: 1,
            identity: "chain",
        },
        &scaler,
        2,
    )
    .unwrap();
    let states = States::from_flat(1, (0..20).map(|i| (i / 2) as Scalar).collect()).unwrap();
    let actions: Vec<usize> = (0..20).map(|i| i % 2).collect();
    let q = ens
        .predict(Queries::new(&states, &actions).unwrap())
        .unwrap();
    let mut worst: Scalar = 0.0;
    for i in 0..20 {
        let t = (i / 2) as i32;
        let truth = -(1.0 - (0.99 as Scalar).powi(10 - t)) / 0.01;
        for k in 0..2 {
            worst = worst.max((q.get(k, i) - truth).abs());
        }
    }
    // Measured 4e-4 (8000 steps, 2 members); the bound leaves room for other seeds.
    eprintln!("chain: max |Q - Q*| = {worst}");
    assert!(worst < 0.05, "max error {worst}");
    for m in &ens.members {
        assert_eq!(m.reason, StopReason::Capped);
        assert_eq!(m.td_curve.len(), 16);
    }
}

fn fixture(env: EnvId, role: &str) -> PolicyFixture {
    let path = format!(
        "{}/fixtures/policies/{env}/{role}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    PolicyFixture::load(std::path::Path::new(&path)).unwrap()
}

/// FQE of the behavior policy b1 on 200 episodes of its own data: the mean over 300
/// reset states of `V(s0) = sum_a pi(a | s0) Q(s0, a)` against the Monte Carlo value.
///
/// Tolerance 2.0: measured error 0.92 (FQE -79.89 vs MC -80.81, `cargo test --test fqe --
/// --nocapture`). Its sources are FQE's approximation from 180 training episodes (a
/// prototype of the method saw 0.9 at 75k steps) and the Monte Carlo value's own standard error
/// of ~0.4 (1000 episodes, return sd ~12). At 15k steps instead of 40k the error was 7.0
/// (values had not propagated: 150 target syncs leave gamma^150 = 0.22 of the initial
/// bias), so the bound does catch under-trained FQE.
#[test]
fn fqe_recovers_a_behavior_policy_value_on_its_own_data() {
    let env = EnvId::MountainCar.env();
    let b1 = fixture(EnvId::MountainCar, "b1");
    let data = collect(env, &b1.policy, 200, 7, "test/fqe-data").unwrap();
    let (train, val) = fqe_split(&data, 20).unwrap();
    let scaler = env.scaler().unwrap();
    let (train, val) = (
        FqeData::new(&train, &scaler, &b1.policy).unwrap(),
        FqeData::new(&val, &scaler, &b1.policy).unwrap(),
    );
    let cfg = FqeConfig {
        max_steps: 40_000,
        rule: StopRule::None,
        ..FqeConfig::default()
    };
    let ens = FqeEnsemble::fit(
        &FqeFit {
            train: &train,
            val: &val,
            config: &cfg.check().unwrap(),
            seed: 3,
            identity: "b1-own",
        },
        &scaler,
        2,
    )
    .unwrap();
    let mut rng = Rng::seed_from_u64(5);
    let n = 300;
    let mut starts = States::new(3);
    let mut s = [0.0; 3];
    for _ in 0..n {
        env.reset(&mut rng, &mut s);
        for _ in 0..3 {
            starts.push(&s);
        }
    }
    let actions: Vec<usize> = (0..3 * n).map(|i| i % 3).collect();
    let q = ens
        .predict(Queries::new(&starts, &actions).unwrap())
        .unwrap();
    let mut probs = vec![0.0; 3 * n * 3];
    b1.policy
        .probabilities(starts.view(), &mut PolicyScratch::default(), &mut probs)
        .unwrap();
    let mut v_hat = 0.0;
    for i in 0..n {
        for a in 0..3 {
            let row = 3 * i + a;
            let med = 0.5 * (q.get(0, row) + q.get(1, row));
            v_hat += probs[row * 3 + a] * med;
        }
    }
    v_hat /= n as Scalar;
    let truth = mc_value(env, &b1.policy, 1000, 0.99, 11, "test/fqe-truth").unwrap();
    eprintln!("b1 own data: FQE {v_hat:.3} vs MC {truth:.3}");
    assert!((v_hat - truth).abs() < 2.0, "FQE {v_hat} vs MC {truth}");
}

#[test]
fn fqe_ensembles_are_identical_for_any_thread_count() {
    let scaler = FeatureScaler::new(vec![0.0], vec![10.0]).unwrap();
    let policy = UniformRandom { n_actions: 2 };
    let (train, val) = fqe_split(&chain(12), 3).unwrap();
    let (train, val) = (
        FqeData::new(&train, &scaler, &policy).unwrap(),
        FqeData::new(&val, &scaler, &policy).unwrap(),
    );
    let cfg = FqeConfig {
        max_steps: 1500,
        check_every: 100,
        ..FqeConfig::default()
    };
    let fit = || {
        FqeEnsemble::fit(
            &FqeFit {
                train: &train,
                val: &val,
                config: &cfg.check().unwrap(),
                seed: 2,
                identity: "threads",
            },
            &scaler,
            3,
        )
        .unwrap()
    };
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let a = pool(1).install(fit);
    let b = pool(2).install(fit);
    assert_eq!(a, b);
    let states = States::from_flat(1, vec![0.0, 1.0, 2.0, 3.0]).unwrap();
    let queries = Queries::new(&states, &[0, 1, 0, 1]).unwrap();
    let (pa, pb) = (a.predict(queries).unwrap(), b.predict(queries).unwrap());
    assert_eq!(pa, pb);
    assert_ne!(a.members[0], a.members[1], "members must differ by seed");
    assert!(
        FqeEnsemble::fit(
            &FqeFit {
                train: &train,
                val: &val,
                config: &cfg.check().unwrap(),
                seed: 2,
                identity: "one"
            },
            &scaler,
            1
        )
        .is_err()
    );
    assert!(fqe_split(&chain(3), 3).is_err());
}

/// One training run followed by both rules gives, for each, exactly the member a
/// separate fit with that rule gives; the members (and the ensemble fit) match per
/// member, and the no-rule member trains the whole budget.
#[test]
fn one_run_with_two_rules_equals_two_separate_fits() {
    let scaler = FeatureScaler::new(vec![0.0], vec![10.0]).unwrap();
    let policy = UniformRandom { n_actions: 2 };
    let (train, val) = fqe_split(&chain(12), 3).unwrap();
    let (train, val) = (
        FqeData::new(&train, &scaler, &policy).unwrap(),
        FqeData::new(&val, &scaler, &policy).unwrap(),
    );
    let cfg = FqeConfig {
        max_steps: 4000,
        check_every: 100,
        tol: 0.01,
        keep: KeepRule::RelativeTd,
        ..FqeConfig::default()
    };
    let none = FqeConfig {
        rule: StopRule::None,
        ..cfg.clone()
    };
    let ens = FqeEnsemble::fit(
        &FqeFit {
            train: &train,
            val: &val,
            config: &cfg.check().unwrap(),
            seed: 9,
            identity: "rules",
        },
        &scaler,
        2,
    )
    .unwrap();
    let ens_none = FqeEnsemble::fit(
        &FqeFit {
            train: &train,
            val: &val,
            config: &none.check().unwrap(),
            seed: 9,
            identity: "rules",
        },
        &scaler,
        2,
    )
    .unwrap();
    let lowest = FqeConfig {
        keep: KeepRule::LowestTd,
        ..cfg.clone()
    };

    let ens_lowest = FqeEnsemble::fit(
        &FqeFit {
            train: &train,
            val: &val,
            config: &lowest.check().unwrap(),
            seed: 9,
            identity: "rules",
        },
        &scaler,
        2,
    )
    .unwrap();
    let rule = |stop, keep| FqeRule { stop, keep };
    for k in 0..2 {
        let both = FqeEnsemble::fit_member_rules(
            &FqeFit {
                train: &train,
                val: &val,
                config: &cfg.check().unwrap(),
                seed: 9,
                identity: "rules",
            },
            &[
                rule(StopRule::Paper, cfg.keep),
                rule(StopRule::None, cfg.keep),
                rule(StopRule::Paper, KeepRule::LowestTd),
            ],
            k,
        )
        .unwrap();
        assert_eq!(both[0], ens.members[k]);
        assert_eq!(both[1], ens_none.members[k]);
        assert_eq!(both[2], ens_lowest.members[k]);
        assert_eq!(both[1].stopped_at, 4000);
        assert_eq!(both[1].reason, StopReason::Capped);
    }
    assert!(
        ens.members
            .iter()
            .all(|m| m.reason == StopReason::Converged && m.stopped_at < 4000),
        "the paper rule should stop early on this chain: {:?}",
        ens.members
            .iter()
            .map(|m| (m.reason, m.stopped_at))
            .collect::<Vec<_>>()
    );
}

/// A member whose TD diverges keeps its lowest-TD network from before the divergence,
/// whatever its keep rule: with a divergence factor of 1.5 and no floor, a near-perfect
/// fit's noise (a TD 50% above the lowest so far) counts as divergence.
#[test]
fn a_diverged_member_keeps_its_lowest_td_network_whatever_the_keep_rule() {
    let scaler = FeatureScaler::new(vec![0.0], vec![10.0]).unwrap();
    let policy = UniformRandom { n_actions: 2 };
    let (train, val) = fqe_split(&chain(20), 3).unwrap();
    let (train, val) = (
        FqeData::new(&train, &scaler, &policy).unwrap(),
        FqeData::new(&val, &scaler, &policy).unwrap(),
    );
    let cfg = FqeConfig {
        max_steps: 20_000,
        check_every: 100,
        rule: StopRule::None,
        diverge_factor: 1.5,
        diverge_floor: 0.0,
        ..FqeConfig::default()
    };
    let fit = FqeFit {
        train: &train,
        val: &val,
        config: &cfg.check().unwrap(),
        seed: 5,
        identity: "diverge",
    };
    let keeps = [
        KeepRule::LowestTd,
        KeepRule::Last,
        KeepRule::RelativeTd,
        KeepRule::Within { factor: 1.5 },
    ];
    let rules: Vec<FqeRule> = keeps
        .iter()
        .map(|&keep| FqeRule {
            stop: cfg.rule,
            keep,
        })
        .collect();
    let members = FqeEnsemble::fit_member_rules(&fit, &rules, 0).unwrap();
    assert_eq!(
        members[0].reason,
        StopReason::Diverged,
        "{:?}",
        members[0].td_curve
    );
    let curve = &members[0].td_curve;
    let lowest = curve[..curve.len() - 1]
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| (i + 1) * cfg.check_every)
        .unwrap();
    // The last check before the divergence is not the lowest, so `last` alone would
    // have kept another network.
    assert!(
        lowest < (curve.len() - 1) * cfg.check_every,
        "lowest at {lowest} of {curve:?}"
    );
    for m in &members {
        assert_eq!(m.reason, StopReason::Diverged);
        assert_eq!(m.kept_step, lowest, "kept step of a diverged member");
        assert_eq!(m.net, members[0].net);
    }
}

/// Keep rules by name on the command line: every rule round-trips, and a bad name or a
/// factor below 1 is an error naming the field.
#[test]
fn keep_rules_parse_by_name_and_reject_bad_ones() {
    for rule in [
        KeepRule::LowestTd,
        KeepRule::Last,
        KeepRule::RelativeTd,
        KeepRule::Within { factor: 1.5 },
        KeepRule::RelativeWithin { factor: 2.0 },
    ] {
        assert_eq!(rule.name().parse::<KeepRule>().unwrap(), rule);
    }
    for bad in [
        "best",
        "within:",
        "within:0.5",
        "relative_within:x",
        "within:inf",
    ] {
        let err = bad.parse::<KeepRule>().unwrap_err().to_string();
        assert!(
            err.contains("fqe.keep") && err.contains(bad),
            "{bad}: {err}"
        );
    }
    let cfg = FqeConfig {
        keep: KeepRule::Within { factor: 0.9 },
        ..FqeConfig::default()
    };
    assert!(cfg.check().is_err());
    // lowest_td is not written and an absent rule reads as lowest_td, so configurations
    // from before the option read back, and serialize, as they did; others round-trip.
    let old = FqeConfig {
        keep: KeepRule::LowestTd,
        ..FqeConfig::default()
    };
    let text = serde_json::to_string(&old).unwrap();
    assert!(!text.contains("keep"), "{text}");
    assert_eq!(serde_json::from_str::<FqeConfig>(&text).unwrap(), old);
    let text = serde_json::to_string(&FqeConfig::default()).unwrap();
    assert!(text.contains("relative_within"), "{text}");
    assert_eq!(
        serde_json::from_str::<FqeConfig>(&text).unwrap(),
        FqeConfig::default()
    );
}

/// A 100-step chain (reward -1 per step) observed with noise: `t + N(0, 2^2)`, states and
/// next states drawn apart, 100 episodes. The noise makes a network's held-out TD grow
/// with the values it has propagated, so the lowest TD is an early, under-propagated
/// network's: FQE keeping it is off by more than half at the chain's start, while the
/// default keep rule (the latest check within 1.15x of the lowest relative TD) and the
/// network at the stop recover the start's value within 5%, from the same training run.
#[test]
fn the_default_keep_rule_recovers_a_noisy_long_chain_that_lowest_td_does_not() {
    let len = 100;
    let mut rng = ssw::seed::stream(7, "noisy-chain");
    let mut noise = || -> Scalar {
        let (u, v): (Scalar, Scalar) = (rng.random(), rng.random());
        2.0 * (-2.0 * (1.0 - u).ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    };
    let mut data = Dataset::new(1);
    for e in 0..100 {
        let mut obs = noise();
        for t in 0..len {
            let next = (t + 1) as Scalar + noise();
            data.push(Transition {
                episode: e,
                t,
                state: &[obs.clamp(-30.0, 130.0)],
                action: (e + t) % 2,
                reward: -1.0,
                next_state: &[next.clamp(-30.0, 130.0)],
                terminated: t == len - 1,
            });
            obs = next;
        }
    }
    let scaler = FeatureScaler::new(vec![-30.0], vec![130.0]).unwrap();
    let policy = UniformRandom { n_actions: 2 };
    let (train, val) = fqe_split(&data, 5).unwrap();
    let (train, val) = (
        FqeData::new(&train, &scaler, &policy).unwrap(),
        FqeData::new(&val, &scaler, &policy).unwrap(),
    );
    let cfg = FqeConfig {
        max_steps: 40_000,
        ..FqeConfig::default()
    };
    let fit = FqeFit {
        train: &train,
        val: &val,
        config: &cfg.check().unwrap(),
        seed: 3,
        identity: "long-chain",
    };
    let keeps = [KeepRule::LowestTd, KeepRule::Last, KeepRule::default()];
    let rules: Vec<FqeRule> = keeps
        .iter()
        .map(|&keep| FqeRule {
            stop: cfg.rule,
            keep,
        })
        .collect();
    let members: Vec<Vec<_>> = (0..2)
        .map(|k| FqeEnsemble::fit_member_rules(&fit, &rules, k).unwrap())
        .collect();
    let states = States::from_flat(1, vec![0.0, 0.0]).unwrap();
    let start = Queries::new(&states, &[0, 1]).unwrap();
    let truth = -(1.0 - (0.99 as Scalar).powi(len as i32)) / 0.01;
    let error = |r: usize| {
        let ens = FqeEnsemble::from_members(
            scaler.clone(),
            members.iter().map(|m| m[r].clone()).collect(),
        )
        .unwrap();
        let q = ens.predict(start).unwrap();
        let mean = (0..2)
            .flat_map(|k| (0..2).map(move |i| (k, i)))
            .map(|(k, i)| q.get(k, i))
            .sum::<Scalar>()
            / 4.0;
        ((mean - truth) / truth).abs()
    };
    let errors: Vec<Scalar> = (0..keeps.len()).map(error).collect();
    assert!(errors[0] > 0.5, "lowest TD: relative errors {errors:?}");
    assert!(errors[1] < 0.05, "last: relative errors {errors:?}");
    assert!(errors[2] < 0.05, "default: relative errors {errors:?}");
}
