//! Members perturbed by an episode-level bootstrap of the training data (docs/method.md
//! §8): a resample is a multiset of whole training episodes, drawn deterministically from
//! the member's own stream, never holding a validation episode; a tiny bootstrap run is
//! identical for any thread count; and choosing `init` explicitly changes nothing, not
//! even an artifact's key.
#![cfg(feature = "json")]

use std::collections::HashMap;
use std::path::Path;

use ssw::Scalar;
use ssw::data::{Dataset, collect};
use ssw::env::EnvId;
use ssw::experiment::{ExperimentConfig, Preset, run_env};
use ssw::ope::{Perturbation, fqe_split};
use ssw::policy::UniformRandom;
use ssw::progress::Silent;

/// Each episode's transitions (states, actions, rewards, next states, done) as one key.
fn episodes(d: &Dataset) -> Vec<Vec<u64>> {
    let mut out: Vec<Vec<u64>> = Vec::new();
    for i in 0..d.len() {
        if i == 0 || d.episode[i] != d.episode[i - 1] {
            out.push(Vec::new());
        }
        let tr = d.transition(i);
        let e = out.last_mut().expect("pushed above");
        e.push(tr.t as u64);
        e.extend(
            tr.state
                .iter()
                .chain(tr.next_state)
                .map(|v: &Scalar| v.to_bits()),
        );
        e.extend([
            tr.action as u64,
            tr.reward.to_bits(),
            u64::from(tr.terminated),
        ]);
    }
    out
}

#[test]
fn a_resample_is_a_multiset_of_whole_training_episodes() {
    let env = EnvId::TwoDWorld.env();
    let data = collect(env, &UniformRandom { n_actions: 9 }, 40, 3, "test/boot").unwrap();
    let (train, val) = fqe_split(&data, 8).unwrap();
    let originals: HashMap<Vec<u64>, usize> = episodes(&train)
        .into_iter()
        .enumerate()
        .map(|(i, e)| (e, i))
        .collect();
    let held_out = episodes(&val);
    let member = |k| Perturbation::Bootstrap.member_data(&train, (7, "fqe/test", k));
    let a = member(0);
    assert_eq!(a.episode_count(), train.episode_count());
    let drawn = episodes(&a);
    let mut counts = vec![0usize; train.episode_count()];
    for e in &drawn {
        let i = originals
            .get(e)
            .expect("every resampled episode is a whole training episode");
        counts[*i] += 1;
        assert!(!held_out.contains(e), "a validation episode was drawn");
    }
    assert_eq!(counts.iter().sum::<usize>(), train.episode_count());
    assert!(
        counts.iter().any(|&c| c > 1),
        "with replacement: some episode repeats"
    );
    // Renumbered 0, 1, ... in draw order.
    assert_eq!(*a.episode.last().unwrap(), train.episode_count() - 1);
    // Deterministic from the member's stream; another member draws another resample.
    assert_eq!(*member(0), *a);
    assert_ne!(*member(1), *a);
    // The paper's perturbation leaves the data as they are.
    assert_eq!(
        *Perturbation::Init.member_data(&train, (7, "fqe/test", 0)),
        train
    );
}

/// A check subsample (`Dataset::episode_subsample`): whole episodes of the data, in the
/// data's order with their ids, at most the asked-for transitions, seeded; none when the
/// data already fit.
#[test]
fn an_episode_subsample_keeps_whole_episodes_in_order_within_its_size() {
    let env = EnvId::TwoDWorld.env();
    let data = collect(env, &UniformRandom { n_actions: 9 }, 40, 3, "test/sub").unwrap();
    let rng = || ssw::seed::stream(3, "test/sub/checks");
    assert!(data.episode_subsample(data.len(), &mut rng()).is_none());
    let cap = data.len() / 3;
    let sub = data
        .episode_subsample(cap, &mut rng())
        .expect("a third of the data");
    assert!(
        !sub.is_empty() && sub.len() <= cap,
        "{} of {cap}",
        sub.len()
    );
    let all = episodes(&data);
    let kept = episodes(&sub);
    let mut at = 0;
    for e in &kept {
        let found = all[at..]
            .iter()
            .position(|a| a == e)
            .expect("a whole episode, in order");
        at += found + 1;
    }
    let mut ids = sub.episode.clone();
    ids.dedup();
    assert!(
        ids.windows(2).all(|w| w[0] < w[1]),
        "the data's ids, in order"
    );
    assert_eq!(data.episode_subsample(cap, &mut rng()), Some(sub.clone()));
    // One episode at least, even when it alone is longer than asked for.
    let one = data
        .episode_subsample(1, &mut rng())
        .expect("over 1 transition");
    assert_eq!(one.episode_count(), 1);
}

#[test]
fn bootstrap_runs_are_thread_independent_and_init_is_the_default() {
    let fixtures = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/policies"));
    let out = std::env::temp_dir().join(format!("ssw-boot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut config = ExperimentConfig::new(Preset::Tiny, EnvId::MountainCar);
    config.ablation_fqe_no_rule = false;
    config.ablation_reward_models.clear();
    let boot = ExperimentConfig {
        perturbation: Perturbation::Bootstrap,
        ..config.clone()
    };
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let run = |c: &ExperimentConfig| {
        run_env(
            EnvId::MountainCar,
            &c.check().unwrap(),
            fixtures,
            None,
            4,
            &Silent,
        )
        .unwrap()
    };
    let (a, b) = (
        pool(1).install(|| run(&boot)),
        pool(2).install(|| run(&boot)),
    );
    assert_eq!(
        a.pairs, b.pairs,
        "bootstrap members depend on the thread count"
    );
    let first = run_env(
        EnvId::MountainCar,
        &config.check().unwrap(),
        fixtures,
        Some(&out),
        4,
        &Silent,
    )
    .unwrap();
    assert_ne!(
        first.pairs[0].estimates.fqe, a.pairs[0].estimates.fqe,
        "the resample changes the members"
    );
    // `init` chosen explicitly: the same artifacts (same keys) and the same results; the
    // configuration serializes as before (no perturbation field).
    let explicit = ExperimentConfig {
        perturbation: Perturbation::Init,
        ..config.clone()
    };
    let again = run_env(
        EnvId::MountainCar,
        &explicit.check().unwrap(),
        fixtures,
        Some(&out),
        4,
        &Silent,
    )
    .unwrap();
    assert_eq!((again.computed, again.reused), (0, first.computed));
    assert_eq!(again.pairs, first.pairs);
    assert!(
        !serde_json::to_string(&config)
            .unwrap()
            .contains("perturbation")
    );
    // A bootstrap run in the same directory recomputes its members, never reuses init's.
    let mixed = run_env(
        EnvId::MountainCar,
        &boot.check().unwrap(),
        fixtures,
        Some(&out),
        4,
        &Silent,
    )
    .unwrap();
    assert_eq!(mixed.pairs, a.pairs);
    std::fs::remove_dir_all(&out).unwrap();
}
