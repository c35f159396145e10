//! The termination-aware reward model (docs/method.md §7) on constructed models whose
//! outputs are known exactly: a corridor task `(x, t)`, goal `x >= 5`, horizon 30, a
//! transition net moving `x` by exactly 1 a step (or not at all), and constant reward
//! nets. The goal's +10 is paid exactly once, on the step into the goal; a literal
//! `(s, a)` net that pays +10 where the model never reaches the goal loops, the
//! termination-aware model does not; and the data split gives steps cut by the horizon to
//! the step net.

use crate::common;

use ssw::Scalar;
use ssw::data::{Dataset, Transition};
use ssw::env::{Task, TaskSpec, UserTask};
use ssw::nn::{NetSpec, Network, ParamId, Params};
use ssw::ope::mbe::{
    MbeMember, NetRecord, RewardFit, RewardNet, RewardNets, TransitionModel, reward_split,
};
use ssw::ope::{RolloutRequest, Termination};
use ssw::policy::UniformRandom;
use ssw::seed::Streams;
use ssw::states::QuerySet;

const GAMMA: Scalar = 0.99;

fn corridor() -> UserTask {
    let spec = TaskSpec {
        name: "corridor".into(),
        gamma: GAMMA,
        horizon: 30,
        n_actions: Some(1),
        action_low: None,
        action_high: None,
        lower: vec![0.0, 0.0],
        upper: vec![10.0, 30.0],
        time_feature: Some(1),
        goal: Some(ssw::env::GoalBox {
            lower: vec![Some(5.0), None],
            upper: vec![None, None],
        }),
        terminate_outside: None,
        terminate_inside: Vec::new(),
    };
    UserTask::new(spec, "corridor").unwrap()
}

/// A single affine layer `inputs -> outputs` with zero weights and the given biases: a
/// network whose output is `bias` for every input.
fn constant(inputs: usize, bias: &[Scalar]) -> Network {
    let spec = NetSpec::plain(inputs, &[], bias.len());
    let probe = Network::init(spec.clone(), &mut ssw::seed::stream(0, "const")).unwrap();
    let mut params = Params::zeros(probe.params().layout().clone());
    params.slice_mut(ParamId(1)).copy_from_slice(bias);
    Network::from_parts(spec, params).unwrap()
}

fn record() -> NetRecord {
    NetRecord {
        val_curve: Vec::new(),
        steps: 0,
        best_val: 0.0,
    }
}

fn reward_net(value: Scalar, (min, max): (Scalar, Scalar)) -> RewardFit {
    RewardFit::Net(RewardNet {
        net: constant(3, &[value]),
        min,
        max,
        record: record(),
    })
}

/// A member moving `x` by `dx` per step (scaled units: `x` spans 10, so 1 is 0.2).
fn member(dx: Scalar, reward: RewardNets) -> MbeMember {
    MbeMember {
        transition: TransitionModel {
            net: constant(3, &[dx * 0.2]),
            delta_scale: vec![1.0],
            record: record(),
        },
        reward,
        step_reward_max: -1.0,
        ends: Default::default(),
    }
}

fn aware() -> RewardNets {
    RewardNets::TerminationAware {
        step: reward_net(-1.0, (-1.0, -1.0)),
        goal: Some(reward_net(10.0, (10.0, 10.0))),
    }
}

fn rollouts(m: &MbeMember, starts: &[[Scalar; 2]], record: usize) -> ssw::ope::ModelRollouts {
    let task = corridor();
    let mut q = QuerySet::new(2);
    for s in starts {
        q.push(s, 0);
    }
    m.rollouts(&RolloutRequest {
        task: &task,
        policy: &UniformRandom { n_actions: 1 } as &dyn ssw::policy::Policy,
        queries: q.queries(),
        gamma: GAMMA,
        streams: Streams::new(0, "corridor"),
        record,
        chunk: 0,
        visit_every: 0,
    })
    .unwrap()
}

fn close(a: Scalar, b: Scalar) -> bool {
    (a - b).abs() < 1e-9
}

/// From x = 2.5: steps to 3.5, 4.5 (-1 each) and 5.5, the goal (+10, once), so
/// `Q = -1 - 0.99 + 0.99^2 10`. Dropping the terminal step's reward (as some
/// model-based evaluators do) would give `-1.99`; paying it again, more.
#[test]
fn the_terminal_step_reward_is_counted_exactly_once() {
    let out = rollouts(&member(1.0, aware()), &[[2.5, 0.0]], 5);
    let want = -1.0 - GAMMA + GAMMA * GAMMA * 10.0;
    assert!(close(out.q[0], want), "{} vs {want}", out.q[0]);
    assert_eq!(out.steps, vec![3]);
    assert_eq!((out.horizon_ends, out.bonus_without_termination), (0, 0));
    let p = &out.paths[0];
    assert_eq!(p.ended_at, Some(3));
    // CR_t: -1, -1.99, then the goal step's reward, held after the end.
    assert!(close(p.discounted_rewards[0], -1.0));
    assert!(close(p.discounted_rewards[1], -1.0 - GAMMA));
    assert!(p.discounted_rewards[2..].iter().all(|&c| close(c, want)));
}

/// The goal net pays only on steps whose predicted next state is a goal: a rollout that
/// runs into the horizon short of the goal is paid the step net's -1 at every step.
#[test]
fn the_goal_net_pays_only_on_goal_steps() {
    // From x = 0 at t = 27: x = 1, 2, 3 and the horizon, no goal.
    let out = rollouts(&member(1.0, aware()), &[[0.0, 27.0], [3.5, 0.0]], 4);
    let three = -1.0 - GAMMA - GAMMA * GAMMA;
    assert!(close(out.q[0], three), "{}", out.q[0]);
    assert_eq!(out.steps, vec![3, 2]);
    assert_eq!(
        out.horizon_ends, 1,
        "the first ended at the horizon, the second at the goal"
    );
    assert!(close(out.q[1], -1.0 + GAMMA * 10.0), "{}", out.q[1]);
}

/// A model that keeps the state just short of the goal (x = 4.5 forever) with a reward
/// net that pays the goal's +10 there, as a `(s, a)` net extrapolating the bonus does:
/// the literal model collects +10 for all 30 steps to the horizon (29 of them bonuses
/// without termination); the termination-aware step net is clamped to the non-goal
/// rewards and pays -1, and the goal net is never asked.
#[test]
fn a_state_action_net_loops_where_the_termination_aware_model_does_not() {
    let literal = member(0.0, RewardNets::StateAction(reward_net(10.0, (-1.0, 10.0))));
    let out = rollouts(&literal, &[[4.5, 0.0]], 0);
    let thirty = (1.0 - GAMMA.powi(30)) / (1.0 - GAMMA);
    assert!(close(out.q[0], 10.0 * thirty), "{}", out.q[0]);
    assert_eq!(out.steps, vec![30]);
    assert_eq!((out.horizon_ends, out.bonus_without_termination), (1, 29));
    let extrapolating = RewardNets::TerminationAware {
        step: reward_net(10.0, (-1.0, -1.0)),
        goal: Some(RewardFit::Fixed {
            value: 10.0,
            count: 1,
        }),
    };
    let out = rollouts(&member(0.0, extrapolating), &[[4.5, 0.0]], 0);
    assert!(close(out.q[0], -thirty), "{}", out.q[0]);
    assert_eq!((out.horizon_ends, out.bonus_without_termination), (1, 0));
    assert_eq!(
        out.clamped_rewards, 30,
        "every step-net reward was clamped to -1"
    );
}

/// The split behind the two nets: goal entries are terminal transitions into the goal;
/// an episode cut by the horizon is a step like any other.
#[test]
fn steps_cut_by_the_horizon_train_the_step_net() {
    let task = corridor();
    let mut d = Dataset::new(2);
    let mut push = |episode, t: usize, x: Scalar, x2: Scalar, reward, done| {
        d.push(Transition {
            episode,
            t,
            state: &[x, t as Scalar],
            action: 0,
            reward,
            next_state: &[x2, (t + 1) as Scalar],
            terminated: done,
        });
    };
    push(0, 0, 3.5, 4.5, -1.0, false);
    push(0, 1, 4.5, 5.5, 10.0, true); // into the goal
    push(1, 29, 1.0, 2.0, -1.0, true); // cut by the horizon
    push(2, 0, 4.9, 5.0, 10.0, true); // onto the goal's edge (inclusive)
    let (steps, goals) = reward_split(&d, &task, Termination::Declared);
    assert_eq!(steps.rewards, vec![-1.0, -1.0]);
    assert_eq!(steps.t, vec![0, 29]);
    assert_eq!(goals.rewards, vec![10.0, 10.0]);
    assert!(task.is_terminal(&[2.0, 30.0]) && !task.is_goal(&[2.0, 30.0]));
}

/// A reward model that pays one value everywhere says so, and two ensembles with the same
/// transitions and the same such value predict alike (their rollouts are shared).
#[test]
fn constant_reward_models_are_recognized() {
    let fixed = |v| RewardFit::Fixed {
        value: v,
        count: 10,
    };
    let aware = |goal| RewardNets::TerminationAware {
        step: fixed(-1.0),
        goal,
    };
    assert_eq!(aware(None).constant(), Some(-1.0));
    assert_eq!(aware(Some(fixed(-1.0))).constant(), Some(-1.0));
    assert_eq!(aware(Some(fixed(10.0))).constant(), None);
    assert_eq!(RewardNets::StateAction(fixed(-1.0)).constant(), Some(-1.0));
    assert_eq!(
        RewardNets::StateAction(reward_net(-1.0, (-1.0, -1.0))).constant(),
        None
    );
    let ens = |reward| {
        ssw::ope::MbeEnsemble::from_members(vec![member(1.0, reward), member(1.0, aware(None))])
            .unwrap()
    };
    let a = ens(RewardNets::StateAction(fixed(-1.0)));
    assert!(a.predicts_like(&ens(aware(Some(fixed(-1.0))))));
    assert!(!a.predicts_like(&ens(aware(Some(fixed(10.0))))));
}

/// A learned rule replaces the declared one: a sharp classifier of "x >= 6.5" (a logit of
/// `200 (z - 0.3)` on the scaled `z = x / 5 - 1`) ends the rollout from x = 2.5 on the
/// step to 6.5 (4 steps), past the declared goal at 5 that no longer ends it, and the
/// goal net pays on that step, once; the query's own state is judged only by the time
/// limit.
#[test]
fn a_learned_rule_ends_rollouts_where_its_classifier_says() {
    let mut m = member(1.0, aware());
    m.ends = common::termination_rule(&[200.0], -60.0);
    let out = rollouts(&m, &[[2.5, 0.0], [5.5, 0.0]], 5);
    let want = -1.0 - GAMMA - GAMMA.powi(2) + GAMMA.powi(3) * 10.0;
    assert!(close(out.q[0], want), "{} vs {want}", out.q[0]);
    assert_eq!(out.steps, vec![4, 1]);
    assert_eq!(out.paths[0].ended_at, Some(4));
    assert_eq!(out.horizon_ends, 0);
    // From 5.5 (inside the declared goal, which no longer ends anything): one step.
    assert!(close(out.q[1], 10.0), "{}", out.q[1]);
}
