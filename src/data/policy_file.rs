//! Reading the policy to evaluate: a network policy in the project's JSON format (a
//! whole policy fixture, or just its `policy` object), a network exported from PyTorch or
//! JAX as a NumPy archive ([`super::policy_npz`], the `npz` feature), or an action table
//! ([`super::action_table`]). Networks are checked against the task's state width and
//! action count.

use super::action_table::ActionTable;
use crate::env::{ActionBox, Task};
use crate::policy::fixtures::PolicyFixture;
use crate::policy::process::ProcessPolicy;
use crate::policy::{Actor, ActorSpec, ContinuousPolicy, Policy, QPolicy};
use crate::{Error, Result};

fn parse_err(source: &str, location: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Parse {
        path: source.to_string(),
        location: location.into(),
        reason: reason.into(),
    }
}

fn read(path: &std::path::Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// An actor for a task whose actions lie in `bounds`.
fn parse_actor(
    bytes: &[u8],
    source: &str,
    task: &dyn Task,
    bounds: &ActionBox,
) -> Result<EvalPolicy> {
    if bytes.starts_with(b"PK") {
        return actor_npz(bytes, source, task);
    }
    let spec: ActorSpec = serde_json::from_slice(bytes).map_err(|e| {
        parse_err(
            source,
            format!("line {}, column {}", e.line(), e.column()),
            format!("an actor for a box of actions (`net`, `scaler`, `squash`, `log_std`): {e}"),
        )
    })?;
    if spec.net.inputs() != task.state_dim() {
        return Err(parse_err(
            source,
            "network input layer",
            format!(
                "reads {} state features, the task's states have {}",
                spec.net.inputs(),
                task.state_dim()
            ),
        ));
    }
    Actor::new(spec, bounds.clone())
        .map(EvalPolicy::Actor)
        .map_err(|e| parse_err(source, "actor", e.to_string()))
}

#[cfg(feature = "npz")]
fn actor_npz(bytes: &[u8], source: &str, task: &dyn Task) -> Result<EvalPolicy> {
    super::policy_npz::parse_actor_npz(bytes, source, task).map(EvalPolicy::Actor)
}

#[cfg(not(feature = "npz"))]
fn actor_npz(_: &[u8], source: &str, _: &dyn Task) -> Result<EvalPolicy> {
    Err(parse_err(
        source,
        "archive",
        "a NumPy archive (.npz) actor needs the `npz` feature",
    ))
}

#[cfg(feature = "npz")]
fn npz_policy(bytes: &[u8], source: &str, task: &dyn Task) -> Result<EvalPolicy> {
    super::policy_npz::parse_policy_npz(bytes, source, task).map(EvalPolicy::Network)
}

#[cfg(not(feature = "npz"))]
fn npz_policy(_: &[u8], source: &str, _: &dyn Task) -> Result<EvalPolicy> {
    Err(parse_err(
        source,
        "archive",
        "a NumPy archive (.npz) policy needs the `npz` feature",
    ))
}

/// How the policy to evaluate is given.
#[derive(Clone, Debug)]
pub enum EvalPolicy {
    /// A Q-network policy (greedy, or epsilon-greedy).
    Network(QPolicy),
    /// Another program answering batches of states (`--policy-command`).
    Program(std::sync::Arc<ProcessPolicy>),
    /// A function of the caller's answering batches of states (a Python callable).
    Callback(std::sync::Arc<crate::policy::callback::CallbackPolicy>),
    /// Actions at the logged states only.
    Table(ActionTable),
    /// A continuous-action actor (deterministic or Gaussian).
    Actor(Actor),
}

impl EvalPolicy {
    /// The policy as one that acts in any state (`None` for an action table, which knows
    /// only the logged states).
    pub fn acting(&self) -> Option<&(dyn Policy + 'static)> {
        match self {
            EvalPolicy::Network(p) => Some(p),
            EvalPolicy::Program(p) if !p.is_continuous() => Some(&**p),
            EvalPolicy::Callback(p) if !p.is_continuous() => Some(&**p),
            _ => None,
        }
    }

    /// The policy as one choosing continuous actions (`None` unless it is an actor or a
    /// program started for a box).
    pub fn continuous(&self) -> Option<&(dyn ContinuousPolicy + 'static)> {
        match self {
            EvalPolicy::Actor(a) => Some(a),
            EvalPolicy::Program(p) if p.is_continuous() => Some(&**p),
            EvalPolicy::Callback(p) if p.is_continuous() => Some(&**p),
            _ => None,
        }
    }

    /// The action table, if the policy is one.
    pub fn table(&self) -> Option<&ActionTable> {
        match self {
            EvalPolicy::Table(t) => Some(t),
            _ => None,
        }
    }
}

/// Reads a policy file: JSON (a policy fixture as in `fixtures/policies/`, or a bare
/// network policy), a NumPy archive of a framework's network (recognised by its zip
/// signature) or an action table (CSV). The network must read the task's state
/// width and output one value per action.
pub fn load_policy(path: &std::path::Path, task: &dyn Task) -> Result<EvalPolicy> {
    let bytes = read(path)?;
    let source = path.display().to_string();
    parse_policy(&bytes, &source, task)
}

/// [`load_policy`] on bytes; `source` names them in errors. For a task with a box of
/// actions the policy is an actor: a NumPy archive ([`parse_actor_npz`]) or an actor in
/// the project's JSON ([`ActorSpec`]).
///
/// [`parse_actor_npz`]: super::policy_npz::parse_actor_npz
pub fn parse_policy(bytes: &[u8], source: &str, task: &dyn Task) -> Result<EvalPolicy> {
    if let Some(bounds) = task.action_space().as_box() {
        return parse_actor(bytes, source, task, bounds);
    }
    if bytes.starts_with(b"PK") {
        return npz_policy(bytes, source, task);
    }
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace()).copied();
    if first != Some(b'{') {
        return Ok(EvalPolicy::Table(ActionTable::parse(
            bytes,
            source,
            task.n_actions(),
        )?));
    }
    let json_err = |e: serde_json::Error| {
        parse_err(
            source,
            format!("line {}, column {}", e.line(), e.column()),
            e.to_string(),
        )
    };
    let value: serde_json::Value = serde_json::from_slice(bytes).map_err(json_err)?;
    let policy: QPolicy = if value.get("policy").is_some() {
        serde_json::from_value::<PolicyFixture>(value)
            .map_err(|e| parse_err(source, "policy fixture", e.to_string()))?
            .policy
    } else {
        serde_json::from_value(value)
            .map_err(|e| parse_err(source, "network policy", e.to_string()))?
    };
    let policy = QPolicy::new(policy.net, policy.scaler, policy.epsilon)
        .map_err(|e| parse_err(source, "network", e.to_string()))?;
    let (d, n) = (task.state_dim(), task.n_actions());
    if policy.net.inputs() != d {
        return Err(parse_err(
            source,
            "network input layer",
            format!(
                "reads {} state features, the task's states have {d}",
                policy.net.inputs()
            ),
        ));
    }
    if policy.net.outputs() != n {
        return Err(parse_err(
            source,
            "network output layer",
            format!("scores {} actions, the task has {n}", policy.net.outputs()),
        ));
    }
    Ok(EvalPolicy::Network(policy))
}
