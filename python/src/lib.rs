//! `ssw._ssw`, the native half of the Python package: a thin binding over the library's
//! multi-candidate run (`ssw::evaluate::workflow`) and `ssw combine`'s rules. The Python
//! half (`ssw/__init__.py`) stages arrays and dicts as the files the run reads, wraps
//! each callable in an adapter, and reads the results back; this half maps the options
//! by the CLI's names, makes each adapter a policy answered batch by batch
//! (`ssw::policy::callback`), runs with the GIL released (taken only for the callables'
//! calls), stops at Ctrl-C, and turns the library's errors into Python exceptions.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use ssw::env::{Task, UserTask};
use ssw::estimate::document::{CombineInput, CombineRule, combine_document};
use ssw::evaluate::EvalPolicy;
use ssw::evaluate::candidates::{NamedPolicy, PolicySource, check_names};
use ssw::evaluate::inputs::{InputFiles, load_candidate};
use ssw::evaluate::options::EvaluateOptions;
use ssw::evaluate::workflow::{News, Run, RunEvents, RunOutcome, SelectionSettings};
use ssw::policy::callback::{Answer, Answerer, CallbackPolicy, LoggedActions, Question};
use ssw::progress_bars::{Bars, Terminal};
use ssw::{Error, Scalar};

/// How often the waiting thread looks for Ctrl-C while the run works.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// A library error as the Python exception a user expects: bad input or settings are a
/// `ValueError`, a stop a `KeyboardInterrupt`, anything else a `RuntimeError`; each with
/// the CLI's located message.
fn to_py(e: &Error) -> PyErr {
    let text = e.to_string();
    match e {
        Error::InvalidConfig { .. }
        | Error::InvalidInput { .. }
        | Error::Shape { .. }
        | Error::Parse { .. }
        | Error::NonFinite { .. } => PyValueError::new_err(text),
        Error::Interrupted { .. } => PyKeyboardInterrupt::new_err(text),
        _ => PyRuntimeError::new_err(text),
    }
}

/// The rows of `states` as a NumPy array (n, d) of float64.
fn states_array<'py>(
    py: Python<'py>,
    states: faer::MatRef<'_, Scalar>,
) -> PyResult<Bound<'py, numpy::PyArray2<Scalar>>> {
    let (n, d) = (states.nrows(), states.ncols());
    let rows = Array2::from_shape_fn((n, d), |(i, j)| states[(i, j)]);
    Ok(rows.into_pyarray(py))
}

/// A Python adapter (`ssw._Callable`) as the library's [`Answerer`].
struct PyAnswerer {
    adapter: Py<PyAny>,
    /// Set at Ctrl-C: every later question fails at once.
    stop: Arc<AtomicBool>,
}

impl PyAnswerer {
    /// The adapter's answer to `question`, as the library reads it.
    fn ask(&self, py: Python<'_>, question: Question<'_>) -> PyResult<Answer> {
        let adapter = self.adapter.bind(py);
        match question {
            Question::Act { states, seeds } => {
                let s = states_array(py, states)?;
                let seeds = (!seeds.is_empty()).then(|| seeds.to_vec().into_pyarray(py));
                let (kind, values): (String, Bound<'_, PyAny>) =
                    adapter.call_method1("act", (s, seeds))?.extract()?;
                read_actions(&kind, &values)
            }
            Question::LogProbs { states, actions } => {
                let s = states_array(py, states)?;
                let rows = states.nrows();
                let a = match actions {
                    LoggedActions::Indices(a) => {
                        let a: Vec<i64> = a.iter().map(|&x| x as i64).collect();
                        a.into_pyarray(py).into_any()
                    }
                    LoggedActions::Vectors(v) => {
                        let k = v.len() / rows.max(1);
                        let m = Array2::from_shape_fn((rows, k), |(i, j)| v[i * k + j]);
                        m.into_pyarray(py).into_any()
                    }
                };
                let (kind, values): (String, Bound<'_, PyAny>) =
                    adapter.call_method1("log_probs", (s, a))?.extract()?;
                if kind == "unavailable" {
                    return Ok(Answer::Unavailable(values.extract()?));
                }
                let l: PyReadonlyArray1<'_, Scalar> = values.extract()?;
                Ok(Answer::LogProbs(l.as_slice()?.to_vec()))
            }
        }
    }
}

/// An action answer of the adapter: `("actions", int64 (n,))`, `("probabilities",
/// float64 (n, k))` or `("vectors", float64 (n, k))`.
fn read_actions(kind: &str, values: &Bound<'_, PyAny>) -> PyResult<Answer> {
    let rows = |v: &Bound<'_, PyAny>| -> PyResult<Vec<Scalar>> {
        let m: PyReadonlyArray2<'_, Scalar> = v.extract()?;
        Ok(m.as_array().iter().copied().collect())
    };
    match kind {
        "actions" => {
            let a: PyReadonlyArray1<'_, i64> = values.extract()?;
            let a = a.as_slice()?;
            if let Some((i, x)) = a.iter().enumerate().find(|(_, x)| **x < 0) {
                return Err(PyValueError::new_err(format!(
                    "action {x} for state {i} is negative"
                )));
            }
            Ok(Answer::Actions(a.iter().map(|&x| x as usize).collect()))
        }
        "probabilities" => Ok(Answer::Probabilities(rows(values)?)),
        "vectors" => Ok(Answer::Vectors(rows(values)?)),
        other => Err(PyValueError::new_err(format!(
            "unknown answer kind {other:?}"
        ))),
    }
}

impl Answerer for PyAnswerer {
    fn answer(&self, question: Question<'_>) -> Result<Answer, String> {
        if self.stop.load(Ordering::Relaxed) {
            return Err("interrupted (KeyboardInterrupt)".into());
        }
        Python::attach(|py| {
            self.ask(py, question).map_err(|e| {
                if e.is_instance_of::<PyKeyboardInterrupt>(py) {
                    self.stop.store(true, Ordering::Relaxed);
                    return "interrupted (KeyboardInterrupt)".to_string();
                }
                let kind = e
                    .get_type(py)
                    .name()
                    .map_or_else(|_| "exception".to_string(), |n| n.to_string());
                format!("the callable raised {kind}: {}", e.value(py))
            })
        })
    }
}

/// The run's news on standard error as the CLI shows it (with `progress`: bars on a
/// terminal, stage lines otherwise), its failures collected.
struct Events<'a> {
    shown: Option<(&'a Terminal, Bars<'a>)>,
    stop: &'a AtomicBool,
    failures: std::sync::Mutex<Vec<String>>,
}

impl ssw::progress::Progress for Events<'_> {
    fn stage(&self, name: &str, total: usize) {
        if let Some((_, bars)) = &self.shown {
            ssw::progress::Progress::stage(bars, name, total);
        }
    }

    fn advance(&self) {
        if let Some((_, bars)) = &self.shown {
            ssw::progress::Progress::advance(bars);
        }
    }
}

impl RunEvents for Events<'_> {
    fn note(&self, kind: News, text: &str) {
        match (&self.shown, kind) {
            (Some((terminal, _)), News::Phase) => terminal.stage(text),
            (Some(_), News::Line) => eprintln!("{text}"),
            (None, _) => {}
        }
    }

    fn failed(&self, policy: &str, error: &Error) {
        let line = format!("policy {policy}: {error}");
        if self.shown.is_some() {
            eprintln!("error: {line}");
        }
        if let Ok(mut f) = self.failures.lock() {
            f.push(line);
        }
    }

    fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// Each callable's adapter, by its policy's name.
type Adapters = HashMap<String, Py<PyAny>>;

/// The candidates of `policies` (`(name, kind, value)` with kind `file`, `command` or
/// `callable`), and each callable's adapter by name.
fn candidates_of(
    policies: Vec<(String, String, Bound<'_, PyAny>)>,
) -> PyResult<(Vec<NamedPolicy>, Adapters)> {
    let mut adapters = HashMap::new();
    let mut candidates = Vec::with_capacity(policies.len());
    for (name, kind, value) in policies {
        let source = match kind.as_str() {
            "file" => PolicySource::File(value.extract::<PathBuf>()?),
            "command" => PolicySource::Command(value.extract::<String>()?),
            "callable" => {
                let label: String = value.getattr("label")?.extract()?;
                adapters.insert(name.clone(), value.unbind());
                PolicySource::Callable(label)
            }
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown policy kind {other:?}"
                )));
            }
        };
        candidates.push(NamedPolicy {
            name,
            source,
            named: true,
        });
    }
    check_names(&candidates).map_err(|e| to_py(&e))?;
    Ok((candidates, adapters))
}

/// Evaluates every policy on the log into `out` (see `ssw.evaluate`); returns each
/// policy's `evaluation.json` and the `selection.json`, as JSON text, and the selection
/// table as the CLI prints it.
#[pyfunction]
#[pyo3(signature = (data, spec, queries, truth, policies, options, out, progress))]
#[allow(clippy::too_many_arguments)]
fn evaluate(
    py: Python<'_>,
    data: PathBuf,
    spec: PathBuf,
    queries: Option<PathBuf>,
    truth: Option<PathBuf>,
    policies: Vec<(String, String, Bound<'_, PyAny>)>,
    options: &str,
    out: PathBuf,
    progress: bool,
) -> PyResult<(Vec<String>, String, String)> {
    let options = EvaluateOptions::from_json(options).map_err(|e| to_py(&e))?;
    let config = options
        .config()
        .and_then(|c| c.check())
        .map_err(|e| to_py(&e))?;
    let pick_method = options.pick().map_err(|e| to_py(&e))?;
    let (candidates, adapters) = candidates_of(policies)?;
    let files = InputFiles {
        data,
        spec,
        queries,
        clamp_states: options.clamp_states,
        clamp_actions: options.clamp_actions,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let load = |task: &UserTask, c: &NamedPolicy| -> ssw::Result<EvalPolicy> {
        let Some(adapter) = adapters.get(&c.name) else {
            return load_candidate(task, c, options.policy_timeout);
        };
        let answerer = PyAnswerer {
            adapter: Python::attach(|py| adapter.clone_ref(py)),
            stop: stop.clone(),
        };
        let space = task.action_space().clone();
        let policy = CallbackPolicy::new(&c.name, space, Box::new(answerer));
        Ok(EvalPolicy::Callback(Arc::new(policy)))
    };
    let terminal = Terminal::new();
    let events = Events {
        shown: progress.then(|| (&terminal, Bars::new(&terminal))),
        stop: &stop,
        failures: std::sync::Mutex::new(Vec::new()),
    };
    let selection = SelectionSettings {
        top_k: options.top_k,
        pick_method,
        level: options.interval_level,
        seed: options.seed,
    };
    let work = || {
        in_pool(options.threads, || {
            let run = Run {
                out: &out,
                force: options.force,
                config: &config,
                files: &files,
                candidates: &candidates,
                load: &load,
                truth: truth.as_deref(),
                selection,
            };
            run.run(&events)
        })
    };
    let outcome = py.detach(|| watched(work, &stop));
    if let Some((_, bars)) = &events.shown {
        bars.finish();
    }
    finish(outcome, &events, &stop)
}

/// `work` on a thread of its own while this one looks for Ctrl-C every
/// [`SIGNAL_POLL`] (Python runs its signal handlers only on the main thread); Ctrl-C
/// sets `stop`, which the run and the callables read.
fn watched<T: Send>(work: impl FnOnce() -> T + Send, stop: &AtomicBool) -> T {
    std::thread::scope(|s| {
        let handle = s.spawn(work);
        while !handle.is_finished() {
            std::thread::sleep(SIGNAL_POLL);
            let interrupted = Python::attach(|py| py.check_signals().is_err());
            if interrupted {
                stop.store(true, Ordering::Relaxed);
            }
        }
        match handle.join() {
            Ok(t) => t,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })
}

/// `work` on a pool of `threads` workers when given, else on the global pool.
fn in_pool<T: Send>(
    threads: Option<usize>,
    work: impl FnOnce() -> ssw::Result<T> + Send,
) -> ssw::Result<T> {
    let Some(n) = threads else {
        return work();
    };
    if n == 0 {
        return Err(Error::config("threads", "must be at least 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| Error::config("threads", e.to_string()))?;
    pool.install(work)
}

/// The run's outcome as the Python side reads it, or the exception it ended with.
fn finish(
    outcome: ssw::Result<RunOutcome>,
    events: &Events<'_>,
    stop: &AtomicBool,
) -> PyResult<(Vec<String>, String, String)> {
    match outcome {
        Ok(o) => {
            let evaluations = o.evaluations.iter().map(to_json).collect::<PyResult<_>>()?;
            Ok((evaluations, to_json(&o.table)?, o.table.render()))
        }
        Err(e) if stop.load(Ordering::Relaxed) => {
            Err(PyKeyboardInterrupt::new_err(format!("stopped: {e}")))
        }
        Err(e) => {
            let failures = events
                .failures
                .lock()
                .map(|f| f.clone())
                .unwrap_or_default();
            if failures.is_empty() {
                return Err(to_py(&e));
            }
            Err(PyRuntimeError::new_err(format!(
                "{}\n{e}",
                failures.join("\n")
            )))
        }
    }
}

/// `value` as JSON text.
fn to_json<T: serde::Serialize>(value: &T) -> PyResult<String> {
    serde_json::to_string(value).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// `ssw combine`: the rule's output for a combine document (JSON text in, JSON text out).
#[pyfunction]
#[pyo3(signature = (document, rule = "ssw", c = None))]
fn combine(document: &str, rule: &str, c: Option<Scalar>) -> PyResult<String> {
    let rule: CombineRule = rule.parse().map_err(|e: Error| to_py(&e))?;
    let input: CombineInput = serde_json::from_str(document).map_err(|e| {
        PyValueError::new_err(format!(
            "document: line {}, column {}: {e}",
            e.line(),
            e.column()
        ))
    })?;
    let output = combine_document(&input, rule, c).map_err(|e| to_py(&e))?;
    to_json(&output)
}

/// The native module.
#[pymodule]
fn _ssw(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(combine, m)?)?;
    Ok(())
}
