//! Several candidate policies on one log: the shared model-based fits give each policy
//! the evaluation it gets alone; the CLI keeps a failing policy's neighbours, resumes,
//! and writes the selection table with intervals, rankings, picks and, given the true
//! values, DOPE's metrics; every evaluation names its inputs by SHA-256.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::Command;

use ssw::data::log::Log;
use ssw::env::{TaskSpec, UserTask};
use ssw::evaluate::{
    EvaluateConfig, EvaluateInputs, PolicyInputs, SharedFits, evaluate, evaluate_policy,
    load_policy,
};
use ssw::ope::{FqeConfig, MbeConfig, Perturbation};
use ssw::progress::Silent;
use ssw::states::QuerySet;

fn root(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn tiny(perturbation: Perturbation) -> EvaluateConfig {
    EvaluateConfig {
        members: 3,
        fqe: FqeConfig {
            max_steps: 600,
            ..FqeConfig::default()
        },
        mbe: MbeConfig {
            max_steps: 300,
            ..MbeConfig::default()
        },
        bvft_transitions: 40,
        reference: 200,
        perturbation,
        ..EvaluateConfig::default()
    }
}

/// Two policies (a network and an action table) through one [`SharedFits`] give, byte
/// for byte, the evaluations each gets from [`evaluate`] alone; under a bootstrap the
/// value's intervals hold the estimates, from one refit per member.
#[test]
fn shared_fits_give_each_policy_its_own_evaluation() {
    let spec = TaskSpec::load(&root("fixtures/evaluate/mountaincar-spec.json")).unwrap();
    let task = UserTask::new(spec, "spec").unwrap();
    let load_log = || {
        let mut log = Log::load(&root("fixtures/evaluate/mountaincar-b1-log.csv"), 3).unwrap();
        log.check(&task, false).unwrap();
        log
    };
    let policies = [
        load_policy(&root("fixtures/policies/mountaincar/e1.json"), &task).unwrap(),
        load_policy(&root("fixtures/evaluate/mountaincar-e1-actions.csv"), &task).unwrap(),
        load_policy(&root("fixtures/policies/mountaincar/e2.json"), &task).unwrap(),
    ];
    let queries = QuerySet::new(3);
    let config = tiny(Perturbation::Init).check().unwrap();
    let shared = SharedFits::fit(&task, load_log(), (&config, true), &Silent).unwrap();
    for policy in &policies[..2] {
        let inputs = PolicyInputs {
            policy,
            queries: &queries,
            warnings: vec!["read".into()],
        };
        let together = evaluate_policy(&task, &shared, inputs, &config, &Silent).unwrap();
        let alone = evaluate(
            EvaluateInputs {
                task: &task,
                log: load_log(),
                policy,
                queries: &queries,
                warnings: vec!["read".into()],
            },
            &config,
            &Silent,
        )
        .unwrap();
        let json = |e| serde_json::to_string(e).unwrap();
        assert_eq!(json(&together), json(&alone));
        assert!(
            together.value_intervals.is_none(),
            "no refits without a bootstrap"
        );
    }
    let boot = tiny(Perturbation::Bootstrap).check().unwrap();
    let shared = SharedFits::fit(&task, load_log(), (&boot, true), &Silent).unwrap();
    let inputs = PolicyInputs {
        policy: &policies[2],
        queries: &queries,
        warnings: Vec::new(),
    };
    let e = evaluate_policy(&task, &shared, inputs, &boot, &Silent).unwrap();
    let iv = e
        .value_intervals
        .as_ref()
        .expect("a bootstrap gives intervals");
    assert_eq!((iv.refits, iv.level), (3, 0.9));
    for (m, i) in iv.methods.iter() {
        let v = match m {
            ssw::estimate::Method::Opera => e.opera.as_ref().unwrap().weighting.value,
            m => e.value[m].unwrap(),
        };
        // The importance-sampling family's refits may all agree (every weight 0), and
        // so may OPERA-ALL's, which then weighs such an estimator alone.
        let importance = matches!(
            m.kind(),
            ssw::estimate::MethodKind::Importance | ssw::estimate::MethodKind::Aggregate
        );
        assert!(
            (i.lo < v && v < i.hi) || (importance && i.lo <= v && v <= i.hi),
            "{m:?}: {v} outside [{}, {}]",
            i.lo,
            i.hi
        );
        let half = ssw::estimate::interval::t_quantile(0.95, 2) * i.se;
        assert!(((i.hi - i.lo) / 2.0 - half).abs() < 1e-9 * (1.0 + half));
        assert_eq!(i.refits.len(), 3);
    }
    let names: Vec<_> = iv.methods.methods().collect();
    use ssw::estimate::Method::*;
    assert_eq!(
        names[..7],
        [Fqe, Mb, Avg, Ssw, Sswpr, Opera, Pssw],
        "then the importance-sampling family, its behavior estimated, and the aggregates"
    );
    let (family, aggregates) = names[7..].split_at(names.len() - 9);
    assert!(family.iter().all(|m| m.importance().is_some()) && !family.is_empty());
    assert_eq!(aggregates, ssw::estimate::Method::AGGREGATES);
}

fn ssw() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ssw"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// A failing program stops only its own evaluation (named); the others are written; the
/// same output directory with the program replaced resumes, evaluating only it; the
/// selection table then ranks all three, picks by SSW's estimate and lower bound, and
/// with the true values reports DOPE's metrics.
#[test]
fn the_cli_keeps_finished_policies_resumes_and_writes_the_selection_table() {
    let dir = std::env::temp_dir().join(format!("ssw-candidates-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let list = dir.join("policies.txt");
    let policies = root("fixtures/policies/mountaincar");
    let write_list = |third: &str| {
        let text = format!(
            "# candidates\npolicy e1={p}/e1.json\npolicy b2={p}/b2.json\n{third}\n",
            p = policies.display()
        );
        std::fs::write(&list, text).unwrap();
    };
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        ssw()
            .args([
                "evaluate",
                "--data",
                "fixtures/evaluate/mountaincar-b1-log.csv",
            ])
            .args(["--spec", "fixtures/evaluate/mountaincar-spec.json"])
            .args(["--members", "3", "--fqe-steps", "600", "--mbe-steps", "300"])
            .args(["--bvft-transitions", "0", "--reference", "200"])
            .args(["--perturbation", "bootstrap", "--policies"])
            .arg(&list)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    write_list("policy-command broken=python3 -c \"import sys; sys.exit(3)\"");
    let o = run(&[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        stderr.contains("policy broken") && stderr.contains("1 of 3 policies failed"),
        "{stderr}"
    );
    for name in ["e1", "b2"] {
        assert!(
            out.join("policies")
                .join(name)
                .join("evaluation.json")
                .exists()
        );
    }
    assert!(!out.join("selection.json").exists());
    let e1_before = std::fs::read(out.join("policies/e1/evaluation.json")).unwrap();

    write_list(&format!("policy broken={}/e2.json", policies.display()));
    let truth = dir.join("truth.json");
    std::fs::write(&truth, r#"{"e1": -40.0, "b2": -60.0, "broken": -35.0}"#).unwrap();
    let o = run(&[
        "--truth",
        truth.to_str().unwrap(),
        "--top-k",
        "2",
        "--pick-method",
        "ssw",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("2 of 3 policies already evaluated"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(out.join("policies/e1/evaluation.json")).unwrap(),
        e1_before
    );

    let table: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("selection.json")).unwrap()).unwrap();
    let rows = table["policies"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let ssw_of = |r: &serde_json::Value| r["values"]["ssw"].as_f64().unwrap();
    let best = rows
        .iter()
        .max_by(|a, b| ssw_of(a).total_cmp(&ssw_of(b)))
        .unwrap();
    assert_eq!(table["pick"], best["name"]);
    assert_eq!(table["rankings"]["ssw"][0], best["name"]);
    // The recommended interval is SSW's widened to hold FQE's and MB's; the safe pick
    // is by its lower bound.
    let lower = |r: &serde_json::Value| r["recommended_interval"][0].as_f64().unwrap();
    let safest = rows
        .iter()
        .max_by(|a, b| lower(a).total_cmp(&lower(b)))
        .unwrap();
    assert_eq!(table["pick_by_lower_bound"], safest["name"]);
    for r in rows {
        let end = |m: &str, i: usize| r["intervals"][m][i].as_f64().unwrap();
        let (lo, hi) = (end("ssw", 0), end("ssw", 1));
        assert!(lo < ssw_of(r) && ssw_of(r) < hi, "{r}");
        let widened = (lower(r), r["recommended_interval"][1].as_f64().unwrap());
        for m in ["ssw", "fqe", "mb"] {
            assert!(widened.0 <= end(m, 0) && end(m, 1) <= widened.1, "{m}: {r}");
        }
        assert!(widened.0 == lo.min(end("fqe", 0)).min(end("mb", 0)), "{r}");
        let roles: Vec<&str> = r["inputs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i["role"].as_str().unwrap())
            .collect();
        assert_eq!(roles, ["log", "spec", "policy"]);
    }
    // The log's digest is its SHA-256.
    let log_bytes = std::fs::read(root("fixtures/evaluate/mountaincar-b1-log.csv")).unwrap();
    assert_eq!(
        rows[0]["inputs"][0]["sha256"],
        ssw::sha256::hex(&log_bytes).as_str()
    );
    assert_eq!(table["truth_input"]["role"], "truth");
    assert_eq!(
        (&table["config"]["members"], &table["config"]["seed"]),
        (&3.into(), &0.into())
    );
    let metrics = &table["metrics"]["ssw"];
    assert_eq!(metrics["k"], 2);
    let truth_order = [-40.0, -60.0, -35.0];
    let est: Vec<f64> = rows.iter().map(ssw_of).collect();
    let want = ssw::estimate::selection::spearman(&est, &truth_order);
    assert!((metrics["spearman"]["value"].as_f64().unwrap() - want).abs() < 1e-12);
    let csv = std::fs::read_to_string(out.join("selection.csv")).unwrap();
    assert!(
        csv.starts_with("policy,truth,fqe,fqe_lo,fqe_hi,fqe_rank,mb,"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 4);
    // Run again without --pick-method: every policy resumes, and the selection is
    // rewritten with the default pick, OPERA's (it ran: bootstrap members).
    let o = run(&["--truth", truth.to_str().unwrap(), "--top-k", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("selection.json")).unwrap()).unwrap();
    assert_eq!(table["pick_method"], "opera");
    assert_eq!(table["pick"], table["rankings"]["opera"][0]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("pick by OPERA"));
    // A method that did not run for every policy falls back, saying so.
    let o = run(&["--truth", truth.to_str().unwrap(), "--pick-method", "bvft"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("--pick-method bvft: BVFT has no value for every policy")
            && stdout.contains("pick by OPERA"),
        "{stdout}"
    );
    let svg = std::fs::read_to_string(out.join("selection.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains(">broken<") && svg.contains("true value"));
    assert!(
        stdout.contains("pick by OPERA") && stdout.contains("regret@"),
        "{stdout}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A run refused before anything is fitted (a spec whose bounds exclude logged states,
/// then a policy file that does not exist) leaves nothing in the output directory that
/// blocks the corrected run, which then runs in it.
#[test]
fn a_refused_run_leaves_nothing_that_blocks_the_corrected_one() {
    let dir = std::env::temp_dir().join(format!("ssw-refused-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("spec.json");
    let good = std::fs::read_to_string(root("fixtures/evaluate/mountaincar-spec.json")).unwrap();
    let narrow = good.replace("\"lower\": [-1.2, -0.07, 0]", "\"lower\": [-0.5, -0.07, 0]");
    assert_ne!(
        narrow, good,
        "the fixture's bounds changed: update this test"
    );
    let list = dir.join("policies.txt");
    let policies = root("fixtures/policies/mountaincar");
    let out = dir.join("out");
    let run = || {
        ssw()
            .args([
                "evaluate",
                "--data",
                "fixtures/evaluate/mountaincar-b1-log.csv",
            ])
            .arg("--spec")
            .arg(&spec)
            .args(["--members", "2", "--fqe-steps", "300", "--mbe-steps", "200"])
            .args([
                "--bvft-transitions",
                "0",
                "--reference",
                "100",
                "--policies",
            ])
            .arg(&list)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    let write_list = |second: &str| {
        let text = format!(
            "policy e1={}/e1.json\npolicy {second}\n",
            policies.display()
        );
        std::fs::write(&list, text).unwrap();
    };
    write_list(&format!("b2={}/b2.json", policies.display()));
    std::fs::write(&spec, &narrow).unwrap();
    let o = run();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("declared bounds"),
        "{stderr}"
    );
    assert!(
        !out.exists(),
        "a run refused on its spec left {}",
        out.display()
    );

    std::fs::write(&spec, &good).unwrap();
    write_list(&format!("b2={}/missing.json", policies.display()));
    let o = run();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && stderr.contains("missing.json"),
        "{stderr}"
    );
    assert!(
        !out.exists(),
        "a run refused on a policy left {}",
        out.display()
    );

    write_list(&format!("b2={}/b2.json", policies.display()));
    let o = run();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("selection.json").exists() && out.join("run.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
