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
    ] {
        assert!(text.contains(n), "help lacks {n}");
    }
}
