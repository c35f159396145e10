//! The multi-candidate workflow in the library (`ssw::evaluate::workflow`), driven as a
//! binding drives it: its own loader and its own news. A run writes every policy's
//! evaluation and the selection table; the same run again loads nothing and resumes
//! every policy; a loader that fails for one policy is refused before anything is written.
#![cfg(feature = "json")]

use std::cell::RefCell;
use std::path::PathBuf;

use ssw::Error;
use ssw::env::UserTask;
use ssw::evaluate::candidates::{NamedPolicy, policy_file_arg};
use ssw::evaluate::inputs::InputFiles;
use ssw::evaluate::workflow::{News, Run, RunEvents, SelectionSettings, evaluation_path};
use ssw::evaluate::{EvalPolicy, load_policy};

use crate::common::{fixture, tiny_evaluate_config};

/// Records what the run says.
#[derive(Default)]
struct Recorded {
    lines: std::sync::Mutex<Vec<String>>,
}

impl ssw::progress::Progress for Recorded {
    fn stage(&self, _: &str, _: usize) {}
    fn advance(&self) {}
}

impl RunEvents for Recorded {
    fn note(&self, kind: News, text: &str) {
        self.lines.lock().unwrap().push(format!("{kind:?}: {text}"));
    }

    fn failed(&self, policy: &str, error: &Error) {
        self.lines
            .lock()
            .unwrap()
            .push(format!("failed {policy}: {error}"));
    }
}

#[test]
fn a_front_end_runs_resumes_and_is_refused_through_the_library() {
    let out: PathBuf = std::env::temp_dir().join(format!("ssw-workflow-{}", std::process::id()));
    std::fs::remove_dir_all(&out).ok();
    let files = InputFiles {
        data: fixture("evaluate/mountaincar-b1-log.csv"),
        spec: fixture("evaluate/mountaincar-spec.json"),
        queries: None,
        clamp_states: false,
        clamp_actions: false,
    };
    let e1 = fixture("policies/mountaincar/e1.json");
    let e2 = fixture("policies/mountaincar/e2.json");
    let candidates: Vec<NamedPolicy> = [("one", &e1), ("two", &e2)]
        .iter()
        .map(|(n, p)| policy_file_arg(&format!("{n}={}", p.display())))
        .collect();
    let config = tiny_evaluate_config().check().unwrap();
    let loaded = RefCell::new(Vec::new());
    let load = |task: &UserTask, c: &NamedPolicy| -> ssw::Result<EvalPolicy> {
        loaded.borrow_mut().push(c.name.clone());
        match &c.source {
            ssw::evaluate::candidates::PolicySource::File(p) => load_policy(p, task),
            _ => unreachable!("file candidates only"),
        }
    };
    let run = Run {
        out: &out,
        force: false,
        config: &config,
        files: &files,
        candidates: &candidates,
        load: &load,
        truth: None,
        selection: SelectionSettings {
            top_k: 1,
            pick_method: None,
            level: 0.9,
            seed: 0,
        },
    };
    let events = Recorded::default();
    let first = run.run(&events).unwrap();
    assert_eq!((first.resumed, first.evaluations.len()), (0, 2));
    assert_eq!(*loaded.borrow(), ["one", "two"]);
    assert_eq!(first.table.policies.len(), 2);
    assert!(out.join("selection.json").exists() && out.join("run.json").exists());
    assert!(evaluation_path(&out, "two").exists());
    let lines = events.lines.lock().unwrap().clone();
    let phase = format!("Phase: policy 2/2: two ({})", e2.display());
    assert!(lines.contains(&phase), "{lines:?}");
    // The same run again: nothing loaded, both resumed, the same table.
    loaded.borrow_mut().clear();
    let again = run.run(&Recorded::default()).unwrap();
    assert_eq!(again.resumed, 2);
    assert!(loaded.borrow().is_empty());
    assert_eq!(again.table, first.table);
    // An evaluation written by an earlier version's schema (here, its per-query spreads
    // under their old names) is evaluated again, to the same result, and replaced.
    let path = evaluation_path(&out, "two");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\"spread\""));
    std::fs::write(&path, text.replace("\"spread\"", "\"fqe_std\"")).unwrap();
    loaded.borrow_mut().clear();
    let old = run.run(&Recorded::default()).unwrap();
    assert_eq!(
        (old.resumed, loaded.borrow().clone()),
        (1, vec!["two".to_string()])
    );
    assert_eq!(old.table, first.table);
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
    // A loader failing for one policy, into a fresh directory: refused, naming it, and
    // nothing written.
    let fresh = out.join("fresh");
    let failing = |task: &UserTask, c: &NamedPolicy| -> ssw::Result<EvalPolicy> {
        if c.name == "two" {
            return Err(Error::input("the binding", "the callable raised"));
        }
        load(task, c)
    };
    let refused = Run {
        out: &fresh,
        load: &failing,
        ..run
    };
    let err = refused.run(&Recorded::default()).unwrap_err().to_string();
    assert!(
        err.contains("two") && err.contains("the callable raised"),
        "{err}"
    );
    assert!(!fresh.exists(), "a refused run writes nothing");
    std::fs::remove_dir_all(&out).ok();
}
