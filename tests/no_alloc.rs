//! A training step allocates nothing after the first: a counting global allocator
//! counts this thread's allocations across steps 2..N of each network's training.

#![allow(clippy::needless_range_loop)] // parallel arrays indexed together read clearer

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use faer::Mat;
use rand::{RngExt, SeedableRng};
use ssw::Scalar;
use ssw::nn::{AdamConfig, Loss, NetSpec, Network, Tape, Trainer};
use ssw::seed::Rng;

struct Counting;

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts calls on the current thread.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as ours.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as ours.
        unsafe { System.realloc(ptr, layout, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCS.with(|c| c.get())
}

fn batch(rows: usize, cols: usize, rng: &mut Rng) -> Mat<Scalar> {
    Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
}

#[test]
fn q_steps_allocate_nothing_after_the_first() {
    for spec in [NetSpec::fqe(5, 9), NetSpec::dqn(5, 9)] {
        let mut rng = Rng::seed_from_u64(3);
        let mut net = Network::init(spec, &mut rng).unwrap();
        let mut target_net = net.clone();
        let mut target_tape = Tape::new();
        let mut trainer = Trainer::new(&net, &AdamConfig::default().check().unwrap());
        let xs: Vec<Mat<Scalar>> = (0..10).map(|_| batch(32, 5, &mut rng)).collect();
        let actions: Vec<usize> = (0..32).map(|i| i % 9).collect();
        let mut y = vec![0.0; 32];
        let mut step = |i: usize, trainer: &mut Trainer, net: &mut Network| {
            // TD target from the frozen copy, then one step.
            let q = target_net
                .predict(&mut target_tape, xs[i].as_ref())
                .unwrap();
            for (r, v) in y.iter_mut().enumerate() {
                *v = -1.0 + 0.99 * q[(r, actions[r])];
            }
            trainer
                .q_step(
                    net,
                    xs[i].as_ref(),
                    &actions,
                    &y,
                    Loss::Huber { delta: 1.0 },
                )
                .unwrap();
        };
        step(0, &mut trainer, &mut net);
        let before = allocations();
        for i in 1..10 {
            step(i, &mut trainer, &mut net);
        }
        assert_eq!(allocations() - before, 0, "steps 2..10 allocated");
        target_net.params_mut().copy_from(net.params());
    }
}

#[test]
fn regression_steps_allocate_nothing_after_the_first() {
    let mut rng = Rng::seed_from_u64(4);
    let mut net = Network::init(NetSpec::mbe(14, 4), &mut rng).unwrap();
    let mut trainer = Trainer::new(&net, &AdamConfig::with_lr(5e-4).check().unwrap());
    let xs: Vec<Mat<Scalar>> = (0..6).map(|_| batch(32, 14, &mut rng)).collect();
    let ys: Vec<Mat<Scalar>> = (0..6).map(|_| batch(32, 4, &mut rng)).collect();
    trainer
        .regression_step(&mut net, xs[0].as_ref(), ys[0].as_ref())
        .unwrap();
    let before = allocations();
    for i in 1..6 {
        trainer
            .regression_step(&mut net, xs[i].as_ref(), ys[i].as_ref())
            .unwrap();
    }
    assert_eq!(allocations() - before, 0, "steps 2..6 allocated");
}

#[test]
fn the_counter_sees_allocations() {
    // Guards against a counter that never counts (which would make the tests above vacuous).
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(vec![1, 2, 3]);
    assert!(allocations() > before);
    drop(v);
}

/// Model rollouts allocate nothing per step: on a task whose rollouts end only at the
/// horizon, 60 steps allocate exactly as often as 5 (the set-up, done once per call, is
/// the same), with and without recording partial rollouts, under the declared rule and
/// under a learned one (its classifier and draws run every step).
#[test]
fn model_rollout_steps_allocate_nothing() {
    use ssw::data::{Dataset, Transition};
    use ssw::env::{Task, TaskSpec, UserTask};
    use ssw::ope::{MbeConfig, RolloutRequest, mbe, mbe_split};
    use ssw::policy::QPolicy;
    use ssw::seed::Streams;
    use ssw::states::QuerySet;

    let task = |horizon| {
        let spec = TaskSpec {
            name: "alloc".into(),
            gamma: 0.99,
            horizon,
            n_actions: Some(3),
            action_low: None,
            action_high: None,
            lower: vec![-1.0; 2],
            upper: vec![1.0; 2],
            time_feature: None,
            goal: None,
            terminate_outside: None,
            terminate_inside: Vec::new(),
        };
        UserTask::new(spec, "alloc").unwrap()
    };
    let (short, long) = (task(5), task(60));
    let mut rng = Rng::seed_from_u64(9);
    let mut data = Dataset::new(2);
    for e in 0..20 {
        for t in 0..10 {
            let s = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let s2 = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            data.push(Transition {
                episode: e,
                t,
                state: &s,
                action: (e + t) % 3,
                reward: -1.0 - s[0].abs(),
                next_state: &s2,
                terminated: t == 9,
            });
        }
    }
    let (train, val) = mbe_split(&data, 0.2, 1).unwrap();
    let config = MbeConfig {
        max_steps: 100,
        check_every: 50,
        ..MbeConfig::default()
    };
    let member: ssw::ope::MbeMember = mbe::fit(&mbe::MemberFit {
        train: &train,
        val: &val,
        task: &short,
        config: &config.check().unwrap(),
        streams: mbe::ModelStreams::draw(&mut rng),
        name: "alloc",
    })
    .unwrap();
    let net = Network::init(NetSpec::dqn(2, 3), &mut rng).unwrap();
    let policy = QPolicy::new(net, short.scaler().unwrap(), 0.0).unwrap();
    let mut queries = QuerySet::new(2);
    for i in 0..16 {
        queries.push(train.state(i * 3), i % 3);
    }
    // The same member under a learned rule that never fires (a constant logit of -50):
    // its classifier and its draws run on every step.
    let never = {
        let mut m = member.clone();
        m.ends = common::termination_rule(&[0.0, 0.0], -50.0);
        m
    };
    for (member, record) in [(&member, 0), (&member, 3), (&never, 0), (&never, 3)] {
        let count = |task: &UserTask| {
            let request = RolloutRequest {
                task,
                policy: &policy as &dyn ssw::policy::Policy,
                queries: queries.queries(),
                gamma: 0.99,
                streams: Streams::new(0, "alloc"),
                record,
                chunk: 0,
                visit_every: 0,
            };
            let before = allocations();
            let out = member.rollouts(&request).unwrap();
            let n = allocations() - before;
            assert_eq!(
                out.predicted_rewards,
                16 * task.horizon(),
                "every query runs to the horizon"
            );
            drop(out);
            n
        };
        let (a, b) = (count(&short), count(&long));
        assert_eq!(
            a, b,
            "record {record}: {a} allocations for 5 steps, {b} for 60: steps allocate"
        );
    }
}
