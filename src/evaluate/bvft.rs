//! BVFT in an evaluation (docs/method.md §16): which one of the fitted candidates (every
//! FQE and model-based member, and both ensembles' medians) the logged transitions
//! support best, and that candidate's policy value, beside the combinations. The
//! candidates are scored on [`crate::estimate::BvftQueries`], a seeded subsample of the
//! log's transitions.

use serde::{Deserialize, Serialize};

use crate::combine::stats::query_medians;
use crate::data::Dataset;
use crate::estimate::{BvftQueries, bvft_choice};
use crate::predictions::Predictions;
use crate::{Result, Scalar};

/// BVFT's choice in an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BvftReport {
    /// Transitions of the subsample the candidates were scored on.
    pub transitions: usize,
    /// The selected candidate, e.g. `FQE member 2` or `MB median`.
    pub selected: String,
    /// Its policy value at the log's initial states.
    pub value: Scalar,
    /// Every candidate with its score (lower is better) and value.
    pub candidates: Vec<BvftCandidate>,
}

/// One candidate of an evaluation's BVFT.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BvftCandidate {
    /// Its name.
    pub name: String,
    /// Its BVFT score.
    pub score: Scalar,
    /// Its policy value at the log's initial states.
    pub value: Scalar,
}

/// A method's predictions on the subsample's queries and at the initial-state queries.
pub(super) struct MethodCandidates<'a> {
    /// `FQE` or `MB`.
    pub(super) name: &'a str,
    /// Members' predictions on the BVFT queries.
    pub(super) on_queries: &'a Predictions,
    /// Members' predictions on the initial-state queries.
    pub(super) initial: &'a Predictions,
}

/// BVFT among every member and median of `methods`, with each candidate's policy value
/// from the initial-state queries' `weights` over `episodes`.
///
/// # Errors
/// If the candidates' values are not finite.
pub(super) fn select(
    queries: &BvftQueries,
    data: &Dataset,
    gamma: Scalar,
    methods: &[MethodCandidates<'_>],
    (weights, episodes): (&[Scalar], usize),
) -> Result<BvftReport> {
    let on: Vec<&Predictions> = methods.iter().map(|m| m.on_queries).collect();
    let choice = bvft_choice(queries, data, gamma, &on)?;
    let medians: Vec<Vec<Scalar>> = methods.iter().map(|m| query_medians(m.initial)).collect();
    let candidates: Vec<BvftCandidate> = choice
        .candidates
        .iter()
        .zip(&choice.selection.scores)
        .map(|(c, &score)| {
            let m = &methods[c.method];
            let at = |i: usize| match c.member {
                Some(k) => m.initial.get(k, i),
                None => medians[c.method][i],
            };
            let value = (0..m.initial.queries())
                .map(|i| weights[i] * at(i))
                .sum::<Scalar>()
                / episodes as Scalar;
            let name = c.name(m.name);
            BvftCandidate { name, score, value }
        })
        .collect();
    let picked = &candidates[choice.selection.selected];
    Ok(BvftReport {
        transitions: queries.transitions(),
        selected: picked.name.clone(),
        value: picked.value,
        candidates,
    })
}
