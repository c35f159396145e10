//! A policy answered by a function of the caller's (`ssw::policy::callback`, what the
//! Python binding's callables become): a closure over the e1 network answers like the
//! network in process, its actions, probabilities and log-probabilities alike; wrong
//! answers stop it with an error naming the policy and the batch, and every later batch
//! fails with the first failure; a box's answers are checked against the bounds.
#![cfg(feature = "cli")]

use std::sync::Mutex;

use ssw::env::{ActionBox, ActionSpace};
use ssw::policy::callback::{Answer, Answerer, CallbackPolicy, Question};
use ssw::policy::fixtures::PolicyFixture;
use ssw::policy::{ActionDensity, ContinuousPolicy, Policy, PolicyScratch};
use ssw::seed::Streams;

use super::policy_command::{root, states};

/// Answers with a fixed answer, or one computed from the question.
struct Fixed(Mutex<Vec<Answer>>);

impl Answerer for Fixed {
    fn answer(&self, _: Question<'_>) -> Result<Answer, String> {
        let mut answers = self.0.lock().unwrap();
        if answers.is_empty() {
            return Err("ZeroDivisionError: the model broke".into());
        }
        Ok(answers.remove(0))
    }
}

fn fixed(space: ActionSpace, answers: Vec<Answer>) -> CallbackPolicy {
    CallbackPolicy::new("mine", space, Box::new(Fixed(Mutex::new(answers))))
}

/// The e1 network, asked through a closure: its probabilities for actions, and no
/// log-probabilities of its own (so they come from the probabilities).
struct Network(PolicyFixture);

impl Answerer for Network {
    fn answer(&self, q: Question<'_>) -> Result<Answer, String> {
        match q {
            Question::Act { states, .. } => {
                let mut p = vec![0.0; states.nrows() * 3];
                let mut scratch = PolicyScratch::default();
                self.0
                    .policy
                    .probabilities(states, &mut scratch, &mut p)
                    .map_err(|e| e.to_string())?;
                Ok(Answer::Probabilities(p))
            }
            Question::LogProbs { .. } => Ok(Answer::Unavailable("none of its own".into())),
        }
    }
}

fn e1() -> PolicyFixture {
    PolicyFixture::load(&root().join("fixtures/policies/mountaincar/e1.json")).unwrap()
}

#[test]
fn a_closure_over_the_network_answers_like_the_network() {
    let s = states();
    let network = e1();
    let p = CallbackPolicy::new("e1", ActionSpace::Discrete(3), Box::new(Network(e1())));
    let rngs = |n: usize| -> Vec<_> {
        let streams = Streams::new(5, "test/callback");
        (0..n).map(|i| streams.item(i)).collect()
    };
    let (mut want, mut got) = (vec![0; 4], vec![0; 4]);
    let mut scratch = PolicyScratch::default();
    network
        .policy
        .act(s.as_ref(), &mut rngs(4), &mut scratch, &mut want)
        .unwrap();
    Policy::act(&p, s.as_ref(), &mut rngs(4), &mut scratch, &mut got).unwrap();
    assert_eq!(got, want);
    for a in 0..3 {
        let actions = vec![a; 4];
        let want = network
            .policy
            .action_log_probs(s.as_ref(), &actions, &mut scratch);
        let got = p.action_log_probs(s.as_ref(), &actions, &mut scratch);
        assert_eq!(got.unwrap(), want.unwrap());
    }
    // Two batches per log-probability question (asked, then the probabilities).
    assert_eq!(p.batches(), 1 + 3 * 2);
}

#[test]
fn wrong_answers_stop_the_policy_naming_it_and_the_batch() {
    let s = states();
    let mut scratch = PolicyScratch::default();
    let discrete = ActionSpace::Discrete(3);
    let act = |p: &CallbackPolicy| {
        let mut rngs: Vec<_> = (0..4).map(|i| Streams::new(0, "t").item(i)).collect();
        let mut out = vec![0; 4];
        Policy::act(
            p,
            s.as_ref(),
            &mut rngs,
            &mut PolicyScratch::default(),
            &mut out,
        )
        .map(|()| out)
    };
    for (answer, says) in [
        (Answer::Actions(vec![0, 1, 2]), "3 actions for 4 states"),
        (
            Answer::Actions(vec![0, 1, 3, 0]),
            "action 3 for state 2 is not an integer in 0..3",
        ),
        (
            Answer::Probabilities(vec![0.5; 12]),
            "probabilities for state 0 sum to 1.5",
        ),
        (
            Answer::Probabilities(vec![1.0; 3]),
            "3 probabilities where 12 were due",
        ),
        (
            Answer::Vectors(vec![0.0; 4]),
            "is not 3 actions' indices or probabilities",
        ),
        (
            Answer::LogProbs(vec![0.0; 4]),
            "answered actions with log-probabilities",
        ),
    ] {
        let p = fixed(discrete.clone(), vec![answer, Answer::Actions(vec![0; 4])]);
        let err = act(&p).unwrap_err().to_string();
        assert!(
            err.contains("policy \"mine\", batch 1") && err.contains(says),
            "{err}"
        );
        // Every later batch fails with the first failure, whatever it answers.
        let err = act(&p).unwrap_err().to_string();
        assert!(
            err.contains("batch 2") && err.contains("failed earlier"),
            "{err}"
        );
    }
    // The function's own failure, named as it gave it.
    let p = fixed(discrete.clone(), vec![]);
    let err = act(&p).unwrap_err().to_string();
    assert!(
        err.contains("batch 1") && err.contains("ZeroDivisionError"),
        "{err}"
    );
    // Log-probabilities: above 0 for discrete actions, NaN, and the wrong count.
    for (answer, says) in [
        (vec![0.5, 0.0, 0.0, 0.0], "log-probability 0.5 for state 0"),
        (
            vec![f64::NAN, 0.0, 0.0, 0.0],
            "log-probability NaN for state 0",
        ),
        (vec![0.0; 3], "3 log-probabilities for 4 states"),
    ] {
        let p = fixed(discrete.clone(), vec![Answer::LogProbs(answer)]);
        let err = p
            .action_log_probs(s.as_ref(), &[0; 4], &mut scratch)
            .unwrap_err()
            .to_string();
        assert!(err.contains(says), "{err}");
    }
    let p = fixed(
        discrete,
        vec![Answer::LogProbs(vec![-0.5, f64::NEG_INFINITY, 0.0, 1e-9])],
    );
    let got = p
        .action_log_probs(s.as_ref(), &[0; 4], &mut scratch)
        .unwrap();
    assert_eq!(
        got,
        ActionDensity::Values(vec![-0.5, f64::NEG_INFINITY, 0.0, 0.0])
    );
}

#[test]
fn a_boxs_answers_are_checked_against_its_bounds_and_get_seeds() {
    let s = states();
    let bounds = ActionBox::new(vec![-1.0, -2.0], vec![1.0, 2.0]).unwrap();
    let space = ActionSpace::Box(bounds);
    let act = |p: &CallbackPolicy| {
        let mut rngs: Vec<_> = (0..4).map(|i| Streams::new(0, "t").item(i)).collect();
        let mut out = vec![0.0; 8];
        ContinuousPolicy::act(
            p,
            s.as_ref(),
            &mut rngs,
            &mut PolicyScratch::default(),
            &mut out,
        )
        .map(|()| out)
    };
    let ok: Vec<f64> = (0..8).map(|i| 0.1 * i as f64).collect();
    let p = fixed(space.clone(), vec![Answer::Vectors(ok.clone())]);
    assert_eq!(act(&p).unwrap(), ok);
    let mut outside = ok.clone();
    outside[3] = 2.5;
    for (answer, says) in [
        (
            Answer::Vectors(outside),
            "state 1 is outside the box on dimension 1 ([-2, 2])",
        ),
        (
            Answer::Vectors(vec![f64::INFINITY; 8]),
            "is not 2 finite numbers",
        ),
        (
            Answer::Vectors(vec![0.0; 6]),
            "6 action values where 8 were due",
        ),
        (
            Answer::Actions(vec![0; 4]),
            "is not an action vector of 2 per state",
        ),
    ] {
        let p = fixed(space.clone(), vec![answer]);
        let err = act(&p).unwrap_err().to_string();
        assert!(err.contains("batch 1") && err.contains(says), "{err}");
    }
    // The seeds: one per state, each below 2^53, from the states' own streams.
    struct Seeds(Mutex<Vec<u64>>);
    impl Answerer for Seeds {
        fn answer(&self, q: Question<'_>) -> Result<Answer, String> {
            let Question::Act { seeds, states } = q else {
                return Ok(Answer::Unavailable("none".into()));
            };
            self.0.lock().unwrap().extend_from_slice(seeds);
            Ok(Answer::Vectors(vec![0.0; states.nrows() * 2]))
        }
    }
    let seen = std::sync::Arc::new(Seeds(Mutex::new(Vec::new())));
    struct Shared(std::sync::Arc<Seeds>);
    impl Answerer for Shared {
        fn answer(&self, q: Question<'_>) -> Result<Answer, String> {
            self.0.answer(q)
        }
    }
    let p = CallbackPolicy::new("s", space, Box::new(Shared(seen.clone())));
    act(&p).unwrap();
    act(&p).unwrap();
    let seeds = seen.0.lock().unwrap().clone();
    assert_eq!(seeds.len(), 8);
    assert_eq!(
        seeds[..4],
        seeds[4..],
        "the same streams give the same seeds"
    );
    assert!(seeds.iter().all(|&x| x < 1 << 53));
    let density = p.log_density(s.as_ref(), &[0.0; 8], &mut PolicyScratch::default());
    assert_eq!(density.unwrap(), ActionDensity::Unavailable("none".into()));
}
