//! `ssw combine`'s document in the library ([`ssw::estimate::document`]): each rule on
//! JSON input as the command parses it, its results against hand-worked values, and
//! every malformed document an error naming the method, the query and the member.

use ssw::estimate::document::{CombineInput, CombineRule, combine_document};

/// The document's output under `rule`, as JSON, or the error's text.
fn apply(text: &str, rule: CombineRule) -> Result<serde_json::Value, String> {
    let input: CombineInput = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let out = combine_document(&input, rule, None).map_err(|e| e.to_string())?;
    Ok(serde_json::to_value(&out).expect("outputs serialize"))
}

fn run_ok(rule: CombineRule, text: &str) -> serde_json::Value {
    apply(text, rule).unwrap_or_else(|e| panic!("{e}"))
}

fn fails_with(text: &str, rule: CombineRule, needles: &[&str]) {
    let err = match apply(text, rule) {
        Ok(v) => panic!("succeeded on {text}: {v}"),
        Err(e) => e,
    };
    for n in needles {
        assert!(err.contains(n), "the error lacks {n:?}: {err}");
    }
}

fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn sswpr_fixture() -> String {
    format!(
        "{}/fixtures/combine-sswpr-example.json",
        env!("CARGO_MANIFEST_DIR")
    )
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
        CombineRule::Ssw,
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
        CombineRule::Ssw,
        &["queries[0][0]", "no predictions of method \"fqe\""],
    );
    fails_with(
        &edit(&|d| {
            d["partial_rollouts"]["queries"][0][1]["predictions"]["dqn"] = serde_json::json!([]);
        }),
        CombineRule::Ssw,
        &["queries[0][1]", "\"dqn\" is not one of the methods"],
    );
    // Too few states for the horizon (the rollout did not end).
    fails_with(
        &edit(&|d| {
            let r = &mut d["partial_rollouts"]["queries"][1][0]["predictions"];
            r["fqe"].as_array_mut().unwrap().pop();
            r["mb"].as_array_mut().unwrap().pop();
        }),
        CombineRule::Ssw,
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
        CombineRule::Ssw,
        &["partial_rollouts.queries", "1 queries", "predict 2"],
    );
    fails_with(
        &edit(&|d| d["partial_rollouts"]["queries"][0][2]["ended_at"] = serde_json::json!(0)),
        CombineRule::Ssw,
        &["queries[0]", "rollout 2", "ended_at"],
    );
    let third = doc["methods"][1].clone();
    doc["methods"].as_array_mut().unwrap().push(third);
    fails_with(
        &doc.to_string(),
        CombineRule::Ssw,
        &["exactly 2 methods", "3 given"],
    );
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
    let v = run_ok(CombineRule::Avg, &input);
    let est = numbers(&v["estimate"]);
    assert!(
        (est[0] - 4.0).abs() < 1e-12 && (est[1] - 7.0 / 3.0).abs() < 1e-12,
        "{est:?}"
    );
    // OPERA: A = diag(1, 2, 4), alpha = (4, 2, 1) / 7, as tests/peers.rs works out.
    let v = run_ok(CombineRule::Opera, &input);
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
        CombineRule::Opera,
        &["method \"a\".bootstrap_values", "missing"],
    );
    fails_with(
        &input,
        CombineRule::Ssw,
        &["method \"a\".reference", "missing"],
    );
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
    let v = run_ok(CombineRule::Bvft, input);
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
        CombineRule::Bvft,
        &["transitions", "missing"],
    );
    fails_with(
        r#"{"transitions": {"gamma": 0.5, "rewards": [1], "done": [true]},
            "methods": [{"name": "a", "query": [[1, 2]], "transition_q": [[1, 2]]}]}"#,
        CombineRule::Bvft,
        &["method \"a\".next_value", "missing"],
    );
    fails_with(
        r#"{"transitions": {"gamma": 0.5, "rewards": [1, 0], "done": [true, false]},
            "methods": [{"name": "a", "query": [[1, 2]], "transition_q": [[1, 2]], "next_value": [[1, 2]]}]}"#,
        CombineRule::Bvft,
        &[
            "method \"a\".transition_q",
            "1 rows, but transitions.rewards has 2",
        ],
    );
}
