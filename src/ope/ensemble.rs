//! Seeded ensembles (docs/method.md §8): N members per method, fitted in parallel, each
//! member's stream derived from the master seed and its identity, so members (and their
//! predictions) are byte-identical whatever the thread count.

use serde::{Deserialize, Serialize};

use super::fqe::FqeRule;
use super::fqe::{self, FqeConfig, FqeData, FqeMember};
use super::mbe::{
    self, MbeConfig, MbeMember, MemberFit, ModelPath, ModelStreams, RolloutDiagnostics,
    RolloutRequest, shared_rollouts,
};
use crate::checked::Checked;
use crate::data::{ActionColumn, Dataset};
use crate::env::{ActionSpace, Task};
use crate::nn::{Float, Predictor};
use crate::parallel;
use crate::predictions::Predictions;
use crate::scaling::FeatureScaler;
use crate::seed::{Rng, Streams, stream};
use crate::states::{Queries, QueryColumn, States};
use crate::{Error, Result};

/// An FQE ensemble for one (behavior data, evaluation policy) pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct FqeEnsemble<T: Float = f64> {
    /// Input scaling of the environment.
    pub scaler: FeatureScaler,
    /// The fitted members, in member order.
    pub members: Vec<FqeMember<T>>,
}

/// Splits logged data for FQE (docs/method.md §5): the last `val_episodes` episode ids are the
/// validation set, the rest the training set.
///
/// # Errors
/// If the data are empty or `val_episodes` leaves no training or no validation episode.
pub fn fqe_split<A: ActionColumn>(
    data: &Dataset<A>,
    val_episodes: usize,
) -> Result<(Dataset<A>, Dataset<A>)> {
    let max = data
        .episode
        .iter()
        .copied()
        .max()
        .ok_or_else(|| Error::input("FQE data", "is empty"))?;
    let count = data.episode_count();
    if val_episodes == 0 || val_episodes >= count {
        return Err(Error::config(
            "fqe.val_episodes",
            format!(
                "{val_episodes} validation episodes out of {count}: need at least 1 and fewer than all"
            ),
        ));
    }
    let first_val = max + 1 - val_episodes;
    Ok((
        data.episodes_where(|e| e < first_val),
        data.episodes_where(|e| e >= first_val),
    ))
}

/// What makes an ensemble's members differ (docs/method.md §8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Perturbation {
    /// Only the random stream (initialization and batch order), as in the paper.
    #[cfg_attr(
        feature = "cli",
        value(help = "members differ by their random initialization alone (the paper's)")
    )]
    #[default]
    Init,
    /// The random stream and an episode-level bootstrap resample of the training split,
    /// drawn from the member's own stream `"<member identity>/bootstrap"`.
    #[cfg_attr(
        feature = "cli",
        value(help = "each member also fits its own bootstrap resample of the episodes")
    )]
    Bootstrap,
}

impl Perturbation {
    /// The name used in configurations, directories and reports.
    pub fn name(self) -> &'static str {
        match self {
            Perturbation::Init => "init",
            Perturbation::Bootstrap => "bootstrap",
        }
    }

    /// Whether this is the paper's perturbation (the default).
    pub fn is_init(&self) -> bool {
        *self == Perturbation::Init
    }

    /// Member `k`'s training data: `train` itself, or its bootstrap resample drawn from
    /// the stream `(master, "<member identity>/bootstrap")`.
    pub fn member_data<'a, A: ActionColumn>(
        self,
        train: &'a Dataset<A>,
        (master, identity, k): (u64, &str, usize),
    ) -> std::borrow::Cow<'a, Dataset<A>> {
        match self {
            Perturbation::Init => std::borrow::Cow::Borrowed(train),
            Perturbation::Bootstrap => {
                let id = format!("{}/bootstrap", member_identity(identity, k));
                std::borrow::Cow::Owned(train.resample_episodes(&mut stream(master, &id)))
            }
        }
    }
}

impl std::fmt::Display for Perturbation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The identity of member `k` of the ensemble `identity`: its seed stream is
/// `(master, member_identity(identity, k))`. Fitting members one at a time with this
/// identity gives exactly the members of a whole-ensemble fit.
pub fn member_identity(identity: &str, k: usize) -> String {
    format!("{identity}/member{k}")
}

fn check_members(members: usize) -> Result<()> {
    if members < 2 {
        return Err(Error::config(
            "members",
            "an ensemble needs at least 2 members",
        ));
    }
    Ok(())
}

/// Fits `members` members in parallel; member `k` gets the stream
/// `(master, "<identity>/member<k>")` and that identity for its errors.
fn fit_members<M: Send>(
    members: usize,
    master: u64,
    identity: &str,
    fit: impl Fn(&mut Rng, &str) -> Result<M> + Sync,
) -> Result<Vec<M>> {
    check_members(members)?;
    let fitted: Vec<Result<M>> = parallel::map_range(members, |k| {
        let id = member_identity(identity, k);
        fit(&mut stream(master, &id), &id)
    });
    fitted.into_iter().collect()
}

/// What every member of one FQE fit shares: the data in the networks' precision `T`, the
/// checked configuration, and the ensemble's seed and identity (member `k`'s stream is
/// `(seed, "<identity>/member<k>")`, which also names it in errors).
#[derive(Clone, Copy, Debug)]
pub struct FqeFit<'a, T: Float = f64> {
    /// Training transitions.
    pub train: &'a FqeData<T>,
    /// Validation transitions (the TD checks).
    pub val: &'a FqeData<T>,
    /// The checked configuration.
    pub config: &'a Checked<FqeConfig>,
    /// The master seed.
    pub seed: u64,
    /// The ensemble's identity.
    pub identity: &'a str,
}

impl<T: Float> FqeEnsemble<T> {
    /// Fits `members` members in parallel, scaling queries with `scaler` when predicting.
    ///
    /// # Errors
    /// If `members < 2` or a member's fit fails (see [`fqe::fit_rules`]).
    pub fn fit(fit: &FqeFit<'_, T>, scaler: &FeatureScaler, members: usize) -> Result<Self> {
        Ok(FqeEnsemble {
            scaler: scaler.clone(),
            members: fit_members(members, fit.seed, fit.identity, |rng, id| {
                fqe::fit((fit.train, fit.val), fit.config, rng, id)
            })?,
        })
    }

    /// Fits member `k` alone, exactly as [`fit`](Self::fit) would (so a run can save
    /// and resume member by member).
    ///
    /// # Errors
    /// As [`fqe::fit_rules`].
    pub fn fit_member(fit: &FqeFit<'_, T>, k: usize) -> Result<FqeMember<T>> {
        let id = member_identity(fit.identity, k);
        fqe::fit(
            (fit.train, fit.val),
            fit.config,
            &mut stream(fit.seed, &id),
            &id,
        )
    }

    /// Fits member `k` once per stopping rule along one training run
    /// ([`fqe::fit_rules`]): entry `r` is exactly what [`fit_member`](Self::fit_member)
    /// gives with `rules[r]`.
    ///
    /// # Errors
    /// As [`fqe::fit_rules`].
    pub fn fit_member_rules(
        fit: &FqeFit<'_, T>,
        rules: &[FqeRule],
        k: usize,
    ) -> Result<Vec<FqeMember<T>>> {
        let id = member_identity(fit.identity, k);
        fqe::fit_rules(
            (fit.train, fit.val),
            fit.config,
            rules,
            &mut stream(fit.seed, &id),
            &id,
        )
    }

    /// An ensemble of members fitted separately.
    ///
    /// # Errors
    /// If there are fewer than two members.
    pub fn from_members(scaler: FeatureScaler, members: Vec<FqeMember<T>>) -> Result<Self> {
        check_members(members.len())?;
        Ok(FqeEnsemble { scaler, members })
    }

    /// Every member's `Q(s_i, a_i)`: a `members x queries` matrix (a member that reads
    /// the step reads every query at step 0, a fresh start; [`FqeMember::q`]).
    ///
    /// # Errors
    /// If the queries do not fit the members' networks.
    pub fn predict(&self, queries: Queries<'_>) -> Result<Predictions> {
        self.predict_at(queries, None)
    }

    /// [`predict`](Self::predict) with query `i` at step `at[i]` for members that read
    /// the step (docs/method.md §14.24).
    ///
    /// # Errors
    /// If the queries do not fit the members' networks or `at` holds another count.
    pub fn predict_at(&self, queries: Queries<'_>, at: Option<&[usize]>) -> Result<Predictions> {
        let mut pred = Predictor::<T>::new();
        let mut out = Predictions::zeros(self.members.len(), queries.len());
        for (k, m) in self.members.iter().enumerate() {
            let q = m.q(&self.scaler, queries, at, &mut pred)?;
            out.set_member(k, &q);
        }
        Ok(out)
    }

    /// Every member's `Q(s_i, a_i)` for queries of either action kind in `space`:
    /// [`predict`](Self::predict) for indices, [`FqeMember::q_continuous`] for vectors.
    ///
    /// # Errors
    /// If the queries' kind is not `space`'s, or they do not fit the members' networks.
    pub fn predict_in<C: QueryColumn>(
        &self,
        queries: Queries<'_, C>,
        space: &ActionSpace,
    ) -> Result<Predictions> {
        self.predict_in_at(queries, space, None)
    }

    /// [`predict_in`](Self::predict_in) with query `i` at step `at[i]` for members that
    /// read the step (docs/method.md §14.24).
    ///
    /// # Errors
    /// As [`predict_in`](Self::predict_in), or if `at` holds another count.
    pub fn predict_in_at<C: QueryColumn>(
        &self,
        queries: Queries<'_, C>,
        space: &ActionSpace,
        at: Option<&[usize]>,
    ) -> Result<Predictions> {
        if let Some(actions) = C::indices(queries.actions) {
            return self.predict_at(Queries::new(queries.states, actions)?, at);
        }
        let (Some(actions), Some(bounds)) = (C::vectors(queries.actions), space.as_box()) else {
            return Err(Error::input(
                "FQE queries",
                format!("the queries' actions are not of the task's kind ({space})"),
            ));
        };
        let mut pred = Predictor::<T>::new();
        let mut out = Predictions::zeros(self.members.len(), queries.len());
        for (k, m) in self.members.iter().enumerate() {
            let inputs = (bounds, queries.states, actions);
            let q = m.q_continuous(&self.scaler, inputs, at, &mut pred)?;
            out.set_member(k, &q);
        }
        Ok(out)
    }
}

/// A model-based ensemble for one behavior data set, shared by its evaluation policies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct MbeEnsemble<T: Float = f64> {
    /// The fitted members, in member order.
    pub members: Vec<MbeMember<T>>,
}

/// Member predictions of a model-based ensemble with its rollout diagnostics.
#[derive(Clone, Debug, PartialEq)]
pub struct MbePredictions<C: ActionColumn = Vec<usize>> {
    /// `members x queries` rollout returns.
    pub q: Predictions,
    /// Per member: clamped-reward share, horizon endings, bonuses without termination,
    /// rollout length.
    pub diagnostics: Vec<RolloutDiagnostics>,
    /// Per member, per query: the recorded first rollout steps (empty unless asked for).
    pub paths: Vec<Vec<ModelPath<C>>>,
    /// Per member, per query: the steps its rollout took (0 for a terminal query state).
    pub steps: Vec<Vec<usize>>,
    /// Per member: its rollouts' states every [`RolloutRequest::visit_every`] steps
    /// (empty unless asked for).
    pub visited: Vec<States>,
}

/// What every member of one model-based fit shares: the data, the task, the checked
/// configuration, and the ensemble's seed and identity (member `k`'s stream is
/// `(seed, "<identity>/member<k>")`, which also names it in errors).
pub struct MbeFit<'a, A: ActionColumn = Vec<usize>> {
    /// Training transitions.
    pub train: &'a Dataset<A>,
    /// Validation transitions (early stopping).
    pub val: &'a Dataset<A>,
    /// What is known of the task.
    pub task: &'a dyn Task,
    /// The checked configuration (its reward model is the one fitted).
    pub config: &'a Checked<MbeConfig>,
    /// The master seed.
    pub seed: u64,
    /// The ensemble's identity.
    pub identity: &'a str,
}

impl<A: ActionColumn> Clone for MbeFit<'_, A> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<A: ActionColumn> Copy for MbeFit<'_, A> {}

impl<A: ActionColumn> std::fmt::Debug for MbeFit<'_, A> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MbeFit")
            .field("train", &self.train.len())
            .field("val", &self.val.len())
            .field("config", self.config)
            .field("seed", &self.seed)
            .field("identity", &self.identity)
            .finish_non_exhaustive()
    }
}

impl<A: ActionColumn> MbeFit<'_, A> {
    /// `f` of member `k`'s [`MemberFit`]: its streams drawn from `(seed,
    /// "<identity>/member<k>")` as [`MbeEnsemble::fit_member_in`] draws them, its identity
    /// as its name. Fitting each of its networks under it gives that member's networks.
    pub fn with_member<R>(&self, k: usize, f: impl FnOnce(&MemberFit<'_, A>) -> R) -> R {
        let id = member_identity(self.identity, k);
        f(&MemberFit {
            train: self.train,
            val: self.val,
            task: self.task,
            config: self.config,
            streams: ModelStreams::draw(&mut stream(self.seed, &id)),
            name: &id,
        })
    }

    /// Member `k`'s fit: its streams drawn from its own stream, its identity as its name.
    fn member<T: Float>(&self, rng: &mut Rng, id: &str) -> Result<MbeMember<T>> {
        mbe::fit(&MemberFit {
            train: self.train,
            val: self.val,
            task: self.task,
            config: self.config,
            streams: ModelStreams::draw(rng),
            name: id,
        })
    }
}

impl MbeEnsemble<f64> {
    /// An `f64` ensemble's [`fit_in`](MbeEnsemble::fit_in).
    ///
    /// # Errors
    /// As [`fit_in`](MbeEnsemble::fit_in).
    pub fn fit(fit: &MbeFit<'_>, members: usize) -> Result<Self> {
        Self::fit_in(fit, members)
    }

    /// An `f64` ensemble's [`fit_member_in`](MbeEnsemble::fit_member_in).
    ///
    /// # Errors
    /// As [`fit_member_in`](MbeEnsemble::fit_member_in).
    pub fn fit_member(fit: &MbeFit<'_>, k: usize) -> Result<MbeMember<f64>> {
        Self::fit_member_in(fit, k)
    }
}

impl<T: Float> MbeEnsemble<T> {
    /// Fits `members` members in parallel, their networks in precision `T`.
    ///
    /// # Errors
    /// If `members < 2` or a member's fit fails.
    pub fn fit_in(fit: &MbeFit<'_>, members: usize) -> Result<Self> {
        Ok(MbeEnsemble {
            members: fit_members(members, fit.seed, fit.identity, |rng, id| {
                fit.member(rng, id)
            })?,
        })
    }

    /// Fits member `k` alone, exactly as [`fit_in`](Self::fit_in) would.
    ///
    /// # Errors
    /// If the member's fit fails.
    pub fn fit_member_in(fit: &MbeFit<'_>, k: usize) -> Result<MbeMember<T>> {
        let id = member_identity(fit.identity, k);
        fit.member(&mut stream(fit.seed, &id), &id)
    }

    /// An ensemble of members fitted separately.
    ///
    /// # Errors
    /// If there are fewer than two members.
    pub fn from_members(members: Vec<MbeMember<T>>) -> Result<Self> {
        check_members(members.len())?;
        Ok(MbeEnsemble { members })
    }

    /// Whether every member predicts exactly as `other`'s member of the same index: the
    /// same transition model and the same constant reward (as both reward models are on a
    /// task whose every reward is -1). Such ensembles give the same predictions.
    pub fn predicts_like(&self, other: &MbeEnsemble<T>) -> bool {
        self.members.len() == other.members.len()
            && self.members.iter().zip(&other.members).all(|(a, b)| {
                a.transition == b.transition
                    && a.ends == b.ends
                    && a.reward.constant().is_some()
                    && a.reward.constant() == b.reward.constant()
            })
    }

    /// Whether member `k` of every ensemble in `variants` has the same transition model
    /// and termination rule as this ensemble's member `k` (the ensembles differ at most in
    /// their reward models), so that they can roll out together ([`predict_shared`](Self::predict_shared)).
    pub fn shares_transitions(&self, variants: &[&MbeEnsemble<T>]) -> bool {
        variants.iter().all(|v| {
            v.members.len() == self.members.len()
                && v.members
                    .iter()
                    .zip(&self.members)
                    .all(|(a, b)| a.transition == b.transition && a.ends == b.ends)
        })
    }

    /// Every member's `Q_MB(s_i, a_i)` for the request (members in parallel; member `k`
    /// draws from the streams `"<label>/member<k>"`), recording `request.record` steps of
    /// each rollout ([`MbePredictions::paths`]).
    ///
    /// # Errors
    /// If a model fails or the queries do not fit the task.
    pub fn predict<C: ActionColumn>(
        &self,
        request: &RolloutRequest<'_, C>,
    ) -> Result<MbePredictions<C>> {
        let mut one = self.predict_shared(&[], request)?;
        // Invariant: predict_shared returns one result per ensemble, and it got one.
        Ok(one.pop().expect("one ensemble in, one prediction set out"))
    }

    /// [`predict`](Self::predict) for this ensemble and each of `variants` (the same
    /// members under other reward models; see [`shares_transitions`](Self::shares_transitions)),
    /// in that order, rolling each member position out once for all of them
    /// ([`shared_rollouts`]). Each result is bit for bit
    /// that ensemble's own [`predict`](Self::predict).
    ///
    /// # Errors
    /// If a variant's transition models differ from this ensemble's, or a model fails.
    pub fn predict_shared<C: ActionColumn>(
        &self,
        variants: &[&MbeEnsemble<T>],
        request: &RolloutRequest<'_, C>,
    ) -> Result<Vec<MbePredictions<C>>> {
        if !self.shares_transitions(variants) {
            return Err(Error::input(
                "shared model predictions",
                "every ensemble needs the same transition models, member by member",
            ));
        }
        let ensembles: Vec<&MbeEnsemble<T>> = std::iter::once(self)
            .chain(variants.iter().copied())
            .collect();
        let per = parallel::try_map_range(self.members.len(), |k| {
            let label = request.streams.sub_label(&format!("member{k}"));
            let members: Vec<&MbeMember<T>> = ensembles.iter().map(|e| &e.members[k]).collect();
            shared_rollouts(
                &members,
                &RolloutRequest {
                    streams: Streams::new(request.streams.seed, &label),
                    ..*request
                },
            )
        })?;
        let mut out: Vec<MbePredictions<C>> = ensembles
            .iter()
            .map(|_| MbePredictions {
                q: Predictions::zeros(self.members.len(), request.queries.len()),
                diagnostics: Vec::with_capacity(self.members.len()),
                paths: Vec::with_capacity(if request.record > 0 { per.len() } else { 0 }),
                steps: Vec::with_capacity(per.len()),
                visited: Vec::with_capacity(per.len()),
            })
            .collect();
        for (k, member) in per.into_iter().enumerate() {
            for (set, r) in out.iter_mut().zip(member) {
                set.q.set_member(k, &r.q);
                set.diagnostics.push(r.diagnostics());
                set.steps.push(r.steps.clone());
                set.visited.push(r.visited);
                if request.record > 0 {
                    set.paths.push(r.paths);
                }
            }
        }
        Ok(out)
    }
}

#[cfg(feature = "json")]
impl<T: Float> FqeEnsemble<T> {
    /// Writes the fitted ensemble to `path` (JSON, atomically), so a long run can resume
    /// without refitting; [`load`](Self::load) restores it bit-exactly.
    ///
    /// # Errors
    /// If the file cannot be written.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        crate::artifact::save_json(path, self)
    }

    /// Reads an ensemble written by [`save`](Self::save).
    ///
    /// # Errors
    /// If the file cannot be read or parsed.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        crate::artifact::load_json(path)
    }
}

#[cfg(feature = "json")]
impl<T: Float> MbeEnsemble<T> {
    /// Writes the fitted ensemble to `path` (JSON, atomically); see [`FqeEnsemble::save`].
    ///
    /// # Errors
    /// If the file cannot be written.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        crate::artifact::save_json(path, self)
    }

    /// Reads an ensemble written by [`save`](Self::save).
    ///
    /// # Errors
    /// If the file cannot be read or parsed.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        crate::artifact::load_json(path)
    }
}
