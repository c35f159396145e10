//! `ssw reproduce --seeds` and `ssw report` on the tiny preset: two seeds of Mountain Car
//! run in one process and as two shards at once into one directory give byte-identical
//! aggregates; a merge names the units still missing; bad seed and shard arguments are
//! errors. (The library's units and merge, with both perturbations and both precisions,
//! and its refusal of units that do not belong together, are tested in `seeds`.)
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
