//! Logs with continuous actions: a Pendulum log collected in Rust round-trips through the
//! `a0..` CSV and JSON lines bit for bit and passes the checks against a box spec;
//! actions outside the box are located errors or, when asked, clamped with a warning;
//! a log of one action kind against a spec of the other is refused with the reason.

use ssw::data::continuous_log::collect_continuous;
use ssw::data::log::Log;
use ssw::env::{Pendulum, TaskSpec, UserTask};
use ssw::seed::Streams;

use crate::common::{pendulum_actor, pendulum_spec};

fn ppo() -> ssw::policy::Actor {
    pendulum_actor("ppo")
}

fn jsonl(log: &ssw::data::ContinuousDataset) -> String {
    let mut out = String::new();
    for i in 0..log.len() {
        let tr = log.transition(i);
        out.push_str(
            &serde_json::json!({
                "episode": tr.episode, "t": tr.t, "state": tr.state, "action": tr.action,
                "reward": tr.reward, "next_state": tr.next_state, "done": tr.terminated,
            })
            .to_string(),
        );
        out.push('\n');
    }
    out
}

#[test]
fn a_collected_pendulum_log_reads_back_bit_for_bit_and_checks() {
    let data = collect_continuous(&Pendulum::new(), &ppo(), 3, Streams::new(5, "log")).unwrap();
    assert_eq!(
        (data.len(), data.episode_count(), data.action_dim()),
        (600, 3, 1)
    );
    let csv = data.to_csv();
    assert!(
        csv.starts_with("episode,t,s0,s1,s2,s3,a0,reward,next_s0,"),
        "{}",
        &csv[..80]
    );
    for text in [csv, jsonl(&data)] {
        let mut log = Log::parse_continuous(text.as_bytes(), "log", 1).unwrap();
        assert_eq!(log.data, data);
        let report = log.check(&pendulum_spec(), false).unwrap();
        assert_eq!((report.ends.terminated, report.ends.truncated), (3, 0));
        assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    }
}

#[test]
fn actions_outside_the_box_are_located_or_clamped() {
    let data = collect_continuous(&Pendulum::new(), &ppo(), 1, Streams::new(5, "log")).unwrap();
    let mut bad = data.clone();
    bad.actions.row_mut(7)[0] = 2.5;
    let text = bad.to_csv();
    let mut log = Log::parse_continuous(text.as_bytes(), "log.csv", 1).unwrap();
    let e = log.check(&pendulum_spec(), false).unwrap_err().to_string();
    for part in [
        "log.csv",
        "line 9",
        "field a0",
        "2.5",
        "[-2, 2]",
        "--clamp-actions",
    ] {
        assert!(e.contains(part), "{part}: {e}");
    }
    let report = log.check_clamping(&pendulum_spec(), false, true).unwrap();
    assert_eq!(log.data.actions.row(7), &[2.0]);
    assert!(
        report.warnings[0].contains("clamped 1 action(s)") && report.warnings[0].contains("line 9")
    );
    let nan = text.replacen(",2.5,", ",NaN,", 1);
    let e = Log::parse_continuous(nan.as_bytes(), "log.csv", 1)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 9") && e.contains("a0") && e.contains("finite"),
        "{e}"
    );
}

#[test]
fn a_log_and_a_spec_of_different_action_kinds_are_refused() {
    let data = collect_continuous(&Pendulum::new(), &ppo(), 1, Streams::new(5, "log")).unwrap();
    let mut log = Log::parse_continuous(data.to_csv().as_bytes(), "log", 1).unwrap();
    let discrete = pendulum_spec().spec().clone();
    let discrete = TaskSpec {
        n_actions: Some(3),
        action_low: None,
        action_high: None,
        ..discrete
    };
    let e = log
        .check(&UserTask::new(discrete, "s").unwrap(), false)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("vectors") && e.contains("3 discrete actions"),
        "{e}"
    );
    let e = Log::parse_continuous(data.to_csv().as_bytes(), "log", 2)
        .unwrap_err()
        .to_string();
    assert!(e.contains("header") && e.contains("a0..a1"), "{e}");
    // A discrete log (an integer `action` column) against the box spec.
    let csv = "episode,t,s0,s1,s2,s3,action,reward,next_s0,next_s1,next_s2,next_s3,done\n\
               0,0,1,0,0,0,1,-1,1,0,0,1,false\n";
    let mut discrete_log = Log::parse(csv.as_bytes(), "d.csv", 3).unwrap();
    let e = discrete_log
        .check(&pendulum_spec(), false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("indices") && e.contains("a0..a0"), "{e}");
}

/// One `.npy` member of little-endian float64 values.
#[cfg(feature = "npz")]
fn npy_f8(shape: &[usize], values: &[f64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|s| s.to_string()).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(values.iter().flat_map(|v| v.to_le_bytes()));
    out
}

/// The collected log under D4RL's names with float actions of shape `n x 1` reads as
/// the CSV does; a non-finite action is an error naming its index.
#[cfg(feature = "npz")]
#[test]
fn a_d4rl_archive_with_float_actions_reads_as_the_csv() {
    use std::io::Write;
    let data = collect_continuous(&Pendulum::new(), &ppo(), 2, Streams::new(5, "log")).unwrap();
    let n = data.len();
    let flags = |f: &dyn Fn(usize) -> bool| (0..n).map(|i| f(i) as u8 as f64).collect::<Vec<_>>();
    let last = |i: usize| i + 1 == n || data.episode[i + 1] != data.episode[i];
    let archive = |actions: &[f64]| {
        let members = [
            ("observations", npy_f8(&[n, 4], data.states.as_slice())),
            (
                "next_observations",
                npy_f8(&[n, 4], data.next_states.as_slice()),
            ),
            ("actions", npy_f8(&[n, 1], actions)),
            ("rewards", npy_f8(&[n], &data.rewards)),
            ("terminals", npy_f8(&[n], &flags(&|i| data.terminated[i]))),
            (
                "timeouts",
                npy_f8(&[n], &flags(&|i| last(i) && !data.terminated[i])),
            ),
        ];
        let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        for (name, bytes) in members {
            zip.start_file(format!("{name}.npy"), options).unwrap();
            zip.write_all(&bytes).unwrap();
        }
        zip.finish().unwrap().into_inner()
    };
    let dir = std::env::temp_dir().join(format!("ssw-continuous-npz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("log.npz");
    std::fs::write(&path, archive(data.actions.as_slice())).unwrap();
    let mut log = Log::load_continuous(&path, 1).unwrap();
    log.check(&pendulum_spec(), false).unwrap();
    assert_eq!(log.data, data);
    let mut actions = data.actions.as_slice().to_vec();
    actions[3] = f64::INFINITY;
    std::fs::write(&path, archive(&actions)).unwrap();
    let e = Log::load_continuous(&path, 1).unwrap_err().to_string();
    assert!(
        e.contains("array actions, index [3, 0]") && e.contains("finite"),
        "{e}"
    );
    let e = Log::load_continuous(&path, 2).unwrap_err().to_string();
    assert!(e.contains("rows of 1 values, expected 2"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
