//! FQE's step input (docs/method.md §14.24): when a task's state does not count steps
//! and its time limit cuts off a part of the discounted value, a Q that reads only the
//! state estimates the value of going on past the cut. [`StepInput`] gives FQE's
//! networks the step `t` of each logged transition as one more input, ends the
//! bootstrap where the next state is at the horizon, and is read at `t = 0` for a query
//! (a fresh start of `horizon` steps, as a model rollout from the query runs).
//! [`FqeTime`] is the choice `ssw evaluate` offers.

use serde::{Deserialize, Serialize};

use super::fqe::FqeData;
use crate::nn::Float;
use crate::{Error, Result, Scalar};

/// Whether `ssw evaluate`'s FQE reads the step (docs/method.md §14.24).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FqeTime {
    /// Where the task's state has no time feature and the cut matters: more than 1% of
    /// a discounted value lies beyond the horizon (`gamma^horizon > 0.01`), the same
    /// share the propagation floor leaves out (the default).
    #[default]
    Auto,
    /// Wherever the task's state has no time feature.
    On,
    /// Never (FQE bootstraps through a cut its state does not see, as before).
    Off,
}

impl FqeTime {
    /// What a configuration written without the field means: [`FqeTime::Off`].
    pub fn off() -> Self {
        FqeTime::Off
    }

    /// Whether this is [`FqeTime::Off`].
    pub fn is_off(&self) -> bool {
        *self == FqeTime::Off
    }

    /// The step input this choice gives a task of `horizon` steps under discount
    /// `gamma`, `None` where FQE reads the state alone. A task whose state has a time
    /// feature never gets one: its state already counts the steps.
    pub fn input(self, has_time_feature: bool, horizon: usize, gamma: Scalar) -> Option<StepInput> {
        if has_time_feature || horizon == 0 {
            return None;
        }
        let cut_matters = gamma.powf(horizon as Scalar) > 0.01;
        match self {
            FqeTime::Off => None,
            FqeTime::On => Some(StepInput { horizon }),
            FqeTime::Auto => cut_matters.then_some(StepInput { horizon }),
        }
    }
}

impl std::str::FromStr for FqeTime {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(FqeTime::Auto),
            "on" => Ok(FqeTime::On),
            "off" => Ok(FqeTime::Off),
            _ => Err(Error::config(
                "fqe.time",
                format!("`{s}` is not an FQE time choice (expected auto, on or off)"),
            )),
        }
    }
}

impl std::fmt::Display for FqeTime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FqeTime::Auto => "auto",
            FqeTime::On => "on",
            FqeTime::Off => "off",
        })
    }
}

/// The step an FQE network reads after its other inputs: `2 t / horizon - 1`, so the
/// episode's steps span `[-1, 1)` as the scaled state features span their bounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepInput {
    /// The task's time limit in steps (at least 1).
    pub horizon: usize,
}

impl StepInput {
    /// The input value of step `t`.
    pub fn encode(self, t: usize) -> Scalar {
        2.0 * t as Scalar / self.horizon as Scalar - 1.0
    }

    /// Whether a transition taken at step `t` reaches the horizon: its next state has no
    /// step left, so its target is its reward alone.
    pub fn ends(self, t: usize) -> bool {
        t + 1 >= self.horizon
    }
}

impl<T: Float> FqeData<T> {
    /// Adds the step input: each transition's row reads `input.encode(t)` and its next
    /// rows `input.encode(t + 1)` after their other inputs, and a transition that reaches
    /// the horizon ends its bootstrap. `steps` holds each transition's step `t`.
    ///
    /// # Errors
    /// If `steps` does not hold one step per transition, or the data already reads one.
    pub fn with_steps(&mut self, steps: &[usize], input: StepInput) -> Result<()> {
        let n = self.len();
        if steps.len() != n {
            return Err(Error::shape("FQE steps", n, steps.len()));
        }
        if self.steps.is_some() {
            return Err(Error::input("FQE data", "the step input is already added"));
        }
        let (w, m) = (self.d, self.samples);
        let mut x = Vec::with_capacity(n * (w + 1));
        let mut next_x = Vec::with_capacity(n * m * (w + 1));
        for (i, &t) in steps.iter().enumerate() {
            x.extend_from_slice(&self.x[i * w..(i + 1) * w]);
            x.push(T::from_f64(input.encode(t)));
            for r in 0..m {
                let start = (i * m + r) * w;
                next_x.extend_from_slice(&self.next_x[start..start + w]);
                next_x.push(T::from_f64(input.encode(t + 1)));
            }
            if input.ends(t) {
                self.live[i] = 0.0;
            }
        }
        self.x = x;
        self.next_x = next_x;
        self.d = w + 1;
        self.steps = Some(input);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_reads_the_step_only_where_the_cut_matters() {
        // 0.99^50 = 0.61 of a value lies past a 50-step cut; 0.99^500 = 0.0066.
        assert_eq!(
            FqeTime::Auto.input(false, 50, 0.99),
            Some(StepInput { horizon: 50 })
        );
        assert_eq!(FqeTime::Auto.input(false, 500, 0.99), None);
        assert_eq!(
            FqeTime::On.input(false, 500, 0.99),
            Some(StepInput { horizon: 500 })
        );
        assert_eq!(FqeTime::Off.input(false, 50, 0.99), None);
        // A state that counts steps needs none.
        assert_eq!(FqeTime::On.input(true, 50, 0.99), None);
    }

    #[test]
    fn encoding_spans_the_episode() {
        let s = StepInput { horizon: 4 };
        assert_eq!(s.encode(0), -1.0);
        assert_eq!(s.encode(2), 0.0);
        assert_eq!(s.encode(4), 1.0);
        assert!(!s.ends(2) && s.ends(3));
    }

    #[test]
    fn choices_parse_as_they_print() {
        for c in [FqeTime::Auto, FqeTime::On, FqeTime::Off] {
            assert_eq!(c.to_string().parse::<FqeTime>().unwrap(), c);
        }
        assert!("sometimes".parse::<FqeTime>().is_err());
    }
}
