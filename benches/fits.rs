//! Estimator benchmarks (`cargo bench --bench fits`), at the paper's settings on a
//! 100-episode 2DWorld data set of b1: a full FQE fit of e1 (paper stopping rule, at most
//! 75000 steps), a full model-based fit (transition net and termination-aware reward
//! nets, at most 50000 steps each with early stopping), and model-based Q for 1500 start
//! states with 5 members (whose models train for 10k steps, to keep the setup short).
//! Each fit is one thread; the 5-member prediction runs members in parallel.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use ssw::data::collect;
use ssw::env::EnvId;
use ssw::ope::{
    FqeConfig, FqeData, MbeConfig, MbeEnsemble, MbeFit, MemberFit, ModelStreams, RolloutRequest,
    fqe, fqe_split, mbe, mbe_split,
};
use ssw::policy::fixtures::PolicyFixture;
use ssw::seed::{Streams, stream};
use ssw::states::Queries;
use std::hint::black_box;

fn fixture(role: &str) -> PolicyFixture {
    let path = format!(
        "{}/fixtures/policies/2dworld/{role}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    PolicyFixture::load(Path::new(&path)).expect("committed fixture")
}

fn fits(c: &mut Criterion) {
    let env = EnvId::TwoDWorld.env();
    let (b1, e1) = (fixture("b1"), fixture("e1"));
    let data = collect(env, &b1.policy, 100, 0, "bench/data").unwrap();
    let scaler = env.scaler().unwrap();
    let (train, val) = fqe_split(&data, 20).unwrap();
    let (ftrain, fval) = (
        FqeData::new(&train, &scaler, &e1.policy).unwrap(),
        FqeData::new(&val, &scaler, &e1.policy).unwrap(),
    );
    let (mtrain, mval) = mbe_split(&data, 0.1, 0).unwrap();
    let mut g = c.benchmark_group("fits");
    g.sample_size(10);
    let (fqe_config, mbe_config) = (
        FqeConfig::default().check().unwrap(),
        MbeConfig::default().check().unwrap(),
    );
    let mut k = 0u64;
    g.bench_function("fqe_full_fit_2dworld_100ep", |b| {
        b.iter(|| {
            k += 1;
            let mut rng = stream(k, "bench/fqe");
            black_box(
                fqe::fit((&ftrain, &fval), &fqe_config, &mut rng, "bench")
                    .unwrap()
                    .stopped_at,
            )
        })
    });
    g.bench_function("mbe_full_fit_2dworld_100ep", |b| {
        b.iter(|| {
            k += 1;
            let mut rng = stream(k, "bench/mbe");
            black_box(
                mbe::fit::<f64, _>(&MemberFit {
                    train: &mtrain,
                    val: &mval,
                    task: env,
                    config: &mbe_config,
                    streams: ModelStreams::draw(&mut rng),
                    name: "bench",
                })
                .unwrap()
                .transition
                .record
                .steps,
            )
        })
    });
    // The rollout bench's members train for 10k steps instead of up to 50k (setup time);
    // rollout cost depends on the models only through rollout lengths.
    let setup = MbeConfig {
        max_steps: 10_000,
        ..MbeConfig::default()
    };
    let ens = MbeEnsemble::fit(
        &MbeFit {
            train: &mtrain,
            val: &mval,
            task: env,
            config: &setup.check().unwrap(),
            seed: 0,
            identity: "bench/mbe5",
        },
        5,
    )
    .unwrap();
    let rows: Vec<usize> = (0..1500).map(|i| (i * 97) % data.len()).collect();
    let states = data.states.select(&rows);
    let actions: Vec<usize> = rows.iter().map(|&i| data.actions[i]).collect();
    let request = RolloutRequest {
        task: env,
        policy: &e1.policy as &dyn ssw::policy::Policy,
        queries: Queries::new(&states, &actions).unwrap(),
        gamma: 0.99,
        streams: Streams::new(0, "bench/q"),
        record: 0,
        chunk: 0,
        visit_every: 0,
    };
    g.bench_function("mbe_q_1500_states_5_members", |b| {
        b.iter(|| black_box(ens.predict(&request).unwrap().q.get(0, 0)))
    });
    // The same rollouts in chunks of 500 queries (`RolloutRequest::chunk`, as `evaluate`
    // does above 4096): 15 units for the thread pool instead of 5 members.
    let chunked = RolloutRequest {
        chunk: 500,
        visit_every: 0,
        ..request
    };
    g.bench_function("mbe_q_1500_states_5_members_chunks_of_500", |b| {
        b.iter(|| black_box(ens.predict(&chunked).unwrap().q.get(0, 0)))
    });
    g.finish();
}

criterion_group!(benches, fits);
criterion_main!(benches);
