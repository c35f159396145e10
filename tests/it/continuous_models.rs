//! Model-based nets with continuous actions: the transition and reward nets read the
//! action scaled from its box, and on a Pendulum log they learn the dynamics, the
//! torque's effect included.

use ssw::Scalar;
use ssw::data::continuous_log::collect_continuous;
use ssw::env::Pendulum;
use ssw::ope::mbe::member::fit;
use ssw::ope::{MbeConfig, MemberFit, ModelStreams, Termination, mbe_split};
use ssw::seed::{Streams, stream};

/// On held-out transitions of a Gaussian actor's Pendulum log, a member's predicted
/// angular speed is far closer than "no change", its reward error small, and pushing
/// the torque from -2 to +2 at the same states moves the predicted speed by close to the
/// true `3 * 4 * 0.05 = 0.6` (away from the speed limit).
#[test]
fn a_member_learns_pendulum_dynamics_with_the_torque() {
    let actor = crate::common::pendulum_actor("ppo");
    let data = collect_continuous(&Pendulum::new(), &actor, 40, Streams::new(2, "log")).unwrap();
    let task = crate::common::pendulum_spec();
    let (train, val) = mbe_split(&data, 0.1, 7).unwrap();
    let config = MbeConfig {
        max_steps: 1500,
        termination: Termination::None,
        ..MbeConfig::default()
    }
    .check()
    .unwrap();
    let member = fit::<f64, _>(&MemberFit {
        train: &train,
        val: &val,
        task: &task,
        config: &config,
        streams: ModelStreams::draw(&mut stream(3, "member")),
        name: "pendulum",
    })
    .unwrap();
    let (next, rewards) = member.one_step(&task, &val).unwrap();
    let n = val.len() as Scalar;
    let mean = |f: &dyn Fn(usize) -> Scalar| (0..val.len()).map(f).sum::<Scalar>() / n;
    let model = mean(&|i| (next.row(i)[2] - val.next_state(i)[2]).abs());
    let still = mean(&|i| (val.state(i)[2] - val.next_state(i)[2]).abs());
    let reward = mean(&|i| (rewards[i] - val.rewards[i]).abs());
    assert!(
        model < 0.25 * still,
        "speed error {model} vs no-change {still}"
    );
    assert!(reward < 0.3, "reward error {reward}");
    let inner: Vec<usize> = (0..val.len())
        .filter(|&i| val.state(i)[2].abs() < 6.0)
        .collect();
    let at = |torque: Scalar| {
        let mut pushed = val.clone();
        pushed.actions.as_mut_slice().fill(torque);
        member.one_step(&task, &pushed).unwrap().0
    };
    let (low, high) = (at(-2.0), at(2.0));
    let effect = inner
        .iter()
        .map(|&i| high.row(i)[2] - low.row(i)[2])
        .sum::<Scalar>()
        / inner.len() as Scalar;
    assert!((effect - 0.6).abs() < 0.15, "torque effect {effect}");
}
