//! The policy-command protocol's probability request (what importance sampling asks a
//! program): a program's `log_probs` are read as given, checked, and declined or
//! unanswered requests leave the importance-sampling family out with the reason; the
//! plain-Python network server answers like the network in process, and an
//! epsilon-greedy server gives the network's FQE and importance-sampling estimates.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use ssw::env::ActionBox;
use ssw::policy::process::ProcessPolicy;
use ssw::policy::{ActionDensity, ContinuousPolicy, Policy, PolicyScratch};

use super::policy_command::{root, server, states};

fn scratch() -> PolicyScratch {
    PolicyScratch::default()
}

#[test]
fn the_server_answers_the_request_like_the_network_in_process() {
    let e1 = ssw::policy::fixtures::PolicyFixture::load(
        &root().join("fixtures/policies/mountaincar/e1.json"),
    )
    .unwrap();
    let s = states();
    // Every action at every state: the greedy one's log-probability is 0, the others' -inf.
    for a in 0..3 {
        let actions = vec![a; 4];
        let want = e1
            .policy
            .action_log_probs(s.as_ref(), &actions, &mut scratch());
        let ActionDensity::Values(want) = want.unwrap() else {
            panic!("the network has probabilities")
        };
        assert!(want.iter().all(|&l| l == 0.0 || l == f64::NEG_INFINITY));
        // Asked (log_probs), and a program that ignores the request answering actions
        // or probabilities: the same values.
        for flags in ["", "--no-log-probs", "--no-log-probs --probabilities"] {
            let p = ProcessPolicy::start(&server(flags), 3, Duration::from_secs(20)).unwrap();
            let got = p.action_log_probs(s.as_ref(), &actions, &mut scratch());
            assert_eq!(got.unwrap(), ActionDensity::Values(want.clone()), "{flags}");
        }
    }
}

/// A stand-in for a user's continuous policy program, in plain Python: ordinary batches
/// get a zero action; the probability request gets `MODE`'s answer.
const BOX_PROGRAM: &str = r#"
import json, math, sys
mode = sys.argv[1]
for line in sys.stdin:
    r = json.loads(line)
    n = len(r["states"])
    assert len(r["seeds"]) == n, "a box request carries one seed per state"
    if r.get("request") != "log_probs" or mode == "old":
        print(json.dumps({"actions": [[0.0, 0.0] for _ in range(n)]}), flush=True)
        continue
    if mode == "decline":
        print(json.dumps({"unavailable": "the controller is deterministic"}), flush=True)
        continue
    # A unit Gaussian of both dimensions, shifted by the state's first feature.
    logs = [s[0] - 0.5 * (a[0] ** 2 + a[1] ** 2) - math.log(2 * math.pi)
            for s, a in zip(r["states"], r["actions"])]
    if mode == "short":
        logs = logs[:-1]
    if mode == "text":
        logs[1] = "high"
    if mode == "null":
        logs[2] = None
    print(json.dumps({"log_probs": logs}), flush=True)
"#;

fn box_program(dir: &Path, mode: &str) -> ProcessPolicy {
    let script = dir.join("box_policy.py");
    std::fs::write(&script, BOX_PROGRAM).unwrap();
    let bounds = ActionBox::new(vec![-1.0, -2.0], vec![1.0, 2.0]).unwrap();
    let command = format!("python3 {} {mode}", script.display());
    ProcessPolicy::start_continuous(&command, bounds, Duration::from_secs(20)).unwrap()
}

#[test]
fn a_box_programs_log_densities_are_read_checked_or_declined_with_the_reason() {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("ssw-probability-request-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = states();
    let actions = [0.5, -1.0, 0.0, 0.25, -0.75, 1.5, 1.0, -2.0];
    let want: Vec<f64> = (0..4)
        .map(|i| {
            let (a, b) = (actions[2 * i], actions[2 * i + 1]);
            s[(i, 0)] - 0.5 * (a * a + b * b) - (2.0 * std::f64::consts::PI).ln()
        })
        .collect();
    let density =
        |mode: &str| box_program(&dir, mode).log_density(s.as_ref(), &actions, &mut scratch());
    let ActionDensity::Values(got) = density("answer").unwrap() else {
        panic!("the program answers log_probs")
    };
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).abs() < 1e-12, "{got:?} against {want:?}");
    }
    let ActionDensity::Values(got) = density("null").unwrap() else {
        panic!("null is a density of 0")
    };
    assert_eq!(got[2], f64::NEG_INFINITY);
    // Declined with a reason, or a program written before the request (answering
    // actions): no density, and the reason says why.
    let declined = density("decline").unwrap();
    assert!(
        matches!(&declined, ActionDensity::Unavailable(w) if w.contains("deterministic")),
        "{declined:?}"
    );
    let old = density("old").unwrap();
    assert!(
        matches!(&old, ActionDensity::Unavailable(w) if w.contains("log_probs") && !w.contains("  ")),
        "{old:?}"
    );
    // Wrong answers stop with an error naming the batch.
    for (mode, want) in [
        ("short", "does not hold 4 values"),
        ("text", "for state 1 is not a finite number"),
    ] {
        let err = density(mode).unwrap_err().to_string();
        assert!(
            err.contains(want) && err.contains("batch 1"),
            "{mode}: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn evaluate(policy: &[&str], out: &Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_ssw"))
        .current_dir(root())
        .args([
            "evaluate",
            "--data",
            "fixtures/evaluate/mountaincar-b1-log.csv",
            "--spec",
            "fixtures/evaluate/mountaincar-spec.json",
            "--members",
            "2",
            "--fqe-steps",
            "1000",
            "--mbe-steps",
            "300",
            "--bvft-transitions",
            "0",
            "--value-states",
            "4",
            "--reference",
            "50",
            "--force",
            "--out",
        ])
        .arg(out)
        .args(policy)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("evaluation.json")).unwrap()).unwrap();
    doc["value"].clone()
}

/// An epsilon-greedy network served by the program: its probabilities for FQE and its
/// log_probs for importance sampling are the network's, so FQE and the whole family agree
/// exactly (the model-based rollouts draw the program's actions by another rule).
#[test]
fn an_epsilon_greedy_server_gives_the_networks_fqe_and_importance_estimates() {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("ssw-probability-eval-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut fixture: serde_json::Value = serde_json::from_slice(
        &std::fs::read(root().join("fixtures/policies/mountaincar/e1.json")).unwrap(),
    )
    .unwrap();
    fixture["policy"]["epsilon"] = serde_json::json!(0.2);
    let policy = dir.join("e1-eps.json");
    std::fs::write(&policy, serde_json::to_vec(&fixture).unwrap()).unwrap();
    let network = evaluate(
        &["--policy", policy.to_str().unwrap()],
        &dir.join("network"),
    );
    let command = format!(
        "python3 {} {}",
        root().join("scripts/policy_server.py").display(),
        policy.display()
    );
    let program = evaluate(&["--policy-command", &command], &dir.join("program"));
    for m in ["fqe", "is", "wis", "pdis", "wpdis", "dr", "wdr"] {
        assert!(network[m].is_number(), "{m}: {network}");
        assert_eq!(network[m], program[m], "{m}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
