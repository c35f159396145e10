//! Policies, rollouts, DQN training and logged data: determinism across thread counts,
//! the CSV format's round trip and errors, role picking, and the committed fixtures.

use std::path::Path;

use ssw::Scalar;
use ssw::data::{Dataset, Transition, collect, trajectories};
use ssw::env::EnvId;
use ssw::policy::dqn::{DqnConfig, train};
use ssw::policy::fixtures::PolicyFixture;
use ssw::policy::roles::{Candidate, pick_roles};
use ssw::policy::rollout::{EpisodeRequest, Starts, ground_truth, mc_value, run_episodes};
use ssw::policy::{Policy, QPolicy, UniformRandom};
use ssw::seed::Streams;
use ssw::states::{Queries, States};

fn with_threads<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
        .install(f)
}

fn fixture(env: EnvId, role: &str) -> PolicyFixture {
    let path = format!(
        "{}/fixtures/policies/{env}/{role}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    PolicyFixture::load(Path::new(&path)).unwrap()
}

#[test]
fn rollouts_are_identical_for_any_thread_count() {
    let env = EnvId::TwoDWorld.env();
    let b1 = fixture(EnvId::TwoDWorld, "b1");
    let run = || {
        let data = collect(env, &b1.policy, 150, 3, "test/collect").unwrap();
        let v = mc_value(env, &b1.policy, 150, 0.99, 3, "test/mc").unwrap();
        (data, v)
    };
    let (d1, v1) = with_threads(1, run);
    let (d2, v2) = with_threads(2, run);
    assert_eq!(v1.to_bits(), v2.to_bits());
    assert_eq!(d1, d2);
    assert_eq!(d1.to_csv(), d2.to_csv());
}

#[test]
fn committed_fixtures_meet_the_roles_and_reproduce_their_values() {
    for env in EnvId::ALL {
        let f: Vec<PolicyFixture> = ["b1", "b2", "e1", "e2", "e3"]
            .map(|r| fixture(env, r))
            .to_vec();
        let (b_lo, b_hi) = (
            f[0].online_value.min(f[1].online_value),
            f[0].online_value.max(f[1].online_value),
        );
        let evals: Vec<Scalar> = f[2..].iter().map(|x| x.online_value).collect();
        let best = evals.iter().copied().fold(Scalar::MIN, Scalar::max);
        let worst = evals.iter().copied().fold(Scalar::MAX, Scalar::min);
        assert!(
            best > b_hi,
            "{env}: no evaluation policy beats both behaviors"
        );
        assert!(
            worst < b_lo,
            "{env}: no evaluation policy is worse than both behaviors"
        );
        assert!(best - worst >= 10.0, "{env}: spread {}", best - worst);
        for x in &f {
            assert_eq!(x.epsilon, if x.role.is_behavior() { 0.25 } else { 0.0 });
            assert_eq!(x.policy.epsilon, x.epsilon);
            assert_eq!(x.value_episodes, 1000);
        }
        // The recorded online value of e1 recomputes bit for bit from its seeds.
        let e1 = &f[2];
        let label = format!("policies/{env}/eval");
        let v = mc_value(env.env(), &e1.policy, 1000, 0.99, e1.master_seed, &label).unwrap();
        assert_eq!(
            v.to_bits(),
            e1.online_value.to_bits(),
            "{env}: e1 value {v} vs {}",
            e1.online_value
        );
    }
}

#[test]
fn ground_truth_of_a_deterministic_policy_is_one_rollout() {
    let env = EnvId::MountainCar.env();
    let e = fixture(EnvId::MountainCar, "e1");
    let states = States::from_rows(
        3,
        &[[-0.5, 0.0, 0.0], [-0.3, 0.02, 100.0], [0.4, 0.05, 299.0]],
    )
    .unwrap();
    let actions = vec![2, 0, 1];
    let queries = Queries::new(&states, &actions).unwrap();
    let q = ground_truth(
        env,
        &e.policy,
        queries,
        0.99,
        100,
        Streams::new(1, "test/gt"),
    )
    .unwrap();
    // By hand: step with the given action, then greedy actions, -1 per step.
    for (i, s0) in states.rows().enumerate() {
        let mut s = s0.to_vec();
        let mut next = vec![0.0; 3];
        let mut a = actions[i];
        let (mut total, mut disc) = (0.0, 1.0);
        let mut scratch = Default::default();
        loop {
            let (r, done) = env.step(&s, a, &mut next);
            total += disc * r;
            disc *= 0.99;
            s.copy_from_slice(&next);
            if done {
                break;
            }
            let m = faer::Mat::from_fn(1, 3, |_, j| s[j]);
            let mut out = [0];
            e.policy.greedy(m.as_ref(), &mut scratch, &mut out);
            a = out[0];
        }
        assert_eq!(q[i].to_bits(), total.to_bits(), "query {i}");
    }
    // The state at t = 299 takes exactly one step: Q = -1.
    assert_eq!(q[2], -1.0);
}

#[test]
fn stochastic_ground_truth_averages_repeats() {
    let env = EnvId::TwoDWorld.env();
    let policy = UniformRandom { n_actions: 9 };
    let s = States::from_rows(5, &[[2.0, 2.0, 0.0, 0.0, 295.0]]).unwrap();
    let queries = Queries::new(&s, &[4]).unwrap();
    let q = ground_truth(env, &policy, queries, 0.99, 100, Streams::new(2, "test/gt")).unwrap();
    // Five steps in the hazard region, rewards in [-4, -1].
    assert!(q[0] < -4.0 && q[0] > -20.0, "{}", q[0]);
    let policy_err = run_episodes(&EpisodeRequest {
        env,
        policy: &UniformRandom { n_actions: 3 },
        starts: Starts::Reset(1),
        gamma: 0.99,
        streams: Streams::new(0, "x"),
        record: false,
    });
    assert!(policy_err.is_err());
}

#[test]
fn csv_round_trip_is_exact() {
    let env = EnvId::TwoDWorld.env();
    let data = collect(env, &UniformRandom { n_actions: 9 }, 5, 11, "test/random").unwrap();
    assert_eq!(data.episode_count(), 5);
    let text = data.to_csv();
    assert!(text.starts_with("episode,t,s0,s1,s2,s3,s4,action,reward,next_s0,"));
    let back = Dataset::from_csv(&text, "mem", Some(9)).unwrap();
    assert_eq!(back, data);
    let dir = std::env::temp_dir().join(format!("ssw-test-{}", std::process::id()));
    let path = dir.join("d.csv");
    data.save_csv(&path).unwrap();
    assert_eq!(Dataset::load_csv(&path, Some(9)).unwrap(), data);
    std::fs::remove_dir_all(&dir).unwrap();
    // Episodes end with a terminal step and t counts from 0.
    for i in 0..data.len() {
        let last = i + 1 == data.len() || data.episode[i + 1] != data.episode[i];
        assert_eq!(data.terminated[i], last);
        assert_eq!(data.state(i)[4], data.t[i] as Scalar);
    }
}

#[test]
fn malformed_csv_names_line_and_field() {
    let header = "episode,t,s0,s1,s2,action,reward,next_s0,next_s1,next_s2,done";
    let good = "0,0,-0.5,0,0,1,-1,-0.5,0.001,1,false";
    let cases = [
        ("", "line 1", "empty"),
        ("episode,t,x\n", "line 1", "header"),
        (
            &format!("{header}\n{good}\n0,1,-0.5,0,1,1,-1\n") as &str,
            "line 3",
            "7 fields",
        ),
        (
            &format!("{header}\n0,0,abc,0,0,1,-1,-0.5,0.001,1,false\n"),
            "line 2",
            "field 3 (s0)",
        ),
        (
            &format!("{header}\n0,0,NaN,0,0,1,-1,-0.5,0.001,1,false\n"),
            "line 2",
            "finite",
        ),
        (
            &format!("{header}\n0,0,inf,0,0,1,-1,-0.5,0.001,1,false\n"),
            "line 2",
            "finite",
        ),
        (
            &format!("{header}\n0,0,-0.5,0,0,7,-1,-0.5,0.001,1,false\n"),
            "line 2",
            "out of range",
        ),
        (
            &format!("{header}\n-1,0,-0.5,0,0,1,-1,-0.5,0.001,1,false\n"),
            "line 2",
            "field 1 (episode)",
        ),
        (
            &format!("{header}\n0,0,-0.5,0,0,1,-1,-0.5,0.001,1,yes\n"),
            "line 2",
            "true or false",
        ),
    ];
    for (text, loc, what) in cases {
        let e = Dataset::from_csv(text, "log.csv", Some(3))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("log.csv") && e.contains(loc) && e.contains(what),
            "{e}"
        );
    }
    assert!(Dataset::from_csv(&format!("{header}\n{good}\n"), "ok", Some(3)).is_ok());
}

#[test]
fn summary_counts_rewards() {
    let mut d = Dataset::new(1);
    for (e, r) in [(0, -1.0), (0, -1.0), (0, 10.0), (1, -4.0)] {
        d.push(Transition {
            episode: e,
            t: 0,
            state: &[0.0],
            action: 0,
            reward: r,
            next_state: &[0.0],
            terminated: false,
        });
    }
    let s = d.summary();
    assert_eq!((s.transitions, s.episodes), (4, 2));
    assert_eq!(s.mean_steps, 2.0);
    assert_eq!(s.mean_return, 2.0);
    assert_eq!(
        s.reward_shares,
        vec![(-4.0, 0.25), (-1.0, 0.5), (10.0, 0.25)]
    );
}

fn cand(seed: u64, step: usize, g: Scalar, b: Scalar, h: Scalar) -> Candidate {
    Candidate {
        seed,
        step,
        greedy_value: g,
        behavior_value: b,
        hazard_share: h,
        greedy_hazard: 0.0,
    }
}

#[test]
fn roles_follow_the_rule() {
    let c = vec![
        cand(0, 1, -95.0, -95.0, 0.0),
        cand(0, 2, -70.0, -76.0, 0.01),
        cand(0, 3, -84.0, -86.0, 0.05),
        cand(1, 1, -72.0, -77.0, 0.02),
        cand(1, 2, -80.0, -80.0, 0.10),
        cand(1, 3, -75.0, -95.0, 0.30),
    ];
    let p = pick_roles(&c, 10.0).unwrap();
    assert_eq!(p.b1, 1); // best behavior value
    assert_eq!(p.b2, 4); // other seed, within 10, most hazard (index 5 is too far below)
    assert_eq!(p.e1, 3); // best remaining greedy
    assert_eq!(p.e3, 0); // below both behaviors, closest to -90
    assert_eq!(p.e2, 2); // closest to (-72 - 95) / 2
    assert!(p.met, "{:?}", p.problems);
    let flat: Vec<_> = (0..5).map(|i| cand(0, i, -95.0, -95.0, 0.0)).collect();
    let p = pick_roles(&flat, 10.0).unwrap();
    assert!(!p.met && p.problems.len() == 3);
    assert!(pick_roles(&flat[..4], 10.0).is_none());
}

#[test]
fn dqn_training_is_deterministic_and_checked() {
    let env = EnvId::MountainCar.env();
    let cfg = DqnConfig {
        steps: 3000,
        learning_starts: 500,
        snapshot_every: 1000,
        ..DqnConfig::default()
    };
    let checked = cfg.check().unwrap();
    let a = train(env, &checked, 9, &mut |_| {}).unwrap();
    let b = train(env, &checked, 9, &mut |_| {}).unwrap();
    assert_eq!(a.len(), 3);
    assert_eq!(a, b);
    assert_ne!(a[0].net, a[2].net, "the network did not train");
    let bad = DqnConfig {
        n_step: 0,
        ..cfg.clone()
    };
    assert!(bad.check().unwrap_err().to_string().contains("n_step"));
    assert_eq!(DqnConfig::for_env(EnvId::TwoDWorld).n_step, 3);
    assert_eq!(cfg.epsilon(0), 1.0);
    // Linear over the first 10% of 3000 steps: halfway at 150, 0.05 from 300 on.
    assert!((cfg.epsilon(150) - 0.525).abs() < 1e-12);
    assert!((cfg.epsilon(300) - 0.05).abs() < 1e-12 && cfg.epsilon(2999) == cfg.epsilon(300));
}

#[test]
fn qpolicy_validates_and_explores() {
    let e = fixture(EnvId::TwoDWorld, "e1");
    assert!(e.policy.is_deterministic());
    let b = e.policy.with_epsilon(1.0).unwrap();
    assert!(!b.is_deterministic());
    assert!(e.policy.with_epsilon(1.5).is_err());
    let wrong = QPolicy::new(
        e.policy.net.clone(),
        EnvId::MountainCar.env().scaler().unwrap(),
        0.0,
    );
    assert!(wrong.is_err());
    // epsilon = 1 acts uniformly: all 9 actions appear over 2000 draws.
    let env = EnvId::TwoDWorld.env();
    let d = collect(env, &b, 10, 1, "test/eps").unwrap();
    let mut seen = [false; 9];
    d.actions.iter().for_each(|&a| seen[a] = true);
    assert!(seen.iter().all(|&s| s));
    assert_eq!(env.n_actions(), b.n_actions());
}

/// Figures 2-3's trajectories: x-y paths from reset, one state per step plus the start.
#[test]
fn trajectories_follow_the_policy_from_reset() {
    let env = EnvId::TwoDWorld.env();
    let e1 = fixture(EnvId::TwoDWorld, "e1");
    let paths = trajectories(env, &e1.policy, 3, 0, "test/traj").unwrap();
    assert_eq!(paths.len(), 3);
    for p in &paths {
        assert!(
            p.row(0)[0] <= 5.0 / 6.0 && p.row(0)[1] <= 5.0 / 6.0,
            "starts in the lower-left cell"
        );
        for (t, s) in p.rows().enumerate() {
            assert_eq!(s[4], t as Scalar);
        }
        assert!(env.is_terminal(p.row(p.len() - 1)));
    }
}
