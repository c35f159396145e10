//! A network policy exported from a framework as a NumPy archive: the weights of an MLP
//! as `torch.nn.Sequential(...).state_dict()` names them, plus what the state dict does
//! not hold (the activation, the input normalisation, epsilon). Loading checks every
//! shape against the task.
//!
//! Arrays of the archive:
//!
//! - `<prefix><k>.weight` (`out x in`) and `<prefix><k>.bias` (`out`) for each linear
//!   layer, `k` its index in the `Sequential` (`0, 2, 4, ...` when activations sit
//!   between; any increasing integers; one prefix shared by all, e.g. `q_net.`), float32
//!   (widened exactly) or float64. The first layer reads the task's state features, the
//!   last scores its actions; the policy is greedy in those scores.
//! - `activation`: `"relu"` or `"tanh"` (a 0-d string array), between linear layers.
//! - optional input normalisation, applied to the state before the first layer: either
//!   `input_low` and `input_high` (each feature mapped from `[low, high]` onto
//!   `[-1, 1]`, as ssw's own networks read states), or `input_mean` and `input_std`
//!   (`(x - mean) / std`, computed as the same affine map with `low = mean - std`,
//!   `high = mean + std`). Without either the network reads raw states.
//! - optional `epsilon` (0-d float in `[0, 1]`): probability of a uniformly random
//!   action.
//!
//! An *actor* for a task with a box of continuous actions ([`parse_actor_npz`]) has the
//! same layers, input normalisation and `activation`; its last layer outputs the `k`
//! action dimensions (the mean, for a Gaussian), and beside them:
//!
//! - `action_squash`: `"tanh"` (the output's `tanh` scaled onto the bounds: TD3, DDPG,
//!   SAC) or `"clip"` (the output clipped to the bounds: a linear actor, PPO), a 0-d
//!   string;
//! - for a Gaussian actor with a state-independent log-std (PPO), `log_std` of shape
//!   `(k,)`; for one whose log-std is a second head on the last hidden layer (SAC),
//!   `log_std.weight` (`k x h`) and `log_std.bias` (`k`), optionally with 0-d
//!   `log_std_min` and `log_std_max` (the clamp; default -20 and 2). Without either the
//!   actor is deterministic.

use std::collections::BTreeMap;

use super::npz::{NpyArray, NpyValues, Npz};
use crate::env::Task;
use crate::nn::{Layer, NetSpec, Network, ParamLayout, Params};
use crate::policy::{Actor, ActorSpec, LogStd, QPolicy, Squash};
use crate::scaling::FeatureScaler;
use crate::{Error, Result, Scalar};

/// Arrays other than layer weights a policy archive may hold.
const EXTRAS: [&str; 6] = [
    "activation",
    "input_low",
    "input_high",
    "input_mean",
    "input_std",
    "epsilon",
];

/// Arrays other than layer weights an actor archive may hold.
const ACTOR_EXTRAS: [&str; 11] = [
    "activation",
    "input_low",
    "input_high",
    "input_mean",
    "input_std",
    "action_squash",
    "log_std",
    "log_std.weight",
    "log_std.bias",
    "log_std_min",
    "log_std_max",
];

/// One linear layer's arrays.
#[derive(Default)]
struct Linear<'a> {
    weight: Option<(&'a str, &'a NpyArray)>,
    bias: Option<(&'a str, &'a NpyArray)>,
}

/// `name` split as `<prefix><k>.<weight|bias>`.
fn layer_key(name: &str) -> Option<(&str, u64, &str)> {
    let (head, part) = name.rsplit_once('.')?;
    if part != "weight" && part != "bias" {
        return None;
    }
    let digits = head.len() - head.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    if digits == 0 {
        return None;
    }
    let (prefix, k) = head.split_at(head.len() - digits);
    Some((prefix, k.parse().ok()?, part))
}

/// The linear layers of the archive, in index order; `extras` are the other arrays it
/// may hold.
fn linear_layers<'a>(npz: &'a Npz, extras: &[&str]) -> Result<Vec<Linear<'a>>> {
    let mut layers: BTreeMap<u64, Linear<'_>> = BTreeMap::new();
    let mut prefix: Option<&str> = None;
    for (name, array) in &npz.arrays {
        if extras.contains(&name.as_str()) {
            continue;
        }
        let Some((p, k, part)) = layer_key(name) else {
            return Err(npz.err(
                name,
                None,
                format!(
                    "not a layer's weight or bias (<prefix><k>.weight, <prefix><k>.bias) \
                     nor one of {}",
                    extras.join(", ")
                ),
            ));
        };
        if *prefix.get_or_insert(p) != p {
            return Err(npz.err(
                name,
                None,
                format!(
                    "prefix {p:?} differs from the other layers' {:?}",
                    prefix.unwrap_or("")
                ),
            ));
        }
        let layer = layers.entry(k).or_default();
        match part {
            "weight" => layer.weight = Some((name, array)),
            _ => layer.bias = Some((name, array)),
        }
    }
    if layers.is_empty() {
        return Err(Error::Parse {
            path: npz.source.clone(),
            location: "archive".into(),
            reason: "no layer weights (0.weight, 0.bias, ...): is this a policy archive?".into(),
        });
    }
    Ok(layers.into_values().collect())
}

/// The network's spec and parameters, checking that the widths chain; `head`, when
/// given, is a second linear layer reading what the last one reads, its outputs
/// appended to the last layer's.
fn network(
    npz: &Npz,
    layers: &[Linear<'_>],
    activation: Layer,
    head: Option<Linear<'_>>,
) -> Result<Network> {
    let (mut specs, mut layout, mut data) = (Vec::new(), ParamLayout::new(), Vec::new());
    let mut width: Option<usize> = None;
    for (i, layer) in layers.iter().enumerate() {
        let head = head.as_ref().filter(|_| i + 1 == layers.len());
        let (Some((wname, w)), Some((bname, b))) = (layer.weight, layer.bias) else {
            let (have, missing) = match (layer.weight, layer.bias) {
                (Some((n, _)), None) => (n, "its bias"),
                (None, Some((n, _))) => (n, "its weight"),
                _ => unreachable!("a layer is created by one of its arrays"),
            };
            return Err(npz.err(have, None, format!("{missing} is missing")));
        };
        let [out, inp] = w.shape[..] else {
            return Err(npz.err(
                wname,
                None,
                format!("shape {:?}; expected (out, in)", w.shape),
            ));
        };
        if b.shape != [out] {
            return Err(npz.err(
                bname,
                None,
                format!("shape {:?}; expected ({out},)", b.shape),
            ));
        }
        if let Some(prev) = width
            && prev != inp
        {
            return Err(npz.err(
                wname,
                None,
                format!("reads {inp} inputs, but the layer before gives {prev}"),
            ));
        }
        if i > 0 {
            specs.push(activation);
        }
        let extra = match head {
            Some(h) => Some(head_arrays(npz, h, inp)?),
            None => None,
        };
        let total = out + extra.map_or(0, |((_, hw), _)| hw.shape[0]);
        specs.push(Layer::Affine {
            inputs: inp,
            outputs: total,
        });
        // PyTorch's `out x in` row-major weight has the flat order of ssw's `in x out`
        // column-major one; a head's rows follow the layer's (and its biases theirs).
        layout.push(inp, total);
        layout.push(1, total);
        data.extend(finite_numbers(npz, wname, w)?);
        if let Some(((hname, hw), _)) = extra {
            data.extend(finite_numbers(npz, hname, hw)?);
        }
        data.extend(finite_numbers(npz, bname, b)?);
        if let Some((_, (hname, hb))) = extra {
            data.extend(finite_numbers(npz, hname, hb)?);
        }
        width = Some(total);
    }
    let spec = NetSpec::new(specs)?;
    Network::from_parts(spec, Params::from_data(layout, data)?)
}

/// A head's weight and bias, each with its name.
type HeadArrays<'a> = ((&'a str, &'a NpyArray), (&'a str, &'a NpyArray));

/// The head's arrays, checked to read `inputs` values (what the last layer reads).
fn head_arrays<'a>(npz: &Npz, head: &Linear<'a>, inputs: usize) -> Result<HeadArrays<'a>> {
    let (Some((wname, w)), Some((bname, b))) = (head.weight, head.bias) else {
        let have = head.weight.or(head.bias).map_or("log_std", |(n, _)| n);
        return Err(npz.err(have, None, "a head needs its weight and its bias"));
    };
    if w.shape.len() != 2 || w.shape[1] != inputs {
        return Err(npz.err(
            wname,
            None,
            format!(
                "shape {:?}; expected (k, {inputs}): it reads what the last layer reads",
                w.shape
            ),
        ));
    }
    if b.shape != [w.shape[0]] {
        return Err(npz.err(
            bname,
            None,
            format!("shape {:?}; expected ({},)", b.shape, w.shape[0]),
        ));
    }
    Ok(((wname, w), (bname, b)))
}

/// Errors unless the network's first layer reads `d` state features (naming its array).
fn reads_states(npz: &Npz, layers: &[Linear<'_>], net: &Network, d: usize) -> Result<()> {
    if net.inputs() == d {
        return Ok(());
    }
    let first = layers[0].weight.map_or("0.weight", |(name, _)| name);
    Err(npz.err(
        first,
        None,
        format!(
            "the first layer reads {} state features, the task's states have {d}",
            net.inputs()
        ),
    ))
}

/// A 0-d (or one-element) array's only value.
fn scalar_of<'a>(npz: &Npz, name: &str, array: &'a NpyArray) -> Result<&'a NpyValues> {
    if array.len() != 1 {
        return Err(npz.err(
            name,
            None,
            format!("shape {:?}; expected one value", array.shape),
        ));
    }
    Ok(&array.values)
}

fn activation(npz: &Npz) -> Result<Layer> {
    let array = npz.require(
        "activation",
        "the state dict does not say which activation sits between the layers: add \
         activation=\"relu\" or \"tanh\"",
    )?;
    match scalar_of(npz, "activation", array)? {
        NpyValues::Text(v) if v[0] == "relu" => Ok(Layer::Relu),
        NpyValues::Text(v) if v[0] == "tanh" => Ok(Layer::Tanh),
        NpyValues::Text(v) => Err(npz.err(
            "activation",
            None,
            format!("{:?} is not supported; expected \"relu\" or \"tanh\"", v[0]),
        )),
        _ => Err(npz.err(
            "activation",
            None,
            "expected a string, \"relu\" or \"tanh\"",
        )),
    }
}

/// A normalisation vector of `d` finite values.
fn feature_vector(npz: &Npz, name: &str, d: usize) -> Result<Vec<Scalar>> {
    let array = &npz.arrays[name];
    if array.shape != [d] {
        return Err(npz.err(
            name,
            None,
            format!(
                "shape {:?}; expected ({d},), one value per state feature",
                array.shape
            ),
        ));
    }
    finite_numbers(npz, name, array)
}

/// Array `name`'s values as numbers, every one finite.
fn finite_numbers(npz: &Npz, name: &str, array: &NpyArray) -> Result<Vec<Scalar>> {
    let values = npz.numbers(name, array)?;
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(npz.err(name, Some(k.to_string()), "not a finite number"));
    }
    Ok(values)
}

/// The input normalisation as a [`FeatureScaler`] (see the module documentation).
fn input_scaler(npz: &Npz, d: usize) -> Result<FeatureScaler> {
    let has = |n: &str| npz.arrays.contains_key(n);
    let pair = |a: &str, b: &str| -> Result<Option<(Vec<Scalar>, Vec<Scalar>)>> {
        match (has(a), has(b)) {
            (false, false) => Ok(None),
            (true, true) => Ok(Some((
                feature_vector(npz, a, d)?,
                feature_vector(npz, b, d)?,
            ))),
            (true, false) => Err(npz.err(b, None, format!("missing: {a} needs {b}"))),
            (false, true) => Err(npz.err(a, None, format!("missing: {b} needs {a}"))),
        }
    };
    let bounds = pair("input_low", "input_high")?;
    let moments = pair("input_mean", "input_std")?;
    let (lo, hi) = match (bounds, moments) {
        (Some(_), Some(_)) => {
            return Err(npz.err(
                "input_mean",
                None,
                "give input_low/input_high or input_mean/input_std, not both",
            ));
        }
        (Some((lo, hi)), None) => {
            if let Some(j) = (0..d).find(|&j| lo[j] >= hi[j]) {
                return Err(npz.err("input_high", Some(j.to_string()), "must exceed input_low"));
            }
            (lo, hi)
        }
        (None, Some((mean, std))) => {
            if let Some(j) = (0..d).find(|&j| std[j] <= 0.0) {
                return Err(npz.err("input_std", Some(j.to_string()), "must be > 0"));
            }
            (
                mean.iter().zip(&std).map(|(m, s)| m - s).collect(),
                mean.iter().zip(&std).map(|(m, s)| m + s).collect(),
            )
        }
        (None, None) => (vec![-1.0; d], vec![1.0; d]),
    };
    FeatureScaler::new(lo, hi)
}

fn epsilon(npz: &Npz) -> Result<Scalar> {
    let Some(array) = npz.arrays.get("epsilon") else {
        return Ok(0.0);
    };
    scalar_of(npz, "epsilon", array)?;
    let e = npz.numbers("epsilon", array)?[0];
    if !(0.0..=1.0).contains(&e) {
        return Err(npz.err("epsilon", None, format!("{e} is not in [0, 1]")));
    }
    Ok(e)
}

/// The policy in a policy archive (see the [module documentation](self)), checked
/// against `task`'s state width and action count.
///
/// # Errors
/// [`Error::Parse`] naming the array when one is missing, unexpected, of the wrong shape
/// or holds a value out of range.
pub fn parse_policy_npz(bytes: &[u8], source: &str, task: &dyn Task) -> Result<QPolicy> {
    let npz = Npz::parse(bytes, source)?;
    let layers = linear_layers(&npz, &EXTRAS)?;
    let net = network(&npz, &layers, activation(&npz)?, None)?;
    let (d, n) = (task.state_dim(), task.n_actions());
    reads_states(&npz, &layers, &net, d)?;
    let last = layers[layers.len() - 1]
        .weight
        .map_or("weight", |(name, _)| name);
    if net.outputs() != n {
        return Err(npz.err(
            last,
            None,
            format!(
                "the last layer scores {} actions, the task has {n}",
                net.outputs()
            ),
        ));
    }
    QPolicy::new(net, input_scaler(&npz, d)?, epsilon(&npz)?)
}

/// A 0-d string array's value.
fn text_of<'a>(npz: &Npz, name: &str, array: &'a NpyArray) -> Result<&'a str> {
    match scalar_of(npz, name, array)? {
        NpyValues::Text(v) => Ok(&v[0]),
        _ => Err(npz.err(name, None, "expected a string")),
    }
}

/// A 0-d float array's value, or `default` without the array.
fn optional_number(npz: &Npz, name: &str, default: Scalar) -> Result<Scalar> {
    let Some(array) = npz.arrays.get(name) else {
        return Ok(default);
    };
    scalar_of(npz, name, array)?;
    Ok(finite_numbers(npz, name, array)?[0])
}

/// The actor's noise: a fixed `log_std` vector, a `log_std.weight`/`log_std.bias` head
/// (returned for the network to append), or none.
fn actor_noise<'a>(npz: &'a Npz, k: usize) -> Result<(LogStd, Option<Linear<'a>>)> {
    let get = |n: &str| npz.arrays.get_key_value(n).map(|(n, a)| (n.as_str(), a));
    let head = Linear {
        weight: get("log_std.weight"),
        bias: get("log_std.bias"),
    };
    let fixed = npz.arrays.get("log_std");
    match (fixed, head.weight.is_some() || head.bias.is_some()) {
        (Some(_), true) => Err(npz.err(
            "log_std",
            None,
            "give log_std (state-independent) or log_std.weight/log_std.bias (a head), not both",
        )),
        (Some(array), false) => {
            if array.shape != [k] {
                return Err(npz.err(
                    "log_std",
                    None,
                    format!(
                        "shape {:?}; expected ({k},), one per action dimension",
                        array.shape
                    ),
                ));
            }
            Ok((LogStd::Fixed(finite_numbers(npz, "log_std", array)?), None))
        }
        (None, true) => {
            let min = optional_number(npz, "log_std_min", -20.0)?;
            let max = optional_number(npz, "log_std_max", 2.0)?;
            Ok((LogStd::FromNetwork { min, max }, Some(head)))
        }
        (None, false) => {
            for name in ["log_std_min", "log_std_max"] {
                if npz.arrays.contains_key(name) {
                    return Err(npz.err(name, None, "a clamp without a log_std head"));
                }
            }
            Ok((LogStd::Deterministic, None))
        }
    }
}

/// The actor in an actor archive (see the [module documentation](self)), checked against
/// `task`'s state width and action box.
///
/// # Errors
/// [`Error::Parse`] naming the array when one is missing, unexpected, of the wrong shape
/// or holds a value out of range, or when the task's actions are not a box.
pub fn parse_actor_npz(bytes: &[u8], source: &str, task: &dyn Task) -> Result<Actor> {
    let npz = Npz::parse(bytes, source)?;
    let Some(bounds) = task.action_space().as_box() else {
        return Err(npz.err(
            "archive",
            None,
            "an actor needs a task with a box of continuous actions",
        ));
    };
    let (d, k) = (task.state_dim(), bounds.dim());
    let squash = npz.require(
        "action_squash",
        "the state dict does not say how outputs become actions: add action_squash=\"tanh\" \
         (TD3, DDPG, SAC) or \"clip\" (a linear output, PPO)",
    )?;
    let squash: Squash = text_of(&npz, "action_squash", squash)?
        .parse()
        .map_err(|e: Error| npz.err("action_squash", None, e.to_string()))?;
    let layers = linear_layers(&npz, &ACTOR_EXTRAS)?;
    let (log_std, head) = actor_noise(&npz, k)?;
    let net = network(&npz, &layers, activation(&npz)?, head)?;
    reads_states(&npz, &layers, &net, d)?;
    let last = layers[layers.len() - 1]
        .weight
        .map_or("weight", |(name, _)| name);
    let mean = layers[layers.len() - 1]
        .weight
        .map_or(0, |(_, w)| w.shape[0]);
    if mean != k {
        return Err(npz.err(
            last,
            None,
            format!("the last layer outputs {mean} values, the task's actions have {k} dimensions"),
        ));
    }
    if let LogStd::FromNetwork { .. } = log_std
        && net.outputs() != 2 * k
    {
        return Err(npz.err(
            "log_std.weight",
            None,
            format!(
                "outputs {} log-stds, the task's actions have {k} dimensions",
                net.outputs() - k
            ),
        ));
    }
    let spec = ActorSpec {
        net,
        scaler: input_scaler(&npz, d)?,
        squash,
        log_std,
    };
    Actor::new(spec, bounds.clone()).map_err(|e| npz.err("archive", None, e.to_string()))
}
