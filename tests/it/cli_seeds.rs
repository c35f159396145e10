//! `ssw reproduce --seeds` and `ssw report` on the tiny preset: two seeds of Mountain Car
//! run in one process and as two shards at once into one directory give byte-identical
//! aggregates; a merge names the units still missing and refuses units of another
//! configuration or crate version; an init and a bootstrap run in one directory are
//! compared without touching each other's files.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn ssw(args: &[&str], out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ssw"));
    c.args(args)
        .arg("--out")
        .arg(out)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn seeds(out: &Path, shard: Option<&str>) -> Command {
    let mut args = vec![
        "reproduce",
        "--preset",
        "tiny",
        "--env",
        "mountaincar",
        "--threads",
        "1",
        "--seeds",
        "0..2",
    ];
    if let Some(s) = shard {
        args.extend(["--shard", s]);
    }
    ssw(&args, out)
}

fn temp(name: &str) -> PathBuf {
    let out = std::env::temp_dir().join(format!("ssw-seeds-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    out
}

fn ok(o: Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const AGGREGATE: [&str; 5] = [
    "aggregate.md",
    "seeds_mae.csv",
    "seeds_differences.csv",
    "seeds_claims.csv",
    "seeds_per_seed_mae.csv",
];

#[test]
fn sharded_and_unsharded_runs_aggregate_identically() {
    let (whole, sharded) = (temp("whole"), temp("sharded"));
    let stdout = ok(seeds(&whole, None).output().unwrap());
    assert!(
        stdout.contains("mountaincar (init): 2 seeds (0, 1)"),
        "{stdout}"
    );
    // Two shards at once into one directory, then the merge.
    let spawn = |shard| {
        seeds(&sharded, Some(shard))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn("0/2"), spawn("1/2"));
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(ok(a).contains("shard 0/2: 1 unit(s) done"));
    assert!(ok(b).contains("shard 1/2: 1 unit(s) done"));
    assert!(
        !sharded.join("aggregate.md").exists(),
        "shards do not merge"
    );
    ok(ssw(&["report"], &sharded).output().unwrap());
    for f in AGGREGATE {
        assert_eq!(read(&whole.join(f)), read(&sharded.join(f)), "{f}");
    }
    assert!(sharded.join("figures/seeds-mountaincar.svg").exists());
    // Each seed is a report of its own, as a single-seed run writes it.
    for seed in ["seed-0", "seed-1"] {
        assert!(read(&sharded.join(seed).join("report.md")).contains("## mountaincar"));
        assert_eq!(
            read(&whole.join(seed).join("mae.csv")),
            read(&sharded.join(seed).join("mae.csv"))
        );
    }
    let agg = read(&whole.join("aggregate.md"));
    for n in [
        "95%",
        "holds in",
        "SSW - AVG",
        "SSW - min(FQE, MB)",
        "of 2 seeds",
    ] {
        assert!(agg.contains(n), "aggregate lacks {n}");
    }
    let per_seed = read(&whole.join("seeds_per_seed_mae.csv"));
    assert_eq!(
        per_seed.lines().count(),
        1 + 2 * 8 * 9,
        "seeds x pairs x methods"
    );

    // A unit missing: the merge says which and aggregates the rest.
    std::fs::remove_file(sharded.join("seed-1/mountaincar/run.json")).unwrap();
    let stdout = ok(ssw(&["report"], &sharded).output().unwrap());
    assert!(
        stdout.contains("missing (not yet finished): seed 1 mountaincar"),
        "{stdout}"
    );
    assert!(
        stdout.contains("mountaincar (init): 1 seeds (0)"),
        "{stdout}"
    );
    assert!(
        read(&sharded.join("aggregate.md"))
            .contains("Not yet finished (left out): seed 1 mountaincar")
    );

    // Units of another configuration or crate version are refused.
    let unit = whole.join("seed-1/mountaincar/run.json");
    let original = read(&unit);
    let edit = |from: &str, to: &str| {
        assert!(original.contains(from), "{from}");
        std::fs::write(&unit, original.replacen(from, to, 1)).unwrap();
        let o = ssw(&["report"], &whole).output().unwrap();
        assert!(!o.status.success(), "merged a unit with {to}");
        String::from_utf8_lossy(&o.stderr).into_owned()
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
    std::fs::remove_dir_all(&whole).unwrap();
    std::fs::remove_dir_all(&sharded).unwrap();
}

#[test]
fn bad_seed_and_shard_arguments_are_errors() {
    let out = temp("bad");
    for (args, needle) in [
        (vec!["reproduce", "--seeds", "3..3"], "empty range"),
        (
            vec!["reproduce", "--seeds", "0..2", "--shard", "2/2"],
            "0 <= K < N",
        ),
        (vec!["reproduce", "--shard", "0/2"], "--seeds"),
        (
            vec!["reproduce", "--seed", "1", "--seeds", "0..2"],
            "cannot be used with",
        ),
    ] {
        let o = ssw(&args, &out).output().unwrap();
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let o = ssw(&["report"], &out).output().unwrap();
    assert!(!o.status.success());
    assert!(!out.join("aggregate.md").exists());
}

#[test]
fn init_and_bootstrap_runs_in_one_directory_are_compared() {
    let out = temp("compare");
    ok(seeds(&out, None).output().unwrap());
    let init_aggregate = read(&out.join("aggregate.md"));
    let init_mae = read(&out.join("seeds_mae.csv"));
    assert!(
        !out.join("comparison.md").exists(),
        "one run has nothing to compare"
    );
    let stdout = ok(seeds(&out, None)
        .args(["--perturbation", "bootstrap"])
        .output()
        .unwrap());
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
    ok(seeds(&out, None)
        .args(["--precision", "f32"])
        .output()
        .unwrap());
    let stdout = ok(ssw(&["report"], &out).output().unwrap());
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
    ok(seeds(&out, None).output().unwrap());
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
    std::fs::remove_dir_all(&out).unwrap();
}
