//! BVFT's inputs from fitted ensembles (docs/method.md §16): a seeded subsample of logged
//! transitions as queries (each `(s, a)`, then each next state with every action the
//! evaluated policy can take there), and the tournament among every member and median of
//! each method from their predictions on those queries. The reproduction and a user's
//! evaluation both build on it.

use crate::combine::stats::query_medians;
use crate::combine::{BvftConfig, BvftData, BvftSelection, bvft};
use crate::data::Dataset;
use crate::policy::{Policy, PolicyScratch};
use crate::predictions::Predictions;
use crate::seed::stream;
use crate::states::QuerySet;
use crate::{Result, Scalar};

/// The subsample's queries (see the [module documentation](self)).
#[derive(Clone, Debug, PartialEq)]
pub struct BvftQueries {
    /// Rows of the data in the subsample, ascending.
    rows: Vec<usize>,
    /// The transitions' `(s, a)`, then the next-state queries.
    queries: QuerySet,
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
        use rand::seq::SliceRandom;
        let mut rows: Vec<usize> = (0..data.len()).collect();
        rows.shuffle(&mut stream(seed, label));
        rows.truncate(n);
        rows.sort_unstable();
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
            if !data.done[i] {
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

    /// Every query, for the methods to predict on.
    pub fn queries(&self) -> &QuerySet {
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

/// Which member of which method a candidate is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Candidate {
    /// Index of the method.
    pub method: usize,
    /// Its member, or `None` for the method's median.
    pub member: Option<usize>,
}

impl Candidate {
    /// Its name given its method's, e.g. `FQE member 2` or `MB median`.
    pub fn name(&self, method: &str) -> String {
        candidate_name(method, self.member)
    }
}

/// The name of `method`'s `member`, or of its median for `None`: `FQE member 2`,
/// `MB median`.
pub fn candidate_name(method: &str, member: Option<usize>) -> String {
    match member {
        Some(k) => format!("{method} member {k}"),
        None => format!("{method} median"),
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
    pub fn selected(&self) -> Candidate {
        // Invariant: bvft() selects an index of its (non-empty) candidates.
        self.candidates[self.selection.selected]
    }
}

/// BVFT among every member and median of the methods whose member predictions on
/// `queries.queries()` are `methods`, scored on `data`'s sampled transitions.
///
/// # Errors
/// If a prediction is not finite or `gamma` is outside `[0, 1]`.
pub fn bvft_choice(
    queries: &BvftQueries,
    data: &Dataset,
    gamma: Scalar,
    methods: &[&Predictions],
) -> Result<BvftChoice> {
    let (mut q, mut next, mut candidates) = (Vec::new(), Vec::new(), Vec::new());
    for (m, p) in methods.iter().enumerate() {
        let medians = query_medians(p);
        for member in (0..p.members()).map(Some).chain([None]) {
            let (cq, cn) = queries.candidate(|i| member.map_or(medians[i], |k| p.get(k, i)));
            q.push(cq);
            next.push(cn);
            candidates.push(Candidate { method: m, member });
        }
    }
    let rewards: Vec<Scalar> = queries.rows.iter().map(|&i| data.rewards[i]).collect();
    let done: Vec<bool> = queries.rows.iter().map(|&i| data.done[i]).collect();
    let selection = bvft(
        &BvftData {
            q: &q,
            next_value: &next,
            rewards: &rewards,
            done: &done,
            gamma,
        },
        &BvftConfig::default().check()?,
    )?;
    Ok(BvftChoice {
        candidates,
        selection,
    })
}
