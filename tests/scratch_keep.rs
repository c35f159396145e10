use rand::RngExt;
use ssw::Scalar;
use ssw::data::{Dataset, Transition};
use ssw::ope::{FqeConfig, FqeData, FqeEnsemble, FqeFit, FqeRule, KeepRule, StopRule, fqe_split};
use ssw::policy::UniformRandom;
use ssw::scaling::FeatureScaler;
use ssw::states::{Queries, States};

fn noisy_chain(len: usize, episodes: usize, sigma: Scalar) -> Dataset {
    let mut rng = ssw::seed::stream(7, "noisy-chain");
    let mut noise = |r: &mut ssw::seed::Rng| -> Scalar { let u: Scalar = r.random(); let v: Scalar = r.random(); sigma * (-2.0 * (1.0 - u).ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos() };
    let mut d = Dataset::new(1);
    for e in 0..episodes {
        let mut obs = 0.0 + noise(&mut rng);
        for t in 0..len {
            let a = (e + t) % 2;
            let next = (t + 1) as Scalar + noise(&mut rng);
            d.push(Transition { episode: e, t, state: &[obs.clamp(-30.0, 130.0)], action: a, reward: -1.0, next_state: &[next.clamp(-30.0, 130.0)], done: t == len - 1 });
            obs = next;
        }
    }
    d
}

#[test]
fn scratch() {
    let len = 100;
    for (sigma, eps) in [(2.0, 40usize), (3.0, 40), (2.0, 100)] {
    let scaler = FeatureScaler::new(vec![-30.0], vec![130.0]).unwrap();
    let policy = UniformRandom { n_actions: 2 };
    let (train, val) = fqe_split(&noisy_chain(len, eps, sigma), 5).unwrap();
    let (train, val) = (FqeData::new(&train, &scaler, &policy).unwrap(), FqeData::new(&val, &scaler, &policy).unwrap());
    for steps in [40_000usize] {
    let cfg = FqeConfig { max_steps: steps, ..FqeConfig::default() };
    let fit = FqeFit { train: &train, val: &val, config: &cfg.check().unwrap(), seed: 3, identity: "long-chain" };
    let keeps = [KeepRule::RelativeTd, KeepRule::LowestTd, KeepRule::Last];
    let mut rules = vec![];
    for stop in [StopRule::Paper, StopRule::None] { for &keep in &keeps { rules.push(FqeRule{stop, keep}); } }
    let members: Vec<Vec<_>> = (0..2).map(|k| FqeEnsemble::fit_member_rules(&fit, &rules, k).unwrap()).collect();
    let states = States::from_flat(1, vec![0.0, 0.0]).unwrap();
    let start = Queries::new(&states, &[0, 1]).unwrap();
    let truth = -(1.0 - (0.99 as Scalar).powi(len as i32)) / 0.01;
    for (r, rule) in rules.iter().enumerate() {
        let ens = FqeEnsemble::from_members(scaler.clone(), members.iter().map(|m| m[r].clone()).collect()).unwrap();
        let q = ens.predict(start).unwrap();
        let mean = (0..2).flat_map(|k| (0..2).map(move |i| (k, i))).map(|(k, i)| q.get(k, i)).sum::<Scalar>() / 4.0;
        eprintln!("s{sigma} e{eps} {:?} {}: {:.2} (truth {:.2}) err {:.3} stopped {:?} kept {:?}", rule.stop, rule.keep, mean, truth, ((mean-truth)/truth).abs(), members.iter().map(|m| m[r].stopped_at).collect::<Vec<_>>(), members.iter().map(|m| m[r].kept_step).collect::<Vec<_>>());
    }
    }}
}
