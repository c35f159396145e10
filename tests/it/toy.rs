//! Both estimators on a deterministic toy whose Q is known in closed form, and their
//! save/load round trips.
//!
//! The walk: state `(x, t)`, `x` in [0, 11], `t` in [0, 20]. Action 1 moves `x` by 1,
//! action 0 by 0.5; every step pays -1; the episode ends when `x >= 10` (or at `t = 20`).
//! Starts are `x = k + 0.25`, so every crossing of 10 lands at 10.25 or 10.75: no knife
//! edge for a slightly-off model. The evaluation policy always pushes (action 1), so
//! `Q(x, a) = -(1 - gamma^n) / (1 - gamma)` with `n = 1 + ceil(10 - x - step(a))` steps
//! (`n = 1` once `x + step(a) >= 10`).

use faer::MatRef;
use rand::RngExt;
use ssw::Scalar;
use ssw::data::collect;
use ssw::env::{EnvId, Environment, Task};
use ssw::ope::{
    FqeConfig, FqeData, FqeEnsemble, MbeConfig, MbeEnsemble, RolloutRequest, StopRule, fqe_split,
    mbe_split,
};
use ssw::ope::{FqeFit, MbeFit};
use ssw::policy::{Policy, PolicyScratch, UniformRandom};
use ssw::seed::{Rng, Streams};
use ssw::states::QuerySet;

#[derive(Debug)]
struct Walk;

const LOWER: [Scalar; 2] = [0.0, 0.0];
const UPPER: [Scalar; 2] = [11.0, 20.0];

fn step_of(a: usize) -> Scalar {
    if a == 1 { 1.0 } else { 0.5 }
}

impl Task for Walk {
    fn name(&self) -> &str {
        "walk"
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn action_space(&self) -> &ssw::env::ActionSpace {
        static TWO: ssw::env::ActionSpace = ssw::env::ActionSpace::Discrete(2);
        &TWO
    }
    fn lower(&self) -> &[Scalar] {
        &LOWER
    }
    fn upper(&self) -> &[Scalar] {
        &UPPER
    }
    fn horizon(&self) -> usize {
        20
    }
    fn time_feature(&self) -> Option<usize> {
        Some(1)
    }

    fn is_goal(&self, s: &[Scalar]) -> bool {
        s[0] >= 10.0
    }
}

impl Environment for Walk {
    fn reset(&self, rng: &mut Rng, out: &mut [Scalar]) {
        out[0] = rng.random_range(0..10) as Scalar + 0.25;
        out[1] = 0.0;
    }

    fn step(&self, s: &[Scalar], a: usize, next: &mut [Scalar]) -> (Scalar, bool) {
        next[0] = s[0] + step_of(a); // at most 9.75 + 1 < 11: never clamped
        next[1] = s[1] + 1.0;
        (-1.0, self.is_terminal(next))
    }
}

/// Always action 1.
#[derive(Debug)]
struct Push;

impl Policy for Push {
    fn n_actions(&self) -> usize {
        2
    }
    fn act(
        &self,
        s: MatRef<'_, Scalar>,
        _: &mut [Rng],
        _: &mut PolicyScratch,
        out: &mut [usize],
    ) -> ssw::Result<()> {
        out[..s.nrows()].fill(1);
        Ok(())
    }
    fn is_deterministic(&self) -> bool {
        true
    }
    fn probabilities(
        &self,
        s: MatRef<'_, Scalar>,
        _: &mut PolicyScratch,
        out: &mut [Scalar],
    ) -> ssw::Result<()> {
        for i in 0..s.nrows() {
            out[2 * i] = 0.0;
            out[2 * i + 1] = 1.0;
        }
        Ok(())
    }
}

fn truth(x: Scalar, a: usize) -> Scalar {
    let after = x + step_of(a);
    let n = if after >= 10.0 {
        1
    } else {
        1 + (10.0 - after).ceil() as i32
    };
    -(1.0 - (0.99 as Scalar).powi(n)) / 0.01
}

fn queries() -> QuerySet {
    let mut q = QuerySet::new(2);
    for k in 0..10 {
        for a in 0..2 {
            q.push(&[k as Scalar + 0.25, 0.0], a);
        }
    }
    q
}

#[test]
fn both_estimators_recover_closed_form_q() {
    let data = collect(&Walk, &UniformRandom { n_actions: 2 }, 300, 1, "toy").unwrap();
    let qs = queries();
    let request = RolloutRequest {
        task: &Walk,
        policy: &Push as &dyn Policy,
        queries: qs.queries(),
        gamma: 0.99,
        streams: Streams::new(0, "toy/q"),
        record: 0,
        chunk: 0,
        visit_every: 0,
    };
    let dir = std::env::temp_dir().join(format!("ssw-toy-{}", std::process::id()));

    // FQE.
    let scaler = Walk.scaler().unwrap();
    let (train, val) = fqe_split(&data, 20).unwrap();
    let (train, val) = (
        FqeData::new(&train, &scaler, &Push).unwrap(),
        FqeData::new(&val, &scaler, &Push).unwrap(),
    );
    let cfg = FqeConfig {
        max_steps: 30_000,
        rule: StopRule::None,
        ..FqeConfig::default()
    };
    let fqe = FqeEnsemble::fit(
        &FqeFit {
            train: &train,
            val: &val,
            config: &cfg.check().unwrap(),
            seed: 1,
            identity: "toy/fqe",
        },
        &scaler,
        2,
    )
    .unwrap();
    let q_fqe = fqe.predict(qs.queries()).unwrap();

    // Model-based.
    let (mtrain, mval) = mbe_split(&data, 0.1, 1).unwrap();
    let mcfg = MbeConfig {
        max_steps: 4000,
        check_every: 500,
        ..MbeConfig::default()
    };
    let mbe = MbeEnsemble::fit(
        &MbeFit {
            train: &mtrain,
            val: &mval,
            task: &Walk,
            config: &mcfg.check().unwrap(),
            seed: 1,
            identity: "toy/mbe",
        },
        2,
    )
    .unwrap();
    let q_mb = mbe.predict(&request).unwrap();

    let (mut worst_fqe, mut worst_mb): (Scalar, Scalar) = (0.0, 0.0);
    for (i, s) in qs.states.rows().enumerate() {
        let t = truth(s[0], qs.actions[i]);
        for k in 0..2 {
            worst_fqe = worst_fqe.max((q_fqe.get(k, i) - t).abs());
            worst_mb = worst_mb.max((q_mb.q.get(k, i) - t).abs());
        }
    }
    eprintln!("toy: max |Q - Q*| FQE {worst_fqe:.4}, MB {worst_mb:.2e}");
    // Measured (`cargo test --test toy -- --nocapture`): FQE 0.22 at 30k steps (0.46 at
    // 10k, which the bound rejects; values are -1 to -10.5); MB 2e-14: every reward is
    // the data's only value, -1 (no reward net is fitted for a constant), and every
    // predicted crossing of x = 10 falls on the true step. (With the walk clamped at
    // x = 10 the crossing from 9.25 landed exactly on the threshold and the model took one
    // step too many.)
    assert!(worst_fqe < 0.4, "FQE {worst_fqe}");
    assert!(worst_mb < 1e-9, "MB {worst_mb}");
    assert!(
        mbe.members
            .iter()
            .all(|m| m.reward.constant() == Some(-1.0))
    );
    assert!(q_mb.diagnostics.iter().all(|d| d.clamped_share == 0.0));

    // Save and load: bit-exact, and the loaded ensembles predict the same.
    fqe.save(&dir.join("fqe.json")).unwrap();
    mbe.save(&dir.join("mbe.json")).unwrap();
    let fqe2 = FqeEnsemble::<f64>::load(&dir.join("fqe.json")).unwrap();
    let mbe2 = MbeEnsemble::<f64>::load(&dir.join("mbe.json")).unwrap();
    assert_eq!(fqe2, fqe);
    assert_eq!(mbe2, mbe);
    assert_eq!(fqe2.predict(qs.queries()).unwrap(), q_fqe);
    assert_eq!(mbe2.predict(&request).unwrap(), q_mb);
    std::fs::write(dir.join("bad.json"), "{\"scaler\": 3").unwrap();
    let e = FqeEnsemble::<f64>::load(&dir.join("bad.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.json"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
    let _ = EnvId::ALL;
}
