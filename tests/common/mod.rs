//! Helpers shared by the integration tests.
#![allow(dead_code)]

use quickcheck::{Gen, QuickCheck};

/// A QuickCheck runner with a pinned seed, so a failure reproduces on every run; set
/// `QUICKCHECK_SEED` to explore other streams. It must see `tests` cases pass (discarded
/// cases are redrawn, up to 20 times as many in all): a property whose cases are all
/// discarded fails instead of passing vacuously.
pub fn qc(tests: u64) -> QuickCheck {
    let seed = std::env::var("QUICKCHECK_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_5eed_u64);
    QuickCheck::new()
        .rng(Gen::from_size_and_seed(100, seed))
        .tests(tests)
        .max_tests(tests * 20)
        .min_tests_passed(tests)
}

/// A learned termination rule whose classifier is one affine layer with the given
/// weights (one per input feature) and bias, and no prior correction: its probability is
/// `sigmoid(w . z + bias)` on the scaled physical features `z` of the next state.
pub fn termination_rule(weights: &[f64], bias: f64) -> ssw::ope::mbe::RolloutEnds {
    use ssw::nn::{NetSpec, Network, ParamId, Params};
    use ssw::ope::mbe::{LearnedTermination, RolloutEnds, TerminationNet, TerminationRecord};
    let spec = NetSpec::plain(weights.len(), &[], 1);
    let probe = Network::init(spec.clone(), &mut ssw::seed::stream(0, "termination-rule"))
        .expect("a one-layer spec is valid");
    let mut params = Params::zeros(probe.params().layout().clone());
    params.slice_mut(ParamId(0)).copy_from_slice(weights);
    params.slice_mut(ParamId(1)).copy_from_slice(&[bias]);
    RolloutEnds::Learned(LearnedTermination::Net(Box::new(TerminationNet {
        net: Network::from_parts(spec, params).expect("the parameters fit the spec"),
        logit_offset: 0.0,
        record: TerminationRecord {
            train: (0, 0),
            val: (0, 0),
            steps: 0,
            val_curve: Vec::new(),
            val_log_loss: 0.0,
            base_log_loss: 0.0,
            precision: None,
            recall: None,
        },
    })))
}

/// One of the PyTorch-exported Pendulum actors of `fixtures/evaluate/pendulum/`
/// (`td3`, `linear`, `sac`, `ppo`), loaded for the Rust Pendulum.
#[cfg(feature = "npz")]
pub fn pendulum_actor(name: &str) -> ssw::policy::Actor {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("fixtures/evaluate/pendulum/{name}-actor.npz"));
    let bytes = std::fs::read(path).unwrap();
    ssw::data::policy_npz::parse_actor_npz(&bytes, name, &ssw::env::Pendulum::new()).unwrap()
}

/// The Pendulum as a user's spec declares it: a torque box, the time step in the state.
pub fn pendulum_spec() -> ssw::env::UserTask {
    let text = r#"{"name": "pendulum", "gamma": 0.99, "horizon": 200,
        "action_low": [-2.0], "action_high": [2.0],
        "lower": [-1, -1, -8, 0], "upper": [1, 1, 8, 200], "time_feature": 3}"#;
    let spec = ssw::env::TaskSpec::parse(text.as_bytes(), "spec").unwrap();
    ssw::env::UserTask::new(spec, "spec").unwrap()
}

/// The path of `rel` under the repository's `fixtures/`.
pub fn fixture(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

/// Mountain Car declared as a user's task (`fixtures/evaluate/mountaincar-spec.json`).
pub fn mountaincar_task() -> ssw::env::UserTask {
    let spec = ssw::env::TaskSpec::load(&fixture("evaluate/mountaincar-spec.json")).unwrap();
    ssw::env::UserTask::new(spec, "spec").unwrap()
}

/// Two members, a few hundred steps each, no BVFT: an evaluation of the Mountain Car
/// fixture in a second or two.
#[cfg(feature = "json")]
pub fn tiny_evaluate_config() -> ssw::evaluate::EvaluateConfig {
    ssw::evaluate::EvaluateConfig {
        members: 2,
        fqe: ssw::ope::FqeConfig {
            max_steps: 200,
            check_every: 100,
            ..ssw::ope::FqeConfig::default()
        },
        mbe: ssw::ope::MbeConfig {
            max_steps: 100,
            check_every: 50,
            ..ssw::ope::MbeConfig::default()
        },
        bvft_transitions: 0,
        ..ssw::evaluate::EvaluateConfig::default()
    }
}
