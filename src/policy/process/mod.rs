//! A policy served by another program (`ssw evaluate --policy-command`): any code a user
//! has (a PyTorch or JAX network, a controller, a tree) acts through its standard input
//! and output.
//!
//! ## Framing: one JSON line per batch, each way
//!
//! ssw starts the program once and, for every batch of states it needs actions for (one
//! per lockstep rollout step, and one per block of logged next states for FQE), writes one
//! line to the program's standard input:
//!
//! ```text
//! {"batch": 17, "states": [[-0.52, 0.001, 3], [-0.48, 0.0, 3]]}
//! ```
//!
//! and reads one line from its standard output, either the action of each state
//!
//! ```text
//! {"actions": [2, 0]}
//! ```
//!
//! or each state's action probabilities (one row of `n_actions` per state, each finite,
//! non-negative and summing to 1 within `1e-6`):
//!
//! ```text
//! {"probabilities": [[0.1, 0.0, 0.9], [1.0, 0.0, 0.0]]}
//! ```
//!
//! Where ssw needs one action and the program gave probabilities, the action is drawn
//! from the state's own random stream, so rollouts stay deterministic given the seed
//! (and identical for any thread count when the program's answers depend only on the
//! states). Anything else the program prints to standard output is an error; its standard
//! error is passed through. Requests from parallel rollouts take turns: one round trip at
//! a time.
//!
//! A program that exits, answers with the wrong count, an action out of range or a bad
//! probability, or stays silent past the timeout stops the evaluation with an error
//! naming the batch and what was wrong. The program is killed when the policy is dropped.
//!
//! ## Continuous actions
//!
//! For a task with a box of actions ([`ProcessPolicy::start_continuous`]) each request
//! also carries one seed per state, drawn from that state's own random stream (an
//! integer below 2^53):
//!
//! ```text
//! {"batch": 17, "states": [[1.0, 0.0, 0.3, 5], [0.8, 0.6, -1.2, 5]], "seeds": [80923, 5521]}
//! ```
//!
//! and the program answers one action vector per state, every value finite and within
//! the bounds:
//!
//! ```text
//! {"actions": [[0.52], [-1.9]]}
//! ```
//!
//! A stochastic program draws each state's action from a generator seeded with that
//! state's seed (e.g. `numpy.random.default_rng(seed)`), so its actions, and every
//! estimate, depend only on ssw's seed, never on batching or threads; a deterministic
//! one ignores the seeds.
//!
//! ## Probabilities of given actions
//!
//! Importance sampling asks once per block of logged steps for the policy's
//! log-probability of each logged action: the [`density`] module describes the request
//! and its answers; a program that ignores it still serves FQE and MB.

pub mod density;

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::Duration;

use faer::MatRef;

use self::density::Requested;
use super::actor::ContinuousPolicy;
use super::density::ActionDensity;
use super::{Policy, PolicyScratch};
use crate::env::{ActionBox, ActionSpace};
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

/// The program's end of the conversation: its input, its output lines (read by a thread
/// so that a silent program can time out), and how many batches were sent.
#[derive(Debug)]
struct Channel {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<std::io::Result<String>>,
    batches: u64,
    /// States sent, over all batches.
    states: u64,
    /// Wall time from writing a batch to holding its answer, summed.
    waiting: Duration,
    /// The first failure: every later request fails with it.
    failed: Option<String>,
}

/// What a policy program was asked, and how long its answers took.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ProgramTraffic {
    /// Batches sent (one per lockstep rollout step, or block of logged states).
    pub batches: u64,
    /// States sent.
    pub states: u64,
    /// Wall time from writing each batch to reading its answer, summed: the program's
    /// compute plus the framing.
    pub waiting: Duration,
}

/// A policy answered by another program (see the [module documentation](self)).
#[derive(Debug)]
pub struct ProcessPolicy {
    command: String,
    actions: ActionSpace,
    timeout: Duration,
    channel: Mutex<Channel>,
}

/// Splits a command line into words as a POSIX shell does, without expanding anything:
/// whitespace separates words; `'...'` keeps everything inside literally; `"..."` keeps
/// everything but `\"`, `\\`, `\$` and `` \` ``, whose backslash it drops; a backslash
/// outside quotes keeps the next character literally. So a program path with a space is
/// given as `"/opt/my models/serve.py"` or `/opt/my\ models/serve.py`.
///
/// ```
/// use ssw::policy::process::split_command;
///
/// let words = split_command(r#"python3 "/opt/my models/serve.py" --name 'a b' c\ d"#)?;
/// assert_eq!(words, ["python3", "/opt/my models/serve.py", "--name", "a b", "c d"]);
/// # Ok::<(), ssw::Error>(())
/// ```
///
/// # Errors
/// [`Error::InvalidConfig`] for an unclosed quote or a trailing backslash.
pub fn split_command(command: &str) -> Result<Vec<String>> {
    let bad = |why: &str| Error::config("policy-command", format!("{command:?}: {why}"));
    let mut words = Vec::new();
    let mut word: Option<String> = None;
    let mut chars = command.chars();
    while let Some(c) = chars.next() {
        match c {
            c if c.is_whitespace() => words.extend(word.take()),
            '\'' => {
                let w = word.get_or_insert_with(String::new);
                loop {
                    match chars.next() {
                        Some('\'') => break,
                        Some(c) => w.push(c),
                        None => return Err(bad("a single quote is not closed")),
                    }
                }
            }
            '"' => {
                let w = word.get_or_insert_with(String::new);
                loop {
                    match chars.next() {
                        Some('"') => break,
                        Some('\\') => match chars.next() {
                            Some(e @ ('"' | '\\' | '$' | '`')) => w.push(e),
                            Some(other) => {
                                w.push('\\');
                                w.push(other);
                            }
                            None => return Err(bad("a double quote is not closed")),
                        },
                        Some(c) => w.push(c),
                        None => return Err(bad("a double quote is not closed")),
                    }
                }
            }
            '\\' => match chars.next() {
                Some(e) => word.get_or_insert_with(String::new).push(e),
                None => return Err(bad("it ends with a backslash")),
            },
            c => word.get_or_insert_with(String::new).push(c),
        }
    }
    words.extend(word);
    Ok(words)
}

/// One answer of the program.
enum Answer {
    Actions(Vec<usize>),
    Probabilities(Vec<Scalar>),
    /// Action vectors, row-major.
    Vectors(Vec<Scalar>),
}

impl ProcessPolicy {
    /// Starts `command` (a program and its arguments, split as a POSIX shell splits
    /// words: see [`split_command`]) as the policy over `n_actions` actions, each answer
    /// awaited at most `timeout`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] if the command is empty or its quoting is unbalanced;
    /// [`Error::ProgramStart`] naming the program if it cannot be started.
    pub fn start(command: &str, n_actions: usize, timeout: Duration) -> Result<Self> {
        Self::spawn(command, ActionSpace::Discrete(n_actions), timeout)
    }

    /// Starts `command` as a policy over the continuous actions of `bounds` (see
    /// [Continuous actions](self#continuous-actions)).
    ///
    /// # Errors
    /// As [`start`](Self::start).
    pub fn start_continuous(command: &str, bounds: ActionBox, timeout: Duration) -> Result<Self> {
        Self::spawn(command, ActionSpace::Box(bounds), timeout)
    }

    fn spawn(command: &str, actions: ActionSpace, timeout: Duration) -> Result<Self> {
        let words = split_command(command)?;
        let (program, args) = words
            .split_first()
            .ok_or_else(|| Error::config("policy-command", "is empty"))?;
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|source| Error::ProgramStart {
                program: program.clone(),
                source,
            })?;
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().ok_or_else(|| {
            Error::config("policy-command", "the program's standard output is missing")
        })?;
        let (send, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                if send.send(line).is_err() {
                    return;
                }
            }
        });
        Ok(ProcessPolicy {
            command: command.to_string(),
            actions,
            timeout,
            channel: Mutex::new(Channel {
                child,
                stdin,
                lines,
                batches: 0,
                states: 0,
                waiting: Duration::ZERO,
                failed: None,
            }),
        })
    }

    /// Whether the program answers action vectors (it was started for a box).
    pub fn is_continuous(&self) -> bool {
        self.actions.as_box().is_some()
    }

    /// The batches sent so far and the time their answers took.
    pub fn traffic(&self) -> ProgramTraffic {
        // A poisoned lock only means a request panicked; the counters stay readable.
        let ch = self.channel.lock().unwrap_or_else(|e| e.into_inner());
        ProgramTraffic {
            batches: ch.batches,
            states: ch.states,
            waiting: ch.waiting,
        }
    }

    /// The error of batch `batch`.
    fn error(&self, batch: u64, what: impl std::fmt::Display) -> Error {
        Error::input(
            format!("policy command {:?}, batch {batch}", self.command),
            what.to_string(),
        )
    }

    /// One round trip: the states (and, for continuous actions, their seeds) out, the
    /// answer checked and back.
    fn ask(&self, states: MatRef<'_, Scalar>, seeds: &[u64]) -> Result<Answer> {
        let rows = states.nrows();
        self.exchange(states, &seeds_field(seeds), |reply, batch| {
            self.parse(reply, batch, rows)
        })
    }

    /// One round trip of any request: `states` and the further JSON `fields` out, the
    /// answer line read by `read`. The first failure (of the program, or of `read`)
    /// fails every later request.
    fn exchange<T>(
        &self,
        states: MatRef<'_, Scalar>,
        fields: &str,
        read: impl FnOnce(&str, u64) -> Result<T>,
    ) -> Result<T> {
        // A poisoned lock means another thread panicked mid-request; the conversation
        // cannot be trusted then, so it is an error like any other failure.
        let mut ch = self
            .channel
            .lock()
            .map_err(|_| self.error(0, "an earlier request panicked"))?;
        ch.batches += 1;
        let batch = ch.batches;
        if let Some(why) = &ch.failed {
            return Err(self.error(batch, format!("the program failed earlier: {why}")));
        }
        let started = std::time::Instant::now();
        let result = self
            .round_trip(&mut ch, batch, states, fields)
            .and_then(|reply| read(&reply, batch));
        ch.waiting += started.elapsed();
        ch.states += states.nrows() as u64;
        if let Err(e) = &result {
            ch.failed = Some(e.to_string());
        }
        result
    }

    /// Writes the request and reads the answer line.
    fn round_trip(
        &self,
        ch: &mut Channel,
        batch: u64,
        states: MatRef<'_, Scalar>,
        fields: &str,
    ) -> Result<String> {
        let mut line = format!("{{\"batch\": {batch}, \"states\": [");
        for i in 0..states.nrows() {
            line.push_str(if i == 0 { "[" } else { ", [" });
            push_numbers(&mut line, (0..states.ncols()).map(|j| states[(i, j)]));
            line.push(']');
        }
        line.push(']');
        line.push_str(fields);
        line.push_str("}\n");
        let stdin = ch
            .stdin
            .as_mut()
            .ok_or_else(|| self.error(batch, "the program's standard input is closed"))?;
        if let Err(e) = stdin
            .write_all(line.as_bytes())
            .and_then(|()| stdin.flush())
        {
            let status = ch.child.try_wait().ok().flatten();
            return Err(self.error(
                batch,
                format!(
                    "cannot write the states ({e}); the program {}",
                    exited(status)
                ),
            ));
        }
        match ch.lines.recv_timeout(self.timeout) {
            Ok(Ok(reply)) => Ok(reply),
            Ok(Err(e)) => Err(self.error(batch, format!("cannot read its answer: {e}"))),
            Err(RecvTimeoutError::Timeout) => Err(self.error(
                batch,
                format!(
                    "no answer within {:.1} s (--policy-timeout)",
                    self.timeout.as_secs_f64()
                ),
            )),
            Err(RecvTimeoutError::Disconnected) => {
                let status = ch.child.wait().ok();
                Err(self.error(batch, format!("no answer: the program {}", exited(status))))
            }
        }
    }

    /// The program's answer line for `rows` states, checked.
    fn parse(&self, reply: &str, batch: u64, rows: usize) -> Result<Answer> {
        let value: serde_json::Value = serde_json::from_str(reply).map_err(|e| {
            self.error(
                batch,
                format!("its answer is not one JSON line ({e}): {}", clip(reply)),
            )
        })?;
        let n = match &self.actions {
            ActionSpace::Discrete(n) => *n,
            ActionSpace::Box(b) => return self.vectors(&value, reply, b, batch, rows),
        };
        if let Some(actions) = value.get("actions").and_then(|v| v.as_array()) {
            if actions.len() != rows {
                return Err(self.error(
                    batch,
                    format!("{} actions for {rows} states", actions.len()),
                ));
            }
            let mut out = Vec::with_capacity(rows);
            for (i, a) in actions.iter().enumerate() {
                match a.as_u64() {
                    Some(a) if (a as usize) < n => out.push(a as usize),
                    _ => {
                        return Err(self.error(
                            batch,
                            format!("action {a} for state {i} is not an integer in 0..{n}"),
                        ));
                    }
                }
            }
            return Ok(Answer::Actions(out));
        }
        if let Some(rows_v) = value.get("probabilities").and_then(|v| v.as_array()) {
            if rows_v.len() != rows {
                return Err(self.error(
                    batch,
                    format!("{} probability rows for {rows} states", rows_v.len()),
                ));
            }
            let mut out = Vec::with_capacity(rows * n);
            for (i, row) in rows_v.iter().enumerate() {
                let row = row.as_array().filter(|r| r.len() == n).ok_or_else(|| {
                    self.error(
                        batch,
                        format!("probability row {i} does not hold {n} numbers"),
                    )
                })?;
                let start = out.len();
                for p in row {
                    match p.as_f64() {
                        Some(p) if p.is_finite() && p >= 0.0 => out.push(p),
                        _ => {
                            return Err(self.error(
                                batch,
                                format!(
                                    "probability {p} for state {i} is not a finite number >= 0"
                                ),
                            ));
                        }
                    }
                }
                let sum: Scalar = out[start..].iter().sum();
                if (sum - 1.0).abs() > 1e-6 {
                    return Err(self.error(
                        batch,
                        format!("the probabilities for state {i} sum to {sum}, not 1"),
                    ));
                }
            }
            return Ok(Answer::Probabilities(out));
        }
        Err(self.error(
            batch,
            format!(
                "its answer has neither \"actions\" nor \"probabilities\": {}",
                clip(reply)
            ),
        ))
    }
}

impl ProcessPolicy {
    /// A continuous-action answer: `rows` action vectors of the box's width, every
    /// value finite and within its bounds.
    fn vectors(
        &self,
        value: &serde_json::Value,
        reply: &str,
        bounds: &ActionBox,
        batch: u64,
        rows: usize,
    ) -> Result<Answer> {
        let k = bounds.dim();
        let Some(actions) = value.get("actions").and_then(|v| v.as_array()) else {
            return Err(self.error(
                batch,
                format!("its answer has no \"actions\": {}", clip(reply)),
            ));
        };
        if actions.len() != rows {
            return Err(self.error(
                batch,
                format!("{} actions for {rows} states", actions.len()),
            ));
        }
        let mut out = Vec::with_capacity(rows * k);
        for (i, a) in actions.iter().enumerate() {
            let row: Option<Vec<Scalar>> = a
                .as_array()
                .filter(|r| r.len() == k)
                .and_then(|r| r.iter().map(serde_json::Value::as_f64).collect());
            let Some(row) = row.filter(|r| r.iter().all(|v| v.is_finite())) else {
                return Err(self.error(
                    batch,
                    format!("action {a} for state {i} is not a list of {k} finite numbers"),
                ));
            };
            if let Some(j) = bounds.violation(&row) {
                return Err(self.error(
                    batch,
                    format!(
                        "action {a} for state {i} is outside the box on dimension {j} \
                         ([{}, {}])",
                        bounds.low()[j],
                        bounds.high()[j]
                    ),
                ));
            }
            out.extend(row);
        }
        Ok(Answer::Vectors(out))
    }
}

/// How a program ended, for messages.
fn exited(status: Option<std::process::ExitStatus>) -> String {
    match status {
        Some(s) => format!("exited ({s})"),
        None => "closed its output".to_string(),
    }
}

/// `, "seeds": [...]` for a continuous request, nothing without seeds.
fn seeds_field(seeds: &[u64]) -> String {
    if seeds.is_empty() {
        return String::new();
    }
    let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
    format!(", \"seeds\": [{}]", seeds.join(", "))
}

/// Appends `values` to `line`, comma-separated, each as Rust prints it (the shortest
/// text that reads back as the same `f64`).
fn push_numbers(line: &mut String, values: impl Iterator<Item = Scalar>) {
    for (j, v) in values.enumerate() {
        if j > 0 {
            line.push_str(", ");
        }
        line.push_str(&format!("{v}"));
    }
}

/// The first 200 characters of a line, for messages.
fn clip(s: &str) -> String {
    let mut out: String = s.chars().take(200).collect();
    if out.len() < s.len() {
        out.push_str("...");
    }
    out
}

impl Drop for ProcessPolicy {
    fn drop(&mut self) {
        let ch = match self.channel.get_mut() {
            Ok(ch) => ch,
            Err(poisoned) => poisoned.into_inner(),
        };
        // Closing its input asks a well-behaved program to end; killing makes sure.
        drop(ch.stdin.take());
        let _ = ch.child.kill();
        let _ = ch.child.wait();
    }
}

impl Policy for ProcessPolicy {
    fn n_actions(&self) -> usize {
        self.actions.n_discrete().unwrap_or(0)
    }

    fn act(
        &self,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        _: &mut PolicyScratch,
        out: &mut [usize],
    ) -> Result<()> {
        if states.nrows() == 0 {
            return Ok(());
        }
        match self.ask(states, &[])? {
            Answer::Actions(a) => out[..a.len()].copy_from_slice(&a),
            Answer::Vectors(_) => {
                return Err(self.error(0, "a continuous policy asked for indices"));
            }
            Answer::Probabilities(p) => {
                let rows = states.nrows();
                let n = self.n_actions();
                super::callback::draw_from(&p, n, &mut rngs[..rows], &mut out[..rows]);
            }
        }
        Ok(())
    }

    fn is_deterministic(&self) -> bool {
        false
    }

    fn probabilities(
        &self,
        states: MatRef<'_, Scalar>,
        _: &mut PolicyScratch,
        out: &mut [Scalar],
    ) -> Result<()> {
        let (rows, n) = (states.nrows(), self.n_actions());
        if rows == 0 {
            return Ok(());
        }
        match self.ask(states, &[])? {
            Answer::Vectors(_) => {
                return Err(self.error(0, "a continuous policy asked for probabilities"));
            }
            Answer::Actions(a) => {
                out[..rows * n].fill(0.0);
                for (i, &a) in a.iter().enumerate() {
                    out[i * n + a] = 1.0;
                }
            }
            Answer::Probabilities(p) => out[..rows * n].copy_from_slice(&p),
        }
        Ok(())
    }

    fn action_log_probs(
        &self,
        states: MatRef<'_, Scalar>,
        actions: &[usize],
        _: &mut PolicyScratch,
    ) -> Result<ActionDensity> {
        self.density(states, Requested::Indices(actions))
    }
}

impl ContinuousPolicy for ProcessPolicy {
    fn action_dim(&self) -> usize {
        self.actions.as_box().map_or(0, ActionBox::dim)
    }

    fn act(
        &self,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        _: &mut PolicyScratch,
        out: &mut [Scalar],
    ) -> Result<()> {
        let rows = states.nrows();
        if rows == 0 {
            return Ok(());
        }
        // One seed per decision from the state's own stream, below 2^53 so that every
        // JSON reader holds it exactly.
        let seeds = super::callback::seeds_of(&mut rngs[..rows]);
        match self.ask(states, &seeds)? {
            Answer::Vectors(v) => out[..v.len()].copy_from_slice(&v),
            _ => return Err(self.error(0, "a discrete policy asked for action vectors")),
        }
        Ok(())
    }

    fn is_deterministic(&self) -> bool {
        false
    }

    fn log_density(
        &self,
        states: MatRef<'_, Scalar>,
        actions: &[Scalar],
        _: &mut PolicyScratch,
    ) -> Result<ActionDensity> {
        self.density(states, Requested::Vectors(actions))
    }
}
