//! A policy answered by a function of the caller's: a Python callable through the
//! binding, or any closure of a program embedding the library. It is asked batch by
//! batch, as a policy program is ([`super::process`]): one call per lockstep rollout
//! step and per block of logged states, with one seed per state for a box of actions
//! (a stochastic function seeds each state's draw with it, so its actions depend only on
//! ssw's seed), and optionally for the log-probabilities of given actions (importance
//! sampling). Its answers are checked as a program's are: the count, an action in range,
//! probabilities that are finite, non-negative and sum to 1, action vectors finite and
//! within the box, log-probabilities finite (at most 0 for discrete actions). A failed or
//! wrong answer stops the evaluation with an error naming the policy and the batch, and
//! every later batch fails with it.

use std::sync::Mutex;

use faer::MatRef;
use rand::RngExt;

use super::actor::ContinuousPolicy;
use super::density::ActionDensity;
use super::{Policy, PolicyScratch};
use crate::env::{ActionBox, ActionSpace};
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

/// The logged actions a probability question is about.
#[derive(Clone, Copy, Debug)]
pub enum LoggedActions<'a> {
    /// One index per state.
    Indices(&'a [usize]),
    /// One action vector per state, row-major.
    Vectors(&'a [Scalar]),
}

/// What the function is asked, for a batch of states (`rows x state_dim`).
#[derive(Clone, Copy, Debug)]
pub enum Question<'a> {
    /// Each state's action (or, for discrete actions, its action probabilities); for a
    /// box, `seeds` holds one seed per state (empty for discrete actions).
    Act {
        /// The states.
        states: MatRef<'a, Scalar>,
        /// One seed per state (a box only), each below 2^53.
        seeds: &'a [u64],
    },
    /// `ln pi(a | s)` of each state's logged action.
    LogProbs {
        /// The states.
        states: MatRef<'a, Scalar>,
        /// Their logged actions.
        actions: LoggedActions<'a>,
    },
}

/// What the function answers.
#[derive(Clone, Debug, PartialEq)]
pub enum Answer {
    /// One action index per state.
    Actions(Vec<usize>),
    /// One row of action probabilities per state, row-major.
    Probabilities(Vec<Scalar>),
    /// One action vector per state, row-major.
    Vectors(Vec<Scalar>),
    /// One `ln pi(a | s)` per state (`-inf` where the policy never takes the action).
    LogProbs(Vec<Scalar>),
    /// It has no probabilities of given actions, and why.
    Unavailable(String),
}

/// The caller's function (see the [module documentation](self)).
pub trait Answerer: Send + Sync {
    /// Its answer to `question`, or why it failed (its exception, say).
    ///
    /// # Errors
    /// The function's own failure, as text.
    fn answer(&self, question: Question<'_>) -> std::result::Result<Answer, String>;
}

/// How far above 0 a discrete log-probability may be (rounding of a probability of 1).
const LOG_PROB_SLACK: Scalar = 1e-6;

/// A policy answered by an [`Answerer`] (see the [module documentation](self)).
pub struct CallbackPolicy {
    name: String,
    actions: ActionSpace,
    answerer: Box<dyn Answerer>,
    /// Batches asked so far, and the first failure: every later batch fails with it.
    state: Mutex<(u64, Option<String>)>,
}

impl std::fmt::Debug for CallbackPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CallbackPolicy")
            .field("name", &self.name)
            .field("actions", &self.actions)
            .finish()
    }
}

impl CallbackPolicy {
    /// The policy `name` (in messages) over `actions`, answered by `answerer`.
    pub fn new(name: &str, actions: ActionSpace, answerer: Box<dyn Answerer>) -> Self {
        CallbackPolicy {
            name: name.to_string(),
            actions,
            answerer,
            state: Mutex::new((0, None)),
        }
    }

    /// Whether it answers action vectors (its task's actions are a box).
    pub fn is_continuous(&self) -> bool {
        self.actions.as_box().is_some()
    }

    /// Batches asked so far.
    pub fn batches(&self) -> u64 {
        // A poisoned lock only means a question panicked; the counter stays readable.
        self.state.lock().unwrap_or_else(|e| e.into_inner()).0
    }

    fn error(&self, batch: u64, what: impl std::fmt::Display) -> Error {
        Error::input(
            format!("policy {:?}, batch {batch}", self.name),
            what.to_string(),
        )
    }

    /// One question of `rows` states, its answer checked. The first failure fails every
    /// later question.
    fn ask(&self, question: Question<'_>, rows: usize) -> Result<Answer> {
        let batch = {
            let mut s = self
                .state
                .lock()
                .map_err(|_| self.error(0, "an earlier question panicked"))?;
            s.0 += 1;
            if let Some(why) = &s.1 {
                return Err(self.error(s.0, format!("the policy failed earlier: {why}")));
            }
            s.0
        };
        let log_probs = matches!(question, Question::LogProbs { .. });
        let checked = self
            .answerer
            .answer(question)
            .and_then(|a| check(a, (&self.actions, log_probs), rows));
        checked.map_err(|why| {
            if let Ok(mut s) = self.state.lock() {
                s.1.get_or_insert_with(|| why.clone());
            }
            self.error(batch, why)
        })
    }

    /// `ln pi(a | s)` of each logged action: the function's own, else (discrete actions)
    /// from its probabilities or actions.
    fn density(
        &self,
        states: MatRef<'_, Scalar>,
        actions: LoggedActions<'_>,
    ) -> Result<ActionDensity> {
        let rows = states.nrows();
        if rows == 0 {
            return Ok(ActionDensity::Values(Vec::new()));
        }
        let asked = self.ask(Question::LogProbs { states, actions }, rows)?;
        let logs = match (asked, actions) {
            (Answer::LogProbs(l), _) => l,
            (Answer::Unavailable(why), LoggedActions::Indices(a)) => {
                match self.ask(Question::Act { states, seeds: &[] }, rows)? {
                    Answer::Probabilities(p) => {
                        let n = p.len() / rows;
                        a.iter()
                            .enumerate()
                            .map(|(i, &a)| p[i * n + a].ln())
                            .collect()
                    }
                    Answer::Actions(took) => a
                        .iter()
                        .zip(&took)
                        .map(|(a, t)| if a == t { 0.0 } else { Scalar::NEG_INFINITY })
                        .collect(),
                    _ => return Ok(ActionDensity::Unavailable(why)),
                }
            }
            (Answer::Unavailable(why), LoggedActions::Vectors(_)) => {
                return Ok(ActionDensity::Unavailable(why));
            }
            // Invariant: `check` lets only these two through for a probability question.
            (_, _) => unreachable!("check lets only log-probabilities through"),
        };
        Ok(ActionDensity::Values(logs))
    }
}

/// `answer` to a question of `rows` states under `actions` (a probability question with
/// `log_probs`), checked.
fn check(
    answer: Answer,
    (actions, log_probs): (&ActionSpace, bool),
    rows: usize,
) -> std::result::Result<Answer, String> {
    let count = |got: usize, what: &str| {
        if got == rows {
            Ok(())
        } else {
            Err(format!("{got} {what} for {rows} states"))
        }
    };
    match (&answer, actions) {
        (Answer::LogProbs(_) | Answer::Unavailable(_), _) if !log_probs => {
            return Err("answered actions with log-probabilities".into());
        }
        (Answer::Actions(_) | Answer::Probabilities(_) | Answer::Vectors(_), _) if log_probs => {
            return Err("answered a probability question with actions".into());
        }
        (Answer::Actions(a), ActionSpace::Discrete(n)) => {
            count(a.len(), "actions")?;
            if let Some((i, a)) = a.iter().enumerate().find(|(_, a)| **a >= *n) {
                return Err(format!(
                    "action {a} for state {i} is not an integer in 0..{n}"
                ));
            }
        }
        (Answer::Probabilities(p), ActionSpace::Discrete(n)) => {
            count_exact(p.len(), rows * n, "probabilities")?;
            for (i, row) in p.chunks(*n).enumerate() {
                if let Some(q) = row.iter().find(|q| !(q.is_finite() && **q >= 0.0)) {
                    return Err(format!(
                        "probability {q} for state {i} is not a finite number >= 0"
                    ));
                }
                let sum: Scalar = row.iter().sum();
                if (sum - 1.0).abs() > 1e-6 {
                    return Err(format!(
                        "the probabilities for state {i} sum to {sum}, not 1"
                    ));
                }
            }
        }
        (Answer::Vectors(v), ActionSpace::Box(b)) => check_vectors(v, b, rows)?,
        (Answer::LogProbs(l), _) => {
            count(l.len(), "log-probabilities")?;
            let discrete = actions.n_discrete().is_some();
            for (i, &v) in l.iter().enumerate() {
                let ok = v == Scalar::NEG_INFINITY
                    || (v.is_finite() && !(discrete && v > LOG_PROB_SLACK));
                if !ok {
                    return Err(format!(
                        "log-probability {v} for state {i} is not a finite number{} (or -inf \
                         for probability 0)",
                        if discrete { " <= 0" } else { "" }
                    ));
                }
            }
            if discrete {
                let clipped = l.iter().map(|v| v.min(0.0)).collect();
                return Ok(Answer::LogProbs(clipped));
            }
        }
        (Answer::Unavailable(_), _) => {}
        (a, ActionSpace::Discrete(n)) => {
            return Err(format!(
                "{a:?} is not {n} actions' indices or probabilities per state"
            ));
        }
        (a, ActionSpace::Box(b)) => {
            return Err(format!(
                "{a:?} is not an action vector of {} per state",
                b.dim()
            ));
        }
    }
    Ok(answer)
}

/// `got` values where `want` were due.
fn count_exact(got: usize, want: usize, what: &str) -> std::result::Result<(), String> {
    if got == want {
        Ok(())
    } else {
        Err(format!("{got} {what} where {want} were due"))
    }
}

/// `rows` action vectors of the box's width, every value finite and within its bounds.
fn check_vectors(v: &[Scalar], bounds: &ActionBox, rows: usize) -> std::result::Result<(), String> {
    let k = bounds.dim();
    count_exact(v.len(), rows * k, "action values")?;
    for (i, row) in v.chunks(k.max(1)).enumerate() {
        if row.iter().any(|x| !x.is_finite()) {
            return Err(format!(
                "action {row:?} for state {i} is not {k} finite numbers"
            ));
        }
        if let Some(j) = bounds.violation(row) {
            return Err(format!(
                "action {row:?} for state {i} is outside the box on dimension {j} ([{}, {}])",
                bounds.low()[j],
                bounds.high()[j]
            ));
        }
    }
    Ok(())
}

/// One action per row drawn from its probabilities `p` (`rows x n`, row-major): one
/// uniform draw from the row's own stream, the action by its cumulative share.
pub(crate) fn draw_from(p: &[Scalar], n: usize, rngs: &mut [Rng], out: &mut [usize]) {
    for (i, (o, rng)) in out.iter_mut().zip(rngs.iter_mut()).enumerate() {
        let Some(row) = p.get(i * n..(i + 1) * n) else {
            return;
        };
        let u: Scalar = rng.random();
        let mut acc = 0.0;
        *o = n - 1;
        for (a, &q) in row.iter().enumerate() {
            acc += q;
            if u < acc {
                *o = a;
                break;
            }
        }
    }
}

/// One seed per row from its own stream, below 2^53 so that every reader holds it exactly.
pub(crate) fn seeds_of(rngs: &mut [Rng]) -> Vec<u64> {
    rngs.iter_mut().map(|r| r.random::<u64>() >> 11).collect()
}

impl Policy for CallbackPolicy {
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
        let rows = states.nrows();
        if rows == 0 {
            return Ok(());
        }
        match self.ask(Question::Act { states, seeds: &[] }, rows)? {
            Answer::Actions(a) => out[..rows].copy_from_slice(&a),
            Answer::Probabilities(p) => {
                draw_from(&p, self.n_actions(), &mut rngs[..rows], &mut out[..rows]);
            }
            other => return Err(self.error(0, format!("answered actions with {other:?}"))),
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
        match self.ask(Question::Act { states, seeds: &[] }, rows)? {
            Answer::Actions(a) => {
                out[..rows * n].fill(0.0);
                for (i, &a) in a.iter().enumerate() {
                    out[i * n + a] = 1.0;
                }
            }
            Answer::Probabilities(p) => out[..rows * n].copy_from_slice(&p),
            other => return Err(self.error(0, format!("answered probabilities with {other:?}"))),
        }
        Ok(())
    }

    fn action_log_probs(
        &self,
        states: MatRef<'_, Scalar>,
        actions: &[usize],
        _: &mut PolicyScratch,
    ) -> Result<ActionDensity> {
        self.density(states, LoggedActions::Indices(actions))
    }
}

impl ContinuousPolicy for CallbackPolicy {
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
        let seeds = seeds_of(&mut rngs[..rows]);
        match self.ask(
            Question::Act {
                states,
                seeds: &seeds,
            },
            rows,
        )? {
            Answer::Vectors(v) => out[..v.len()].copy_from_slice(&v),
            other => return Err(self.error(0, format!("answered action vectors with {other:?}"))),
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
        self.density(states, LoggedActions::Vectors(actions))
    }
}
