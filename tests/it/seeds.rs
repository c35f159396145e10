//! The library's runs over seeds ([`ssw::experiment::seeds`], [`ssw::experiment::merge`])
//! on the tiny preset, without the binary: an init and a bootstrap run of two Mountain
//! Car seeds in one directory are merged and compared without touching each other's
//! files (OPERA lent to the init aggregate, recomputed here from both results.json), an
//! f32 run beside them gives the precision rule's table, a re-run keeps each unit's
//! costs, and units of another configuration or version are refused.

use std::path::{Path, PathBuf};

use ssw::env::EnvId;
use ssw::experiment::Preset;
use ssw::experiment::merge::merge;
use ssw::experiment::seeds::{Plan, precision_tree, run_unit};
use ssw::nn::Precision;
use ssw::ope::{FqeConfig, Perturbation};
use ssw::progress::Silent;

fn policies() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/policies")
}

fn temp(name: &str) -> PathBuf {
    let out = std::env::temp_dir().join(format!("ssw-lib-seeds-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    out
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Seeds 0 and 1 of tiny Mountain Car with `perturbation` in `precision`, each unit run
/// by the library, then merged as `ssw reproduce --seeds 0..2` does; what the merge says.
fn run(out: &Path, perturbation: Perturbation, precision: Precision) -> String {
    let plan = Plan {
        preset: Preset::Tiny,
        perturbation,
        precision,
        fqe_keep: FqeConfig::default().keep,
        envs: vec![EnvId::MountainCar],
        seeds: vec![0, 1],
        shard: None,
        out: precision_tree(out, precision),
        policies: policies(),
    };
    for unit in plan.units().unwrap() {
        run_unit(&plan, unit, &Silent).unwrap();
    }
    merge(&plan.out, &plan.policies).unwrap().to_string()
}

#[test]
fn init_and_bootstrap_runs_in_one_directory_are_compared() {
    let out = temp("compare");
    run(&out, Perturbation::Init, Precision::F64);
    let init_aggregate = read(&out.join("aggregate.md"));
    let init_mae = read(&out.join("seeds_mae.csv"));
    assert!(
        !out.join("comparison.md").exists(),
        "one run has nothing to compare"
    );
    let stdout = run(&out, Perturbation::Bootstrap, Precision::F64);
    assert!(
        stdout.contains("mountaincar (bootstrap): 2 seeds (0, 1)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("comparison.md (init vs bootstrap)"),
        "{stdout}"
    );
    // The bootstrap run has its own tree; the init run's aggregate changes only in
    // gaining OPERA (weights from the bootstrap members of the same seed).
    assert!(out.join("bootstrap/seed-1/mountaincar/run.json").exists());
    let lent_aggregate = read(&out.join("aggregate.md"));
    assert_ne!(read(&out.join("bootstrap/aggregate.md")), init_aggregate);
    assert!(
        lent_aggregate.contains("OPERA here: each pair's weights")
            && lent_aggregate.contains("for the seeds both ran: 0, 1."),
        "{lent_aggregate}"
    );
    let lent_mae = read(&out.join("seeds_mae.csv"));
    let split = |line: &str| -> Vec<String> {
        // Interval cells are quoted ("mean [lo, hi]"); bare cells ("-", names) are not.
        let mut cells = Vec::new();
        let mut rest = line;
        while !rest.is_empty() {
            let (cell, tail) = match rest.strip_prefix('"') {
                Some(q) => q
                    .split_once("\",")
                    .map_or((q.trim_end_matches('"'), ""), |(c, t)| (c, t)),
                None => rest.split_once(',').unwrap_or((rest, "")),
            };
            cells.push(cell.to_string());
            rest = tail;
        }
        cells
    };
    let header = split(init_mae.lines().next().unwrap());
    let opera = header.iter().position(|h| h == "OPERA").unwrap();
    for (before, after) in init_mae.lines().zip(lent_mae.lines()).skip(1) {
        let (mut b, mut a) = (split(before), split(after));
        assert_eq!(b.len(), header.len(), "{before}");
        assert_eq!(b.remove(opera), "-", "{before}");
        assert!(
            a.remove(opera).contains(" ["),
            "OPERA now has seeds: {after}"
        );
        assert_eq!(a, b, "only OPERA changes");
    }
    // Each aggregate and report names its perturbation and precision in its headers.
    assert!(
        init_aggregate.contains("init perturbation, f64)"),
        "{init_aggregate}"
    );
    let boot = read(&out.join("bootstrap/aggregate.md"));
    assert!(boot.contains("bootstrap perturbation, f64)"), "{boot}");
    assert!(read(&out.join("bootstrap/seed-1/report.md")).contains("bootstrap perturbation, f64)"));
    let md = read(&out.join("comparison.md"));
    for n in [
        "## mountaincar (init: 2 seeds, bootstrap: 2 seeds)",
        "agreement bootstrap",
        "FQE u=1 bootstrap",
        "SSW / AVG",
        "mean over pairs",
    ] {
        assert!(md.contains(n), "comparison lacks {n}:\n{md}");
    }
    // OPERA beside SSW: each pair's weights from the bootstrap run's members around the
    // init run's medians, recomputed here from the two runs' results.json.
    for n in [
        "OPERA (weights from the bootstrap run",
        "SSW below OPERA on mean MAE",
        "of 2 seeds",
    ] {
        assert!(md.contains(n), "comparison lacks {n}:\n{md}");
    }
    let results = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&read(&dir.join("results.json"))).unwrap()
    };
    let numbers = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let mut maes = Vec::new();
    for seed in ["seed-0", "seed-1"] {
        let (i, b) = (
            results(&out.join(seed)),
            results(&out.join("bootstrap").join(seed)),
        );
        let (ip, bp) = (&i["runs"][0]["pairs"][0], &b["runs"][0]["pairs"][0]);
        let full = [
            ip["values"]["fqe"].as_f64().unwrap(),
            ip["values"]["mb"].as_f64().unwrap(),
        ];
        let boot = vec![
            numbers(&bp["values"]["fqe_members"]),
            numbers(&bp["values"]["mb_members"]),
        ];
        assert_eq!(boot[0].len(), 2, "one value per member");
        let w = ssw::combine::opera_weights(&full, &boot, 1.0).unwrap();
        let medians = |m: &str| -> Vec<f64> {
            let p: ssw::predictions::Predictions = serde_json::from_value(ip[m].clone()).unwrap();
            ssw::combine::stats::query_medians(&p)
        };
        let (f, m) = (medians("fqe"), medians("mb"));
        let truth = numbers(&ip["truth"]);
        let mae = truth
            .iter()
            .enumerate()
            .map(|(t, q)| (w.alpha[0] * f[t] + w.alpha[1] * m[t] - q).abs())
            .sum::<f64>()
            / truth.len() as f64;
        maes.push(mae);
    }
    let row = read(&out.join("comparison_opera.csv"))
        .lines()
        .nth(1)
        .unwrap()
        .to_string();
    // env, pair, weight, OPERA, ...: each interval cell "mean [lo, hi]" is quoted.
    let cells: Vec<&str> = row.split('"').collect();
    let opera_cell: f64 = cells[3].split(' ').next().unwrap().parse().unwrap();
    let want = 0.5 * (maes[0] + maes[1]);
    assert!((opera_cell - want).abs() < 1e-3, "{row}: want {want}");
    let lines = |f: &str| read(&out.join(f)).lines().count();
    assert_eq!(
        lines("comparison_agreement.csv"),
        1 + 8,
        "header and 8 pairs"
    );
    assert_eq!(
        lines("comparison_mae.csv"),
        1 + 9 * 5,
        "(8 pairs + mean) x 5 methods"
    );
    assert_eq!(lines("comparison_ratio.csv"), 2);
    // Within the bootstrap run, OPERA's own weights come from its members around its own
    // medians; the init run has none (and no verdict on "SSW below OPERA").
    let b = results(&out.join("bootstrap/seed-0"));
    let bp = &b["runs"][0]["pairs"][0];
    let own = ssw::combine::opera_weights(
        &[
            bp["values"]["fqe"].as_f64().unwrap(),
            bp["values"]["mb"].as_f64().unwrap(),
        ],
        &[
            numbers(&bp["values"]["fqe_members"]),
            numbers(&bp["values"]["mb_members"]),
        ],
        1.0,
    )
    .unwrap();
    assert!((bp["opera"]["alpha"][0].as_f64().unwrap() - own.alpha[0]).abs() < 1e-12);
    assert!(
        results(&out.join("seed-0"))["runs"][0]["pairs"][0]
            .get("opera")
            .is_none()
    );
    let claim = |md: &str| -> String {
        md.lines()
            .find(|l| l.starts_with("| SSW below OPERA on mean MAE"))
            .unwrap_or_else(|| panic!("no OPERA claim in\n{md}"))
            .to_string()
    };
    assert!(
        claim(&init_aggregate).ends_with("| - | - |"),
        "{}",
        claim(&init_aggregate)
    );
    // Lent, the init aggregate's claim is the comparison's: the same interval.
    let compared = read(&out.join("comparison_opera_claim.csv"));
    let cell = split(compared.lines().nth(1).unwrap())[3].clone();
    assert!(
        claim(&lent_aggregate).contains(&format!("| {cell} |"))
            && claim(&lent_aggregate).contains("of 2 seeds"),
        "{} against {cell}",
        claim(&lent_aggregate)
    );
    assert!(claim(&boot).contains("of 2 seeds"), "{}", claim(&boot));
    // The same seeds in f32 (under out/f32/): `ssw report` on out writes the precision
    // rule's table, each row the paired f32 - f64 difference of mean MAE over pairs.
    run(&out, Perturbation::Init, Precision::F32);
    let stdout = merge(&out, &policies()).unwrap().to_string();
    assert!(
        stdout.contains("precision.md (f32 against f64)"),
        "{stdout}"
    );
    assert_eq!(
        read(&out.join("comparison.md")),
        md,
        "the comparison is unchanged"
    );
    let mean_mae = |tree: &Path, method: &str, seed: &str| -> f64 {
        let rows: Vec<f64> = read(&tree.join("seeds_per_seed_mae.csv"))
            .lines()
            .filter_map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                (c[1] == seed && c[3] == method).then(|| c[4].parse().unwrap())
            })
            .collect();
        assert_eq!(rows.len(), 8, "{method} seed {seed}: one row per pair");
        rows.iter().sum::<f64>() / 8.0
    };
    let want: Vec<f64> = ["0", "1"]
        .iter()
        .map(|s| mean_mae(&out.join("f32"), "SSW", s) - mean_mae(&out, "SSW", s))
        .collect();
    let precision = read(&out.join("precision.csv"));
    let row = precision
        .lines()
        .find(|l| l.starts_with("mountaincar,SSW,"))
        .unwrap_or_else(|| panic!("no SSW row in\n{precision}"));
    let cell: f64 = row
        .split('"')
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        (cell - 0.5 * (want[0] + want[1])).abs() < 1e-3,
        "{row}: want {want:?}"
    );
    assert!(read(&out.join("precision_outcome.csv")).lines().count() == 2);
    // Running the init seeds again reuses every artifact; each unit's file keeps both
    // runs' costs, and costs.md lists them (the from-scratch run first).
    run(&out, Perturbation::Init, Precision::F64);
    let unit: serde_json::Value =
        serde_json::from_str(&read(&out.join("seed-0/mountaincar/run.json"))).unwrap();
    let history = unit["history"].as_array().unwrap();
    assert_eq!(history.len(), 2, "{history:?}");
    assert!(history[0]["computed"].as_u64().unwrap() > 0);
    assert_eq!(history[1]["computed"], 0);
    let costs = read(&out.join("costs.md"));
    let row = costs
        .lines()
        .find(|l| l.starts_with("| 0 | mountaincar |"))
        .unwrap_or_else(|| panic!("{costs}"));
    assert!(row.contains(" (0) |"), "{row}");
    // Units of another configuration or crate version are refused by the merge, naming
    // the file and what differs.
    let unit = out.join("seed-1/mountaincar/run.json");
    let original = read(&unit);
    let edit = |from: &str, to: &str| {
        assert!(original.contains(from), "{from}");
        std::fs::write(&unit, original.replacen(from, to, 1)).unwrap();
        let err = merge(&out, &policies()).unwrap_err().to_string();
        std::fs::write(&unit, &original).unwrap();
        err
    };
    let err = edit("\"episodes\": 30", "\"episodes\": 31");
    assert!(
        err.contains("configuration differs") && err.contains("seed-"),
        "{err}"
    );
    let err = edit(
        &format!("\"crate_version\": \"{}\"", env!("CARGO_PKG_VERSION")),
        "\"crate_version\": \"0.0.1\"",
    );
    assert!(
        err.contains("ssw 0.0.1") && err.contains("one version"),
        "{err}"
    );
    std::fs::remove_dir_all(&out).unwrap();
}

/// A directory without finished units is an error, not an empty report.
#[test]
fn nothing_to_merge_is_an_error() {
    let out = temp("empty");
    assert!(merge(&out, &policies()).is_err(), "no directory");
    std::fs::create_dir_all(out.join("seed-0")).unwrap();
    let err = merge(&out, &policies()).unwrap_err().to_string();
    assert!(err.contains("no finished unit"), "{err}");
    assert!(!out.join("aggregate.md").exists());
    std::fs::remove_dir_all(&out).unwrap();
}
