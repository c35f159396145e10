//! NumPy archives in: the README's Mountain Car log under D4RL's names (transition
//! layout) and Minari's (episode layout, one-hot float32 actions, uint8 flags, deflated)
//! reads as exactly the CSV log; the e1 network exported under PyTorch's state_dict
//! names scores states exactly as its JSON does and gives the same estimates; arrays
//! without next states drop truncated episodes' last rows with a warning and refuse
//! terminated ones; every malformed archive or policy is an error naming the array; and
//! corrupted bytes never panic.
#![cfg(all(feature = "npz", feature = "cli"))]

use crate::common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use faer::Mat;
use ssw::data::arrays::{ArrayNames, LogArrays};
use ssw::data::log::Log;
use ssw::data::npz::{NpyValues, Npz};
use ssw::data::policy_npz::parse_policy_npz;
use ssw::env::{TaskSpec, UserTask};
use ssw::evaluate::{EvalPolicy, parse_policy};
use ssw::policy::{Policy, PolicyScratch, QPolicy};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

fn mc_task() -> UserTask {
    let spec = TaskSpec::load(&fixture("evaluate/mountaincar-spec.json")).unwrap();
    UserTask::new(spec, "spec").unwrap()
}

fn checked(mut log: Log) -> Log {
    log.check(&mc_task(), false).unwrap();
    log
}

/// One `.npy` member: `descr`, `shape`, the little-endian value bytes, storage order.
fn npy(descr: &str, shape: &[usize], body: &[u8], fortran: bool) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|s| s.to_string()).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!(
        "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
        if fortran { "True" } else { "False" }
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(body);
    out
}

fn f8(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn i8s(values: &[i64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn bools(values: &[bool]) -> Vec<u8> {
    values.iter().map(|&b| b as u8).collect()
}

/// An archive of `(name, npy bytes)` members, stored.
fn npz(members: &[(&str, Vec<u8>)]) -> Vec<u8> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in members {
        zip.start_file(format!("{name}.npy"), options).unwrap();
        zip.write_all(bytes).unwrap();
    }
    zip.finish().unwrap().into_inner()
}

/// A valid four-transition D4RL log: episode 0 terminates after 3 steps (the goal),
/// episode 1 is cut after 1.
fn d4rl_members() -> Vec<(&'static str, Vec<u8>)> {
    let obs = [
        -0.5, 0.0, 0.0, -0.499, 0.001, 1.0, -0.497, 0.002, 2.0, -0.45, 0.0, 0.0,
    ];
    let next = [
        -0.499, 0.001, 1.0, -0.497, 0.002, 2.0, 0.55, 0.002, 3.0, -0.451, -0.001, 1.0,
    ];
    vec![
        ("observations", npy("<f8", &[4, 3], &f8(&obs), false)),
        ("next_observations", npy("<f8", &[4, 3], &f8(&next), false)),
        ("actions", npy("<i8", &[4], &i8s(&[2, 2, 1, 0]), false)),
        ("rewards", npy("<f8", &[4], &f8(&[-1.0; 4]), false)),
        (
            "terminals",
            npy("|b1", &[4], &bools(&[false, false, true, false]), false),
        ),
        (
            "timeouts",
            npy("|b1", &[4], &bools(&[false, false, false, true]), false),
        ),
    ]
}

fn with(
    mut members: Vec<(&'static str, Vec<u8>)>,
    name: &'static str,
    bytes: Option<Vec<u8>>,
) -> Vec<u8> {
    members.retain(|(n, _)| *n != name);
    if let Some(b) = bytes {
        members.push((name, b));
    }
    npz(&members)
}

fn log_err(bytes: &[u8]) -> String {
    let r = Npz::parse(bytes, "log.npz")
        .and_then(|z| z.log_arrays())
        .and_then(|a| a.into_log("log.npz"))
        .and_then(|mut log| log.check(&mc_task(), false).map(|_| log));
    r.expect_err("expected an error").to_string()
}

fn assert_names(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "{msg:?} lacks {p:?}");
    }
}

#[test]
fn both_array_spellings_read_as_exactly_the_csv_log() {
    let csv = checked(Log::load(&fixture("evaluate/mountaincar-b1-log.csv"), 3).unwrap());
    for name in ["mountaincar-b1-log.npz", "mountaincar-b1-log-minari.npz"] {
        let log = checked(Log::load(&fixture(&format!("evaluate/{name}")), 3).unwrap());
        assert_eq!(log.data, csv.data, "{name}");
        assert_eq!(log.ends, csv.ends, "{name}");
        assert!(log.read_warnings.is_empty(), "{name}");
    }
    assert_eq!((csv.ends.terminated, csv.ends.truncated), (20, 0));
}

#[test]
fn a_hand_built_archive_reads_its_episodes_and_flags() {
    let log = checked(
        Npz::parse(&npz(&d4rl_members()), "log.npz")
            .unwrap()
            .log_arrays()
            .unwrap()
            .into_log("log.npz")
            .unwrap(),
    );
    assert_eq!(log.data.episode, [0, 0, 0, 1]);
    assert_eq!(log.data.t, [0, 1, 2, 0]);
    assert_eq!(log.data.terminated, [false, false, true, false]);
    assert_eq!(log.truncated, [false, false, false, true]);
    assert_eq!(log.data.next_states.row(2), [0.55, 0.002, 3.0]);
    // Fortran order, float flags and (n, 1) rewards read the same.
    let obs = [
        -0.5, 0.0, 0.0, -0.499, 0.001, 1.0, -0.497, 0.002, 2.0, -0.45, 0.0, 0.0,
    ];
    let fortran: Vec<f64> = (0..3)
        .flat_map(|j| (0..4).map(move |i| obs[i * 3 + j]))
        .collect();
    let mut members = d4rl_members();
    members.retain(|(n, _)| !matches!(*n, "observations" | "terminals" | "rewards"));
    members.push(("observations", npy("<f8", &[4, 3], &f8(&fortran), true)));
    members.push((
        "terminals",
        npy("<f8", &[4], &f8(&[0.0, 0.0, 1.0, 0.0]), false),
    ));
    members.push(("rewards", npy("<f8", &[4, 1], &f8(&[-1.0; 4]), false)));
    let other = checked(
        Npz::parse(&npz(&members), "log.npz")
            .unwrap()
            .log_arrays()
            .unwrap()
            .into_log("log.npz")
            .unwrap(),
    );
    assert_eq!(other.data, log.data);
}

fn arrays(terminations: [bool; 4], truncations: [bool; 4]) -> LogArrays {
    LogArrays {
        state_dim: 1,
        observations: vec![0.0, 1.0, 2.0, 3.0],
        next_observations: None,
        actions: vec![0, 1, 0, 1],
        rewards: vec![1.0; 4],
        terminations: terminations.to_vec(),
        truncations: truncations.to_vec(),
        names: ArrayNames::Minari,
        behavior: None,
    }
}

#[test]
fn without_next_states_a_truncated_last_row_is_dropped_and_a_terminated_one_refused() {
    // Episodes [0, 1] (cut) and [2, 3] (cut at the end of the arrays): the next state of
    // rows 1 and 3 is not in the arrays.
    let log = arrays([false; 4], [false, true, false, false])
        .into_log("a")
        .unwrap();
    assert_eq!(log.data.len(), 2);
    assert_eq!(log.data.episode, [0, 1]);
    assert_eq!(log.data.next_states.as_slice(), [1.0, 3.0]);
    assert_eq!(log.truncated, [true, true]);
    assert_names(
        &log.read_warnings.join(" "),
        &[
            "dropped the last transition of 2 truncated episode(s)",
            "next_observations",
        ],
    );
    // A terminal last row without its next state is an error, not a silent cut.
    let msg = arrays([false, true, false, false], [false; 4])
        .into_log("a")
        .unwrap_err()
        .to_string();
    assert_names(&msg, &["array terminations, index 1", "no next state"]);
    // The episode layout: one more observation per episode, every next state known.
    let mut a = arrays([false, true, false, false], [false; 4]);
    a.observations = vec![0.0, 1.0, 9.0, 2.0, 3.0, 8.0];
    let log = a.into_log("a").unwrap();
    assert_eq!(log.data.next_states.as_slice(), [1.0, 9.0, 3.0, 8.0]);
    assert_eq!(log.data.terminated, [false, true, false, false]);
    // Neither layout.
    let mut a = arrays([false; 4], [false; 4]);
    a.observations = vec![0.0; 7];
    assert_names(
        &a.into_log("a").unwrap_err().to_string(),
        &["array observations", "7 rows; expected 4", "or 5"],
    );
}

#[test]
fn malformed_log_archives_name_the_array() {
    let m = d4rl_members;
    let cases: Vec<(Vec<u8>, &[&str])> = vec![
        (b"PK\x03\x04 not really".to_vec(), &["archive", "zip"]),
        (with(m(), "rewards", None), &["array rewards", "missing"]),
        (
            with(m(), "timeouts", None),
            &["array timeouts", "missing", "both flags"],
        ),
        (
            with(m(), "truncations", Some(npy("|b1", &[4], &[0; 4], false))),
            &["mixes D4RL", "Minari"],
        ),
        (
            with(
                m(),
                "rewards",
                Some(npy("<f8", &[3], &f8(&[1.0; 3]), false)),
            ),
            &["array rewards", "3 rows, but actions has 4"],
        ),
        (
            with(
                m(),
                "actions",
                Some(npy("<i8", &[4], &i8s(&[0, -1, 0, 0]), false)),
            ),
            &["array actions, index 1", "-1"],
        ),
        (
            with(
                m(),
                "actions",
                Some(npy("<i8", &[4], &i8s(&[0, 7, 0, 0]), false)),
            ),
            &["index 1", "actions[1]", "7 is out of range 0..3"],
        ),
        (
            with(
                m(),
                "actions",
                Some(npy(
                    "<f8",
                    &[4, 2],
                    &f8(&[1., 0., 1., 1., 0., 1., 1., 0.]),
                    false,
                )),
            ),
            &["array actions, index 1", "not one-hot"],
        ),
        (
            with(
                m(),
                "terminals",
                Some(npy("<f8", &[4], &f8(&[0.0, 0.5, 0.0, 0.0]), false)),
            ),
            &["array terminals, index 1", "not a flag"],
        ),
        (
            with(
                m(),
                "observations",
                Some(npy(
                    "<f8",
                    &[4, 3],
                    &f8(&[0., 0., 0., 0., f64::NAN, 0., 0., 0., 0., 0., 0., 0.]),
                    false,
                )),
            ),
            &["array observations, index [1, 1]", "finite"],
        ),
        (
            with(
                m(),
                "observations",
                Some(npy("<f8", &[4, 3], &f8(&[9.0; 12]), false)),
            ),
            &[
                "index 0",
                "observations[0, 0]",
                "outside the declared bounds",
            ],
        ),
        (
            with(
                m(),
                "next_observations",
                Some(npy("<f8", &[4, 2], &f8(&[0.0; 8]), false)),
            ),
            &["array next_observations", "rows of 2 values, expected 3"],
        ),
        (
            with(
                m(),
                "rewards",
                Some(npy("<f8", &[4], &f8(&[1.0; 2]), false)),
            ),
            &["array rewards", "needs 32 bytes"],
        ),
        (
            with(m(), "rewards", Some(npy("|O", &[4], &[0; 32], false))),
            &["array rewards", "object"],
        ),
        (
            with(m(), "rewards", Some(npy("<c16", &[4], &[0; 64], false))),
            &["array rewards", "not supported"],
        ),
        (
            with(m(), "rewards", Some(b"\x93NUMPY garbage".to_vec())),
            &["array rewards", "not a .npy"],
        ),
    ];
    for (bytes, parts) in cases {
        assert_names(&log_err(&bytes), parts);
    }
    let mut members = d4rl_members();
    members.push(("notes", b"plain text".to_vec()));
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default();
    for (name, bytes) in &members {
        zip.start_file(name.to_string(), options).unwrap();
        zip.write_all(bytes).unwrap();
    }
    let bytes = zip.finish().unwrap().into_inner();
    assert_names(&log_err(&bytes), &["member", "is not a .npy array"]);
}

fn e1_json() -> QPolicy {
    match parse_policy(
        &std::fs::read(fixture("policies/mountaincar/e1.json")).unwrap(),
        "e1.json",
        &mc_task(),
    )
    .unwrap()
    {
        EvalPolicy::Network(p) => p,
        _ => unreachable!("e1 is a network"),
    }
}

fn scores(policy: &QPolicy, states: &Mat<f64>) -> Vec<f64> {
    let mut tape = ssw::nn::Tape::default();
    let mut scaled = states.clone();
    for i in 0..states.nrows() {
        for j in 0..states.ncols() {
            scaled[(i, j)] = policy.scaler.scale(j, states[(i, j)]);
        }
    }
    let q = policy.net.predict(&mut tape, scaled.as_ref()).unwrap();
    (0..q.nrows())
        .flat_map(|i| (0..q.ncols()).map(move |j| q[(i, j)]))
        .collect()
}

fn states() -> Mat<f64> {
    Mat::from_fn(16, 3, |i, j| match j {
        0 => -1.1 + 0.1 * i as f64,
        1 => -0.06 + 0.008 * i as f64,
        _ => 17.0 * i as f64,
    })
}

#[test]
fn the_exported_network_scores_states_exactly_as_its_json() {
    let json = e1_json();
    let bytes = std::fs::read(fixture("evaluate/mountaincar-e1-policy.npz")).unwrap();
    let npz = parse_policy_npz(&bytes, "e1.npz", &mc_task()).unwrap();
    assert_eq!(npz.net, json.net);
    assert_eq!(npz.scaler, json.scaler);
    assert_eq!(scores(&npz, &states()), scores(&json, &states()));
    let (mut a, mut b) = (vec![0.0; 48], vec![0.0; 48]);
    let mut scratch = PolicyScratch::default();
    json.probabilities(states().as_ref(), &mut scratch, &mut a)
        .unwrap();
    npz.probabilities(states().as_ref(), &mut scratch, &mut b)
        .unwrap();
    assert_eq!(a, b);
}

#[test]
fn a_flax_export_scores_states_as_flax_does() {
    // scripts/flax_policy.py: float32 kernels transposed (stored in Fortran order), and
    // the Q values Flax computed in float32 on 32 states.
    let bytes = std::fs::read(fixture("evaluate/flax-policy.npz")).unwrap();
    let npz = Npz::parse(&bytes, "flax").unwrap();
    assert_eq!(npz.arrays["0.weight"].dtype, "<f4");
    let p = parse_policy_npz(&bytes, "flax-policy.npz", &mc_task()).unwrap();
    let want: serde_json::Value = serde_json::from_slice(
        &std::fs::read(fixture("evaluate/flax-policy-scores.json")).unwrap(),
    )
    .unwrap();
    let rows: Vec<Vec<f64>> = serde_json::from_value(want["states"].clone()).unwrap();
    let q: Vec<Vec<f64>> = serde_json::from_value(want["q"].clone()).unwrap();
    let states = Mat::from_fn(rows.len(), 3, |i, j| rows[i][j]);
    let got = scores(&p, &states);
    let mut greedy = vec![0; rows.len()];
    let mut rngs: Vec<_> = (0..rows.len())
        .map(|i| ssw::seed::stream(0, &i.to_string()))
        .collect();
    p.act(
        states.as_ref(),
        &mut rngs,
        &mut PolicyScratch::default(),
        &mut greedy,
    )
    .unwrap();
    for (i, row) in q.iter().enumerate() {
        for (a, &w) in row.iter().enumerate() {
            assert!(
                (got[i * 3 + a] - w).abs() < 1e-5 * (1.0 + w.abs()),
                "state {i} action {a}"
            );
        }
        assert_eq!(
            greedy[i] as u64,
            want["greedy"][i].as_u64().unwrap(),
            "state {i}"
        );
    }
}

/// A one-hidden-layer policy archive with `extra` members, prefix `net.`.
fn small_policy(extra: Vec<(&'static str, Vec<u8>)>, skip: &[&str]) -> Vec<u8> {
    let w0: Vec<f64> = (0..12).map(|k| 0.1 * k as f64 - 0.5).collect(); // 4 x 3
    let w1: Vec<f64> = (0..12).map(|k| 0.05 * k as f64 - 0.3).collect(); // 3 x 4
    let mut members = vec![
        ("net.0.weight", npy("<f8", &[4, 3], &f8(&w0), false)),
        (
            "net.0.bias",
            npy("<f8", &[4], &f8(&[0.1, -0.2, 0.3, 0.0]), false),
        ),
        ("net.2.weight", npy("<f8", &[3, 4], &f8(&w1), false)),
        (
            "net.2.bias",
            npy("<f8", &[3], &f8(&[0.0, 0.1, -0.1]), false),
        ),
        ("activation", npy("<U4", &[], &utf32("tanh", 4), false)),
    ];
    members.retain(|(n, _)| !skip.contains(n));
    members.extend(extra);
    npz(&members)
}

fn utf32(s: &str, width: usize) -> Vec<u8> {
    let mut chars: Vec<u32> = s.chars().map(u32::from).collect();
    chars.resize(width, 0);
    chars.iter().flat_map(|c| c.to_le_bytes()).collect()
}

#[test]
fn a_tanh_policy_with_moments_computes_its_layers_by_hand() {
    let mean = [-0.3, 0.0, 150.0];
    let std = [0.5, 0.05, 80.0];
    let bytes = small_policy(
        vec![
            ("input_mean", npy("<f8", &[3], &f8(&mean), false)),
            ("input_std", npy("<f8", &[3], &f8(&std), false)),
            ("epsilon", npy("<f8", &[], &f8(&[0.1]), false)),
        ],
        &[],
    );
    let p = parse_policy_npz(&bytes, "p.npz", &mc_task()).unwrap();
    assert_eq!(p.epsilon, 0.1);
    let s = states();
    let got = scores(&p, &s);
    for i in 0..s.nrows() {
        let x: Vec<f64> = (0..3).map(|j| (s[(i, j)] - mean[j]) / std[j]).collect();
        let h: Vec<f64> = (0..4)
            .map(|o| {
                let b = [0.1, -0.2, 0.3, 0.0][o];
                (b + (0..3)
                    .map(|j| (0.1 * (o * 3 + j) as f64 - 0.5) * x[j])
                    .sum::<f64>())
                .tanh()
            })
            .collect();
        for a in 0..3 {
            let b = [0.0, 0.1, -0.1][a];
            let want = b
                + (0..4)
                    .map(|o| (0.05 * (a * 4 + o) as f64 - 0.3) * h[o])
                    .sum::<f64>();
            assert!((got[i * 3 + a] - want).abs() < 1e-12, "{i} {a}");
        }
    }
}

#[test]
fn malformed_policy_archives_name_the_array() {
    let task = mc_task();
    let err = |bytes: Vec<u8>| {
        parse_policy_npz(&bytes, "p.npz", &task)
            .unwrap_err()
            .to_string()
    };
    let f = |shape: &[usize], v: &[f64]| npy("<f8", shape, &f8(v), false);
    assert_names(
        &err(small_policy(vec![], &["activation"])),
        &["array activation", "missing"],
    );
    assert_names(
        &err(small_policy(
            vec![("activation", npy("<U4", &[], &utf32("gelu", 4), false))],
            &["activation"],
        )),
        &["array activation", "\"gelu\" is not supported"],
    );
    assert_names(
        &err(small_policy(vec![], &["net.2.bias"])),
        &["array net.2.weight", "its bias is missing"],
    );
    assert_names(
        &err(small_policy(
            vec![("net.2.bias", f(&[4], &[0.0; 4]))],
            &["net.2.bias"],
        )),
        &["array net.2.bias", "shape [4]; expected (3,)"],
    );
    assert_names(
        &err(small_policy(
            vec![("net.0.weight", f(&[4, 2], &[0.0; 8]))],
            &["net.0.weight"],
        )),
        &[
            "array net.0.weight",
            "2 state features, the task's states have 3",
        ],
    );
    assert_names(
        &err(small_policy(
            vec![("net.2.weight", f(&[3, 5], &[0.0; 15]))],
            &["net.2.weight"],
        )),
        &[
            "array net.2.weight",
            "reads 5 inputs, but the layer before gives 4",
        ],
    );
    assert_names(
        &err(small_policy(
            vec![
                ("net.2.weight", f(&[2, 4], &[0.0; 8])),
                ("net.2.bias", f(&[2], &[0.0; 2])),
            ],
            &["net.2.weight", "net.2.bias"],
        )),
        &["array net.2.weight", "scores 2 actions, the task has 3"],
    );
    assert_names(
        &err(small_policy(
            vec![("pi.4.weight", f(&[3, 3], &[0.0; 9]))],
            &[],
        )),
        &["array pi.4.weight", "prefix"],
    );
    assert_names(
        &err(small_policy(vec![("optimizer", f(&[1], &[0.0]))], &[])),
        &["array optimizer", "not a layer"],
    );
    assert_names(
        &err(small_policy(vec![("input_low", f(&[3], &[0.0; 3]))], &[])),
        &["array input_high", "missing"],
    );
    assert_names(
        &err(small_policy(
            vec![
                ("input_mean", f(&[3], &[0.0; 3])),
                ("input_std", f(&[3], &[1.0, 0.0, 1.0])),
            ],
            &[],
        )),
        &["array input_std, index 1", "> 0"],
    );
    assert_names(
        &err(small_policy(
            vec![
                ("input_low", f(&[2], &[0.0; 2])),
                ("input_high", f(&[2], &[1.0; 2])),
            ],
            &[],
        )),
        &["array input_low", "expected (3,)"],
    );
    assert_names(
        &err(small_policy(vec![("epsilon", f(&[], &[1.5]))], &[])),
        &["array epsilon", "not in [0, 1]"],
    );
    // A log archive given as the policy says what it lacks.
    assert_names(
        &err(npz(&d4rl_members())),
        &["array actions", "not a layer"],
    );
    // Without a layer at all.
    assert_names(
        &err(npz(&[(
            "activation",
            npy("<U4", &[], &utf32("relu", 4), false),
        )])),
        &["no layer weights"],
    );
}

fn corrupted_inputs_never_panic(at: usize, byte: u8) -> bool {
    static INPUTS: std::sync::OnceLock<(Vec<u8>, Vec<u8>, UserTask)> = std::sync::OnceLock::new();
    let (log, policy, task) = INPUTS.get_or_init(|| {
        let log = std::fs::read(fixture("evaluate/mountaincar-b1-log-minari.npz")).unwrap();
        (log, small_policy(vec![], &[]), mc_task())
    });
    for bytes in [log, policy] {
        let mut b = bytes.clone();
        let i = at % b.len();
        b[i] = byte;
        if let Ok(z) = Npz::parse(&b, "fuzz")
            && let Ok(a) = z.log_arrays()
            && let Ok(mut l) = a.into_log("fuzz")
        {
            let _ = l.check(task, true);
        }
        let _ = parse_policy_npz(&b, "fuzz", task);
    }
    true
}

#[test]
fn one_corrupted_byte_never_panics() {
    // Uncorrupted, both parse (so the property is not vacuous).
    let log = std::fs::read(fixture("evaluate/mountaincar-b1-log-minari.npz")).unwrap();
    assert!(matches!(
        Npz::parse(&log, "x").unwrap().arrays["actions"].values,
        NpyValues::Float(_)
    ));
    parse_policy_npz(&small_policy(vec![], &[]), "p", &mc_task()).unwrap();
    common::qc(300).quickcheck(corrupted_inputs_never_panic as fn(usize, u8) -> bool);
}

fn ssw() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ssw"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn evaluate(data: &str, policy: &str, out: &Path) -> serde_json::Value {
    let o = ssw()
        .args(["evaluate", "--data", data, "--policy", policy])
        .args(["--spec", "fixtures/evaluate/mountaincar-spec.json"])
        .args([
            "--members",
            "2",
            "--fqe-steps",
            "1000",
            "--mbe-steps",
            "500",
        ])
        .args(["--force", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("evaluation.json")).unwrap()).unwrap();
    v["value"].clone()
}

#[test]
fn archives_give_the_estimates_of_the_csv_log_and_the_json_network() {
    let dir = std::env::temp_dir().join(format!("ssw-npz-{}", std::process::id()));
    let csv = evaluate(
        "fixtures/evaluate/mountaincar-b1-log.csv",
        "fixtures/policies/mountaincar/e1.json",
        &dir.join("csv"),
    );
    let npz = evaluate(
        "fixtures/evaluate/mountaincar-b1-log-minari.npz",
        "fixtures/evaluate/mountaincar-e1-policy.npz",
        &dir.join("npz"),
    );
    assert_eq!(csv, npz);
    assert!(csv["ssw"].as_f64().unwrap().is_finite());
    std::fs::remove_dir_all(&dir).ok();
}
