//! The benchmark's driver (`benchmarks/run.py`) on its tiny task, which needs no
//! Gymnasium: it builds the task, evaluates every candidate, and its report's counts are
//! the ones `selection.json` and the true values give; a second run resumes without
//! evaluating again; an unknown task is refused by name.

use std::path::Path;
use std::process::Command;

fn run(out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new("python3")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("benchmarks/run.py")
        .args(["--tiny", "--ssw", env!("CARGO_BIN_EXE_ssw"), "--out"])
        .arg(out)
        .arg("--doc")
        .arg(out.join("benchmark.md"))
        .args(extra)
        .output()
        .expect("python3 runs (the standard library is all the driver needs)")
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The report's `k/n` cells of a method's row in the task's table.
fn row_cells(doc: &str, method: &str) -> Vec<String> {
    let section = doc.split("### reach").nth(1).expect("the task's section");
    let line = section
        .lines()
        .find(|l| l.starts_with(&format!("| {method} |")))
        .unwrap_or_else(|| panic!("no row for {method}:\n{section}"));
    line.split('|').map(|c| c.trim().to_string()).collect()
}

#[test]
fn the_benchmark_driver_reports_what_the_evaluation_gave_and_resumes() {
    let dir = std::env::temp_dir().join(format!("ssw-benchmark-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = run(&dir, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let task = dir.join("reach");
    let selection = json(&task.join("eval/selection.json"));
    let truth = json(&task.join("truth.json"));
    let doc = std::fs::read_to_string(dir.join("benchmark.md")).unwrap();
    let policies = selection["policies"].as_array().unwrap();
    assert_eq!(policies.len(), 4);
    for (method, key) in [
        ("FQE", "fqe"),
        ("MB", "mb"),
        ("SSW", "ssw"),
        ("OPERA", "opera"),
    ] {
        let (mut within, mut covered) = (0, 0);
        for p in policies {
            let t = p["truth"].as_f64().unwrap();
            assert_eq!(t, truth[p["name"].as_str().unwrap()].as_f64().unwrap());
            let v = p["values"][key].as_f64().unwrap();
            within += usize::from((v - t).abs() <= 0.1 * t.abs());
            let i = &p["intervals"][key];
            let (lo, hi) = (i[0].as_f64().unwrap(), i[1].as_f64().unwrap());
            covered += usize::from(lo <= t && t <= hi);
        }
        let cells = row_cells(&doc, method);
        assert_eq!(cells[5], format!("{within}/4"), "{method}: {cells:?}");
        assert_eq!(cells[6], format!("{covered}/4"), "{method}: {cells:?}");
        let spearman = selection["metrics"][key]["spearman"]["value"]
            .as_f64()
            .unwrap();
        assert_eq!(cells[3], format!("{spearman:.3}"), "{method}: {cells:?}");
    }
    // BVFT has no interval; every method has its row in the totals.
    assert_eq!(row_cells(&doc, "BVFT")[6], "—");
    let totals = doc.split("## Totals").nth(1).unwrap();
    for m in ["FQE", "MB", "AVG", "SSW", "SSWPR", "OPERA", "BVFT"] {
        assert!(
            totals.contains(&format!("| {m} |")),
            "{m} missing from the totals"
        );
    }

    // Again: nothing is built or evaluated, and the report is the same.
    let log = std::fs::read_to_string(task.join("eval.log")).unwrap();
    let o = run(&dir, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(task.join("eval.log")).unwrap(), log);
    assert_eq!(
        std::fs::read_to_string(dir.join("benchmark.md")).unwrap(),
        doc
    );

    let o = run(&dir, &["--tasks", "reach,nope"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("unknown task(s) nope"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
