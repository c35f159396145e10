//! `ssw train-policies` and `ssw collect` end to end, on tiny configurations.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ssw(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ssw"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the ssw binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ssw-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn read_all(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

/// Rerunning with the same seed rewrites identical files.
#[test]
fn train_policies_is_reproducible() {
    let tiny = [
        "train-policies",
        "--env",
        "mountaincar",
        "--seed",
        "5",
        "--steps",
        "3000",
        "--snapshot-every",
        "600",
        "--eval-episodes",
        "20",
        "--learning-starts",
        "500",
        "--allow-unmet-roles",
        "--out",
    ];
    let (a, b) = (temp_dir("pol-a"), temp_dir("pol-b"));
    for dir in [&a, &b] {
        let mut args = tiny.to_vec();
        let d = dir.to_string_lossy().into_owned();
        args.push(&d);
        let out = ssw(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let (fa, fb) = (
        read_all(&a.join("mountaincar")),
        read_all(&b.join("mountaincar")),
    );
    let names: Vec<&str> = fa.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        ["b1.json", "b2.json", "e1.json", "e2.json", "e3.json"]
    );
    assert_eq!(fa, fb);
    let text = String::from_utf8_lossy(&fa[0].1);
    for key in [
        "\"training_steps\"",
        "\"online_value\"",
        "\"epsilon\": 0.25",
        "\"recipe\"",
        "\"train_seed\"",
    ] {
        assert!(text.contains(key), "fixture lacks {key}");
    }
    // Without --allow-unmet-roles the unmet roles are an error and nothing is written.
    let c = temp_dir("pol-c");
    let mut args = tiny.to_vec();
    args.retain(|a| *a != "--allow-unmet-roles");
    let d = c.to_string_lossy().into_owned();
    args.push(&d);
    let out = ssw(&args);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("roles are not met"));
    assert!(!c.exists());
    for d in [a, b] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn collect_writes_data_and_a_summary() {
    let dir = temp_dir("collect");
    let path = dir.join("b1.csv");
    let p = path.to_string_lossy().into_owned();
    let args = [
        "collect",
        "--env",
        "2dworld",
        "--policy",
        "b1",
        "--episodes",
        "20",
        "--seed",
        "3",
        "--out",
        &p,
    ];
    let out = ssw(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for n in ["transitions", "mean steps per episode", "reward    -1"] {
        assert!(text.contains(n), "summary lacks {n}: {text}");
    }
    let data = ssw::data::Dataset::load_csv(&path, Some(9)).unwrap();
    assert_eq!(data.episode_count(), 20);
    // An existing file is never overwritten without --force.
    let again = ssw(&args);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let mut forced = args.to_vec();
    forced.push("--force");
    assert!(ssw(&forced).status.success());
    // Wrong environment for the policy file.
    let pol = format!(
        "{}/fixtures/policies/2dworld/b1.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let bad = ssw(&[
        "collect",
        "--env",
        "mountaincar",
        "--policy",
        &pol,
        "--out",
        &format!("{p}.2"),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("not mountaincar"));
    std::fs::remove_dir_all(dir).unwrap();
}
