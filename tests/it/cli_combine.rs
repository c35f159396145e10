//! `ssw combine` end to end: the binary on the worked example in `fixtures/`, on stdin,
//! and on malformed input.
#![cfg(feature = "cli")]

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn ssw(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ssw"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the ssw binary runs");
    if let Some(text) = stdin {
        child
            .stdin
            .take()
            .expect("stdin is piped")
            .write_all(text.as_bytes())
            .expect("write stdin");
    } else {
        drop(child.stdin.take());
    }
    child.wait_with_output().expect("ssw exits")
}

fn fixture() -> String {
    format!(
        "{}/fixtures/combine-example.json",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

/// `ssw combine` of the fixture with `extra` arguments: its output, after checking that
/// its five estimates are `want`.
fn combined_estimates(extra: &[&str], want: [f64; 5]) -> serde_json::Value {
    let fixture = fixture();
    let mut args = vec!["combine", fixture.as_str()];
    args.extend_from_slice(extra);
    let out = ssw(&args, None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON output");
    let est = numbers(&v["estimate"]);
    assert_eq!(est.len(), 5);
    for (a, b) in est.iter().zip(want) {
        assert!((a - b).abs() < 1e-12, "{est:?}");
    }
    v
}

/// The worked example of `tests/combine.rs` (hand-computed there), through the binary.
#[test]
fn combines_the_fixture() {
    let v = combined_estimates(&[], [10.0, 10.75, 12.0, 11.0, 11.0]);
    let methods = v["methods"].as_array().unwrap();
    assert_eq!(methods[0]["name"], "fqe");
    assert_eq!(methods[1]["name"], "mb");
    assert_eq!(methods[0]["lo"].as_f64(), Some(2.0));
    assert_eq!(methods[1]["hi"].as_f64(), Some(1.625));
    let alpha = numbers(&methods[1]["weight"]);
    assert!((alpha[1] - 0.375).abs() < 1e-12);
    for key in ["median", "std", "instability", "weight"] {
        assert_eq!(numbers(&methods[0][key]).len(), 5, "{key}");
    }
}

#[test]
fn reads_stdin_and_overrides_c() {
    let text = std::fs::read_to_string(fixture()).unwrap();
    let out = ssw(&["combine", "--c", "0.2"], Some(&text));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // c = 0.2 over FQE spreads {1..5}: lo = q(0.2) = 1.8.
    assert!((v["methods"][0]["lo"].as_f64().unwrap() - 1.8).abs() < 1e-12);
}

fn fails_with(stdin: &str, args: &[&str], needles: &[&str]) {
    let mut all = vec!["combine"];
    all.extend_from_slice(args);
    let out = ssw(&all, Some(stdin));
    assert!(!out.status.success(), "succeeded on {stdin}");
    assert!(out.stdout.is_empty(), "wrote output on error");
    let err = String::from_utf8_lossy(&out.stderr);
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
}

#[test]
fn errors_say_what_and_where() {
    fails_with("{\"methods\": [", &[], &["<stdin>", "line 1"]);
    fails_with("", &[], &["<stdin>"]);
    fails_with(
        r#"{"methods": [{"name": "fqe", "reference": [[1, 2]], "query": [[1, 2]]},
                         {"name": "mb", "reference": [[1, 2]], "query": [[1, 2], [1]]}]}"#,
        &[],
        &["\"mb\" query, tuple 1", "ragged"],
    );
    fails_with(
        r#"{"c": 0.6, "methods": [{"name": "a", "reference": [[1, 2]], "query": [[1, 2]]},
                                  {"name": "b", "reference": [[1, 2]], "query": [[1, 2]]}]}"#,
        &[],
        &["`c`", "0.6"],
    );
    fails_with(
        r#"{"methods": [{"name": "a", "reference": [[1e999, 2]], "query": [[1, 2]]}]}"#,
        &[],
        &["line 1"],
    );
    fails_with(
        r#"{"methods": [{"name": "a", "reference": [[1, 2]], "query": [[1, 2]], "extra": 1}]}"#,
        &[],
        &["extra"],
    );
    let out = ssw(&["combine", "/nonexistent/input.json"], None);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/input.json"));
}

#[test]
fn help_shows_the_schema() {
    let out = ssw(&["combine", "--help"], None);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for n in [
        "\"reference\"",
        "\"query\"",
        "\"estimate\"",
        "instability",
        "(0, 0.5)",
        "\"partial_rollouts\"",
        "\"discounted_rewards\"",
        "\"ended_at\"",
    ] {
        assert!(text.contains(n), "help lacks {n}");
    }
}

fn sswpr_fixture() -> String {
    format!(
        "{}/fixtures/combine-sswpr-example.json",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// SSWPR through the binary equals the library's `sswpr` on partial rollouts assembled by
/// hand from the same input: `alpha` at each rollout state from SSW on that state alone
/// (the reference quantiles do not depend on the other states), unread steps after the
/// end left at zero.
#[test]
fn sswpr_from_partial_rollouts_matches_the_library() {
    use ssw::combine::{MethodPredictions, PartialRollout, SswConfig, combine, sswpr};
    let out = ssw(&["combine", &sswpr_fixture()], None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let input: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sswpr_fixture()).unwrap()).unwrap();
    let rows = |x: &serde_json::Value| -> Vec<Vec<f64>> {
        x.as_array().unwrap().iter().map(numbers).collect()
    };
    let refs: Vec<Vec<Vec<f64>>> = (0..2)
        .map(|m| rows(&input["methods"][m]["reference"]))
        .collect();
    let c = input["c"].as_f64().unwrap();
    let alpha_at = |f: &[f64], m: &[f64]| {
        let methods = [
            MethodPredictions::from_rows("fqe", &refs[0], &[f.to_vec()]).unwrap(),
            MethodPredictions::from_rows("mb", &refs[1], &[m.to_vec()]).unwrap(),
        ];
        combine(&methods, &SswConfig { c }.check().unwrap())
            .unwrap()
            .methods[1]
            .weight[0]
    };
    let pr = &input["partial_rollouts"];
    let (gamma, k) = (pr["gamma"].as_f64().unwrap(), 2);
    let estimates = numbers(&v["sswpr"]["estimate"]);
    for (q, query) in pr["queries"].as_array().unwrap().iter().enumerate() {
        let rollouts: Vec<PartialRollout> = query
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                let cr = numbers(&r["discounted_rewards"]);
                let (f, m) = (
                    rows(&r["predictions"]["fqe"]),
                    rows(&r["predictions"]["mb"]),
                );
                let steps = cr.len();
                let mut p = PartialRollout {
                    discounted_rewards: cr,
                    ended_at: r["ended_at"].as_u64().map(|t| t as usize),
                    alpha: vec![0.0; steps],
                    fqe: vec![0.0; steps * 3],
                    mb: vec![0.0; steps * 3],
                };
                for t in 0..f.len() {
                    p.alpha[t] = alpha_at(&f[t], &m[t]);
                    p.fqe[t * 3..t * 3 + 3].copy_from_slice(&f[t]);
                    p.mb[t * 3..t * 3 + 3].copy_from_slice(&m[t]);
                }
                p
            })
            .collect();
        let want = sswpr(&rollouts, 3, gamma, k).unwrap();
        assert_eq!(estimates[q].to_bits(), want.estimate.to_bits(), "query {q}");
        assert_eq!(numbers(&v["sswpr"]["weights"][q]), want.weights);
    }
    // Query 0, step 1: FQE's members agree at the first rollout state (spread 0, u = 0),
    // so alpha = 0 there and that rollout's values are 1 + 0.9 * 10 = 10 for every pair.
    assert_eq!(numbers(&v["sswpr"]["medians"][0])[0], 10.0);
    assert_eq!(v["sswpr"]["k"], 2);
}

/// `--rule pssw` on the worked example gives the pooled example hand-computed in
/// `tests/it/pssw.rs` (both methods' `lo`, `hi` the pooled 1 and 3), and refuses partial
/// rollouts, which only SSW's rule reads.
#[test]
fn pssw_rule_on_the_fixture_and_without_partial_rollouts() {
    let v = combined_estimates(&["--rule", "pssw"], [11.0, 11.6, 12.0, 11.0, 11.0]);
    for m in v["methods"].as_array().unwrap() {
        assert_eq!((m["lo"].as_f64(), m["hi"].as_f64()), (Some(1.0), Some(3.0)));
    }
    let out = ssw(&["combine", &sswpr_fixture(), "--rule", "pssw"], None);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("partial_rollouts"),
        "{stderr}"
    );
}
