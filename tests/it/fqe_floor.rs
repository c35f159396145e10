//! What `evaluate` changes in FQE beyond the paper (docs/method.md §14.22-23): a next
//! state at the horizon by the task's time feature ends the bootstrap whatever the log's
//! flags say, no member stops or keeps a network before its target has been synced
//! once per step of the effective horizon, and (§14.24) where the state does not count
//! steps FQE reads the step so that a cut the state does not see ends the bootstrap.

use std::process::Command;

use ssw::Scalar;
use ssw::data::ContinuousDataset;
use ssw::nn::Predictor;
use ssw::ope::fqe::{FqeData, fit, td_error};
use ssw::ope::{FqeConfig, FqeFloor, StopReason};
use ssw::seed::stream;
use ssw::states::States;

use super::continuous_fqe::{action_net, unit};

/// The one-step transitions of `continuous_fqe`, none terminated.
fn one_step(n: usize) -> ContinuousDataset {
    let mut data = super::continuous_fqe::one_step(n, 7);
    data.terminated.iter_mut().for_each(|t| *t = false);
    data
}

/// With `Q(s, a)` = the scaled action, the TD error is `|a/2 - r - gamma live a'/2|`:
/// the ended transitions' targets are their rewards alone.
#[test]
fn ended_transitions_bootstrap_nothing() {
    let data = one_step(9);
    let (scaler, bounds) = unit();
    let draws = States::from_flat(1, (0..9).map(|r| -2.0 + 0.4 * r as Scalar).collect()).unwrap();
    let mut fqe = FqeData::<f64>::continuous_in(&data, &scaler, &bounds, &draws, 1).unwrap();
    let ended: Vec<bool> = (0..9).map(|i| i % 3 == 0).collect();
    fqe.end_bootstrap_at(&ended).unwrap();
    let net = action_net();
    let gamma = 0.9;
    let want = (0..9)
        .map(|i| {
            let live = if ended[i] { 0.0 } else { 1.0 };
            let q = data.actions.row(i)[0] / 2.0;
            (q - data.rewards[i] - gamma * live * draws.row(i)[0] / 2.0).abs()
        })
        .sum::<Scalar>()
        / 9.0;
    let got = td_error(&net, &fqe, gamma, &mut Predictor::new()).unwrap();
    assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    assert!(fqe.end_bootstrap_at(&ended[..8]).is_err());
}

/// The floor's arithmetic: 459 syncs at gamma 0.99 (0.99^459 < 0.01 < 0.99^458), fewer
/// on a shorter horizon, capped at the budget's last check; `off` asks for nothing.
#[test]
fn the_floor_is_the_effective_horizon_in_syncs() {
    let config = FqeConfig::default();
    assert!(0.99f64.powi(459) < 0.01 && 0.99f64.powi(458) > 0.01);
    assert_eq!(config.floor_steps(FqeFloor::Horizon, 1000), 45_900);
    assert_eq!(config.floor_steps(FqeFloor::Horizon, 50), 5_000);
    let small = FqeConfig {
        max_steps: 20_000,
        ..FqeConfig::default()
    };
    assert_eq!(small.floor_steps(FqeFloor::Horizon, 1000), 20_000);
    let ragged = FqeConfig {
        max_steps: 20_250,
        ..FqeConfig::default()
    };
    // The last TD check (every 500 steps) within the budget.
    assert_eq!(ragged.floor_steps(FqeFloor::Horizon, 1000), 20_000);
    let undiscounted = FqeConfig {
        gamma: 1.0,
        ..FqeConfig::default()
    };
    assert_eq!(undiscounted.floor_steps(FqeFloor::Horizon, 30), 3_000);
    assert_eq!(config.floor_steps(FqeFloor::Off, 1000), 0);
    let beyond = FqeConfig {
        min_steps: 80_000,
        ..FqeConfig::default()
    };
    let err = beyond.check().unwrap_err().to_string();
    assert!(err.contains("fqe.min_steps"), "{err}");
    assert_eq!("horizon".parse::<FqeFloor>().unwrap(), FqeFloor::Horizon);
    assert!("sometimes".parse::<FqeFloor>().is_err());
}

/// A member that converges early without the floor trains past it with it, and keeps a
/// network from after it.
#[test]
fn no_member_stops_or_keeps_a_network_before_the_floor() {
    let data = one_step(500);
    let (scaler, bounds) = unit();
    let draws = States::zeros(1, data.len());
    let mut fqe = FqeData::<f64>::continuous_in(&data, &scaler, &bounds, &draws, 1).unwrap();
    fqe.end_bootstrap_at(&vec![true; data.len()]).unwrap();
    let run = |min_steps| {
        let config = FqeConfig {
            max_steps: 12_000,
            tol: 0.05,
            min_steps,
            ..FqeConfig::default()
        }
        .check()
        .unwrap();
        fit((&fqe, &fqe), &config, &mut stream(3, "fqe"), "floor").unwrap()
    };
    let free = run(0);
    assert_eq!(free.reason, StopReason::Converged);
    assert!(free.stopped_at < 6_000, "stopped at {}", free.stopped_at);
    let held = run(6_000);
    assert!(held.stopped_at >= 6_000, "stopped at {}", held.stopped_at);
    assert!(held.kept_step >= 6_000, "kept step {}", held.kept_step);
    // The floor changes only when to stop and what to keep, not the updates: the TD
    // curves agree over the checks both made.
    let n = free.td_curve.len();
    assert_eq!(free.td_curve[..], held.td_curve[..n]);
}

/// Writes `csv`, a spec of `horizon` steps over two state features (the second the
/// step count when `time_feature`) and a policy always taking action 1 into a fresh
/// directory, runs `evaluate` with `extra` arguments, and returns FQE's value.
fn fqe_value(
    name: &str,
    csv: &str,
    (horizon, time_feature): (usize, bool),
    extra: &[&str],
) -> Scalar {
    let dir = std::env::temp_dir().join(format!("ssw-fqe-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("log.csv"), csv).unwrap();
    let mut spec = serde_json::json!({
        "name": name, "gamma": if time_feature { 0.99 } else { 0.9 }, "horizon": horizon,
        "n_actions": 2, "lower": [0.0, 0.0], "upper": [2.0, 1.0]
    });
    if time_feature {
        spec["time_feature"] = 1.into();
    }
    std::fs::write(dir.join("spec.json"), spec.to_string()).unwrap();
    // Always action 1: a one-layer network whose second output is larger.
    let policy = serde_json::json!({
        "net": {"spec": {"layers": [{"affine": {"inputs": 2, "outputs": 2}}]},
                "params": {"layout": {"shapes": [[2, 2], [1, 2]]}, "data": [0, 0, 0, 0, 0, 1]}},
        "scaler": {"lo": [0.0, 0.0], "hi": [2.0, 1.0]}, "epsilon": 0.0
    });
    std::fs::write(dir.join("policy.json"), policy.to_string()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_ssw"))
        .current_dir(&dir)
        .args(["evaluate", "--data", "log.csv", "--spec", "spec.json"])
        .args(["--policy", "policy.json", "--out", "out", "--members", "2"])
        .args(["--fqe-steps", "3000", "--mbe-steps", "300"])
        .args(["--reference", "50", "--bvft-transitions", "0"])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/evaluation.json")).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    v["value"]["fqe"].as_f64().unwrap()
}

/// A task whose episodes last one step (horizon 1, the step count a feature) and are
/// flagged `truncated`, as Gymnasium's time limit flags them: the value is the first
/// reward, which `evaluate`'s FQE finds although no row says `terminated`.
#[test]
fn a_cut_at_the_horizon_ends_the_bootstrap_when_the_state_counts_steps() {
    let mut csv =
        String::from("episode,t,s0,s1,action,reward,next_s0,next_s1,terminated,truncated\n");
    let mut total = 0.0;
    for e in 0..200 {
        let s = 0.5 + (e as Scalar) / 200.0;
        let a = e % 2;
        total += s;
        csv.push_str(&format!("{e},0,{s},0,{a},{s},{s},1,false,true\n"));
    }
    let fqe = fqe_value("floor", &csv, (1, true), &[]);
    let truth = total / 200.0;
    // Bootstrapping through the cut (reading Q at a state no transition starts from)
    // gave 1.90 against 1.00 here before the fix.
    assert!(
        (fqe - truth).abs() < 0.1 * truth,
        "FQE {fqe} against {truth}"
    );
}

/// A task whose state does not count steps, cut after 3 steps (truncated) with reward 1
/// per step and a state that never changes within an episode: the value is
/// `1 + 0.9 + 0.81 = 2.71`. A Q of the state alone cannot tell the last step from the
/// first and bootstraps through the cut toward `1 / (1 - 0.9) = 10`; with the step as
/// an input (the default where, as here, `0.9^3` of the value lies past the cut) FQE
/// finds the three-step value.
#[test]
fn the_step_input_ends_the_bootstrap_at_a_cut_the_state_does_not_see() {
    let mut csv =
        String::from("episode,t,s0,s1,action,reward,next_s0,next_s1,terminated,truncated\n");
    for e in 0..150 {
        let s = 0.5 + (e as Scalar) / 150.0;
        for t in 0..3 {
            let a = (e + t) % 2;
            let cut = t == 2;
            csv.push_str(&format!("{e},{t},{s},0.5,{a},1,{s},0.5,false,{cut}\n"));
        }
    }
    let truth = 2.71;
    let with_steps = fqe_value("steps", &csv, (3, false), &[]);
    assert!(
        (with_steps - truth).abs() < 0.1 * truth,
        "FQE {with_steps} against {truth}"
    );
    let without = fqe_value("nosteps", &csv, (3, false), &["--fqe-time", "off"]);
    assert!(without > 5.0, "FQE without the step input: {without}");
}
