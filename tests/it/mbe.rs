//! Model-based evaluation (docs/method.md §7): held-out one-step accuracy, rollout mechanics and
//! thread-count invariance.

use ssw::Scalar;
use ssw::data::collect;
use ssw::env::{EnvId, Task};
use ssw::ope::mbe::{RewardFit, RewardNets};
use ssw::ope::{FittedMbe, MbeFit};
use ssw::ope::{
    MbeConfig, MbeEnsemble, MbePredictions, RewardModel, RolloutRequest, Termination, mbe_split,
};
use ssw::policy::Policy;
use ssw::policy::fixtures::PolicyFixture;
use ssw::seed::Streams;
use ssw::states::{Queries, States};

/// `ens`'s predictions from `(states, actions)` under `policy`, recording `record` steps.
fn predict(
    ens: &MbeEnsemble,
    task: &dyn Task,
    policy: &(dyn Policy + 'static),
    states: &States,
    actions: &[usize],
    (gamma, seed, label): (Scalar, u64, &str),
    record: usize,
) -> ssw::Result<MbePredictions> {
    ens.predict(&RolloutRequest {
        task,
        policy,
        queries: Queries::new(states, actions)?,
        gamma,
        streams: Streams::new(seed, label),
        record,
        chunk: 0,
        visit_every: 0,
    })
}

fn fixture(env: EnvId, role: &str) -> PolicyFixture {
    let path = format!(
        "{}/fixtures/policies/{env}/{role}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    PolicyFixture::load(std::path::Path::new(&path)).unwrap()
}

fn small() -> MbeConfig {
    MbeConfig {
        max_steps: 6000,
        check_every: 500,
        ..MbeConfig::default()
    }
}

/// One-step accuracy on held-out episodes, against the trivial predictors: "no change"
/// for the transition (whose MSE is the mean squared scaled step) and "the mean reward"
/// for the paper's `(s, a)` reward net (whose MSE is the reward variance).
///
/// Measured at 6000 steps (`cargo test --test mbe -- --nocapture`): transition MSE
/// 9.7e-5 against a baseline of 7.7e-4 (0.125x, still falling), reward MSE 0.29 against
/// 0.97 (0.30x). Bounds: 0.2x and 0.5x. Without standardized targets the transition
/// error plateaued at 0.4x, which this bound rejects.
#[test]
fn one_step_predictions_beat_trivial_baselines_on_held_out_data() {
    let env = EnvId::TwoDWorld.env();
    let b2 = fixture(EnvId::TwoDWorld, "b2");
    let data = collect(env, &b2.policy, 100, 4, "test/mbe-data").unwrap();
    let (train, val) = mbe_split(&data, 0.1, 4).unwrap();
    assert_eq!(val.episode_count(), 10);
    // Member 0 of each reward model: a member's fit depends only on its own streams, so
    // a second member would check the same bounds on another draw at the cost of a fit.
    let first_member = |config: &MbeConfig| {
        MbeEnsemble::fit_member(
            &MbeFit {
                train: &train,
                val: &val,
                task: env,
                config: &config.check().unwrap(),
                seed: 1,
                identity: "mbe-test",
            },
            0,
        )
        .unwrap()
    };
    let literal = first_member(&MbeConfig {
        reward_model: RewardModel::StateAction,
        ..small()
    });
    let scaler = env.scaler().unwrap();
    let mut baseline_t = 0.0;
    for i in 0..val.len() {
        for j in 0..4 {
            let dz = scaler.scale(j, val.next_state(i)[j]) - scaler.scale(j, val.state(i)[j]);
            baseline_t += dz * dz;
        }
    }
    baseline_t /= (val.len() * 4) as Scalar;
    let mean_r = val.rewards.iter().sum::<Scalar>() / val.len() as Scalar;
    let baseline_r = val
        .rewards
        .iter()
        .map(|r| (r - mean_r).powi(2))
        .sum::<Scalar>()
        / val.len() as Scalar;
    let RewardNets::StateAction(RewardFit::Net(net)) = &literal.reward else {
        panic!("the state_action model fits one net")
    };
    // The transition record is in standardized units: convert back to scaled ones.
    let r = net.record.best_val;
    let tr = &literal.transition;
    let t = tr.record.best_val * tr.delta_scale.iter().map(|s| s * s).sum::<Scalar>() / 4.0;
    eprintln!(
        "transition MSE {t:.3e} (baseline {baseline_t:.3e}), reward MSE {r:.4} (baseline {baseline_r:.4})"
    );
    assert!(
        t < 0.2 * baseline_t,
        "transition {t} vs baseline {baseline_t}"
    );
    assert!(r < 0.5 * baseline_r, "reward {r} vs baseline {baseline_r}");
    assert_eq!((net.min, net.max), (-2.0, 10.0));
    assert_eq!(literal.step_reward_max, -1.0);
    // The termination-aware model on the same data: the same transition nets (the
    // reward model has its own stream), a step net clamped to the non-goal rewards, and
    // for the goal entries, which all pay +10, that value (no net).
    let aware = first_member(&small());
    assert_eq!(
        aware.transition, literal.transition,
        "transition nets are shared"
    );
    let RewardNets::TerminationAware {
        step: RewardFit::Net(step),
        goal,
    } = &aware.reward
    else {
        panic!("the default model is termination-aware, with a step net")
    };
    assert_eq!((step.min, step.max), (-2.0, -1.0));
    match goal {
        Some(RewardFit::Fixed { value, count }) => assert!(*value == 10.0 && *count > 32),
        other => panic!("the goal entries all pay +10: {other:?}"),
    }
}

#[test]
fn rollouts_follow_the_known_structure() {
    let env = EnvId::MountainCar.env();
    let b1 = fixture(EnvId::MountainCar, "b1");
    let e1 = fixture(EnvId::MountainCar, "e1");
    let data = collect(env, &b1.policy, 30, 2, "test/mbe-mc").unwrap();
    let (train, val) = mbe_split(&data, 0.2, 2).unwrap();
    let cfg = MbeConfig {
        max_steps: 1500,
        check_every: 500,
        ..MbeConfig::default()
    };
    let ens = MbeEnsemble::fit(
        &MbeFit {
            train: &train,
            val: &val,
            task: env,
            config: &cfg.check().unwrap(),
            seed: 3,
            identity: "mbe-mc",
        },
        2,
    )
    .unwrap();
    // From t = 299 exactly one step remains; rewards are clamped to [-1, -1].
    let states = States::from_rows(
        3,
        &[[-0.5, 0.0, 299.0], [-0.5, 0.0, 298.0], [-0.5, 0.0, 300.0]],
    )
    .unwrap();
    let p = predict(
        &ens,
        env,
        &e1.policy,
        &states,
        &[0, 2, 1],
        (0.99, 0, "q"),
        0,
    )
    .unwrap();
    for k in 0..2 {
        assert_eq!(p.q.get(k, 0), -1.0);
        assert_eq!(p.q.get(k, 1), -1.0 - 0.99);
        assert_eq!(p.q.get(k, 2), 0.0, "a terminal start has value 0");
        assert!((0.0..=1.0).contains(&p.diagnostics[k].clamped_share));
    }
    assert!(
        predict(
            &ens,
            env,
            &e1.policy,
            &states,
            &[0, 3, 1],
            (0.99, 0, "q"),
            0
        )
        .is_err()
    );
}

#[test]
fn mbe_ensembles_are_identical_for_any_thread_count() {
    let env = EnvId::TwoDWorld.env();
    let b1 = fixture(EnvId::TwoDWorld, "b1");
    let e1 = fixture(EnvId::TwoDWorld, "e1");
    let data = collect(env, &b1.policy, 20, 9, "test/mbe-threads").unwrap();
    let (train, val) = mbe_split(&data, 0.2, 9).unwrap();
    let states = data
        .states
        .select(&(0..40).map(|i| i * 7).collect::<Vec<_>>());
    let actions: Vec<usize> = (0..40).map(|i| i % 9).collect();
    // The known goal, and a termination learned from the data (its rollouts draw from
    // per-query streams, docs/method.md §7a).
    for termination in [Termination::Declared, Termination::Learned] {
        let cfg = MbeConfig {
            max_steps: 400,
            check_every: 100,
            termination,
            ..MbeConfig::default()
        };
        thread_invariance(&cfg, (&train, &val), (&states, &actions), (&b1, &e1));
    }
    assert!(mbe_split(&data, 0.0, 1).is_err());
}

/// Fits an ensemble and predicts with it (with and without recorded paths) on 1 and on 2
/// threads: everything identical.
fn thread_invariance(
    cfg: &MbeConfig,
    (train, val): (&ssw::data::Dataset, &ssw::data::Dataset),
    (states, actions): (&States, &[usize]),
    (b1, e1): (&PolicyFixture, &PolicyFixture),
) {
    let env = EnvId::TwoDWorld.env();
    let run = || {
        let ens = MbeEnsemble::fit(
            &MbeFit {
                train,
                val,
                task: env,
                config: &cfg.check().unwrap(),
                seed: 5,
                identity: "mbe-threads",
            },
            3,
        )
        .unwrap();
        let p = predict(&ens, env, &b1.policy, states, actions, (0.99, 1, "p"), 0).unwrap();
        let g = predict(&ens, env, &e1.policy, states, actions, (0.99, 1, "g"), 3).unwrap();
        (ens, p, g)
    };
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let a = pool(1).install(run);
    let b = pool(2).install(run);
    assert_eq!(a, b);
    for m in &a.0.members {
        assert_eq!(m.ends.kind(), cfg.termination);
    }
}

/// The recorded partial rollouts (docs/method.md §10) come from the same rollouts as `Q_MB`: the
/// returns are unchanged by recording, `CR_t + gamma^t tail_t` rebuilds `Q_MB(s, a)`,
/// each tail equals a fresh rollout from the recorded state (deterministic policy), and
/// rollouts that end inside the horizon keep their return.
#[test]
fn recorded_partial_rollouts_agree_with_fresh_rollouts() {
    let env = EnvId::TwoDWorld.env();
    let b2 = fixture(EnvId::TwoDWorld, "b2");
    let e1 = fixture(EnvId::TwoDWorld, "e1");
    let data = collect(env, &b2.policy, 30, 5, "test/mbe-rec").unwrap();
    let (train, val) = mbe_split(&data, 0.2, 5).unwrap();
    let cfg = MbeConfig {
        max_steps: 1000,
        check_every: 500,
        ..MbeConfig::default()
    };
    let ens = MbeEnsemble::fit(
        &MbeFit {
            train: &train,
            val: &val,
            task: env,
            config: &cfg.check().unwrap(),
            seed: 6,
            identity: "mbe-rec",
        },
        2,
    )
    .unwrap();
    let (gamma, k): (Scalar, usize) = (0.99, 7);
    // Ordinary starts, one three steps before the horizon, and a terminal one.
    let mut states = data
        .states
        .select(&(0..12).map(|i| i * 7).collect::<Vec<_>>());
    states.push(&[1.0, 1.0, 0.0, 0.0, 297.0]);
    states.push(&[1.0, 1.0, 0.0, 0.0, 300.0]);
    let actions: Vec<usize> = (0..states.len()).map(|i| i % 9).collect();
    let plain = predict(&ens, env, &e1.policy, &states, &actions, (gamma, 0, "q"), 0).unwrap();
    let rec = predict(&ens, env, &e1.policy, &states, &actions, (gamma, 0, "q"), k).unwrap();
    assert_eq!(plain.q, rec.q, "recording must not change the returns");
    assert!(plain.paths.is_empty());
    for (m, paths) in rec.paths.iter().enumerate() {
        assert_eq!(paths.len(), states.len());
        for (i, p) in paths.iter().enumerate() {
            let q = rec.q.get(m, i);
            assert_eq!(p.discounted_rewards.len(), k);
            assert_eq!(p.states.len(), p.actions.len());
            assert_eq!(p.states.len(), p.tails.len());
            match p.ended_at {
                Some(tau) => {
                    assert_eq!(p.states.len(), tau - 1);
                    assert!((p.discounted_rewards[k - 1] - q).abs() < 1e-9);
                }
                None => assert_eq!(p.states.len(), k),
            }
            for (t, tail) in p.tails.iter().enumerate() {
                let t1 = t + 1;
                let rebuilt = p.discounted_rewards[t1 - 1] + gamma.powi(t1 as i32) * tail;
                assert!(
                    (rebuilt - q).abs() < 1e-9 * (1.0 + q.abs()),
                    "{rebuilt} vs {q}"
                );
                let one = p.states.select(&[t]);
                let fresh = ens.members[m]
                    .rollouts(&RolloutRequest {
                        task: env,
                        policy: &e1.policy as &dyn Policy,
                        queries: Queries::new(&one, &p.actions[t..=t]).unwrap(),
                        gamma,
                        streams: Streams::new(0, "fresh"),
                        record: 0,
                        chunk: 0,
                        visit_every: 0,
                    })
                    .unwrap()
                    .q[0];
                assert!(
                    (fresh - tail).abs() < 1e-9 * (1.0 + tail.abs()),
                    "{fresh} vs {tail}"
                );
            }
        }
        // Three steps before the horizon: ends at step 3; a terminal start at step 1.
        assert_eq!(paths[12].ended_at, Some(3));
        assert_eq!(paths[13].ended_at, Some(1));
        assert_eq!(paths[13].discounted_rewards, vec![0.0; k]);
    }
}

/// Both reward models' ensembles share their transition nets, so `predict_shared` and
/// `mb_prediction_sets` roll each member out once for both: every result must be bit for
/// bit what each ensemble gives alone (here under b1, whose epsilon-greedy actions draw
/// from the rollout streams). Ensembles with other transition nets cannot share
/// (`predict_shared` refuses) and `mb_prediction_sets` then rolls each out alone.
#[test]
fn shared_rollouts_give_each_reward_models_own_predictions() {
    use ssw::estimate::{ModelPredictionRequest, QuerySets, mb_prediction_set, mb_prediction_sets};
    use ssw::progress::Silent;
    let env = EnvId::TwoDWorld.env();
    let b2 = fixture(EnvId::TwoDWorld, "b2");
    let b1 = fixture(EnvId::TwoDWorld, "b1");
    let data = collect(env, &b2.policy, 30, 8, "test/mbe-shared").unwrap();
    let (train, val) = mbe_split(&data, 0.2, 8).unwrap();
    let aware_cfg = MbeConfig {
        max_steps: 1000,
        check_every: 500,
        ..MbeConfig::default()
    };
    let literal_cfg = MbeConfig {
        reward_model: RewardModel::StateAction,
        ..aware_cfg.clone()
    };
    let aware = MbeEnsemble::fit(
        &MbeFit {
            train: &train,
            val: &val,
            task: env,
            config: &aware_cfg.check().unwrap(),
            seed: 9,
            identity: "mbe-sh",
        },
        2,
    )
    .unwrap();
    let literal = MbeEnsemble::fit(
        &MbeFit {
            train: &train,
            val: &val,
            task: env,
            config: &literal_cfg.check().unwrap(),
            seed: 9,
            identity: "mbe-sh",
        },
        2,
    )
    .unwrap();
    let other = MbeEnsemble::fit(
        &MbeFit {
            train: &train,
            val: &val,
            task: env,
            config: &literal_cfg.check().unwrap(),
            seed: 10,
            identity: "mbe-sh",
        },
        2,
    )
    .unwrap();
    assert!(aware.shares_transitions(&[&literal]));
    assert!(!aware.shares_transitions(&[&other]));
    let tuples = data.draw(15, 8, "test/mbe-shared/tuples");
    let reference = train.draw(10, 8, "test/mbe-shared/reference");
    let values = data.draw(4, 8, "test/mbe-shared/values");
    let request = RolloutRequest {
        task: env,
        policy: &b1.policy as &dyn Policy,
        queries: tuples.queries(),
        gamma: 0.99,
        streams: Streams::new(3, "shared"),
        record: 4,
        chunk: 0,
        visit_every: 0,
    };
    let both = aware.predict_shared(&[&literal], &request).unwrap();
    assert_eq!(both.len(), 2);
    assert_eq!(both[0], aware.predict(&request).unwrap());
    assert_eq!(both[1], literal.predict(&request).unwrap());
    assert_ne!(
        both[0].q, both[1].q,
        "the reward models differ on these rollouts"
    );
    assert!(aware.predict_shared(&[&other], &request).is_err());
    // Keeping the rollouts' states every 3 steps changes nothing else, and keeps each
    // live rollout's state at steps 3, 6, ...: at most one per query per visit.
    let visiting = RolloutRequest {
        visit_every: 3,
        ..request
    };
    let seen = aware.predict(&visiting).unwrap();
    let plain = aware.predict(&request).unwrap();
    assert_eq!(seen.q, plain.q);
    assert_eq!(seen.steps, plain.steps);
    assert!(plain.visited.iter().all(|v| v.is_empty()));
    for (v, steps) in seen.visited.iter().zip(&seen.steps) {
        // A rollout that took `n` steps is live after steps 3, 6, ... below `n`.
        let want: usize = steps.iter().map(|&n| n.saturating_sub(1) / 3).sum();
        assert_eq!(v.len(), want);
    }

    let (aware, literal, other) = (
        FittedMbe::F64(aware),
        FittedMbe::F64(literal),
        FittedMbe::F64(other),
    );
    let model_request = |ensemble| ModelPredictionRequest {
        task: env,
        ensemble,
        policy: &b1.policy as &dyn Policy,
        sets: QuerySets {
            tuples: tuples.queries(),
            reference: reference.queries(),
            values: values.queries(),
        },
        gamma: 0.99,
        k_max: 3,
        streams: Streams::new(4, "shared/sets"),
        progress: &Silent,
        chunk: 0,
        visit_every: 0,
    };
    for variant in [&literal, &other] {
        let sets = mb_prediction_sets(&model_request(&aware), &[variant]).unwrap();
        assert_eq!(sets.len(), 2);
        assert_eq!(sets[0], mb_prediction_set(&model_request(&aware)).unwrap());
        assert_eq!(sets[1], mb_prediction_set(&model_request(variant)).unwrap());
    }
}

/// A member's networks fitted one by one (as `evaluate` fits them, each its own parallel
/// unit) equal the member fitted in one go, for every termination rule: each network
/// draws from its own stream of the member's.
#[test]
fn a_member_fitted_net_by_net_equals_the_member_fitted_in_one_go() {
    use ssw::nn::Precision;
    use ssw::ope::{FittedMbeMember, FittedNet, MemberNet};
    let env = EnvId::MountainCar.env();
    let b1 = fixture(EnvId::MountainCar, "b1");
    let data = collect(env, &b1.policy, 12, 2, "test/mbe-nets").unwrap();
    let (train, val) = mbe_split(&data, 0.2, 2).unwrap();
    for rule in [
        Termination::Declared,
        Termination::Learned,
        Termination::None,
    ] {
        let cfg = MbeConfig {
            max_steps: 200,
            check_every: 100,
            termination: rule,
            ..MbeConfig::default()
        }
        .check()
        .unwrap();
        let fit = MbeFit {
            train: &train,
            val: &val,
            task: env,
            config: &cfg,
            seed: 5,
            identity: "mbe-nets",
        };
        for precision in [Precision::F64, Precision::F32] {
            let one_go = FittedMbeMember::fit(precision, &fit, 1).unwrap();
            let nets = MemberNet::of(cfg.reward_model, rule)
                .into_iter()
                .map(|net| fit.with_member(1, |mf| FittedNet::fit(net, precision, mf)))
                .collect::<ssw::Result<Vec<_>>>()
                .unwrap();
            let by_net = FittedMbeMember::from_nets(nets, rule, &train, env).unwrap();
            assert_eq!(one_go, by_net, "{rule} in {precision:?}");
        }
        // Networks that do not match the rule are refused.
        let transition_only = vec![fit.with_member(0, |mf| {
            FittedNet::fit(MemberNet::Transition, Precision::F64, mf).unwrap()
        })];
        assert!(FittedMbeMember::from_nets(transition_only, rule, &train, env).is_err());
    }
}

/// A request with a `chunk` rolls out in chunks of equal size side by side: each query's
/// return, steps and recorded path are bit for bit those of the same query in a request
/// of just its chunk's queries in one batch, and the counts add up (under the greedy
/// e1, whose rollouts draw nothing, so a query's result does not depend on its stream's
/// number); against the whole request in one batch, the same up to rounding under e1 and
/// under the epsilon-greedy b1.
#[test]
fn rollouts_in_chunks_equal_their_chunks_rolled_out_alone() {
    let env = EnvId::TwoDWorld.env();
    let b2 = fixture(EnvId::TwoDWorld, "b2");
    let e1 = fixture(EnvId::TwoDWorld, "e1");
    let data = collect(env, &b2.policy, 30, 5, "test/mbe-chunks").unwrap();
    let (train, val) = mbe_split(&data, 0.2, 5).unwrap();
    let cfg = MbeConfig {
        max_steps: 300,
        check_every: 100,
        ..MbeConfig::default()
    };
    let fit = MbeFit {
        train: &train,
        val: &val,
        task: env,
        config: &cfg.check().unwrap(),
        seed: 6,
        identity: "mbe-chunks",
    };
    let ensemble = MbeEnsemble::fit(&fit, 2).unwrap();
    let member = &ensemble.members[0];
    // At most 100 queries a chunk, of equal size: 11 chunks, 10 of 99 queries and one
    // of 95.
    let (n, size) = (1085, 99);
    let rows: Vec<usize> = (0..n).map(|i| (i * 13) % data.len()).collect();
    let states = data.states.select(&rows);
    let actions: Vec<usize> = (0..n).map(|i| i % 9).collect();
    let b1 = fixture(EnvId::TwoDWorld, "b1");
    let run_under = |policy: &(dyn Policy + 'static), states: &States, actions: &[usize], chunk| {
        member
            .rollouts(&RolloutRequest {
                task: env,
                policy,
                queries: Queries::new(states, actions).unwrap(),
                gamma: 0.99,
                streams: Streams::new(0, "chunks"),
                record: 3,
                chunk,
                visit_every: 0,
            })
            .unwrap()
    };
    let run =
        |states: &States, actions: &[usize], chunk| run_under(&e1.policy, states, actions, chunk);
    let all = run(&states, &actions, 100);
    assert_eq!(all.q.len(), n);
    let (mut predicted, mut horizon_ends) = (0, 0);
    for lo in (0..n).step_by(size) {
        let part: Vec<usize> = (lo..n.min(lo + size)).collect();
        let acts: Vec<usize> = part.iter().map(|&i| actions[i]).collect();
        let one = run(&states.select(&part), &acts, 0);
        for (j, &i) in part.iter().enumerate() {
            assert_eq!(all.q[i].to_bits(), one.q[j].to_bits(), "query {i}");
            assert_eq!(all.steps[i], one.steps[j], "query {i}");
            assert_eq!(all.paths[i], one.paths[j], "query {i}");
        }
        predicted += one.predicted_rewards;
        horizon_ends += one.horizon_ends;
    }
    assert_eq!(
        (all.predicted_rewards, all.horizon_ends),
        (predicted, horizon_ends)
    );
    // The same request without chunks: the same returns up to rounding; and so under b1,
    // whose epsilon-greedy actions draw from each query's stream, which a chunk must
    // number by the query's place in the whole request.
    let few: Vec<usize> = (0..300).collect();
    let (few_states, few_actions) = (states.select(&few), &actions[..300]);
    for (policy, states, actions) in [
        (&e1.policy, &states, &actions[..]),
        (&b1.policy, &few_states, few_actions),
    ] {
        let whole = run_under(policy, states, actions, 0);
        let chunked = run_under(policy, states, actions, 100);
        // The chunks are the request's, not the pool's: one thread gives the same bits.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let alone = pool.install(|| run_under(policy, states, actions, 100));
        assert_eq!(alone, chunked);
        assert_eq!(whole.steps, chunked.steps);
        for (a, b) in whole.q.iter().zip(&chunked.q) {
            assert!((a - b).abs() <= 1e-9 * (1.0 + a.abs()), "{a} vs {b}");
        }
    }
}
