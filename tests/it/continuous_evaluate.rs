//! `evaluate` on a box of continuous actions, end to end: the committed Pendulum log
//! (written by `scripts/continuous_tasks.py` from Gymnasium's Pendulum-v1) evaluated
//! by every method, from its CSV and its NumPy archive alike, with a Gaussian actor on
//! one and two threads alike; queries with action vectors; the CLI's box path.
#![cfg(all(feature = "cli", feature = "npz"))]

use std::path::{Path, PathBuf};
use std::process::Command;

use ssw::data::log::Log;
use ssw::env::{Task, TaskSpec, UserTask};
use ssw::estimate::Method;
use ssw::evaluate::{
    EvalPolicy, EvaluateConfig, EvaluateInputs, Evaluation, QueryAction, evaluate,
    parse_box_queries,
};
use ssw::ope::{FqeConfig, MbeConfig};
use ssw::progress::Silent;
use ssw::states::{QuerySet, States};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/evaluate/pendulum")
        .join(rel)
}

fn task() -> UserTask {
    let spec = TaskSpec::load(&fixture("spec.json")).unwrap();
    UserTask::new(spec, "spec").unwrap()
}

fn actor(name: &str, task: &UserTask) -> EvalPolicy {
    let path = fixture(&format!("{name}-actor.npz"));
    ssw::evaluate::load_policy(&path, task).unwrap()
}

/// Budgets small enough for a test: every method runs, none converges.
fn tiny() -> EvaluateConfig {
    EvaluateConfig {
        members: 2,
        fqe: FqeConfig {
            max_steps: 1500,
            ..FqeConfig::default()
        },
        mbe: MbeConfig {
            max_steps: 1000,
            ..MbeConfig::default()
        },
        reference: 100,
        bvft_transitions: 40,
        value_states: 8,
        action_samples: Some(2),
        ..EvaluateConfig::default()
    }
}

fn run(log: &str, policy: &EvalPolicy, queries: &QuerySet<States>, threads: usize) -> Evaluation {
    let task = task();
    let mut log = Log::load_continuous(&fixture(log), 1).unwrap();
    log.check_clamping(&task, false, false).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        evaluate(
            EvaluateInputs {
                task: &task,
                log,
                policy,
                queries,
                warnings: Vec::new(),
            },
            &tiny().check().unwrap(),
            &Silent,
        )
        .unwrap()
    })
}

/// The Gaussian (SAC) actor on the CSV log with two threads and on the archive with one:
/// the same evaluation bit for bit, every method finite, the initial-state queries
/// two draws of the actor's action per state, the user's queries reported with their
/// action vectors, the draws recorded.
#[test]
fn a_box_log_evaluates_by_every_method_alike_from_csv_and_npz_on_one_and_two_threads() {
    let task = task();
    let policy = actor("sac", &task);
    let text = std::fs::read(fixture("queries.csv")).unwrap();
    let queries = parse_box_queries(&text, "queries.csv", &task).unwrap();
    let csv = run("log.csv", &policy, &queries, 2);
    let npz = run("log.npz", &policy, &queries, 1);
    assert_eq!(csv, npz);
    for m in [
        Method::Fqe,
        Method::Mb,
        Method::Avg,
        Method::Ssw,
        Method::Sswpr,
    ] {
        let v = csv.value[m].unwrap();
        assert!(v.is_finite() && v < 0.0, "{m:?}: {v}");
    }
    assert!(csv.bvft.is_some());
    assert_eq!(csv.initial.len(), 2 * 8);
    assert_eq!(csv.config.action_samples, Some(2));
    assert_eq!(csv.queries.len(), 2);
    assert_eq!(csv.queries[1].action, QueryAction::Values(vec![2.0]));
    let QueryAction::Values(a) = &csv.initial[0].action else {
        panic!("a box query's action is a vector");
    };
    assert!(a.len() == 1 && a[0].abs() <= 2.0);
    assert_ne!(csv.initial[0].action, csv.initial[1].action);
}

/// A deterministic actor takes one draw per state; the recorded config says so.
#[test]
fn a_deterministic_actor_takes_one_action_per_initial_state() {
    let task = task();
    let r = run("log.csv", &actor("td3", &task), &QuerySet::new_box(4, 1), 2);
    assert_eq!(r.initial.len(), 8);
    assert_eq!(r.config.action_samples, Some(1));
    assert!(r.value[Method::Ssw].unwrap().is_finite());
}

/// Queries with action vectors: the header names `a0..`, and an action outside the box
/// or a malformed value is an error naming the line and the field.
#[test]
fn box_queries_are_checked_against_the_header_and_the_bounds() {
    let task = task();
    let parse = |text: &str| parse_box_queries(text.as_bytes(), "q.csv", &task);
    let q = parse("s0,s1,s2,s3,a0\n1,0,0,0,-1.5\n").unwrap();
    assert_eq!(q.actions.row(0), &[-1.5]);
    let e = parse("s0,s1,s2,s3,action\n1,0,0,0,1\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("s0,s1,s2,s3,a0"), "{e}");
    let e = parse("s0,s1,s2,s3,a0\n1,0,0,0,2.5\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 2") && e.contains("a0") && e.contains("[-2, 2]"),
        "{e}"
    );
    let e = parse("s0,s1,s2,s3,a0\n1,0,0,0,nan\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2") && e.contains("field a0"), "{e}");
}

fn ssw() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ssw"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// `ssw evaluate` on the box log with an exported actor and action-vector queries
/// prints every method and the queries' actions, and writes them; `--clamp-actions`
/// on a discrete spec is refused before anything is read.
#[test]
fn the_cli_evaluates_a_box_log_and_refuses_clamping_discrete_actions() {
    let out = std::env::temp_dir().join(format!("ssw-box-eval-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = ssw()
        .args(["evaluate", "--data", "fixtures/evaluate/pendulum/log.csv"])
        .args(["--spec", "fixtures/evaluate/pendulum/spec.json"])
        .args(["--policy", "fixtures/evaluate/pendulum/td3-actor.npz"])
        .args(["--queries", "fixtures/evaluate/pendulum/queries.csv"])
        .args(["--members", "2", "--fqe-steps", "800", "--mbe-steps", "600"])
        .args(["--bvft-transitions", "20", "--value-states", "4"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for part in ["FQE", "MB", "SSW", "SSWPR", "[2.000]"] {
        assert!(stdout.contains(part), "{stdout} lacks {part}");
    }
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("evaluation.json")).unwrap()).unwrap();
    assert_eq!(v["queries"][1]["action"], serde_json::json!([2.0]));
    assert_eq!(v["task"]["action_high"], serde_json::json!([2.0]));
    std::fs::remove_dir_all(&out).unwrap();
    let o = ssw()
        .args([
            "evaluate",
            "--data",
            "fixtures/evaluate/mountaincar-b1-log.csv",
        ])
        .args(["--spec", "fixtures/evaluate/mountaincar-spec.json"])
        .args(["--policy", "fixtures/policies/mountaincar/e1.json"])
        .arg("--clamp-actions")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("clamp-actions") && stderr.contains("discrete"),
        "{stderr}"
    );
    assert!(!out.exists());
}

/// The task has no termination: the rollouts end at the horizon.
#[test]
fn the_pendulum_spec_has_a_box_and_no_termination_rule() {
    let task = task();
    assert_eq!(task.action_width(), 1);
    assert!(!task.spec().declares_termination());
}

/// ssw's own JSON form of an actor (`ActorSpec`) is read as the policy of a box task and
/// acts as the actor built from the same spec; a malformed one is an error naming the
/// file and the fields an actor needs.
#[test]
fn an_actor_in_ssws_json_is_read_for_a_box_task() {
    use ssw::nn::{NetSpec, Network};
    use ssw::policy::{Actor, ActorSpec, ContinuousPolicy, LogStd, PolicyScratch, Squash};
    use ssw::scaling::FeatureScaler;
    let task = task();
    let spec = ActorSpec {
        net: Network::init(
            NetSpec::plain(4, &[8], 1),
            &mut ssw::seed::stream(3, "json-actor"),
        )
        .unwrap(),
        scaler: FeatureScaler::new(task.lower().to_vec(), task.upper().to_vec()).unwrap(),
        squash: Squash::Tanh,
        log_std: LogStd::Fixed(vec![-1.0]),
    };
    let json = serde_json::to_vec(&spec).unwrap();
    let EvalPolicy::Actor(read) = ssw::evaluate::parse_policy(&json, "actor.json", &task).unwrap()
    else {
        panic!("a box task's JSON policy is an actor");
    };
    let bounds = task.action_space().as_box().unwrap().clone();
    let built = Actor::new(spec, bounds).unwrap();
    let states = States::from_rows(4, &[[1.0, 0.0, 0.5, 0.0], [0.0, 1.0, -2.0, 7.0]]).unwrap();
    let act = |a: &Actor| {
        let mut rngs = vec![ssw::seed::stream(1, "a"), ssw::seed::stream(1, "b")];
        let mut out = vec![0.0; 2];
        a.act(
            states.view(),
            &mut rngs,
            &mut PolicyScratch::default(),
            &mut out,
        )
        .unwrap();
        out
    };
    assert_eq!(act(&read), act(&built));
    let e = ssw::evaluate::parse_policy(b"{\"net\": 1}", "bad.json", &task)
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.json") && e.contains("squash"), "{e}");
}

/// A logged action outside the box stops `ssw evaluate` with the line, the dimension and
/// the flag that clamps it; with `--clamp-actions` it is clamped, the run goes on and the
/// evaluation carries the warning.
#[test]
fn the_cli_refuses_or_clamps_a_logged_action_outside_the_box() {
    let dir = std::env::temp_dir().join(format!("ssw-box-clamp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(fixture("log.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut fields: Vec<String> = lines[2].split(',').map(str::to_string).collect();
    fields[6] = "2.5".into(); // a0 of line 3
    lines[2] = fields.join(",");
    let log = dir.join("log.csv");
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
    let run = |clamp: bool, out: &Path| {
        let mut c = ssw();
        c.args(["evaluate", "--spec", "fixtures/evaluate/pendulum/spec.json"])
            .args(["--policy", "fixtures/evaluate/pendulum/td3-actor.npz"])
            .args(["--members", "2", "--fqe-steps", "200", "--mbe-steps", "200"])
            .args([
                "--bvft-transitions",
                "0",
                "--value-states",
                "2",
                "--reference",
                "20",
            ])
            .arg("--data")
            .arg(&log)
            .arg("--out")
            .arg(out);
        if clamp {
            c.arg("--clamp-actions");
        }
        c.output().unwrap()
    };
    let refused = dir.join("refused");
    let o = run(false, &refused);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    for part in ["line 3", "a0", "--clamp-actions"] {
        assert!(stderr.contains(part), "{stderr} lacks {part}");
    }
    assert!(!refused.exists());
    let clamped = dir.join("clamped");
    let o = run(true, &clamped);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(clamped.join("evaluation.json")).unwrap()).unwrap();
    let warnings = v["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w["kind"] == "input" && w["message"].as_str().unwrap().contains("line 3")),
        "{warnings:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
