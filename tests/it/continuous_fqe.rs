//! FQE with continuous actions: the network reads the scaled state and the scaled action;
//! the target averages `Q(s', a')` over the policy's draws at `s'`. Checked exactly on a
//! linear network, on a one-step task whose Q is known, and for the draws' seeding.

use ssw::Scalar;
use ssw::data::ContinuousDataset;
use ssw::data::Transition;
use ssw::env::{ActionBox, Pendulum};
use ssw::nn::{NetSpec, Network, ParamId, Params, Predictor};
use ssw::ope::FqeConfig;
use ssw::ope::fqe::{FqeData, fit, next_action_draws, td_error};
use ssw::scaling::FeatureScaler;
use ssw::seed::{Streams, stream};
use ssw::states::States;

/// A one-step task: state `s` in `[-1, 1]`, action `a` in `[-2, 2]`, reward
/// `-(a / 2 - s)^2`, every episode ending after its step.
pub(super) fn one_step(n: usize, seed: u64) -> ContinuousDataset {
    use rand::RngExt;
    let mut rng = stream(seed, "one-step");
    let mut data = ContinuousDataset::new_continuous(1, 1);
    for e in 0..n {
        let s: Scalar = rng.random_range(-1.0..1.0);
        let a: Scalar = rng.random_range(-2.0..2.0);
        data.push(Transition {
            episode: e,
            t: 0,
            state: &[s],
            action: &[a],
            reward: -(a / 2.0 - s).powi(2),
            next_state: &[s],
            terminated: e % 2 == 0,
        });
    }
    data
}

pub(super) fn unit() -> (FeatureScaler, ActionBox) {
    (
        FeatureScaler::new(vec![-1.0], vec![1.0]).unwrap(),
        ActionBox::new(vec![-2.0], vec![2.0]).unwrap(),
    )
}

/// The linear network `Q(s, a) = scaled a` (weight 1 on the action input, 0 on the state).
pub(super) fn action_net() -> Network {
    let spec = NetSpec::plain(2, &[], 1);
    let probe = Network::init(spec.clone(), &mut stream(0, "linear")).unwrap();
    let mut params = Params::zeros(probe.params().layout().clone());
    params.slice_mut(ParamId(0)).copy_from_slice(&[0.0, 1.0]);
    Network::from_parts(spec, params).unwrap()
}

/// `Q(s, a) = scaled a` (weight 1 on the action input, 0 on the state): the TD error is
/// `|a/2 - r - gamma live mean_j a'_j / 2|`, computed here by hand over three draws.
#[test]
fn the_target_averages_q_over_the_policys_draws() {
    let data = one_step(7, 1);
    let (scaler, bounds) = unit();
    let draws = States::from_flat(1, (0..21).map(|r| -2.0 + 0.19 * r as Scalar).collect()).unwrap();
    let fqe = FqeData::<f64>::continuous_in(&data, &scaler, &bounds, &draws, 3).unwrap();
    let net = action_net();
    let gamma = 0.9;
    let want: Scalar = (0..7)
        .map(|i| {
            let live = if data.terminated[i] { 0.0 } else { 1.0 };
            let next: Scalar = (0..3)
                .map(|j| draws.row(3 * i + j)[0] / 2.0)
                .sum::<Scalar>()
                / 3.0;
            (data.actions.row(i)[0] / 2.0 - data.rewards[i] - gamma * live * next).abs()
        })
        .sum::<Scalar>()
        / 7.0;
    let got = td_error(&net, &fqe, gamma, &mut Predictor::new()).unwrap();
    assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    let short = States::zeros(1, 20);
    assert!(FqeData::<f64>::continuous_in(&data, &scaler, &bounds, &short, 3).is_err());
}

/// On the one-step task with every episode terminated FQE learns `Q(s, a) = -(a/2 -
/// s)^2` (values in `[-4, 0]`): within 0.03 on average over a 9 x 9 grid.
#[test]
fn fqe_learns_a_known_continuous_q() {
    let mut data = one_step(2000, 2);
    data.terminated.iter_mut().for_each(|t| *t = true);
    let (scaler, bounds) = unit();
    let draws = States::zeros(1, data.len());
    let fqe = FqeData::<f64>::continuous_in(&data, &scaler, &bounds, &draws, 1).unwrap();
    let config = FqeConfig {
        max_steps: 3000,
        gamma: 0.99,
        ..FqeConfig::default()
    }
    .check()
    .unwrap();
    let member = fit((&fqe, &fqe), &config, &mut stream(3, "fqe"), "one-step").unwrap();
    let (mut states, mut actions) = (States::new(1), States::new(1));
    for i in 0..9 {
        for j in 0..9 {
            states.push(&[-0.8 + 0.2 * i as Scalar]);
            actions.push(&[-1.6 + 0.4 * j as Scalar]);
        }
    }
    let q = member
        .q_continuous(
            &scaler,
            (&bounds, &states, &actions),
            None,
            &mut Predictor::new(),
        )
        .unwrap();
    let err: Scalar = (0..81)
        .map(|r| (q[r] + (actions.row(r)[0] / 2.0 - states.row(r)[0]).powi(2)).abs())
        .sum::<Scalar>()
        / 81.0;
    assert!(err < 0.03, "mean |Q - true| = {err}");
}

/// The draws come from one stream per (transition, draw): equal for 1 and 2 threads and
/// for any block split, and a Gaussian actor's draws differ between draws of a state.
#[test]
fn next_action_draws_are_seeded_per_row() {
    let actor = crate::common::pendulum_actor("ppo");
    let data = ssw::data::continuous_log::collect_continuous(
        &Pendulum::new(),
        &actor,
        1,
        Streams::new(9, "log"),
    )
    .unwrap();
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let draw = || next_action_draws(&data, &actor, 4, Streams::new(1, "fqe-next")).unwrap();
    let one = pool(1).install(draw);
    assert_eq!(one, pool(2).install(draw));
    assert_eq!(one.len(), 800);
    assert_ne!(one.row(0), one.row(1));
    assert!(one.as_slice().iter().all(|a| (-2.0..=2.0).contains(a)));
}
