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

/// The worked example of `tests/combine.rs` (hand-computed there), through the binary.
#[test]
fn combines_the_fixture() {
    let out = ssw(&["combine", &fixture()], None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON output");
    let est = numbers(&v["estimate"]);
    let want = [10.0, 10.75, 12.0, 11.0, 11.0];
    assert_eq!(est.len(), 5);
    for (a, b) in est.iter().zip(want) {
        assert!((a - b).abs() < 1e-12, "{est:?}");
    }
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

#[test]
fn sswpr_errors_name_method_query_and_member() {
    let text = std::fs::read_to_string(sswpr_fixture()).unwrap();
    let mut doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut d = doc.clone();
        f(&mut d);
        d.to_string()
    };
    // A member missing from one state's row.
    fails_with(
        &edit(&|d| {
            d["partial_rollouts"]["queries"][1][2]["predictions"]["mb"][1] =
                serde_json::json!([10, 12]);
        }),
        &[],
        &[
            "queries[1][2]",
            "method \"mb\"",
            "step 2",
            "2 member predictions, expected 3",
        ],
    );
    // A method without predictions, and one that is not among the methods.
    fails_with(
        &edit(&|d| {
            let p = d["partial_rollouts"]["queries"][0][0]["predictions"]
                .as_object_mut()
                .unwrap();
            p.remove("fqe");
        }),
        &[],
        &["queries[0][0]", "no predictions of method \"fqe\""],
    );
    fails_with(
        &edit(&|d| {
            d["partial_rollouts"]["queries"][0][1]["predictions"]["dqn"] = serde_json::json!([]);
        }),
        &[],
        &["queries[0][1]", "\"dqn\" is not one of the methods"],
    );
    // Too few states for the horizon (the rollout did not end).
    fails_with(
        &edit(&|d| {
            let r = &mut d["partial_rollouts"]["queries"][1][0]["predictions"];
            r["fqe"].as_array_mut().unwrap().pop();
            r["mb"].as_array_mut().unwrap().pop();
        }),
        &[],
        &["queries[1][0]", "1 rollout states", "k = 2 reads 2"],
    );
    // A query count unlike the methods', a bad end step, three methods.
    fails_with(
        &edit(&|d| {
            d["partial_rollouts"]["queries"]
                .as_array_mut()
                .unwrap()
                .pop();
        }),
        &[],
        &["partial_rollouts.queries", "1 queries", "predict 2"],
    );
    fails_with(
        &edit(&|d| d["partial_rollouts"]["queries"][0][2]["ended_at"] = serde_json::json!(0)),
        &[],
        &["queries[0]", "rollout 2", "ended_at"],
    );
    let third = doc["methods"][1].clone();
    doc["methods"].as_array_mut().unwrap().push(third);
    fails_with(&doc.to_string(), &[], &["exactly 2 methods", "3 given"]);
}

fn run_ok(args: &[&str], stdin: &str) -> serde_json::Value {
    let out = ssw(args, Some(stdin));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON output")
}

#[test]
fn the_peer_rules_combine_like_the_library() {
    let r = 2f64.sqrt();
    let input = format!(
        r#"{{"methods": [
          {{"name": "a", "query": [[1, 2, 3], [4, 5, 6]], "value": 10,
            "bootstrap_values": [11, 9, 11, 9]}},
          {{"name": "b", "query": [[2, 2, 2], [0, 1, 5]], "value": 20,
            "bootstrap_values": [{p}, {p}, {m}, {m}]}},
          {{"name": "c", "query": [[7, 8, 9], [1, 1, 1]], "value": 30,
            "bootstrap_values": [32, 28, 28, 32]}}]}}"#,
        p = 20.0 + r,
        m = 20.0 - r
    );
    // AVG: the mean of the medians (2, 2, 8) and (5, 1, 1).
    let v = run_ok(&["combine", "--rule", "avg"], &input);
    let est = numbers(&v["estimate"]);
    assert!(
        (est[0] - 4.0).abs() < 1e-12 && (est[1] - 7.0 / 3.0).abs() < 1e-12,
        "{est:?}"
    );
    // OPERA: A = diag(1, 2, 4), alpha = (4, 2, 1) / 7, as tests/peers.rs works out.
    let v = run_ok(&["combine", "--rule", "opera"], &input);
    let w: Vec<f64> = v["methods"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["weight"].as_f64().unwrap())
        .collect();
    for (got, want) in w.iter().zip([4.0 / 7.0, 2.0 / 7.0, 1.0 / 7.0]) {
        assert!((got - want).abs() < 1e-9, "{w:?}");
    }
    assert!((v["value"].as_f64().unwrap() - 110.0 / 7.0).abs() < 1e-9);
    let est = numbers(&v["estimate"]);
    assert!((est[0] - (8.0 + 4.0 + 8.0) / 7.0).abs() < 1e-9, "{est:?}");
    assert_eq!(v["solve"], "inverse");
    // Without the bootstrap values OPERA names what is missing; SSW names the reference.
    fails_with(
        r#"{"methods": [{"name": "a", "query": [[1, 2]], "value": 1},
                         {"name": "b", "query": [[1, 2]], "value": 2}]}"#,
        &["--rule", "opera"],
        &["method \"a\".bootstrap_values", "missing"],
    );
    fails_with(&input, &[], &["method \"a\".reference", "missing"]);
}

#[test]
fn bvft_selects_the_consistent_candidate_and_names_missing_fields() {
    // Q = (1, 0.5, 0.25) satisfies every transition's Bellman equation (gamma 0.5);
    // method "bad" is off by a constant that its targets do not follow.
    let input = r#"{"transitions": {"gamma": 0.5, "rewards": [1, 0, 0], "done": [true, false, false]},
      "methods": [
        {"name": "bad", "query": [[9, 9]], "transition_q": [[2, 2], [1.5, 1.5], [1.25, 1.25]],
         "next_value": [[0, 0], [2, 2], [1.5, 1.5]]},
        {"name": "good", "query": [[3, 5]], "transition_q": [[1, 1], [0.5, 0.5], [0.25, 0.25]],
         "next_value": [[0, 0], [1, 1], [0.5, 0.5]]}]}"#;
    let v = run_ok(&["combine", "--rule", "bvft"], input);
    assert_eq!(v["selected"], "good member 0");
    assert_eq!(numbers(&v["estimate"]), [3.0]);
    let names: Vec<&str> = v["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "bad member 0",
            "bad member 1",
            "bad median",
            "good member 0",
            "good member 1",
            "good median"
        ]
    );
    fails_with(
        r#"{"methods": [{"name": "a", "query": [[1, 2]]}]}"#,
        &["--rule", "bvft"],
        &["transitions", "missing"],
    );
    fails_with(
        r#"{"transitions": {"gamma": 0.5, "rewards": [1], "done": [true]},
            "methods": [{"name": "a", "query": [[1, 2]], "transition_q": [[1, 2]]}]}"#,
        &["--rule", "bvft"],
        &["method \"a\".next_value", "missing"],
    );
    fails_with(
        r#"{"transitions": {"gamma": 0.5, "rewards": [1, 0], "done": [true, false]},
            "methods": [{"name": "a", "query": [[1, 2]], "transition_q": [[1, 2]], "next_value": [[1, 2]]}]}"#,
        &["--rule", "bvft"],
        &[
            "method \"a\".transition_q",
            "1 rows, but transitions.rewards has 2",
        ],
    );
}
