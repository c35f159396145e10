//! Whether a continuous policy's actions at logged states lie where the log holds
//! actions, read by density rather than by per-dimension range (docs/evaluate.md,
//! "Warnings"). At a checked logged state the log's actions at its
//! [`NEIGHBOURS`] nearest other logged states (features scaled by the log's standard
//! deviations) are a local sample of the behavior policy's actions there. The policy's
//! action is *outside* when it is farther from all of them than the
//! [`REFERENCE_QUANTILE`] quantile of the same distance for the logged action itself;
//! so a policy that acts as the behavior did is outside at about 5% of the states,
//! whatever the task.

use crate::Scalar;
use crate::parallel;
use crate::states::States;

/// Logged states whose actions stand for the behavior's actions at a state.
pub const NEIGHBOURS: usize = 10;
/// Quantile of the logged actions' own distances beyond which an action is outside.
pub const REFERENCE_QUANTILE: Scalar = 0.95;

/// How a policy's actions at checked logged states sit against the log's actions.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionSupport {
    /// Checked states.
    pub checked: usize,
    /// Checked states where the policy's action is outside.
    pub outside: usize,
    /// The distance (in the log's standard deviations) beyond which an action is outside.
    pub threshold: Scalar,
}

impl ActionSupport {
    /// Share of the checked states where the policy's action is outside.
    pub fn share(&self) -> Scalar {
        self.outside as Scalar / self.checked.max(1) as Scalar
    }
}

/// Per column of `m`, its standard deviation (1 where it is zero or not finite).
fn column_scales(m: &States) -> Vec<Scalar> {
    let (n, w) = (m.len().max(1) as Scalar, m.width());
    (0..w)
        .map(|j| {
            let mean = m.rows().map(|r| r[j]).sum::<Scalar>() / n;
            let var = m.rows().map(|r| (r[j] - mean).powi(2)).sum::<Scalar>() / n;
            let s = var.sqrt();
            if s.is_finite() && s > 0.0 { s } else { 1.0 }
        })
        .collect()
}

/// Squared distance between `a` and `b` with per-feature `scales`.
fn scaled_sq(a: &[Scalar], b: &[Scalar], scales: &[Scalar]) -> Scalar {
    a.iter()
        .zip(b)
        .zip(scales)
        .map(|((x, y), s)| ((x - y) / s).powi(2))
        .sum()
}

/// The `k` logged rows nearest to row `r` of `states` (itself excluded), nearest first
/// (ties by row).
fn nearest(states: &States, r: usize, k: usize, scales: &[Scalar]) -> Vec<usize> {
    nearest_to(states, states.row(r), Some(r), k, scales)
}

/// The `k` rows of `states` nearest to `point` (row `skip` excluded), nearest first (ties
/// by row).
fn nearest_to(
    states: &States,
    point: &[Scalar],
    skip: Option<usize>,
    k: usize,
    scales: &[Scalar],
) -> Vec<usize> {
    let mut best: Vec<(Scalar, usize)> = Vec::with_capacity(k + 1);
    for (j, s) in states.rows().enumerate() {
        if Some(j) == skip {
            continue;
        }
        let d = scaled_sq(point, s, scales);
        if best.len() == k && d >= best[k - 1].0 {
            continue;
        }
        let at = best.partition_point(|&(e, _)| e <= d);
        best.insert(at, (d, j));
        best.truncate(k);
    }
    best.into_iter().map(|(_, j)| j).collect()
}

/// The distance beyond which an action is outside: the [`REFERENCE_QUANTILE`] quantile
/// (nearest rank) of the logged actions' own distances.
fn threshold_of(mut reference: Vec<Scalar>) -> Scalar {
    reference.sort_by(Scalar::total_cmp);
    let at = ((reference.len() - 1) as Scalar * REFERENCE_QUANTILE).round() as usize;
    reference[at]
}

/// Distance from `a` to the nearest of the `logged` actions of rows `near`.
fn min_dist(a: &[Scalar], logged: &States, near: &[usize], scales: &[Scalar]) -> Scalar {
    near.iter()
        .map(|&j| scaled_sq(a, logged.row(j), scales))
        .fold(Scalar::INFINITY, Scalar::min)
        .sqrt()
}

/// The policy's `actions` (one per row of `rows`, in order) against the log's actions
/// near each checked logged state `rows[i]` of `states` (the log's states, `logged` its
/// actions). `None` when the log has too few rows to hold `NEIGHBOURS` others.
pub fn action_support(
    states: &States,
    logged: &States,
    rows: &[usize],
    actions: &States,
) -> Option<ActionSupport> {
    if states.len() <= NEIGHBOURS || rows.is_empty() {
        return None;
    }
    let (s_scale, a_scale) = (column_scales(states), column_scales(logged));
    // Per checked state: (the logged action's distance, the policy's distance).
    let pairs: Vec<(Scalar, Scalar)> = parallel::map_range(rows.len(), |i| {
        let near = nearest(states, rows[i], NEIGHBOURS, &s_scale);
        (
            min_dist(logged.row(rows[i]), logged, &near, &a_scale),
            min_dist(actions.row(i), logged, &near, &a_scale),
        )
    });
    let threshold = threshold_of(pairs.iter().map(|p| p.0).collect());
    Some(ActionSupport {
        checked: rows.len(),
        outside: pairs.iter().filter(|p| p.1 > threshold).count(),
        threshold,
    })
}

/// Rollout states the state-support check keeps per rollout of the task's horizon
/// ([`visit_every`]).
pub const VISITS_PER_ROLLOUT: usize = 16;
/// The most logged states and rollout states the state-support check reads (evenly
/// spaced among them).
pub const STATE_CHECK_ROWS: usize = 2000;

/// Steps between the rollout states the state-support check keeps, for a task of
/// `horizon` steps: about [`VISITS_PER_ROLLOUT`] per rollout that lasts the horizon.
pub fn visit_every(horizon: usize) -> usize {
    (horizon / VISITS_PER_ROLLOUT).max(1)
}

/// How the model rollouts' states sit against the log's states (docs/method.md §7,
/// "Rollout states against the log's").
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StateSupport {
    /// Rollout states checked.
    pub checked: usize,
    /// Rollout states farther from every logged state than the threshold.
    pub outside: usize,
    /// The distance (in the log's standard deviations) beyond which a state is outside.
    pub threshold: Scalar,
}

impl StateSupport {
    /// Share of the checked rollout states that are outside.
    pub fn share(&self) -> Scalar {
        self.outside as Scalar / self.checked.max(1) as Scalar
    }
}

/// At most `cap` of `len` rows, evenly spaced (every row when there are fewer).
pub(super) fn spaced(len: usize, cap: usize) -> Vec<usize> {
    let n = len.min(cap);
    (0..n).map(|i| i * len / n).collect()
}

/// Distance from `point` to the nearest row of `states` that `skip` does not exclude.
fn nearest_distance(
    states: &States,
    point: &[Scalar],
    scales: &[Scalar],
    skip: impl Fn(usize) -> bool,
) -> Scalar {
    states
        .rows()
        .enumerate()
        .filter(|&(j, _)| !skip(j))
        .map(|(_, s)| scaled_sq(point, s, scales))
        .fold(Scalar::INFINITY, Scalar::min)
        .sqrt()
}

/// What the model rollouts' states are measured against: the log's feature scales and the
/// distance beyond which a state is outside. A rollout state is *outside* when it lies
/// farther from every logged state than the [`REFERENCE_QUANTILE`] quantile of a logged
/// state's distance to the nearest state of *another* episode (a rollout state belongs to
/// no logged episode, so a state's own episode, whose neighbouring steps lie close by
/// construction, is no yardstick). Features are scaled by the log's standard deviations;
/// at most [`STATE_CHECK_ROWS`] logged and rollout states, evenly spaced. The same for
/// every candidate, so built once per log.
#[derive(Clone, Debug, PartialEq)]
pub struct StateReference {
    scales: Vec<Scalar>,
    threshold: Scalar,
}

impl StateReference {
    /// The reference of the log's `states` (their `episode` ids alongside); `None` for a
    /// log of one episode.
    pub fn new(states: &States, episode: &[usize]) -> Option<Self> {
        let episodes_differ = episode
            .first()
            .is_some_and(|e| episode.iter().any(|f| f != e));
        if !episodes_differ {
            return None;
        }
        let scales = column_scales(states);
        let rows = spaced(states.len(), STATE_CHECK_ROWS);
        let reference = parallel::map_range(rows.len(), |i| {
            let own = episode[rows[i]];
            nearest_distance(states, states.row(rows[i]), &scales, |j| episode[j] == own)
        });
        Some(StateReference {
            scales,
            threshold: threshold_of(reference),
        })
    }

    /// The `visited` rollout states against the log's `states` (the ones this reference
    /// was built from); `None` without rollout states.
    pub fn support(&self, states: &States, visited: &States) -> Option<StateSupport> {
        if visited.is_empty() || visited.width() != states.width() {
            return None;
        }
        let checked = spaced(visited.len(), STATE_CHECK_ROWS);
        let outside = parallel::map_range(checked.len(), |i| {
            nearest_distance(states, visited.row(checked[i]), &self.scales, |_| false)
                > self.threshold
        });
        Some(StateSupport {
            checked: checked.len(),
            outside: outside.into_iter().filter(|&o| o).count(),
            threshold: self.threshold,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn state_support(states: &States, episode: &[usize], visited: &States) -> Option<StateSupport> {
        StateReference::new(states, episode)?.support(states, visited)
    }

    /// A log on a line: states x in [0, 1], actions x + N(0, 0.1)-ish uniform noise.
    fn log(n: usize) -> (States, States) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (mut s, mut a) = (States::new(1), States::new(1));
        for i in 0..n {
            let x = i as Scalar / n as Scalar;
            s.push(&[x]);
            a.push(&[x + 0.2 * (rng.random::<Scalar>() - 0.5)]);
        }
        (s, a)
    }

    #[test]
    fn rollout_states_beyond_the_logged_episodes_are_outside() {
        // Ten episodes along the line [0, 1], each at its own offset.
        let mut states = States::new(1);
        let mut episode = Vec::new();
        for e in 0..10 {
            for t in 0..100 {
                states.push(&[t as Scalar / 100.0 + e as Scalar * 0.001]);
                episode.push(e);
            }
        }
        let on = |xs: &[Scalar]| {
            States::from_rows(1, &xs.iter().map(|&x| [x]).collect::<Vec<_>>()).unwrap()
        };
        let inside: Vec<Scalar> = (0..200).map(|i| i as Scalar / 200.0).collect();
        let s = state_support(&states, &episode, &on(&inside)).unwrap();
        assert_eq!(s.outside, 0, "{s:?}");
        // Half the rollout states beyond the logged range.
        let half: Vec<Scalar> = (0..200).map(|i| i as Scalar / 100.0).collect();
        let s = state_support(&states, &episode, &on(&half)).unwrap();
        assert!((s.share() - 0.5).abs() < 0.05, "{s:?}");
        // One episode: no other episode to measure against.
        assert!(state_support(&states.select(&[0, 1, 2]), &[0, 0, 0], &on(&half)).is_none());
    }

    #[test]
    fn nearest_is_the_naive_sort() {
        let (s, _) = log(50);
        let scales = column_scales(&s);
        let mut naive: Vec<(Scalar, usize)> = (0..50)
            .filter(|&j| j != 20)
            .map(|j| (scaled_sq(s.row(20), s.row(j), &scales), j))
            .collect();
        naive.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let want: Vec<usize> = naive.iter().take(NEIGHBOURS).map(|p| p.1).collect();
        assert_eq!(nearest(&s, 20, NEIGHBOURS, &scales), want);
    }

    #[test]
    fn the_behavior_is_inside_and_an_action_beyond_the_local_ones_is_outside() {
        let (s, a) = log(2000);
        let rows: Vec<usize> = (0..2000).step_by(4).collect();
        // The behavior's own mean: inside nearly everywhere.
        let mean =
            States::from_rows(1, &rows.iter().map(|&r| [s.row(r)[0]]).collect::<Vec<_>>()).unwrap();
        let inside = action_support(&s, &a, &rows, &mean).unwrap();
        assert!(inside.share() < 0.05, "{inside:?}");
        // Within the logged actions' overall range, but far from the actions logged at
        // each state: x + 0.5 is inside [min a, max a] for most x, yet outside here.
        let shifted = States::from_rows(
            1,
            &rows
                .iter()
                .map(|&r| [s.row(r)[0] + 0.5])
                .collect::<Vec<_>>(),
        )
        .unwrap();
        let outside = action_support(&s, &a, &rows, &shifted).unwrap();
        assert!(outside.share() > 0.95, "{outside:?}");
    }
}
