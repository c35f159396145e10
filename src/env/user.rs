//! A user's own task, declared in a small JSON spec: discount, horizon, number of
//! actions (or, for continuous actions, their bounds), per-feature bounds, which feature is the time step (if any) and optionally a
//! declared termination rule: a goal box, a box the episode ends on leaving, boxes it
//! ends on entering. It carries no dynamics (a [`Task`], not an
//! [`Environment`](super::Environment)): it is what model-based rollouts and FQE need to
//! evaluate a policy on logged data.
//!
//! ```json
//! {
//!   "name": "my-task",
//!   "gamma": 0.99,
//!   "horizon": 300,
//!   "n_actions": 3,
//!   "lower": [-1.2, -0.07, 0],
//!   "upper": [0.6, 0.07, 300],
//!   "time_feature": 2,
//!   "goal": { "lower": [0.5, null, null], "upper": [null, null, null] }
//! }
//! ```
//!
//! A state is terminal when every bounded coordinate of the goal box holds (bounds are
//! inclusive, `null` is unbounded), or when its time feature reaches the horizon. Model
//! rollouts also stop after `horizon` steps, which ends them on tasks without a time
//! feature.
//!
//! A task whose episodes end when the state leaves a region (a pole that falls, a cart
//! off its track) declares the region it stays in, and a task that ends in any of several
//! places declares them as a list:
//!
//! ```json
//! {
//!   "terminate_outside": { "lower": [-2.4, null, -0.2095, null], "upper": [2.4, null, 0.2095, null] },
//!   "terminate_inside": [ { "lower": [0.9, null], "upper": [null, null] } ]
//! }
//! ```
//!
//! (beside the other fields). A state is then also terminal when some bounded coordinate
//! of `terminate_outside` fails, or when it lies in one of the `terminate_inside` boxes.
//! The goal, the regions and the time feature are the task's *declared* rule; without
//! one, `ssw evaluate` learns when episodes end from the log's terminations
//! (docs/method.md §7a).

use serde::{Deserialize, Serialize};

use super::action_space::{ActionBox, ActionSpace};
use super::task::Task;
use crate::{Error, Result, Scalar};

/// A box of states (a goal, or a termination region): per feature an optional inclusive
/// lower and upper bound.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalBox {
    /// Lower bound per feature (`null`: none).
    pub lower: Vec<Option<Scalar>>,
    /// Upper bound per feature (`null`: none).
    pub upper: Vec<Option<Scalar>>,
}

impl GoalBox {
    /// Whether `state` lies in the box.
    pub fn contains(&self, state: &[Scalar]) -> bool {
        state.iter().enumerate().all(|(j, &v)| {
            self.lower
                .get(j)
                .copied()
                .flatten()
                .is_none_or(|lo| v >= lo)
                && self
                    .upper
                    .get(j)
                    .copied()
                    .flatten()
                    .is_none_or(|hi| v <= hi)
        })
    }
}

fn default_name() -> String {
    "user".to_string()
}

/// The JSON spec of a user's task (see the [module documentation](self)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// A name for messages and random-stream labels (default `user`).
    #[serde(default = "default_name")]
    pub name: String,
    /// Discount in `(0, 1]`.
    pub gamma: Scalar,
    /// Maximum steps per episode (at least 1).
    pub horizon: usize,
    /// Number of discrete actions (at least 1), for a discrete action space; exactly
    /// one of this and the box bounds `action_low`/`action_high`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n_actions: Option<usize>,
    /// Lower bound per action dimension, for a box action space (with `action_high`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_low: Option<Vec<Scalar>>,
    /// Upper bound per action dimension, for a box action space (with `action_low`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_high: Option<Vec<Scalar>>,
    /// Lower bound per state feature.
    pub lower: Vec<Scalar>,
    /// Upper bound per state feature (each above its lower bound).
    pub upper: Vec<Scalar>,
    /// Index of the time-step feature, if the state has one.
    #[serde(default)]
    pub time_feature: Option<usize>,
    /// Goal region ending an episode, if any.
    #[serde(default)]
    pub goal: Option<GoalBox>,
    /// The region an episode stays in: leaving it ends the episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terminate_outside: Option<GoalBox>,
    /// Regions whose entry ends an episode.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub terminate_inside: Vec<GoalBox>,
}

impl TaskSpec {
    /// Validates the fields; errors name `source` and the field.
    pub fn check(&self, source: &str) -> Result<()> {
        let bad = |field: String, reason: String| Error::Parse {
            path: source.to_string(),
            location: format!("field `{field}`"),
            reason,
        };
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(bad(
                "gamma".into(),
                format!("must lie in (0, 1], got {}", self.gamma),
            ));
        }
        if self.horizon == 0 {
            return Err(bad("horizon".into(), "must be at least 1".into()));
        }
        self.action_space(source)?;
        let d = self.lower.len();
        if d == 0 {
            return Err(bad(
                "lower".into(),
                "needs one bound per state feature, got none".into(),
            ));
        }
        if self.upper.len() != d {
            return Err(bad(
                "upper".into(),
                format!("has {} bounds, `lower` has {d}", self.upper.len()),
            ));
        }
        for j in 0..d {
            let (lo, hi) = (self.lower[j], self.upper[j]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(bad(
                    format!("lower[{j}], upper[{j}]"),
                    format!("need finite bounds with lower < upper, got {lo} and {hi}"),
                ));
            }
        }
        if let Some(t) = self.time_feature {
            if t >= d {
                return Err(bad(
                    "time_feature".into(),
                    format!("is {t}, but states have {d} features (0..{d})"),
                ));
            }
            if d == 1 {
                return Err(bad(
                    "time_feature".into(),
                    "a state that is only a time step leaves nothing to learn".into(),
                ));
            }
        }
        self.check_boxes(d, &bad)
    }

    /// The goal and termination boxes: one entry per feature, each finite or `null`.
    fn check_boxes(&self, d: usize, bad: &dyn Fn(String, String) -> Error) -> Result<()> {
        let boxes = self
            .goal
            .iter()
            .map(|g| ("goal".to_string(), g))
            .chain(
                self.terminate_outside
                    .iter()
                    .map(|g| ("terminate_outside".to_string(), g)),
            )
            .chain(
                self.terminate_inside
                    .iter()
                    .enumerate()
                    .map(|(i, g)| (format!("terminate_inside[{i}]"), g)),
            );
        for (field, g) in boxes {
            for (side, v) in [("lower", &g.lower), ("upper", &g.upper)] {
                let name = format!("{field}.{side}");
                if v.len() != d {
                    return Err(bad(
                        name,
                        format!("has {} entries, states have {d} features", v.len()),
                    ));
                }
                if let Some(j) = v.iter().position(|b| b.is_some_and(|b| !b.is_finite())) {
                    return Err(bad(format!("{name}[{j}]"), "must be finite or null".into()));
                }
            }
        }
        Ok(())
    }

    /// The action space the spec declares: `n_actions` for discrete actions, or
    /// `action_low` with `action_high` for a box; exactly one of the two.
    ///
    /// # Errors
    /// If neither or both are given, `n_actions` is 0, or the box's bounds are invalid;
    /// the error names `source` and the field.
    pub fn action_space(&self, source: &str) -> Result<ActionSpace> {
        let bad = |field: &str, reason: String| Error::Parse {
            path: source.to_string(),
            location: format!("field `{field}`"),
            reason,
        };
        match (self.n_actions, &self.action_low, &self.action_high) {
            (Some(0), None, None) => Err(bad("n_actions", "must be at least 1".into())),
            (Some(n), None, None) => Ok(ActionSpace::Discrete(n)),
            (None, Some(low), Some(high)) => ActionBox::new(low.clone(), high.clone())
                .map(ActionSpace::Box)
                .map_err(|e| match e {
                    Error::InvalidConfig { field, reason } => bad(&field, reason),
                    other => other,
                }),
            (None, None, None) => Err(bad(
                "n_actions",
                "missing: give `n_actions` for discrete actions, or `action_low` and \
                 `action_high` for a box of continuous ones"
                    .into(),
            )),
            (Some(_), _, _) => Err(bad(
                "n_actions",
                "given with `action_low`/`action_high`: a task has discrete actions or a \
                 box, not both"
                    .into(),
            )),
            (None, Some(_), None) => Err(bad(
                "action_high",
                "missing: a box needs `action_low` and `action_high`".into(),
            )),
            (None, None, Some(_)) => Err(bad(
                "action_low",
                "missing: a box needs `action_low` and `action_high`".into(),
            )),
        }
    }

    /// Whether the spec declares a termination rule besides the horizon (a goal, or a
    /// termination region).
    pub fn declares_termination(&self) -> bool {
        self.goal.is_some() || self.terminate_outside.is_some() || !self.terminate_inside.is_empty()
    }

    /// Whether the declared rule ends an episode in `state` (the horizon aside).
    pub fn ends_in(&self, state: &[Scalar]) -> bool {
        self.goal.as_ref().is_some_and(|g| g.contains(state))
            || self
                .terminate_outside
                .as_ref()
                .is_some_and(|g| !g.contains(state))
            || self.terminate_inside.iter().any(|g| g.contains(state))
    }

    /// Parses and validates a spec from bytes; `source` names it in errors, which give
    /// the line and column of a syntax error or the field of an invalid value.
    #[cfg(feature = "json")]
    pub fn parse(bytes: &[u8], source: &str) -> Result<Self> {
        if bytes.iter().all(u8::is_ascii_whitespace) {
            return Err(Error::Parse {
                path: source.to_string(),
                location: "line 1".into(),
                reason: "empty file: expected a JSON task spec".into(),
            });
        }
        let spec: TaskSpec = serde_json::from_slice(bytes).map_err(|e| Error::Parse {
            path: source.to_string(),
            location: format!("line {}, column {}", e.line(), e.column()),
            reason: e.to_string(),
        })?;
        spec.check(source)?;
        Ok(spec)
    }

    /// Reads and validates a spec file.
    #[cfg(feature = "json")]
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&bytes, &path.display().to_string())
    }
}

/// A validated [`TaskSpec`] as a [`Task`].
#[derive(Clone, Debug, PartialEq)]
pub struct UserTask {
    spec: TaskSpec,
    actions: ActionSpace,
}

impl UserTask {
    /// Validates `spec` (errors name `source`).
    pub fn new(spec: TaskSpec, source: &str) -> Result<Self> {
        spec.check(source)?;
        let actions = spec.action_space(source)?;
        Ok(UserTask { spec, actions })
    }

    /// The spec.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }
}

impl Task for UserTask {
    fn name(&self) -> &str {
        &self.spec.name
    }
    fn state_dim(&self) -> usize {
        self.spec.lower.len()
    }
    fn action_space(&self) -> &ActionSpace {
        &self.actions
    }
    fn lower(&self) -> &[Scalar] {
        &self.spec.lower
    }
    fn upper(&self) -> &[Scalar] {
        &self.spec.upper
    }
    fn horizon(&self) -> usize {
        self.spec.horizon
    }
    fn time_feature(&self) -> Option<usize> {
        self.spec.time_feature
    }
    fn is_goal(&self, state: &[Scalar]) -> bool {
        self.spec.ends_in(state)
    }
}
