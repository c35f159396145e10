//! The log parser (CSV or JSON lines) and the checks against a task: any bytes give
//! `Ok` or `Err`, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ssw::data::log::Log;
use ssw::env::{TaskSpec, UserTask};

fuzz_target!(|bytes: &[u8]| {
    let spec = TaskSpec {
        name: "fuzz".into(),
        gamma: 0.99,
        horizon: 300,
        n_actions: 3,
        lower: vec![-1.2, -0.07, 0.0],
        upper: vec![0.6, 0.07, 300.0],
        time_feature: Some(2),
        goal: None,
    };
    let task = UserTask::new(spec, "fuzz").expect("a valid spec");
    if let Ok(mut log) = Log::parse(bytes, "fuzz", 3) {
        let clamp = bytes.first().is_some_and(|b| b % 2 == 0);
        if log.check(&task, clamp).is_ok() {
            log.renumber_episodes();
            let _ = log.initial_rows();
        }
    }
});
