//! `ssw reproduce` end to end on the tiny preset: report, results, CSV tables and
//! figures written, the summary printed, a rerun reusing every artifact, and a run
//! killed midway resuming to the same numbers as an uninterrupted one.
#![cfg(feature = "cli")]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn reproduce(out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ssw"));
    c.args([
        "reproduce",
        "--preset",
        "tiny",
        "--env",
        "mountaincar",
        "--threads",
        "2",
    ])
    .arg("--out")
    .arg(out)
    .current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn temp(name: &str) -> std::path::PathBuf {
    let out = std::env::temp_dir().join(format!("ssw-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    out
}

#[test]
fn tiny_reproduce_writes_the_report_and_resumes() {
    let out = temp("repro");
    let first = reproduce(&out).output().expect("ssw runs");
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let stdout = String::from_utf8_lossy(&first.stdout);
    for n in [
        "mean MAE",
        "SSWPR",
        "ORACLE",
        "report.md",
        "figures",
        "peak memory",
    ] {
        assert!(stdout.contains(n), "stdout lacks {n}: {stdout}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for n in [
        "MAE per pair",
        "Summary",
        "Partitions",
        "Stability-error agreement",
        "Ablations (Table 8)",
        "FQE rule none",
        "FQE keep lowest_td",
        "c = 0.15",
        "k = 7",
        "SSWPR step weights",
        "Diagnostics",
        "Reward models",
        "state_action",
        "The paper's claims",
        "Table 4",
        "b2/e3",
        "figures/mountaincar-ssw-vs-sswpr.svg",
    ] {
        assert!(report.contains(n), "report lacks {n}");
    }
    let csv = std::fs::read_to_string(out.join("mae.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9, "header + 8 pairs");
    assert!(csv.starts_with("env,pair,FQE,MB,AVG,SSW,SSWPR,ORACLE,PICK"));
    for table in [
        "summary",
        "partitions",
        "agreement",
        "ablations",
        "values",
        "data",
        "reward_models",
        "reward_model_summary",
        "claims",
        "bvft",
    ] {
        assert!(out.join(format!("{table}.csv")).exists(), "{table}.csv");
    }
    // Figures: 2 per pair, SSW vs SSWPR, trajectories, every method's MAE per pair; each
    // titled, labelled, with a legend.
    let figures: Vec<_> = std::fs::read_dir(out.join("figures")).unwrap().collect();
    assert_eq!(figures.len(), 8 * 2 + 3);
    let bars = std::fs::read_to_string(out.join("figures/mountaincar-mae-per-pair.svg")).unwrap();
    for n in [
        "every method's MAE per pair",
        "MAE over the tuples",
        "BVFT (mean",
        "b2/e3",
    ] {
        assert!(bars.contains(n), "the MAE figure lacks {n}");
    }
    // An init run has no OPERA bar (it needs bootstrap members).
    assert!(!bars.contains("OPERA (mean"));
    let svg = std::fs::read_to_string(out.join("figures/mountaincar-b1-e2-predicted-vs-true.svg"))
        .unwrap();
    for n in [
        "<svg",
        "mountaincar b1/e2",
        "true Q (discounted return)",
        "predicted = true",
    ] {
        assert!(svg.contains(n), "figure lacks {n}");
    }
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let pairs = results["runs"][0]["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 8);
    // One SSWPR estimate per tuple of the tiny preset.
    let tiny = ssw::experiment::ExperimentConfig::new(
        ssw::experiment::Preset::Tiny,
        ssw::env::EnvId::MountainCar,
    );
    assert_eq!(pairs[0]["sswpr"].as_array().unwrap().len(), tiny.tuples);
    assert_eq!(results["threads"], 2);
    assert!(results["wall_seconds"].as_f64().unwrap() > 0.0);
    assert!(results["runs"][0]["timings"].as_array().unwrap().len() >= 6);
    // The stage lines go to stderr when it is not a terminal.
    assert!(String::from_utf8_lossy(&first.stderr).contains("stage: mountaincar: FQE fits"));
    // PSSW in its own table: each pair's MAE from the per-tuple estimates results.json
    // records, SSW's as in mae.csv.
    let variants = std::fs::read_to_string(out.join("variants.csv")).unwrap();
    let rows: Vec<Vec<&str>> = variants.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows[0], ["env", "pair", "SSW", "AVG", "PSSW", "PSSW - SSW"]);
    assert_eq!(rows.len(), 1 + 8 + 1, "header, 8 pairs, their mean");
    let mae_rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    for (i, p) in pairs.iter().enumerate() {
        let est: Vec<f64> = serde_json::from_value(p["pssw"].clone()).unwrap();
        let truth: Vec<f64> = serde_json::from_value(p["truth"].clone()).unwrap();
        let mae = est
            .iter()
            .zip(&truth)
            .map(|(e, t)| (e - t).abs())
            .sum::<f64>()
            / est.len() as f64;
        assert_eq!(rows[i + 1][4], format!("{mae:.3}"), "PSSW of pair {i}");
        assert_eq!(rows[i + 1][2], mae_rows[i][5], "SSW of pair {i}");
    }
    assert!(
        std::fs::read_to_string(out.join("variants.md"))
            .unwrap()
            .contains("PSSW beside SSW")
    );
    let second = reproduce(&out).output().expect("ssw runs");
    assert!(second.status.success());
    // 71 artifacts as on 2DWorld (tests/experiment.rs) but for the literal reward model's
    // 8 prediction sets: every Mountain Car reward is -1, so both reward models are that
    // constant and share the main model's predictions. (71: 51, then the learned-termination
    // ablation's 2 x 2 classifiers and 8 prediction sets, then BVFT's 8.)
    assert!(String::from_utf8_lossy(&second.stdout).contains("63 artifacts reused, 0 computed"));
    let csv2 = std::fs::read_to_string(out.join("mae.csv")).unwrap();
    assert_eq!(csv, csv2, "a resumed run reproduces the numbers");
    std::fs::remove_dir_all(&out).unwrap();
}

/// Kill the process once some FQE members are on disk, rerun, and compare with an
/// uninterrupted run: same tables, and the rerun reused what the killed run finished.
#[test]
fn a_killed_run_resumes_to_the_same_numbers() {
    let (killed, clean) = (temp("killed"), temp("clean"));
    let mut child = reproduce(&killed)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("ssw starts");
    let marker = killed.join("mountaincar/fqe-b1-b1-m0.json");
    let start = Instant::now();
    while !marker.exists() && start.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().expect("kill");
    let _ = child.wait();
    assert!(marker.exists(), "the run never reached the FQE fits");
    assert!(
        !killed.join("report.md").exists(),
        "killed before the end: no report yet"
    );
    let resumed = reproduce(&killed).output().expect("ssw runs");
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    assert!(stdout.contains("artifacts reused"), "{stdout}");
    let full = reproduce(&clean).output().expect("ssw runs");
    assert!(full.status.success());
    for table in ["mae.csv", "ablations.csv", "summary.csv"] {
        assert_eq!(
            std::fs::read_to_string(killed.join(table)).unwrap(),
            std::fs::read_to_string(clean.join(table)).unwrap(),
            "{table}"
        );
    }
    std::fs::remove_dir_all(&killed).unwrap();
    std::fs::remove_dir_all(&clean).unwrap();
}

#[test]
fn an_f32_run_writes_its_own_tree_and_records_its_precision() {
    let out = temp("repro-f32");
    let run = reproduce(&out)
        .args(["--precision", "f32"])
        .output()
        .expect("ssw runs");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        !out.join("results.json").exists(),
        "an f32 run must not write the f64 tree"
    );
    let text = std::fs::read_to_string(out.join("f32").join("results.json")).unwrap();
    let results: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(results["runs"][0]["config"]["precision"], "f32");
    // The report says what it shows: an f32 report is not read as an f64 one.
    let report = std::fs::read_to_string(out.join("f32").join("report.md")).unwrap();
    assert!(report.contains("init perturbation, f32)"), "{report}");
    let bad = reproduce(&out)
        .args(["--precision", "f16"])
        .output()
        .expect("ssw runs");
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("f16") && err.contains("f32"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}
