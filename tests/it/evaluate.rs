//! Bring-your-own-data evaluation: every malformed input is an error naming the file,
//! the line or row and the field; arbitrary bytes never panic a parser; a non-finite
//! training loss names the member and the step; outputs are never overwritten without
//! `--force`; and a collect -> evaluate round trip lands near the Monte Carlo truth.
#![cfg(feature = "cli")]

use crate::common;
use crate::common::tiny_evaluate_config;

use std::path::{Path, PathBuf};
use std::process::Command;

use quickcheck::TestResult;
use ssw::data::log::Log;
use ssw::env::{Task, TaskSpec, UserTask};
use ssw::evaluate::{
    ActionTable, EvalPolicy, EvaluateConfig, EvaluateInputs, evaluate, parse_policy, parse_queries,
};
use ssw::ope::{FqeConfig, MbeConfig};
use ssw::progress::Silent;
use ssw::states::QuerySet;

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

fn mc_task() -> UserTask {
    static TASK: std::sync::OnceLock<UserTask> = std::sync::OnceLock::new();
    TASK.get_or_init(|| {
        let spec = TaskSpec::load(&fixture("evaluate/mountaincar-spec.json")).unwrap();
        UserTask::new(spec, "spec").unwrap()
    })
    .clone()
}

const HEADER: &str = "episode,t,s0,s1,s2,action,reward,next_s0,next_s1,next_s2,done";

/// A valid three-transition Mountain Car log with `edit` applied to line `line`.
fn log_text(edit: Option<(usize, &str)>) -> String {
    let mut lines = [
        HEADER.to_string(),
        "0,0,-0.5,0,0,2,-1,-0.499,0.001,1,false".to_string(),
        "0,1,-0.499,0.001,1,2,-1,-0.497,0.002,2,false".to_string(),
        "0,2,-0.497,0.002,2,1,-1,-0.495,0.002,3,true".to_string(),
        "1,0,-0.45,0,0,0,-1,-0.451,-0.001,1,true".to_string(),
    ];
    if let Some((line, text)) = edit {
        lines[line - 1] = text.to_string();
    }
    lines.join("\n") + "\n"
}

fn check_log(text: &str, clamp: bool) -> ssw::Result<Log> {
    let task = mc_task();
    let mut log = Log::parse(text.as_bytes(), "log.csv", 3)?;
    log.check(&task, clamp)?;
    Ok(log)
}

/// `evaluate` of `policy` on `log` of the Mountain Car task, no queries, silently.
fn evaluate_mc(
    log: Log,
    policy: &EvalPolicy,
    cfg: &EvaluateConfig,
) -> ssw::Result<ssw::evaluate::Evaluation> {
    evaluate(
        EvaluateInputs {
            task: &mc_task(),
            log,
            policy,
            queries: &QuerySet::new(3),
            warnings: Vec::new(),
        },
        &cfg.check()?,
        &Silent,
    )
}

fn err(r: ssw::Result<impl std::fmt::Debug>) -> String {
    r.expect_err("expected an error").to_string()
}

fn assert_names(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "{msg:?} lacks {p:?}");
    }
}

#[test]
fn a_valid_log_passes_every_check() {
    let log = check_log(&log_text(None), false).unwrap();
    assert_eq!(log.data.len(), 4);
    assert_eq!(log.lines, vec![2, 3, 4, 5]);
    assert_eq!(log.initial_rows(), vec![0, 3]);
}

#[test]
fn wrong_column_count_names_the_line() {
    let msg = err(check_log(
        &log_text(Some((3, "0,1,-0.499,0.001,1,2,-1,-0.497,0.002,false"))),
        false,
    ));
    assert_names(&msg, &["log.csv", "line 3", "10 fields, expected 11"]);
}

#[test]
fn non_numeric_and_non_finite_values_name_the_field() {
    let msg = err(check_log(
        &log_text(Some((2, "0,0,-0.5,abc,0,2,-1,-0.499,0.001,1,false"))),
        false,
    ));
    assert_names(
        &msg,
        &["log.csv", "line 2", "(s1)", "expected a number", "abc"],
    );
    let msg = err(check_log(
        &log_text(Some((4, "0,2,-0.497,0.002,2,1,inf,-0.495,0.002,3,true"))),
        false,
    ));
    assert_names(&msg, &["line 4", "(reward)", "finite"]);
    let msg = err(check_log(
        &log_text(Some((5, "1,0,-0.45,0,0,0,-1,NaN,-0.001,1,true"))),
        false,
    ));
    assert_names(&msg, &["line 5", "(next_s0)", "finite"]);
}

#[test]
fn actions_out_of_range_name_the_line() {
    let msg = err(check_log(
        &log_text(Some((3, "0,1,-0.499,0.001,1,3,-1,-0.497,0.002,2,false"))),
        false,
    ));
    assert_names(&msg, &["log.csv", "line 3", "action", "out of range 0..3"]);
}

#[test]
fn states_outside_the_bounds_are_errors_or_clamped_with_a_warning() {
    let bad = "0,1,-0.499,0.09,1,2,-1,-0.497,0.002,2,false";
    let msg = err(check_log(&log_text(Some((3, bad))), false));
    assert_names(
        &msg,
        &[
            "log.csv",
            "line 3",
            "field s1",
            "0.09",
            "[-0.07, 0.07]",
            "--clamp-states",
        ],
    );
    let task = mc_task();
    let text = log_text(Some((3, bad)));
    let mut log = Log::parse(text.as_bytes(), "log.csv", 3).unwrap();
    let report = log.check(&task, true).unwrap();
    assert_eq!(report.clamped, 1);
    assert_names(
        &report.warnings.join(" "),
        &["log.csv", "line 3", "field s1", "clamped 1"],
    );
    assert_eq!(log.data.state(1)[1], 0.07);
}

#[test]
fn episode_structure_errors_name_the_line() {
    // A gap in t.
    let msg = err(check_log(
        &log_text(Some((4, "0,3,-0.497,0.002,2,1,-1,-0.495,0.002,3,true"))),
        false,
    ));
    assert_names(
        &msg,
        &[
            "line 4",
            "field t",
            "episode 0 jumps from t = 1 to t = 3, expected 2",
        ],
    );
    // An episode that does not start at 0.
    let msg = err(check_log(
        &log_text(Some((5, "1,4,-0.45,0,0,0,-1,-0.451,-0.001,1,true"))),
        false,
    ));
    assert_names(&msg, &["line 5", "episode 1 starts at t = 4"]);
    // Rows after the terminal one.
    let msg = err(check_log(
        &log_text(Some((3, "0,1,-0.499,0.001,1,2,-1,-0.497,0.002,2,true"))),
        false,
    ));
    assert_names(
        &msg,
        &[
            "line 4",
            "continues after its terminal transition",
            "line 3",
        ],
    );
    // An episode split in two.
    let text = log_text(None) + "0,3,-0.495,0.002,3,1,-1,-0.49,0.002,4,true\n";
    let msg = err(check_log(&text, false));
    assert_names(&msg, &["line 6", "episode 0 appears again"]);
}

#[test]
fn empty_inputs_are_errors() {
    for text in ["", "  \n\n", &format!("{HEADER}\n")] {
        let msg = err(Log::parse(text.as_bytes(), "empty.csv", 3));
        assert_names(&msg, &["empty.csv", "line"]);
    }
    assert_names(
        &err(TaskSpec::parse(b"", "spec.json")),
        &["spec.json", "empty"],
    );
    assert_names(
        &err(ActionTable::parse(b"", "table.csv", 3)),
        &["table.csv", "empty"],
    );
}

#[test]
fn json_lines_logs_parse_and_their_errors_name_line_and_field() {
    let good = r#"{"episode": 0, "t": 0, "state": [-0.5, 0, 0], "action": 2, "reward": -1, "next_state": [-0.499, 0.001, 1], "done": false}
{"episode": 0, "t": 1, "state": [-0.499, 0.001, 1], "action": 2, "reward": -1, "next_state": [-0.497, 0.002, 2], "done": true}
"#;
    let mut log = Log::parse(good.as_bytes(), "log.jsonl", 3).unwrap();
    log.check(&mc_task(), false).unwrap();
    assert_eq!(log.data.len(), 2);
    let short = good.replace("[-0.497, 0.002, 2]", "[-0.497, 0.002]");
    assert_names(
        &err(Log::parse(short.as_bytes(), "log.jsonl", 3)),
        &[
            "log.jsonl",
            "line 2",
            "field next_state",
            "2 values, expected 3",
        ],
    );
    let typo = good.replace(
        "\"reward\": -1, \"next_state\": [-0.499",
        "\"reward\": \"x\", \"next_state\": [-0.499",
    );
    assert_names(
        &err(Log::parse(typo.as_bytes(), "log.jsonl", 3)),
        &["log.jsonl", "line 1, column", "invalid type"],
    );
    let unknown = good.replace("\"done\": true", "\"done\": true, \"extra\": 1");
    assert_names(
        &err(Log::parse(unknown.as_bytes(), "log.jsonl", 3)),
        &["line 2", "unknown field `extra`"],
    );
    let action = good.replace(
        "\"action\": 2, \"reward\": -1, \"next_state\": [-0.497",
        "\"action\": 7, \"reward\": -1, \"next_state\": [-0.497",
    );
    assert_names(
        &err(Log::parse(action.as_bytes(), "log.jsonl", 3)),
        &["line 2", "field action", "out of range"],
    );
}

#[test]
fn spec_errors_name_the_place() {
    let good = std::fs::read_to_string(fixture("evaluate/mountaincar-spec.json")).unwrap();
    let syntax = good.replace("\"horizon\": 300,", "\"horizon\": 300");
    assert_names(
        &err(TaskSpec::parse(syntax.as_bytes(), "spec.json")),
        &["spec.json", "line 5, column"],
    );
    let bounds = good.replace("[-1.2, -0.07, 0]", "[-1.2, 0.08, 0]");
    assert_names(
        &err(TaskSpec::parse(bounds.as_bytes(), "spec.json")),
        &["spec.json", "lower[1], upper[1]", "lower < upper"],
    );
    let time = good.replace("\"time_feature\": 2", "\"time_feature\": 3");
    assert_names(
        &err(TaskSpec::parse(time.as_bytes(), "spec.json")),
        &["field `time_feature`", "3 features"],
    );
    let goal = good.replace("[0.5, 0.0, null]", "[0.5, 0.0]");
    assert_names(
        &err(TaskSpec::parse(goal.as_bytes(), "spec.json")),
        &["field `goal.lower`", "2 entries"],
    );
    let typo = good.replace("\"gamma\"", "\"gama\"");
    assert_names(
        &err(TaskSpec::parse(typo.as_bytes(), "spec.json")),
        &["spec.json", "unknown field `gama`"],
    );
    let gamma = good.replace("0.99", "1.5");
    assert_names(
        &err(TaskSpec::parse(gamma.as_bytes(), "spec.json")),
        &["field `gamma`", "(0, 1]"],
    );
}

#[test]
fn a_spec_declares_discrete_actions_or_a_box_and_errors_name_the_field() {
    use ssw::env::{ActionSpace, Task};
    let good = std::fs::read_to_string(fixture("evaluate/mountaincar-spec.json")).unwrap();
    let discrete = TaskSpec::parse(good.as_bytes(), "spec.json").unwrap();
    assert_eq!(
        discrete.action_space("spec.json").unwrap(),
        ActionSpace::Discrete(3)
    );
    let torque = good.replace(
        "\"n_actions\": 3",
        "\"action_low\": [-2.0, 0], \"action_high\": [2.0, 1]",
    );
    let task = UserTask::new(
        TaskSpec::parse(torque.as_bytes(), "spec.json").unwrap(),
        "s",
    )
    .unwrap();
    let b = task.action_space().as_box().unwrap();
    assert_eq!((b.low(), b.high()), (&[-2.0, 0.0][..], &[2.0, 1.0][..]));
    assert_eq!((task.action_width(), task.n_actions()), (2, 0));
    for (text, names) in [
        (
            good.replace("\"n_actions\": 3", "\"n_actions\": 0"),
            &["field `n_actions`", "at least 1"][..],
        ),
        (
            good.replace("\"n_actions\": 3,", ""),
            &["field `n_actions`", "missing", "action_low"][..],
        ),
        (
            good.replace(
                "\"n_actions\": 3",
                "\"n_actions\": 3, \"action_low\": [-1], \"action_high\": [1]",
            ),
            &["field `n_actions`", "not both"][..],
        ),
        (
            good.replace("\"n_actions\": 3", "\"action_low\": [-1]"),
            &["field `action_high`", "missing"][..],
        ),
        (
            good.replace(
                "\"n_actions\": 3",
                "\"action_low\": [-1, 2], \"action_high\": [1, 2]",
            ),
            &[
                "spec.json",
                "field `action_low[1], action_high[1]`",
                "low < high",
            ][..],
        ),
        (
            good.replace(
                "\"n_actions\": 3",
                "\"action_low\": [-1, 0], \"action_high\": [1]",
            ),
            &["field `action_high`", "1 bounds", "has 2"][..],
        ),
    ] {
        assert_names(&err(TaskSpec::parse(text.as_bytes(), "spec.json")), names);
    }
}

#[test]
fn a_policy_of_the_wrong_width_is_refused() {
    let bytes = std::fs::read(fixture("policies/2dworld/e1.json")).unwrap();
    let msg = err(parse_policy(&bytes, "e1.json", &mc_task()));
    assert_names(
        &msg,
        &[
            "e1.json",
            "network input layer",
            "reads 5 state features",
            "states have 3",
        ],
    );
    let ok = std::fs::read(fixture("policies/mountaincar/e1.json")).unwrap();
    assert!(matches!(
        parse_policy(&ok, "e1.json", &mc_task()).unwrap(),
        EvalPolicy::Network(_)
    ));
    let msg = err(parse_policy(b"{\"net\": 3", "p.json", &mc_task()));
    assert_names(&msg, &["p.json", "line 1, column"]);
}

#[test]
fn action_tables_and_queries_report_rows_and_fields() {
    let task = mc_task();
    let msg = err(ActionTable::parse(
        b"episode,t,action\n0,0,1\n0,1,5\n",
        "table.csv",
        3,
    ));
    assert_names(&msg, &["table.csv", "line 3", "field action", "5"]);
    let msg = err(ActionTable::parse(
        b"episode,t,action\n0,0,1\n0,0,2\n",
        "table.csv",
        3,
    ));
    assert_names(&msg, &["line 3", "appears twice"]);
    let msg = err(ActionTable::parse(b"episode,action\n0,1\n", "table.csv", 3));
    assert_names(&msg, &["line 1", "header"]);
    // A table missing the action at a non-terminal next state.
    let table =
        ActionTable::parse(b"episode,t,action\n0,0,2\n0,1,2\n1,0,0\n", "table.csv", 3).unwrap();
    let log = check_log(&log_text(None), false).unwrap();
    let cfg = EvaluateConfig {
        members: 2,
        fqe: FqeConfig {
            max_steps: 100,
            check_every: 50,
            ..FqeConfig::default()
        },
        ..EvaluateConfig::default()
    };
    let msg = err(evaluate_mc(log, &EvalPolicy::Table(table), &cfg));
    assert_names(&msg, &["table.csv", "episode 0, t = 2", "no row"]);
    let msg = err(parse_queries(
        b"s0,s1,s2,action\n-0.5,0,0,1\n-0.5,0.5,0,1\n",
        "q.csv",
        &task,
    ));
    assert_names(
        &msg,
        &["q.csv", "line 3", "field s1", "outside the declared bounds"],
    );
    let msg = err(parse_queries(
        b"s0,s1,s2,action\n-0.5,0,0,x\n",
        "q.csv",
        &task,
    ));
    assert_names(&msg, &["q.csv", "line 2", "field action"]);
}

/// A log whose rewards overflow every loss: the first member to see one stops with an
/// error naming the member and the step.
#[test]
fn a_non_finite_training_loss_names_the_member_and_the_step() {
    let task = mc_task();
    let mut text = log_text(None).replace(",-1,", ",-1e300,");
    text.push_str(
        "2,0,-0.4,0,0,1,-1e300,-0.401,-0.001,1,true\n3,0,-0.41,0,0,1,-1e300,-0.411,-0.001,1,true\n",
    );
    let log = check_log(&text, false).unwrap();
    let policy = parse_policy(
        &std::fs::read(fixture("policies/mountaincar/e1.json")).unwrap(),
        "e1.json",
        &task,
    )
    .unwrap();
    let cfg = EvaluateConfig {
        members: 2,
        fqe: FqeConfig {
            max_steps: 200,
            check_every: 50,
            ..FqeConfig::default()
        },
        mbe: MbeConfig {
            max_steps: 200,
            check_every: 50,
            val_fraction: 0.25,
            ..MbeConfig::default()
        },
        fqe_val_fraction: 0.25,
        ..EvaluateConfig::default()
    };
    let msg = err(evaluate_mc(log, &policy, &cfg));
    assert_names(&msg, &["non-finite", "evaluate/fqe/member", "step "]);
}

/// Arbitrary bytes never panic the log, spec, table or query parsers, and are refused.
#[test]
fn arbitrary_bytes_are_errors_never_panics() {
    fn prop(bytes: Vec<u8>) -> TestResult {
        let task = mc_task();
        let log = Log::parse(&bytes, "fuzz", 3);
        let spec = TaskSpec::parse(&bytes, "fuzz");
        let table = ActionTable::parse(&bytes, "fuzz", 3);
        let queries = parse_queries(&bytes, "fuzz", &task);
        TestResult::from_bool(log.is_err() && spec.is_err() && table.is_err() && queries.is_err())
    }
    common::qc(2000).quickcheck(prop as fn(Vec<u8>) -> TestResult);
}

/// Corrupting one byte of a valid log or spec gives `Ok` or `Err`, never a panic; and a
/// corrupted log that still parses passes or fails its checks without panicking.
/// A two-episode Mountain Car log with Gymnasium's `terminated,truncated` columns.
const TT_LOG: &str = "episode,t,s0,s1,s2,action,reward,next_s0,next_s1,next_s2,terminated,truncated\n\
                      0,0,-0.5,0,0,2,-1,-0.499,0.001,1,false,false\n\
                      0,1,-0.499,0.001,1,2,-1,-0.497,0.002,2,false,true\n\
                      1,0,-0.45,0,0,0,-1,-0.451,-0.001,1,true,false\n";

/// The same as JSON lines.
const TT_JSONL: &str = r#"{"episode": 0, "t": 0, "state": [-0.5, 0, 0], "action": 2, "reward": -1, "next_state": [-0.499, 0.001, 1], "terminated": false, "truncated": false}
{"episode": 0, "t": 1, "state": [-0.499, 0.001, 1], "action": 2, "reward": -1, "next_state": [-0.497, 0.002, 2], "terminated": false, "truncated": true}
{"episode": 1, "t": 0, "state": [-0.45, 0, 0], "action": 0, "reward": -1, "next_state": [-0.451, -0.001, 1], "terminated": true, "truncated": false}
"#;

#[test]
fn one_corrupted_byte_never_panics() {
    fn prop(at: usize, byte: u8) -> bool {
        let task = mc_task();
        let log = log_text(None).into_bytes();
        let spec = std::fs::read(fixture("evaluate/mountaincar-spec.json")).unwrap();
        let mut l = log.clone();
        let i = at % l.len();
        l[i] = byte;
        if let Ok(mut parsed) = Log::parse(&l, "fuzz", 3) {
            let _ = parsed.check(&task, byte.is_multiple_of(2));
        }
        // The same with Gymnasium's end flags, in CSV and in JSON lines.
        for text in [TT_LOG, TT_JSONL] {
            let mut l = text.as_bytes().to_vec();
            let i = at % l.len();
            l[i] = byte;
            if let Ok(mut parsed) = Log::parse(&l, "fuzz", 3) {
                let _ = parsed.check(&task, byte.is_multiple_of(2));
            }
        }
        let mut s = spec.clone();
        let j = at % s.len();
        s[j] = byte;
        if let Ok(spec) = TaskSpec::parse(&s, "fuzz")
            && let Ok(t) = UserTask::new(spec, "fuzz")
        {
            let _ = t.is_terminal(&vec![0.0; t.state_dim()]);
        }
        true
    }
    // Uncorrupted, both flag logs parse and pass the checks (so the property is not vacuous).
    for text in [TT_LOG, TT_JSONL] {
        let mut log = Log::parse(text.as_bytes(), "tt", 3).unwrap();
        log.check(&mc_task(), false).unwrap();
        assert_eq!((log.ends.terminated, log.ends.truncated), (1, 1));
    }
    common::qc(3000).quickcheck(prop as fn(usize, u8) -> bool);
}

fn ssw() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ssw"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn temp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("ssw-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

#[test]
fn an_existing_output_is_never_overwritten_without_force() {
    let out = temp("force");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("evaluation.json"), b"precious").unwrap();
    let args = [
        "evaluate",
        "--data",
        "fixtures/evaluate/mountaincar-b1-log.csv",
        "--policy",
        "fixtures/evaluate/mountaincar-e1-actions.csv",
        "--spec",
        "fixtures/evaluate/mountaincar-spec.json",
        "--members",
        "2",
        "--fqe-steps",
        "300",
    ];
    let o = ssw().args(args).arg("--out").arg(&out).output().unwrap();
    assert!(!o.status.success());
    assert_names(&String::from_utf8_lossy(&o.stderr), &["exists", "--force"]);
    assert_eq!(
        std::fs::read(out.join("evaluation.json")).unwrap(),
        b"precious"
    );
    let o = ssw()
        .args(args)
        .arg("--out")
        .arg(&out)
        .arg("--force")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_names(
        &stdout,
        &["FQE", "model-based estimates skipped", "network policy"],
    );
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("evaluation.json")).unwrap()).unwrap();
    assert!(v["value"]["fqe"].as_f64().unwrap().is_finite());
    assert!(v["value"]["mb"].is_null());
    std::fs::remove_dir_all(&out).unwrap();
}

/// The committed action table is the network policy e1's greedy action at every state of
/// the committed log (and at each episode's last next state): it regenerates from them.
#[test]
fn the_action_table_fixture_matches_its_network_policy() {
    use ssw::policy::{Policy, PolicyScratch};
    let task = mc_task();
    let log = check_log(
        &std::fs::read_to_string(fixture("evaluate/mountaincar-b1-log.csv")).unwrap(),
        false,
    )
    .unwrap();
    let EvalPolicy::Network(e1) = parse_policy(
        &std::fs::read(fixture("policies/mountaincar/e1.json")).unwrap(),
        "e1.json",
        &task,
    )
    .unwrap() else {
        panic!("a network policy");
    };
    let d = &log.data;
    let mut rows = vec!["episode,t,action".to_string()];
    let act = |s: &[f64]| {
        let m = faer::Mat::from_fn(1, 3, |_, j| s[j]);
        let mut p = vec![0.0; 3];
        e1.probabilities(m.as_ref(), &mut PolicyScratch::default(), &mut p)
            .unwrap();
        p.iter().position(|&x| x == 1.0).unwrap()
    };
    for r in 0..d.len() {
        rows.push(format!("{},{},{}", d.episode[r], d.t[r], act(d.state(r))));
        let last = r + 1 == d.len() || d.episode[r + 1] != d.episode[r];
        if last && !d.terminated[r] {
            rows.push(format!(
                "{},{},{}",
                d.episode[r],
                d.t[r] + 1,
                act(d.next_state(r))
            ));
        }
    }
    let expected = rows.join("\n") + "\n";
    // The log itself is what `ssw collect` writes for b1, 20 episodes, seed 0.
    let fresh = temp("fixture-log").with_extension("csv");
    let o = ssw()
        .args([
            "collect",
            "--env",
            "mountaincar",
            "--policy",
            "b1",
            "--episodes",
            "20",
            "--seed",
            "0",
            "--out",
        ])
        .arg(&fresh)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(&fresh).unwrap(),
        std::fs::read(fixture("evaluate/mountaincar-b1-log.csv")).unwrap(),
        "the log fixture is `ssw collect --env mountaincar --policy b1 --episodes 20 --seed 0`"
    );
    let _ = std::fs::remove_file(&fresh);
    let committed =
        std::fs::read_to_string(fixture("evaluate/mountaincar-e1-actions.csv")).unwrap();
    if std::env::var("SSW_WRITE_FIXTURES").is_ok() {
        std::fs::write(fixture("evaluate/mountaincar-e1-actions.csv"), &expected).unwrap();
    } else {
        assert_eq!(committed, expected, "regenerate with SSW_WRITE_FIXTURES=1");
    }
}

/// `ssw collect` then `ssw evaluate` of the same (behavior) policy on its own log: the
/// FQE value at the log's initial states lands near the Monte Carlo value, AVG lies
/// between FQE and MB, and per initial-state query SSW does too.
///
/// Measured (`cargo test --test evaluate collect_then -- --nocapture`): FQE -77.72, MB
/// -81.05, SSW -79.95, SSWPR -79.93 against MC -80.75 (1000 episodes, standard error
/// ~0.4). Bounds: 4.0 for FQE (one of its two members stopped by the rule at 29.5k
/// steps; tests/fqe.rs sees 0.9 when both train 40k steps), 2.0 for MB, SSW and SSWPR.
/// A wrong discount, horizon or goal in the spec moves these values by tens.
#[test]
fn collect_then_evaluate_lands_near_the_monte_carlo_value() {
    let dir = temp("roundtrip");
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("b1.csv");
    let o = ssw()
        .args([
            "collect",
            "--env",
            "mountaincar",
            "--policy",
            "b1",
            "--episodes",
            "200",
            "--seed",
            "7",
            "--out",
        ])
        .arg(&log)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("eval");
    let o = ssw()
        .args([
            "evaluate",
            "--policy",
            "fixtures/policies/mountaincar/b1.json",
            "--spec",
            "fixtures/evaluate/mountaincar-spec.json",
            "--members",
            "2",
            "--fqe-steps",
            "40000",
            "--fqe-tol",
            "0.00025",
            "--mbe-steps",
            "3000",
            "--data",
        ])
        .arg(&log)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("evaluation.json")).unwrap()).unwrap();
    let val = |m: &str| v["value"][m].as_f64().unwrap();
    let env = ssw::env::EnvId::MountainCar.env();
    let b1 = ssw::policy::fixtures::PolicyFixture::load(&fixture("policies/mountaincar/b1.json"))
        .unwrap();
    let truth =
        ssw::policy::rollout::mc_value(env, &b1.policy, 1000, 0.99, 11, "test/eval-truth").unwrap();
    eprintln!(
        "round trip: FQE {:.3}, MB {:.3}, SSW {:.3}, SSWPR {:.3} vs MC {truth:.3}; FQE stops {}",
        val("fqe"),
        val("mb"),
        val("ssw"),
        val("sswpr"),
        v["fqe_stops"]
    );
    assert!(
        (val("fqe") - truth).abs() < 4.0,
        "FQE {} vs MC {truth}",
        val("fqe")
    );
    for m in ["mb", "ssw", "sswpr"] {
        assert!((val(m) - truth).abs() < 2.0, "{m} {} vs MC {truth}", val(m));
    }
    let between = |x: f64, a: f64, b: f64| x >= a.min(b) - 1e-9 && x <= a.max(b) + 1e-9;
    assert!(between(val("avg"), val("fqe"), val("mb")));
    for q in v["initial"].as_array().unwrap() {
        let e = |m: &str| q["estimates"][m].as_f64().unwrap();
        assert!(between(e("ssw"), e("fqe"), e("mb")), "{q}");
    }
    assert!(val("sswpr").is_finite());
    // BVFT chose among 2 x (2 members + median) candidates; a median candidate's value is
    // that method's value, and the selected one's is BVFT's.
    let bvft = &v["bvft"];
    let candidates = bvft["candidates"].as_array().unwrap();
    assert_eq!(candidates.len(), 6, "{bvft}");
    assert_eq!(bvft["transitions"], 500);
    let value_of = |name: &str| {
        candidates.iter().find(|c| c["name"] == name).unwrap()["value"]
            .as_f64()
            .unwrap()
    };
    assert!((value_of("FQE median") - val("fqe")).abs() < 1e-9);
    assert!((value_of("MB median") - val("mb")).abs() < 1e-9);
    let selected = bvft["selected"].as_str().unwrap();
    assert_eq!(value_of(selected), bvft["value"].as_f64().unwrap());
    let best = candidates
        .iter()
        .map(|c| c["score"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(
        candidates.iter().find(|c| c["name"] == selected).unwrap()["score"]
            .as_f64()
            .unwrap(),
        best
    );
    eprintln!("BVFT: {selected}, {:.3} vs MC {truth:.3}", bvft["value"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--perturbation bootstrap`: OPERA's weights over FQE and MB are those of the members'
/// policy values (each member one resample) around the medians' values, recomputed here
/// from the members' values BVFT reports; the OPERA value is the weighted sum of the two
/// medians' values. Per query, SSW and PSSW are the weighted medians of the weights the
/// evaluation reports. An `init` run has no OPERA, and a bootstrap with an action table
/// is refused (its actions are keyed by the episodes a resample renumbers).
#[test]
fn bootstrap_evaluations_weigh_fqe_and_mb_by_opera() {
    let dir = temp("opera");
    let _ = std::fs::remove_dir_all(&dir);
    let run = |perturbation: &str, policy: &str, out: &str| {
        ssw()
            .args([
                "evaluate",
                "--data",
                "fixtures/evaluate/mountaincar-b1-log.csv",
                "--spec",
                "fixtures/evaluate/mountaincar-spec.json",
                "--queries",
                "fixtures/evaluate/mountaincar-queries.csv",
                "--members",
                "3",
                "--fqe-steps",
                "600",
                "--mbe-steps",
                "300",
                "--bvft-transitions",
                "40",
                "--perturbation",
                perturbation,
                "--policy",
                policy,
                "--out",
            ])
            .arg(dir.join(out))
            .output()
            .unwrap()
    };
    let o = run("bootstrap", "fixtures/policies/mountaincar/e1.json", "boot");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("OPERA"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("boot/evaluation.json")).unwrap()).unwrap();
    assert_eq!(v["config"]["perturbation"], "bootstrap");
    let opera = &v["opera"];
    let alpha = (
        opera["alpha"][0].as_f64().unwrap(),
        opera["alpha"][1].as_f64().unwrap(),
    );
    assert!((alpha.0 + alpha.1 - 1.0).abs() < 1e-12, "{opera}");
    let value = |m: &str| v["value"][m].as_f64().unwrap();
    let combined = alpha.0 * value("fqe") + alpha.1 * value("mb");
    assert!((opera["value"].as_f64().unwrap() - combined).abs() < 1e-9);
    // The members' values, as BVFT lists them, give the same weights.
    let candidates = v["bvft"]["candidates"].as_array().unwrap();
    let members = |method: &str| -> Vec<f64> {
        (0..3)
            .map(|k| {
                let name = format!("{method} member {k}");
                candidates
                    .iter()
                    .find(|c| c["name"] == name.as_str())
                    .unwrap()["value"]
                    .as_f64()
                    .unwrap()
            })
            .collect()
    };
    let w = ssw::combine::opera::opera_weights(
        &[value("fqe"), value("mb")],
        &[members("FQE"), members("MB")],
        1.0,
    )
    .unwrap();
    assert!(
        (w.alpha[0] - alpha.0).abs() < 1e-9,
        "{:?} vs {alpha:?}",
        w.alpha
    );
    // Per user query: the same weights on its two medians.
    let queries = v["queries"].as_array().unwrap();
    let per_query = opera["queries"].as_array().unwrap();
    assert_eq!(per_query.len(), queries.len());
    for (q, o) in queries.iter().zip(per_query) {
        let e = |m: &str| q["estimates"][m].as_f64().unwrap();
        let want = alpha.0 * e("fqe") + alpha.1 * e("mb");
        assert!((o.as_f64().unwrap() - want).abs() < 1e-9);
    }
    // Per query: each Q-estimator's spread, SSW's and PSSW's weights on them summing to 1,
    // SSW and PSSW their weighted medians (clamped between them), AVG their mean.
    for q in v["initial"].as_array().unwrap().iter().chain(queries) {
        let e = |m: &str| q["estimates"][m].as_f64().unwrap();
        let (lo, hi) = (e("fqe").min(e("mb")), e("fqe").max(e("mb")));
        for (weights, method) in [("weights", "ssw"), ("pssw_weights", "pssw")] {
            let w = |m: &str| q[weights][m].as_f64().unwrap();
            assert!((w("fqe") + w("mb") - 1.0).abs() < 1e-12, "{q}");
            let want = (w("fqe") * e("fqe") + w("mb") * e("mb")).clamp(lo, hi);
            assert!((e(method) - want).abs() < 1e-9, "{method}: {q}");
        }
        assert!((e("avg") - 0.5 * (e("fqe") + e("mb"))).abs() < 1e-12);
        assert!(q["spread"]["fqe"].as_f64().unwrap() >= 0.0);
        assert!(q["spread"]["mb"].as_f64().unwrap() >= 0.0);
    }
    let initial = v["initial"].as_array().unwrap();
    for m in ["fqe", "mb"] {
        let mean = initial
            .iter()
            .map(|q| q["spread"][m].as_f64().unwrap())
            .sum::<f64>()
            / initial.len() as f64;
        assert!((v["value_spread"][m].as_f64().unwrap() - mean).abs() < 1e-12);
    }
    let o = run("init", "fixtures/policies/mountaincar/e1.json", "init");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("init/evaluation.json")).unwrap()).unwrap();
    assert!(v.get("opera").is_none());
    let o = run(
        "bootstrap",
        "fixtures/evaluate/mountaincar-e1-actions.csv",
        "table",
    );
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("perturbation") && stderr.contains("acts in any state"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `value_states`: a log with more episodes than it has its value computed over a seeded
/// subsample of that many initial states, says so in `value_states`, and reports FQE's
/// value over every initial state, which is FQE's value of the run that uses them all
/// (the fits do not depend on the subsample). A log with no more episodes uses them all
/// and says nothing.
#[test]
fn a_value_state_subsample_is_seeded_reported_and_leaves_the_fits_alone() {
    let task = mc_task();
    let policy =
        ssw::data::policy_file::load_policy(&fixture("policies/mountaincar/e1.json"), &task)
            .unwrap();
    let run = |value_states: usize| {
        let log = Log::load(&fixture("evaluate/mountaincar-b1-log.csv"), 3).unwrap();
        let cfg = EvaluateConfig {
            value_states,
            ..tiny_evaluate_config()
        };
        evaluate_mc(log, &policy, &cfg).unwrap()
    };
    let all = run(20);
    assert!(all.value_states.is_none(), "20 episodes, 20 used");
    let sub = run(5);
    let vs = sub.value_states.clone().expect("a subsample is reported");
    assert_eq!((vs.episodes, vs.used), (20, 5));
    let fqe = |e: &ssw::evaluate::Evaluation| e.value[ssw::estimate::Method::Fqe].unwrap();
    assert_eq!(vs.fqe_subsample, fqe(&sub));
    assert!(
        (vs.fqe_all - fqe(&all)).abs() < 1e-9,
        "{} vs {}",
        vs.fqe_all,
        fqe(&all)
    );
    assert_ne!(
        vs.fqe_subsample, vs.fqe_all,
        "5 of 20 starts differ from all 20"
    );
    // Seeded: the same subsample again.
    assert_eq!(run(5).value, sub.value);
    assert!(
        EvaluateConfig {
            value_states: 0,
            ..EvaluateConfig::default()
        }
        .check()
        .is_err()
    );
}

/// `model_check_transitions`: a model validation split larger than it is checked on a
/// seeded subsample of whole episodes, at most that many transitions, reported in
/// `model_checks`; the model-based members then differ from those checked on the whole
/// split and FQE does not. A cap above the split changes nothing and reports nothing.
#[test]
fn model_checks_over_a_cap_read_a_seeded_subsample_and_say_so() {
    let task = mc_task();
    let policy =
        ssw::data::policy_file::load_policy(&fixture("policies/mountaincar/e1.json"), &task)
            .unwrap();
    let run = |model_check_transitions: usize| {
        let log = Log::load(&fixture("evaluate/mountaincar-b1-log.csv"), 3).unwrap();
        let cfg = EvaluateConfig {
            // A high learning rate makes the validation loss jump from check to check,
            // so which weights are kept depends on the transitions it is measured on.
            mbe: MbeConfig {
                max_steps: 400,
                check_every: 10,
                lr: 2e-2,
                ..MbeConfig::default()
            },
            model_check_transitions,
            ..tiny_evaluate_config()
        };
        evaluate_mc(log, &policy, &cfg).unwrap()
    };
    let whole = run(100_000);
    assert!(
        whole.model_checks.is_none(),
        "3407 transitions, all checked"
    );
    // Every episode of this log is 143 to 232 transitions long: a cap of 240 keeps one
    // of the model split's two validation episodes.
    let capped = run(240);
    let checks = capped.model_checks.expect("a subsample is reported");
    assert!(checks.used >= 143 && checks.used <= 240, "{checks:?}");
    assert!(checks.of > checks.used, "{checks:?}");
    let said = format!("checked on {} of the {} held-out", checks.used, checks.of);
    assert!(ssw::evaluate::summary::summary(&capped).contains(&said));
    assert!(!ssw::evaluate::summary::summary(&whole).contains("held-out transitions"));
    use ssw::estimate::Method;
    assert_eq!(
        capped.value[Method::Fqe],
        whole.value[Method::Fqe],
        "FQE's checks are whole"
    );
    assert_ne!(
        capped.value[Method::Mb],
        whole.value[Method::Mb],
        "other checks, other kept nets"
    );
    // Seeded: the same subsample again.
    assert_eq!(run(240).value, capped.value);
    assert!(
        EvaluateConfig {
            model_check_transitions: 0,
            ..EvaluateConfig::default()
        }
        .check()
        .is_err()
    );
}
