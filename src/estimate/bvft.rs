//! BVFT's inputs from fitted ensembles (docs/method.md §16): a seeded subsample of logged
//! transitions as queries (each `(s, a)`, then each next state with every action the
//! evaluated policy can take there, or, for continuous actions, with `K` draws of its
//! action there), and the tournament among every member and median of
//! each method from their predictions on those queries. The reproduction and a user's
//! evaluation both build on it.

use crate::combine::stats::query_medians;
use crate::combine::{BvftConfig, BvftData, BvftSelection, bvft};
use crate::data::{ActionColumn, ContinuousDataset, Dataset};
use crate::policy::{ContinuousPolicy, Policy, PolicyScratch, draw_actions};
use crate::predictions::Predictions;
use crate::seed::{Streams, stream};
use crate::states::{QueryColumn, QuerySet, States};
use serde::{Deserialize, Serialize};

use crate::{Result, Scalar};

/// The subsample's queries (see the [module documentation](self)).
#[derive(Clone, Debug, PartialEq)]
pub struct BvftQueries<C: QueryColumn = Vec<usize>> {
    /// Rows of the data in the subsample, ascending.
    rows: Vec<usize>,
    /// The transitions' `(s, a)`, then the next-state queries.
    queries: QuerySet<C>,
    /// Per transition: its next-state queries and their probabilities (none if terminal).
    next: Vec<Vec<(usize, Scalar)>>,
}

impl BvftQueries {
    /// Up to `n` transitions of `data`, drawn from the stream `(seed, label)`.
    ///
    /// # Errors
    /// If the policy fails on the next states.
    pub fn new(
        data: &Dataset,
        policy: &dyn Policy,
        n: usize,
        (seed, label): (u64, &str),
    ) -> Result<Self> {
        let rows = subsample(data.len(), n, (seed, label));
        let mut queries = QuerySet::new(data.state_dim());
        for &i in &rows {
            queries.push(data.states.row(i), data.actions[i]);
        }
        let next_states = data.next_states.select(&rows);
        let n_act = policy.n_actions();
        let mut probs = vec![0.0; rows.len() * n_act];
        policy.probabilities(
            next_states.view(),
            &mut PolicyScratch::default(),
            &mut probs,
        )?;
        let mut next = Vec::with_capacity(rows.len());
        for (t, &i) in rows.iter().enumerate() {
            let mut terms = Vec::new();
            if !data.terminated[i] {
                for a in 0..n_act {
                    let p = probs[t * n_act + a];
                    if p > 0.0 {
                        terms.push((queries.len(), p));
                        queries.push(data.next_states.row(i), a);
                    }
                }
            }
            next.push(terms);
        }
        Ok(BvftQueries {
            rows,
            queries,
            next,
        })
    }
}

impl BvftQueries<States> {
    /// Up to `n` transitions of `data`, drawn from the stream `(seed, label)`, each next
    /// state with `samples` draws of `policy`'s action there, each of weight
    /// `1 / samples` (transition `t`'s draw `j` from the stream `"<label>/next/<t *
    /// samples + j>"`).
    ///
    /// # Errors
    /// If the policy fails on the next states.
    pub fn new_continuous(
        data: &ContinuousDataset,
        policy: &dyn ContinuousPolicy,
        (n, samples): (usize, usize),
        (seed, label): (u64, &str),
    ) -> Result<Self> {
        let rows = subsample(data.len(), n, (seed, label));
        let mut queries = QuerySet::new_box(data.state_dim(), data.action_dim());
        for &i in &rows {
            queries.push_box(data.states.row(i), data.actions.row(i));
        }
        let samples = samples.max(1);
        let next_label = format!("{label}/next");
        let streams = Streams::new(seed, &next_label);
        let mut next = Vec::with_capacity(rows.len());
        let state = |t: usize| data.next_states.row(rows[t]);
        let actions = draw_actions(
            policy,
            (rows.len(), data.state_dim()),
            state,
            samples,
            |r| streams.item(r),
        )?;
        let w = 1.0 / samples as Scalar;
        for (t, &i) in rows.iter().enumerate() {
            let mut terms = Vec::new();
            if !data.terminated[i] {
                for r in t * samples..(t + 1) * samples {
                    terms.push((queries.len(), w));
                    queries.push_box(data.next_states.row(i), actions.row(r));
                }
            }
            next.push(terms);
        }
        Ok(BvftQueries {
            rows,
            queries,
            next,
        })
    }
}

/// Up to `n` of `len` rows drawn from the stream `(seed, label)`, ascending.
fn subsample(len: usize, n: usize, (seed, label): (u64, &str)) -> Vec<usize> {
    use rand::seq::SliceRandom;
    let mut rows: Vec<usize> = (0..len).collect();
    rows.shuffle(&mut stream(seed, label));
    rows.truncate(n);
    rows.sort_unstable();
    rows
}

impl<C: QueryColumn> BvftQueries<C> {
    /// Every query, for the methods to predict on.
    pub fn queries(&self) -> &QuerySet<C> {
        &self.queries
    }

    /// Transitions in the subsample.
    pub fn transitions(&self) -> usize {
        self.rows.len()
    }

    /// One candidate's `Q(s_i, a_i)` and `E_pi Q(s'_i, .)` from its value at each query.
    fn candidate(&self, at: impl Fn(usize) -> Scalar) -> (Vec<Scalar>, Vec<Scalar>) {
        let q = (0..self.rows.len()).map(&at).collect();
        let next = self
            .next
            .iter()
            .map(|terms| terms.iter().map(|&(j, w)| w * at(j)).sum())
            .collect();
        (q, next)
    }
}

/// One candidate Q function: a member of a method's ensemble, or the method's median.
/// Serialized as `{"method": "FQE", "member": 2}` (`null` for the median).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Candidate {
    /// The method's name (`FQE`, `MB`, or a user's method in `ssw combine`).
    pub method: String,
    /// Its member, or `None` for the method's median.
    pub member: Option<usize>,
}

impl Candidate {
    /// Its name, e.g. `FQE member 2` or `MB median` ([`candidate_name`]).
    pub fn name(&self) -> String {
        candidate_name(&self.method, self.member)
    }
}

/// The name of `method`'s `member`, or of its median for `None`: `FQE member 2`,
/// `MB median`. Every report names BVFT's candidates so.
pub fn candidate_name(method: &str, member: Option<usize>) -> String {
    match member {
        Some(k) => format!("{method} member {k}"),
        None => format!("{method} median"),
    }
}

/// One candidate's line in a report: its name, its BVFT score (lower is better) and,
/// where the report has them, its policy value and the resolution it scored best at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateScore {
    /// Its [name](candidate_name).
    pub name: String,
    /// Its BVFT score.
    pub score: Scalar,
    /// Its policy value at the log's initial states (an evaluation's report).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<Scalar>,
    /// The resolution of its score (`ssw combine`'s report).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resolution: Option<Scalar>,
}

/// BVFT's candidates with their values at the sampled transitions and the expected
/// values at the next states, built method by method: each method's members in order,
/// then its median.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BvftCandidates {
    /// The candidates, in order.
    pub candidates: Vec<Candidate>,
    /// `q[c][i]`: candidate `c`'s `Q(s_i, a_i)`.
    pub q: Vec<Vec<Scalar>>,
    /// `next[c][i]`: candidate `c`'s `E_pi Q(s'_i, .)`.
    pub next: Vec<Vec<Scalar>>,
}

impl BvftCandidates {
    /// No candidates yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `members` members of `method`, then its median: `column(Some(k))` gives
    /// member `k`'s `(q, next)` values, `column(None)` the median's.
    pub fn push_method(
        &mut self,
        method: &str,
        members: usize,
        mut column: impl FnMut(Option<usize>) -> (Vec<Scalar>, Vec<Scalar>),
    ) {
        for member in (0..members).map(Some).chain([None]) {
            let (q, next) = column(member);
            self.q.push(q);
            self.next.push(next);
            self.candidates.push(Candidate {
                method: method.to_string(),
                member,
            });
        }
    }

    /// BVFT's choice among the candidates on transitions with `rewards`, `done` flags and
    /// discount `gamma`.
    ///
    /// # Errors
    /// If a value is not finite, the shapes disagree or `gamma` is outside `[0, 1]`.
    pub fn select(self, rewards: &[Scalar], done: &[bool], gamma: Scalar) -> Result<BvftChoice> {
        let selection = bvft(
            &BvftData {
                q: &self.q,
                next_value: &self.next,
                rewards,
                done,
                gamma,
            },
            &BvftConfig::default().check()?,
        )?;
        Ok(BvftChoice {
            candidates: self.candidates,
            selection,
        })
    }
}

/// BVFT's choice among every member and median of some methods.
#[derive(Clone, Debug, PartialEq)]
pub struct BvftChoice {
    /// The candidates, each method's members then its median, methods in order.
    pub candidates: Vec<Candidate>,
    /// The tournament's scores and selection (indices into `candidates`).
    pub selection: BvftSelection,
}

impl BvftChoice {
    /// The selected candidate.
    pub fn selected(&self) -> &Candidate {
        // Invariant: bvft() selects an index of its (non-empty) candidates.
        &self.candidates[self.selection.selected]
    }
}

/// BVFT among every member and median of the named methods whose member predictions on
/// `queries.queries()` are `methods`, scored on `data`'s sampled transitions.
///
/// # Errors
/// If a prediction is not finite or `gamma` is outside `[0, 1]`.
pub fn bvft_choice<C: ActionColumn>(
    queries: &BvftQueries<C>,
    data: &Dataset<C>,
    gamma: Scalar,
    methods: &[(&str, &Predictions)],
) -> Result<BvftChoice> {
    let mut candidates = BvftCandidates::new();
    for &(name, p) in methods {
        let medians = query_medians(p);
        candidates.push_method(name, p.members(), |member| {
            queries.candidate(|i| member.map_or(medians[i], |k| p.get(k, i)))
        });
    }
    let rewards: Vec<Scalar> = queries.rows.iter().map(|&i| data.rewards[i]).collect();
    let done: Vec<bool> = queries.rows.iter().map(|&i| data.terminated[i]).collect();
    candidates.select(&rewards, &done, gamma)
}

/// BVFT's choice in an evaluation: the candidate selected, its policy value at the log's
/// initial states, and every candidate's score and value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BvftReport {
    /// Transitions of the subsample the candidates were scored on.
    pub transitions: usize,
    /// The selected candidate, e.g. `FQE member 2` or `MB median`.
    pub selected: String,
    /// Its policy value at the log's initial states.
    pub value: Scalar,
    /// Every candidate with its score (lower is better) and value.
    pub candidates: Vec<CandidateScore>,
}

/// A method's member predictions on BVFT's queries and at an evaluation's initial-state
/// queries.
#[derive(Clone, Copy, Debug)]
pub struct MethodCandidates<'a> {
    /// `FQE` or `MB`.
    pub name: &'a str,
    /// Members' predictions on the BVFT queries.
    pub on_queries: &'a Predictions,
    /// Members' predictions on the initial-state queries.
    pub initial: &'a Predictions,
}

/// BVFT among every member and median of `methods` in an evaluation, with each
/// candidate's policy value from the initial-state queries' `weights` (each action's
/// probability) over `episodes`.
///
/// # Errors
/// If the candidates' values are not finite.
pub fn evaluation_report<C: ActionColumn>(
    queries: &BvftQueries<C>,
    data: &Dataset<C>,
    gamma: Scalar,
    methods: &[MethodCandidates<'_>],
    (weights, episodes): (&[Scalar], usize),
) -> Result<BvftReport> {
    let on: Vec<(&str, &Predictions)> = methods.iter().map(|m| (m.name, m.on_queries)).collect();
    let choice = bvft_choice(queries, data, gamma, &on)?;
    let value_of = |c: &Candidate| -> Scalar {
        let Some(m) = methods.iter().find(|m| m.name == c.method) else {
            return Scalar::NAN;
        };
        let at: Vec<Scalar> = match c.member {
            Some(k) => m.initial.member(k).collect(),
            None => query_medians(m.initial),
        };
        at.iter().zip(weights).map(|(q, w)| w * q).sum::<Scalar>() / episodes as Scalar
    };
    let candidates: Vec<CandidateScore> = choice
        .candidates
        .iter()
        .zip(&choice.selection.scores)
        .map(|(c, &score)| CandidateScore {
            name: c.name(),
            score,
            value: Some(value_of(c)),
            resolution: None,
        })
        .collect();
    let picked = &candidates[choice.selection.selected];
    Ok(BvftReport {
        transitions: queries.transitions(),
        selected: picked.name.clone(),
        value: picked.value.unwrap_or(Scalar::NAN),
        candidates,
    })
}
