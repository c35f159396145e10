//! Continuous-action actors: the `.npz` conventions against actors exported from PyTorch
//! (`scripts/actor_fixtures.py`), the JSON form, and the checks on what a file declares.

use faer::MatRef;
use rand::SeedableRng;
use ssw::Scalar;
use ssw::data::policy_npz::parse_actor_npz;
use ssw::env::{ActionBox, MountainCar, Pendulum};
use ssw::policy::{Actor, ActorSpec, ContinuousPolicy, LogStd, PolicyScratch};
use ssw::seed::Rng;

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/evaluate/pendulum")
        .join(name)
}

fn actor(name: &str) -> Actor {
    crate::common::pendulum_actor(name)
}

fn rows(v: &serde_json::Value) -> Vec<Vec<Scalar>> {
    serde_json::from_value(v.clone()).unwrap()
}

/// Every convention (TD3's tanh, a clipped linear output with mean/std inputs, SAC's
/// tanh-squashed Gaussian with a log-std head and its clamp, PPO's clipped Gaussian with
/// a fixed log-std) gives PyTorch's actions on the same states and draws: to 1e-12
/// against PyTorch in float64 on the saved float32 weights, and to 1e-6 against the
/// actor run in float32 as trained.
#[test]
fn npz_actors_give_the_actions_pytorch_gives() {
    let text = std::fs::read_to_string(fixture("actor-actions.json")).unwrap();
    let want: serde_json::Value = serde_json::from_str(&text).unwrap();
    let states = rows(&want["states"]);
    let eps: Vec<Scalar> = rows(&want["eps"]).concat();
    let flat: Vec<Scalar> = (0..4)
        .flat_map(|j| states.iter().map(move |s| s[j]))
        .collect();
    let x = MatRef::from_column_major_slice(&flat, states.len(), 4);
    for name in ["td3", "linear", "sac", "ppo"] {
        let a = actor(name);
        assert_eq!(
            a.is_deterministic(),
            matches!(name, "td3" | "linear"),
            "{name}"
        );
        let mut out = vec![0.0; states.len()];
        a.act_with_noise(x, &eps, &mut PolicyScratch::default(), &mut out);
        for (precision, tol) in [("float64", 1e-12), ("float32", 1e-6)] {
            let torch: Vec<Scalar> = rows(&want[precision][name]).concat();
            for (i, (&o, &t)) in out.iter().zip(&torch).enumerate() {
                assert!(
                    (o - t).abs() <= tol,
                    "{name} row {i} vs {precision}: {o} vs {t}"
                );
            }
        }
        assert!(out.iter().all(|&v| (-2.0..=2.0).contains(&v)), "{name}");
    }
}

/// A Gaussian actor's draws come from each row's own stream, one standard normal per
/// dimension: `act` equals the actions on those draws, and a row's action does not
/// depend on the rows batched with it (beyond the last bits of the batched product).
#[test]
fn a_gaussian_actor_draws_from_each_rows_stream() {
    use rand_distr::{Distribution, StandardNormal};
    let a = actor("ppo");
    let states = [1.0, 0.0, 0.5, 3.0, 0.0, 1.0, -2.0, 40.0];
    let x = MatRef::from_row_major_slice(&states, 2, 4);
    let streams = || {
        (0..2)
            .map(|i| Rng::seed_from_u64(100 + i))
            .collect::<Vec<_>>()
    };
    let mut both = [0.0; 2];
    a.act(x, &mut streams(), &mut PolicyScratch::default(), &mut both)
        .unwrap();
    let eps: Vec<Scalar> = streams()
        .iter_mut()
        .map(|r| StandardNormal.sample(r))
        .collect();
    let mut drawn = [0.0; 2];
    a.act_with_noise(x, &eps, &mut PolicyScratch::default(), &mut drawn);
    assert_eq!(both, drawn);
    let mut second = [0.0];
    let mut rng = vec![streams().remove(1)];
    a.act(
        x.subrows(1, 1),
        &mut rng,
        &mut PolicyScratch::default(),
        &mut second,
    )
    .unwrap();
    assert!((both[1] - second[0]).abs() < 1e-12, "{both:?} {second:?}");
    let mut mean = [0.0; 2];
    a.act_with_noise(x, &[0.0, 0.0], &mut PolicyScratch::default(), &mut mean);
    assert!(
        both.iter().zip(&mean).all(|(b, m)| (b - m).abs() > 1e-3),
        "{both:?} {mean:?}"
    );
}

/// ssw's own JSON form of an actor reads back equal, and the checks name what is wrong.
#[test]
fn actor_json_round_trips_and_shapes_are_checked() {
    let a = actor("sac");
    let json = serde_json::to_string(a.spec()).unwrap();
    let spec: ActorSpec = serde_json::from_str(&json).unwrap();
    let bounds = ActionBox::new(vec![-2.0], vec![2.0]).unwrap();
    assert_eq!(Actor::new(spec.clone(), bounds.clone()).unwrap(), a);
    let fixed = ActorSpec {
        log_std: LogStd::Fixed(vec![0.0]),
        ..spec.clone()
    };
    let e = Actor::new(fixed, bounds.clone()).unwrap_err().to_string();
    assert!(
        e.contains("actor network output") && e.contains("1 values"),
        "{e}"
    );
    let e = Actor::new(spec, ActionBox::new(vec![-1.0; 2], vec![1.0; 2]).unwrap()).unwrap_err();
    assert!(
        e.to_string()
            .contains("4 values (2 action dimensions, then as many log-stds)"),
        "{e}"
    );
}

/// `bytes`' archive with its members filtered by `keep` and `extra` added (stored).
fn rezip(bytes: &[u8], keep: impl Fn(&str) -> bool, extra: &[(&str, &[u8])]) -> Vec<u8> {
    use std::io::{Read, Write};
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    let mut out = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for i in 0..archive.len() {
        let mut member = archive.by_index(i).unwrap();
        let name = member.name().unwrap().to_string();
        if keep(&name) {
            let mut data = Vec::new();
            member.read_to_end(&mut data).unwrap();
            out.start_file(name, options).unwrap();
            out.write_all(&data).unwrap();
        }
    }
    for (name, data) in extra {
        out.start_file(*name, options).unwrap();
        out.write_all(data).unwrap();
    }
    out.finish().unwrap().into_inner()
}

#[test]
fn actor_archives_that_say_too_little_or_too_much_are_refused() {
    let td3 = std::fs::read(fixture("td3-actor.npz")).unwrap();
    let e = parse_actor_npz(&td3, "td3", &MountainCar::new())
        .unwrap_err()
        .to_string();
    assert!(e.contains("box of continuous actions"), "{e}");
    let unsquashed = rezip(&td3, |n| n != "action_squash.npy", &[]);
    let e = parse_actor_npz(&unsquashed, "td3", &Pendulum::new())
        .unwrap_err()
        .to_string();
    assert!(e.contains("action_squash") && e.contains("\"tanh\""), "{e}");
    let sac = std::fs::read(fixture("sac-actor.npz")).unwrap();
    let headless = rezip(&sac, |n| n != "log_std.bias.npy", &[]);
    let e = parse_actor_npz(&headless, "sac", &Pendulum::new())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("log_std.weight") && e.contains("weight and its bias"),
        "{e}"
    );
    let ppo = std::fs::read(fixture("ppo-actor.npz")).unwrap();
    let log_std = zip::ZipArchive::new(std::io::Cursor::new(&ppo[..]))
        .unwrap()
        .by_name("log_std.npy")
        .map(|mut m| {
            let mut v = Vec::new();
            std::io::Read::read_to_end(&mut m, &mut v).unwrap();
            v
        })
        .unwrap();
    let both = rezip(&sac, |_| true, &[("log_std.npy", &log_std)]);
    let e = parse_actor_npz(&both, "sac", &Pendulum::new())
        .unwrap_err()
        .to_string();
    assert!(e.contains("not both"), "{e}");
}

/// A Gaussian actor's Monte Carlo value on the Rust Pendulum is the same bit for bit on
/// 1 and 2 threads, moves with the seed, and its recorded episodes chain: each step
/// starts where the last ended, actions stay in the box, and only the 200-step cut ends
/// an episode.
#[test]
fn a_gaussian_actors_value_is_reproducible_whatever_the_thread_count() {
    use ssw::policy::continuous_rollout::{
        ContinuousRequest, continuous_mc_value, run_continuous_episodes,
    };
    use ssw::seed::Streams;
    let (env, a) = (Pendulum::new(), actor("ppo"));
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let value = |seed| continuous_mc_value(&env, &a, 130, 0.99, Streams::new(seed, "mc"));
    let one = pool(1).install(|| value(3)).unwrap();
    let two = pool(2).install(|| value(3)).unwrap();
    assert_eq!(one.to_bits(), two.to_bits());
    assert_ne!(one, value(4).unwrap());
    assert!(one.is_finite() && one < 0.0, "{one}");
    let episodes = run_continuous_episodes(&ContinuousRequest {
        env: &env,
        policy: &a,
        episodes: 3,
        gamma: 0.99,
        streams: Streams::new(3, "mc"),
        record: true,
    })
    .unwrap();
    for e in &episodes {
        assert_eq!((e.steps, e.trajectory.len()), (200, 200));
        for (t, w) in e.trajectory.windows(2).enumerate() {
            assert_eq!(w[0].next_state, w[1].state);
            assert!(!w[0].done, "step {t}");
        }
        assert!(e.trajectory.last().unwrap().done);
        assert!(
            e.trajectory
                .iter()
                .all(|s| (-2.0..=2.0).contains(&s.action[0]))
        );
    }
}

/// A stochastic Pendulum controller served by a Python program (seeded per state from
/// the seeds ssw sends) has the same Monte Carlo value bit for bit on 1 and 2 threads;
/// its noise moves the value; an action outside the box is an error naming the batch,
/// the state and the dimension.
#[cfg(feature = "json")]
#[test]
fn a_program_policy_with_continuous_actions_is_seeded_by_ssw() {
    use ssw::policy::continuous_rollout::continuous_mc_value;
    use ssw::policy::process::ProcessPolicy;
    use ssw::seed::Streams;
    use std::time::Duration;
    let env = Pendulum::new();
    let bounds = ActionBox::new(vec![-2.0], vec![2.0]).unwrap();
    let script = fixture("policy.py");
    let program = |flags: &str| {
        let command = format!("python3 {} {flags}", script.display());
        ProcessPolicy::start_continuous(&command, bounds.clone(), Duration::from_secs(20)).unwrap()
    };
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let noisy = program("--noise 0.5");
    let value = |p: &ProcessPolicy| continuous_mc_value(&env, p, 70, 0.99, Streams::new(1, "mc"));
    let one = pool(1).install(|| value(&noisy)).unwrap();
    let two = pool(2).install(|| value(&noisy)).unwrap();
    assert_eq!(one.to_bits(), two.to_bits());
    let plain = value(&program("")).unwrap();
    assert_ne!(one, plain);
    assert!(
        plain > -300.0 && plain < 0.0,
        "the swing-up holds the pendulum up: {plain}"
    );
    let outside = ProcessPolicy::start_continuous(
        r#"python3 -c "import sys, json; [print(json.dumps({'actions': [[2.5]] * len(json.loads(l)['states'])}), flush=True) for l in sys.stdin]""#,
        bounds,
        Duration::from_secs(20),
    )
    .unwrap();
    let e = pool(1).install(|| value(&outside)).unwrap_err().to_string();
    assert!(
        e.contains("batch 1:") && e.contains("state 0") && e.contains("dimension 0"),
        "{e}"
    );
}
