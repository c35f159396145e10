//! A policy served by another program (`--policy-command`): the README's Mountain Car
//! example gives the same estimates through the plain-Python server as from the network
//! JSON, and a program that crashes, miscounts, answers an action out of range or a line
//! that is not JSON, or hangs, stops the evaluation with an error naming the batch; the
//! program is ended when the policy is dropped.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use faer::Mat;
use ssw::policy::process::ProcessPolicy;
use ssw::policy::{Policy, PolicyScratch};
use ssw::seed::Rng;

pub(crate) fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

pub(crate) fn server(flags: &str) -> String {
    format!(
        "python3 {} {} {flags}",
        root().join("scripts/policy_server.py").display(),
        root()
            .join("fixtures/policies/mountaincar/e1.json")
            .display()
    )
}

pub(crate) fn states() -> Mat<f64> {
    Mat::from_fn(4, 3, |i, j| match j {
        0 => -0.9 + 0.3 * i as f64,
        1 => 0.01 * i as f64 - 0.02,
        _ => i as f64,
    })
}

fn act(policy: &ProcessPolicy) -> ssw::Result<Vec<usize>> {
    let s = states();
    let mut rngs: Vec<Rng> = (0..4)
        .map(|i| ssw::seed::stream(1, &format!("r{i}")))
        .collect();
    let mut out = vec![0; 4];
    policy.act(
        s.as_ref(),
        &mut rngs,
        &mut PolicyScratch::default(),
        &mut out,
    )?;
    Ok(out)
}

#[test]
fn the_server_answers_like_the_network_in_process() {
    let e1 = ssw::policy::fixtures::PolicyFixture::load(
        &root().join("fixtures/policies/mountaincar/e1.json"),
    )
    .unwrap();
    let mut want = vec![0; 4];
    e1.policy
        .act(
            states().as_ref(),
            &mut [],
            &mut PolicyScratch::default(),
            &mut want,
        )
        .unwrap();
    for flags in ["", "--probabilities"] {
        let p = ProcessPolicy::start(&server(flags), 3, Duration::from_secs(20)).unwrap();
        assert_eq!(act(&p).unwrap(), want, "{flags}");
        let mut probs = vec![0.0; 12];
        p.probabilities(states().as_ref(), &mut PolicyScratch::default(), &mut probs)
            .unwrap();
        for (i, &a) in want.iter().enumerate() {
            assert_eq!(probs[i * 3 + a], 1.0, "{flags}");
        }
    }
}

#[test]
fn misbehaving_programs_stop_with_an_error_naming_the_batch() {
    for (flags, want) in [
        ("--crash-after 1", "exited"),
        ("--wrong-count", "3 actions for 4 states"),
        ("--bad-action", "not an integer in 0..3"),
        ("--garbage", "not one JSON line"),
        ("--hang", "no answer within 1.0 s"),
    ] {
        let p = ProcessPolicy::start(&server(flags), 3, Duration::from_secs(1)).unwrap();
        let first = act(&p);
        let msg = match flags {
            // The first answer is right; the second batch finds the program gone.
            "--crash-after 1" => {
                first.unwrap();
                act(&p).unwrap_err().to_string()
            }
            _ => first.unwrap_err().to_string(),
        };
        assert!(
            msg.contains(want) && msg.contains("batch"),
            "{flags}: {msg}"
        );
        // Every later request fails too, without asking the program again.
        let again = act(&p).unwrap_err().to_string();
        assert!(again.contains("failed earlier"), "{flags}: {again}");
    }
    let err =
        ProcessPolicy::start("/nonexistent/policy --x", 3, Duration::from_secs(1)).unwrap_err();
    assert!(
        matches!(&err, ssw::Error::ProgramStart { program, .. } if program == "/nonexistent/policy"),
        "{err:?}"
    );
    assert!(
        err.to_string()
            .contains("cannot start the program \"/nonexistent/policy\"")
    );
    assert!(ProcessPolicy::start("  ", 3, Duration::from_secs(1)).is_err());
    assert!(ProcessPolicy::start("python3 'unclosed", 3, Duration::from_secs(1)).is_err());
}

/// A program whose path holds a space starts when the path is quoted (or its space
/// escaped), as in a shell, and answers like the same program anywhere else.
#[test]
fn a_program_path_with_a_space_is_quoted_as_in_a_shell() {
    let dir = std::env::temp_dir().join(format!("ssw policy dir {}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("serve policy.py");
    std::fs::copy(root().join("scripts/policy_server.py"), &script).unwrap();
    let e1 = root().join("fixtures/policies/mountaincar/e1.json");
    let plain = ProcessPolicy::start(&server(""), 3, Duration::from_secs(20)).unwrap();
    let want = act(&plain).unwrap();
    for command in [
        format!("python3 \"{}\" '{}'", script.display(), e1.display()),
        format!(
            "python3 {} {}",
            script.display().to_string().replace(' ', "\\ "),
            e1.display()
        ),
    ] {
        let p = ProcessPolicy::start(&command, 3, Duration::from_secs(20))
            .unwrap_or_else(|e| panic!("{command}: {e}"));
        assert_eq!(act(&p).unwrap(), want, "{command}");
    }
    // Unquoted, the path splits into two words and the program (python3) fails on the
    // first: the policy's first request names the failure.
    let split = format!("python3 {} {}", script.display(), e1.display());
    let p = ProcessPolicy::start(&split, 3, Duration::from_secs(20)).unwrap();
    assert!(act(&p).is_err(), "{split}");
    std::fs::remove_dir_all(&dir).ok();
}

fn ssw() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ssw"))
}

fn evaluate(policy: &[&str], out: &Path) -> std::process::Output {
    ssw()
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
            "500",
            // BVFT's extra rollouts would go through the plain-Python server too, and
            // so do the rollouts from each initial state: 4 of the 20 keep it quick.
            "--bvft-transitions",
            "0",
            "--value-states",
            "4",
            // SSW's reference rollouts too: 100 of the default 1000.
            "--reference",
            "100",
            "--force",
            "--out",
        ])
        .arg(out)
        .args(policy)
        .output()
        .unwrap()
}

fn value(out: &Path) -> serde_json::Value {
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("evaluation.json")).unwrap()).unwrap();
    v["value"].clone()
}

#[test]
fn the_command_path_gives_the_json_policys_estimates() {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("ssw-policy-command-{}", std::process::id()));
    let (a, b, c) = (dir.join("json"), dir.join("command"), dir.join("crash"));
    let o = evaluate(&["--policy", "fixtures/policies/mountaincar/e1.json"], &a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = evaluate(&["--policy-command", &server("")], &b);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(value(&a), value(&b));
    // A program that dies mid-run stops the command with the batch; nothing is written.
    let o = evaluate(&["--policy-command", &server("--crash-after 3")], &c);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("batch 4") && err.contains("exited"), "{err}");
    assert!(!c.join("evaluation.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}
