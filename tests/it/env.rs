//! The environments of docs/method.md §2: Mountain Car against Gymnasium's own recordings, and
//! 2DWorld's clamps, walls, penalty map, goal, horizon and action layout.
#![allow(clippy::needless_range_loop)] // parallel arrays indexed together read clearer

use rand::SeedableRng;
use ssw::Scalar;
use ssw::env::two_d_world::{GOAL, PENALTY};
use ssw::env::{EnvId, Environment, MountainCar, TwoDWorld};
use ssw::ope::MbeFit;
use ssw::seed::Rng;

/// Every step of 12 episodes recorded from Gymnasium 1.4's `MountainCar-v0` (float64
/// internal state; `fixtures/gymnasium-mountaincar-v0.jsonl`), to 1e-12.
#[test]
fn mountain_car_matches_gymnasium() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/gymnasium-mountaincar-v0.jsonl"
    ))
    .unwrap();
    let env = MountainCar::new();
    let mut episodes = 0;
    let mut steps = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let ep: serde_json::Value = serde_json::from_str(line).unwrap();
        let init: Vec<Scalar> = serde_json::from_value(ep["initial_state"].clone()).unwrap();
        let actions: Vec<usize> = serde_json::from_value(ep["actions"].clone()).unwrap();
        let after: Vec<Vec<Scalar>> = serde_json::from_value(ep["states_after"].clone()).unwrap();
        let rewards: Vec<Scalar> = serde_json::from_value(ep["rewards"].clone()).unwrap();
        let terminated = ep["terminated"].as_bool().unwrap();
        let mut s = vec![init[0], init[1], 0.0];
        let mut next = vec![0.0; 3];
        for (t, &a) in actions.iter().enumerate() {
            let (r, done) = env.step(&s, a, &mut next);
            assert!(
                (next[0] - after[t][0]).abs() <= 1e-12,
                "episode {episodes} step {t}: position"
            );
            assert!(
                (next[1] - after[t][1]).abs() <= 1e-12,
                "episode {episodes} step {t}: velocity"
            );
            assert_eq!(r, rewards[t]);
            let last = t + 1 == actions.len();
            let at_goal = MountainCar::at_goal(next[0], next[1]);
            assert_eq!(
                at_goal,
                last && terminated,
                "episode {episodes} step {t}: termination"
            );
            assert_eq!(done, at_goal || t + 1 == 300);
            s.copy_from_slice(&next);
            steps += 1;
        }
        episodes += 1;
    }
    assert_eq!(episodes, 12);
    assert!(steps > 2000, "{steps}");
}

/// Five 200-step episodes of Gymnasium 1.4's `Pendulum-v1` driven by random float64
/// torques, some beyond the clip (`scripts/pendulum_replay.py`,
/// `fixtures/gymnasium-pendulum-v1.jsonl`): the Rust Pendulum, stepped from each
/// recorded initial state, follows every recorded state and reward to 1e-9.
#[test]
fn pendulum_matches_gymnasium() {
    use ssw::env::{ContinuousEnvironment, Pendulum, Task};
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/gymnasium-pendulum-v1.jsonl"
    ))
    .unwrap();
    let env = Pendulum::new();
    let mut episodes = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let ep: serde_json::Value = serde_json::from_str(line).unwrap();
        let init: Vec<Scalar> = serde_json::from_value(ep["initial_state"].clone()).unwrap();
        let torques: Vec<Scalar> = serde_json::from_value(ep["torques"].clone()).unwrap();
        let after: Vec<Vec<Scalar>> = serde_json::from_value(ep["states_after"].clone()).unwrap();
        let rewards: Vec<Scalar> = serde_json::from_value(ep["rewards"].clone()).unwrap();
        assert_eq!(torques.len(), env.horizon());
        let mut s = vec![init[0].cos(), init[0].sin(), init[1], 0.0];
        let mut next = vec![0.0; 4];
        for (t, &u) in torques.iter().enumerate() {
            let (r, done) = env.step(&s, &[u], &mut next);
            let want = [after[t][0].cos(), after[t][0].sin(), after[t][1]];
            for j in 0..3 {
                assert!(
                    (next[j] - want[j]).abs() <= 1e-9,
                    "episode {episodes} step {t} feature {j}: {} vs {}",
                    next[j],
                    want[j]
                );
            }
            assert!(
                (r - rewards[t]).abs() <= 1e-9,
                "episode {episodes} step {t}: reward"
            );
            assert_eq!(next[3], (t + 1) as Scalar);
            assert_eq!(
                done,
                t + 1 == 200,
                "episode {episodes} step {t}: only the cut ends it"
            );
            s.copy_from_slice(&next);
        }
        episodes += 1;
    }
    assert_eq!(episodes, 5);
}

#[test]
fn mountain_car_reset_and_left_wall() {
    let env = MountainCar::new();
    let mut rng = Rng::seed_from_u64(1);
    let mut s = [0.0; 3];
    for _ in 0..1000 {
        env.reset(&mut rng, &mut s);
        assert!((-0.6..-0.4).contains(&s[0]) && s[1] == 0.0 && s[2] == 0.0);
    }
    // Hitting the left wall zeroes a negative velocity.
    let mut next = [0.0; 3];
    env.step(&[-1.19, -0.07, 5.0], 0, &mut next);
    assert_eq!((next[0], next[1], next[2]), (-1.2, 0.0, 6.0));
}

#[test]
fn two_d_world_action_layout() {
    let mut seen = std::collections::HashSet::new();
    for k in 0..9 {
        let (ax, ay) = TwoDWorld::action_components(k);
        assert_eq!(k as i32, 3 * (ax + 1) + (ay + 1));
        seen.insert((ax, ay));
    }
    assert_eq!(seen.len(), 9);
    assert_eq!(TwoDWorld::action_components(4), (0, 0));
    // Action 8 accelerates up-right; 0 down-left.
    let env = TwoDWorld::new();
    let mut n = [0.0; 5];
    env.step(&[1.0, 1.0, 0.0, 0.0, 0.0], 8, &mut n);
    assert_eq!((n[2], n[3]), (0.001, 0.001));
    env.step(&[1.0, 1.0, 0.0, 0.0, 0.0], 0, &mut n);
    assert_eq!((n[2], n[3]), (-0.001, -0.001));
    env.step(&[1.0, 1.0, 0.0, 0.0, 0.0], 5, &mut n); // ax = 0, ay = +1
    assert_eq!((n[2], n[3]), (0.0, 0.001));
}

#[test]
fn two_d_world_velocity_clamp() {
    let env = TwoDWorld::new();
    let mut n = [0.0; 5];
    env.step(&[2.0, 2.0, 0.1, -0.1, 3.0], 8, &mut n);
    assert_eq!((n[2], n[3]), (0.1, -0.099));
    assert_eq!((n[0], n[1]), (2.1, 2.0 - 0.099));
    env.step(&[2.0, 2.0, -0.0995, 0.0999, 3.0], 0, &mut n);
    assert_eq!(n[2], -0.1);
    assert!((n[3] - 0.0989).abs() < 1e-15);
}

#[test]
fn two_d_world_wall_stops_the_clamped_axis() {
    let env = TwoDWorld::new();
    let mut n = [0.0; 5];
    // x runs into the left wall: x clamped to 0, vx zeroed; y keeps moving.
    env.step(&[0.05, 2.0, -0.08, 0.05, 0.0], 4, &mut n);
    assert_eq!((n[0], n[2]), (0.0, 0.0));
    assert_eq!((n[1], n[3]), (2.05, 0.05));
    // y into the top wall.
    env.step(&[2.0, 4.95, 0.0, 0.09, 0.0], 4, &mut n);
    assert_eq!((n[1], n[3]), (5.0, 0.0));
    // Landing exactly on a wall is not a clamp: velocity stays.
    env.step(&[2.0, 0.5, 0.0, -0.05, 0.0], 4, &mut n);
    assert_eq!((n[1], n[3]), (0.45, -0.05));
}

#[test]
fn two_d_world_penalty_map_cell_by_cell() {
    let c = 5.0 / 6.0;
    for j in 0..6 {
        for i in 0..6 {
            let (x, y) = ((i as Scalar + 0.5) * c, (j as Scalar + 0.5) * c);
            assert_eq!(TwoDWorld::cell(x, y), (i, j));
            let want = if (i, j) == (5, 5) {
                10.0
            } else {
                PENALTY[j][i]
            };
            assert_eq!(TwoDWorld::reward_at(x, y), want, "cell ({i}, {j})");
        }
    }
    // The map of docs/method.md §2.1: the hazard's -4 core and its -2 ring.
    assert_eq!(PENALTY[2][2], -4.0);
    assert_eq!(PENALTY[3][3], -4.0);
    assert_eq!(PENALTY[4][2], -2.0);
    assert_eq!(PENALTY[1][3], -2.0);
    assert_eq!(PENALTY[0][0], -1.0);
    // Positions on the far walls fall in the last cell.
    assert_eq!(TwoDWorld::cell(5.0, 0.0), (5, 0));
}

#[test]
fn two_d_world_goal_step_ends_the_episode() {
    let env = TwoDWorld::new();
    let mut n = [0.0; 5];
    let (r, done) = env.step(&[GOAL - 0.01, 4.5, 0.02, 0.0, 10.0], 4, &mut n);
    assert_eq!((r, done), (10.0, true));
    // Just outside the goal in y: the ordinary cell penalty, not done.
    let (r, done) = env.step(&[4.5, GOAL - 0.05, 0.0, 0.0, 10.0], 4, &mut n);
    assert_eq!((r, done), (-1.0, false));
}

#[test]
fn horizon_is_300_steps() {
    for id in EnvId::ALL {
        let env = id.env();
        let mut rng = Rng::seed_from_u64(4);
        let mut s = vec![0.0; env.state_dim()];
        let mut n = vec![0.0; env.state_dim()];
        env.reset(&mut rng, &mut s);
        let neutral = env.n_actions() / 2;
        let mut steps = 0;
        loop {
            let (_, done) = env.step(&s, neutral, &mut n);
            steps += 1;
            s.copy_from_slice(&n);
            if done {
                break;
            }
        }
        // Neither environment reaches its goal by standing still.
        assert_eq!(steps, 300, "{id}");
        assert_eq!(s[env.time_feature().unwrap()], 300.0);
        assert!(env.is_terminal(&s));
    }
}

#[test]
fn declared_bounds_are_valid_and_reset_within_them() {
    for id in EnvId::ALL {
        let env = id.env();
        assert_eq!(env.lower().len(), env.state_dim());
        let scaler = env.scaler().unwrap();
        let mut rng = Rng::seed_from_u64(5);
        let mut s = vec![0.0; env.state_dim()];
        env.reset(&mut rng, &mut s);
        for j in 0..env.state_dim() {
            let z = scaler.scale(j, s[j]);
            assert!((-1.0..=1.0).contains(&z), "{id} feature {j}");
        }
        assert_eq!(EnvId::parse(id.name()).unwrap(), id);
    }
    assert!(EnvId::parse("cartpole").is_err());
}

/// A task whose declared bounds are unusable (here `lower == upper` in one feature) is an
/// error wherever its scaling is needed, never a panic.
#[test]
fn bad_task_bounds_are_errors() {
    use ssw::data::collect;
    use ssw::ope::{MbeConfig, mbe_split};
    use ssw::policy::UniformRandom;

    #[derive(Debug)]
    struct Flat;
    impl ssw::env::Task for Flat {
        fn name(&self) -> &str {
            "flat"
        }
        fn state_dim(&self) -> usize {
            5
        }
        fn action_space(&self) -> &ssw::env::ActionSpace {
            static NINE: ssw::env::ActionSpace = ssw::env::ActionSpace::Discrete(9);
            &NINE
        }
        fn lower(&self) -> &[Scalar] {
            &[0.0, 0.0, -0.1, -0.1, 0.0]
        }
        fn upper(&self) -> &[Scalar] {
            &[5.0, 0.0, 0.1, 0.1, 300.0]
        }
        fn horizon(&self) -> usize {
            300
        }
        fn time_feature(&self) -> Option<usize> {
            Some(4)
        }
        fn is_goal(&self, _: &[Scalar]) -> bool {
            false
        }
    }
    let err = ssw::env::Task::scaler(&Flat).unwrap_err().to_string();
    assert!(err.contains("bounds[1]"), "{err}");
    let env = EnvId::TwoDWorld.env();
    let data = collect(env, &UniformRandom { n_actions: 9 }, 10, 0, "test/flat").unwrap();
    let (train, val) = mbe_split(&data, 0.2, 0).unwrap();
    let cfg = MbeConfig {
        max_steps: 10,
        check_every: 5,
        ..MbeConfig::default()
    };
    let fit = ssw::ope::MbeEnsemble::fit(
        &MbeFit {
            train: &train,
            val: &val,
            task: &Flat,
            config: &cfg.check().unwrap(),
            seed: 0,
            identity: "flat",
        },
        2,
    );
    assert!(fit.unwrap_err().to_string().contains("bounds[1]"));
}
