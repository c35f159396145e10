//! The lean build gives the parallel build's results: a small run through every layer
//! (data collection, FQE and model-based fits, rollouts with partial-rollout recording,
//! ground truth, SSW and SSWPR) reduced to one digest of its output bits, pinned here.
//! `cargo test --test lean` checks it with rayon, `cargo test --no-default-features --test
//! lean` without (members, chunks and pairs then run in order on one thread).

use ssw::Scalar;
use ssw::data::collect;
use ssw::env::{EnvId, Task};
use ssw::estimate::{
    CombinationRequest, ModelPredictionRequest, NamedSets, PartialRollouts, QuerySets,
    RolloutIndex, combination, fqe_prediction_sets, mb_prediction_set,
};
use ssw::ope::{
    FqeConfig, FqeData, FqeEnsemble, KeepRule, MbeConfig, MbeEnsemble, fqe_split, mbe_split,
};
use ssw::ope::{FqeFit, MbeFit};
use ssw::policy::QPolicy;
use ssw::policy::rollout::ground_truth;
use ssw::progress::Silent;
use ssw::seed::{Streams, stream};
use ssw::states::QuerySet;

/// FNV-1a over the bits of every value.
fn digest(values: &[Scalar]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in values {
        for b in v.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// A 2DWorld greedy policy from a freshly initialized DQN network (no fixture needed).
fn policy(env: &dyn Task, seed: u64) -> QPolicy {
    let net = ssw::nn::Network::init(
        ssw::nn::NetSpec::dqn(env.state_dim(), env.n_actions()),
        &mut stream(seed, "lean/policy"),
    )
    .unwrap();
    QPolicy::new(net, env.scaler().unwrap(), 0.0).unwrap()
}

#[test]
fn a_small_run_through_every_layer_is_pinned() {
    let env = EnvId::TwoDWorld.env();
    let behavior = policy(env, 1).with_epsilon(0.5).unwrap();
    let target = policy(env, 2);
    let data = collect(env, &behavior, 12, 3, "lean/data").unwrap();
    let scaler = env.scaler().unwrap();
    let (train, val) = fqe_split(&data, 3).unwrap();
    // The keep rule of the run the digest was pinned with.
    let fqe_cfg = FqeConfig {
        max_steps: 300,
        check_every: 50,
        keep: KeepRule::LowestTd,
        ..FqeConfig::default()
    };
    let (ftrain, fval) = (
        FqeData::new(&train, &scaler, &target).unwrap(),
        FqeData::new(&val, &scaler, &target).unwrap(),
    );
    let fqe = FqeEnsemble::fit(
        &FqeFit {
            train: &ftrain,
            val: &fval,
            config: &fqe_cfg.check().unwrap(),
            seed: 4,
            identity: "lean/fqe",
        },
        &scaler,
        2,
    )
    .unwrap();
    let (mtrain, mval) = mbe_split(&data, 0.25, 4).unwrap();
    let mbe_cfg = MbeConfig {
        max_steps: 200,
        check_every: 100,
        ..MbeConfig::default()
    };
    let mbe = MbeEnsemble::fit(
        &MbeFit {
            train: &mtrain,
            val: &mval,
            task: env,
            config: &mbe_cfg.check().unwrap(),
            seed: 4,
            identity: "lean/mbe",
        },
        2,
    )
    .unwrap();
    let tuples = data.draw(10, 5, "lean/tuples");
    let reference = train.draw(20, 5, "lean/reference");
    let values = QuerySet::new(env.state_dim());
    let sets = QuerySets {
        tuples: tuples.queries(),
        reference: reference.queries(),
        values: values.queries(),
    };
    let mb = mb_prediction_set(&ModelPredictionRequest {
        task: env,
        ensemble: &ssw::ope::FittedMbe::F64(mbe),
        policy: &target as &dyn ssw::policy::Policy,
        sets,
        gamma: 0.99,
        k_max: 3,
        streams: Streams::new(6, "lean/mb"),
        progress: &Silent,
        chunk: 0,
        visit_every: 0,
    })
    .unwrap();
    let index = RolloutIndex::new(&mb.paths, env.state_dim());
    let fqe = ssw::ope::FittedFqe::F64(fqe);
    let fqe_sets = fqe_prediction_sets(&fqe, sets, &index).unwrap();
    let methods = [
        NamedSets {
            name: "fqe",
            sets: fqe_sets.as_sets(),
        },
        NamedSets {
            name: "mb",
            sets: mb.as_sets(),
        },
    ];
    let comb = combination(&CombinationRequest {
        methods: &methods,
        rollouts: PartialRollouts {
            model: 1,
            q_function: 0,
            paths: &mb.paths,
            index: &index,
            ks: &[1, 3],
        },
        c: 0.2,
        gamma: 0.99,
    })
    .unwrap();
    let truth = ground_truth(
        env,
        &behavior,
        tuples.queries(),
        0.99,
        3,
        Streams::new(7, "lean/truth"),
    )
    .unwrap();
    let mut all: Vec<Scalar> = data.rewards.clone();
    all.extend(fqe_sets.tuples.as_slice());
    all.extend(mb.tuples.as_slice());
    all.extend(mb.rollout.as_slice());
    all.extend(&comb.ssw);
    all.extend(comb.sswpr.iter().flatten());
    all.extend(&truth);
    assert!(all.iter().all(|v| v.is_finite()));
    assert_eq!(digest(&all), PINNED, "digest {:#018x}", digest(&all));
}

/// The digest of the run above, measured with the default (parallel) build.
const PINNED: u64 = 0x3c3c_d7cf_f000_fa8c;
