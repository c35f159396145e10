//! The task-spec parser: any bytes give `Ok` or `Err`, never a panic; a spec that parses
//! makes a task whose termination rule and scaling work on states inside its bounds.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ssw::env::{Task, TaskSpec, UserTask};

fuzz_target!(|bytes: &[u8]| {
    if let Ok(spec) = TaskSpec::parse(bytes, "fuzz") {
        let task = UserTask::new(spec, "fuzz").expect("a parsed spec is valid");
        let _ = task.is_terminal(task.lower());
        let _ = task.is_terminal(task.upper());
        let _ = task.scaler();
    }
});
