//! `ssw reproduce` end to end on the tiny preset: report, results and CSV written, the
//! summary printed, and a rerun reusing every fitted ensemble.
#![cfg(feature = "cli")]

use std::process::Command;

#[test]
fn tiny_reproduce_writes_the_report_and_resumes() {
    let out = std::env::temp_dir().join(format!("ssw-repro-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = out.to_string_lossy().into_owned();
    let run = || {
        Command::new(env!("CARGO_BIN_EXE_ssw"))
            .args([
                "reproduce",
                "--preset",
                "tiny",
                "--env",
                "mountaincar",
                "--out",
                &o,
                "--threads",
                "2",
            ])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("ssw runs")
    };
    let first = run();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let stdout = String::from_utf8_lossy(&first.stdout);
    for n in ["mean MAE", "SSW", "ORACLE", "report.md", "Not yet built"] {
        assert!(stdout.contains(n), "stdout lacks {n}: {stdout}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for n in [
        "MAE per pair",
        "Summary",
        "Partitions",
        "Stability-error agreement",
        "Diagnostics",
        "Table 4",
        "b2/e3",
    ] {
        assert!(report.contains(n), "report lacks {n}");
    }
    let csv = std::fs::read_to_string(out.join("mae.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9, "header + 8 pairs");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["runs"][0]["pairs"].as_array().unwrap().len(), 8);
    assert_eq!(results["threads"], 2);
    // The stage lines go to stderr when it is not a terminal.
    assert!(String::from_utf8_lossy(&first.stderr).contains("stage: FQE fits"));
    let second = run();
    assert!(second.status.success());
    assert!(String::from_utf8_lossy(&second.stdout).contains("10 ensembles reused"));
    let csv2 = std::fs::read_to_string(out.join("mae.csv")).unwrap();
    assert_eq!(csv, csv2, "a resumed run reproduces the numbers");
    std::fs::remove_dir_all(&out).unwrap();
}
