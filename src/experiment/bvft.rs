//! BVFT in the reproduction (docs/method.md §16): per pair, which one of the fitted
//! candidates (every FQE and model-based member, and both ensembles' medians) the logged
//! transitions support best, chosen on one seeded subsample of the behavior data and
//! again on a second one to tell how stable the choice is; the chosen candidate's
//! estimates on the tuples are the `BVFT` row beside the combinations, a data-driven
//! counterpart to PICK.

use serde::{Deserialize, Serialize};

use crate::data::Dataset;
use crate::estimate::{BvftQueries, Candidate, Method, bvft_choice, query_medians};
use crate::ope::FittedFqe;
use crate::predictions::Predictions;
use crate::{Result, Scalar};

/// What BVFT chose for one pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BvftPick {
    /// Logged transitions in each subsample.
    pub transitions: usize,
    /// The candidate chosen on the first subsample (the one reported).
    pub selected: Candidate,
    /// The candidate chosen on the second subsample.
    pub selected_second: Candidate,
    /// Every candidate's score on the first subsample (lower is better), FQE's members
    /// then its median, then the model-based ones.
    pub scores: Vec<Scalar>,
}

impl BvftPick {
    /// Whether both subsamples chose the same candidate.
    pub fn stable(&self) -> bool {
        self.selected == self.selected_second
    }
}

/// A candidate's estimates from FQE's and the model-based method's member predictions
/// (`None` if it names a method or member they do not have).
pub fn candidate_estimates(
    c: &Candidate,
    fqe: &Predictions,
    mb: &Predictions,
) -> Option<Vec<Scalar>> {
    let p = match c.method.parse::<Method>().ok()? {
        Method::Fqe => fqe,
        Method::Mb => mb,
        _ => return None,
    };
    match c.member {
        None => Some(query_medians(p)),
        Some(k) if k < p.members() => Some(p.member(k).collect()),
        Some(_) => None,
    }
}

/// One pair's BVFT subsamples with the model-based members' values on their queries.
#[derive(Clone, Debug)]
pub struct PairBvftSets {
    /// The subsamples, first then second.
    pub queries: [BvftQueries; 2],
    /// The model-based members' predictions on each subsample's queries.
    pub mb: [Predictions; 2],
}

/// BVFT's choice on both subsamples among the FQE ensemble `fqe`'s members and the
/// model-based ones of `sets`, scored on `data`'s transitions with discount `gamma`.
///
/// # Errors
/// If a prediction fails or is not finite.
pub fn bvft_pick(
    sets: &PairBvftSets,
    fqe: &FittedFqe,
    data: &Dataset,
    gamma: Scalar,
) -> Result<BvftPick> {
    let mut choices = Vec::with_capacity(2);
    for (queries, mb) in sets.queries.iter().zip(&sets.mb) {
        let on_fqe = fqe.predict(queries.queries().queries())?;
        let methods = [(Method::Fqe.name(), &on_fqe), (Method::Mb.name(), mb)];
        choices.push(bvft_choice(queries, data, gamma, &methods)?);
    }
    Ok(BvftPick {
        transitions: sets.queries[0].transitions(),
        selected: choices[0].selected().clone(),
        selected_second: choices[1].selected().clone(),
        scores: choices[0].selection.scores.clone(),
    })
}
