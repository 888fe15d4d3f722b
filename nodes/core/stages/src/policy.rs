//! The policy stage: a frozen policy answering each attacked observation with a command, with
//! the fail-safe fallback (what the `policy` node publishes).

use radar_msgs::std_msgs::{Float64MultiArray, Header};
use radar_msgs::{Command, Observation};
use radar_policy_runtime::FrozenPolicy;

/// The policy stage; DDS-free.
#[derive(Debug)]
pub struct PolicyStage {
    policy: FrozenPolicy,
    action: Vec<f64>,
    fallback: Vec<f64>,
    names: Vec<String>,
    failures: u64,
    /// Noise of a smoothed policy (unused otherwise).
    noise: rand_chacha::ChaCha8Rng,
    /// The last answered (episode, step), its action and whether that was the fallback: a
    /// re-sent observation gets the same answer without drawing new noise.
    last: Option<Answer>,
    /// The episode of the last logged failure (failures are logged once per episode).
    failing_episode: Option<u32>,
    /// Why the policy last refused an input.
    last_failure: Option<String>,
}

/// An answered (episode, step), its action and whether that was the fallback.
type Answer = ((u32, u32), Vec<f64>, bool);

/// The fallback is what the plant gets when the policy cannot act: it must be a command the
/// actuator can take (one finite value per action, inside the action range).
pub fn check_fallback(policy: &FrozenPolicy, fallback: &[f64]) -> Result<(), String> {
    let m = policy.meta();
    if fallback.len() != policy.act_dim() {
        return Err(format!(
            "fallback has {} values, the policy {} actions",
            fallback.len(),
            policy.act_dim()
        ));
    }
    for (k, (&f, (&lo, &hi))) in fallback
        .iter()
        .zip(m.action_low.iter().zip(&m.action_high))
        .enumerate()
    {
        if !(f.is_finite() && lo <= f && f <= hi) {
            return Err(format!(
                "fallback[{k}] = {f}: must be finite and inside the action range [{lo}, {hi}]"
            ));
        }
    }
    Ok(())
}

impl PolicyStage {
    /// A stage for `policy`; `fallback` empty = the centre of the policy's action range.
    pub fn new(
        policy: FrozenPolicy,
        fallback: Vec<f64>,
        names: Vec<String>,
    ) -> Result<Self, String> {
        let fallback = if fallback.is_empty() {
            policy.action_centre()
        } else {
            fallback
        };
        check_fallback(&policy, &fallback)?;
        Ok(PolicyStage {
            action: vec![0.0; policy.act_dim()],
            policy,
            fallback,
            names,
            failures: 0,
            noise: radar_policy_runtime::deployment_noise(0),
            last: None,
            failing_episode: None,
            last_failure: None,
        })
    }

    /// Seeds a smoothed policy's noise with the evaluation seed (`deployment_noise`).
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.noise = radar_policy_runtime::deployment_noise(seed);
        self
    }

    /// The action for `obs` (the fallback, logged and counted, when the policy refuses it —
    /// as in-process evaluation does: `FrozenPolicy::act_fail_safe`).
    pub fn act(&mut self, obs: &[f64]) -> Vec<f64> {
        self.act_flagged(obs, None).0
    }

    /// The action for a `std_msgs/Float64MultiArray` input: its layout must describe a plain
    /// vector of its values (one dimension of that size, or none, and no data offset), else
    /// the fallback; returns the action and whether it is the fallback.
    pub fn act_on_array(&mut self, input: &Float64MultiArray) -> (Vec<f64>, bool) {
        let layout = &input.layout;
        let fits = layout.data_offset == 0
            && match layout.dim.as_slice() {
                [] => true,
                [d] => d.size as usize == input.data.len(),
                _ => false,
            };
        if fits {
            return self.act_flagged(&input.data, None);
        }
        let why = format!(
            "the input's layout ({} dimension(s), sizes {:?}, data_offset {}) is not a vector of \
             its {} values",
            layout.dim.len(),
            layout.dim.iter().map(|d| d.size).collect::<Vec<_>>(),
            layout.data_offset,
            input.data.len()
        );
        self.fail(&why, None);
        (self.fallback.clone(), true)
    }

    /// The command answering a `std_msgs/Float64MultiArray` input (see
    /// [`PolicyStage::act_on_array`]), stamped `header`: such inputs have no episode or step.
    pub fn on_array(&mut self, input: &Float64MultiArray, header: Header) -> Command {
        let (values, fallback) = self.act_on_array(input);
        Command {
            header,
            names: self.names.clone(),
            values,
            fallback,
            ..Command::default()
        }
    }

    /// Replaces the fallback (a run-time parameter update), checked as at start-up.
    pub fn set_fallback(&mut self, fallback: Vec<f64>) -> Result<(), String> {
        check_fallback(&self.policy, &fallback)?;
        self.fallback = fallback;
        Ok(())
    }

    /// The frozen policy.
    pub fn policy(&self) -> &FrozenPolicy {
        &self.policy
    }

    /// The fallback action.
    pub fn fallback(&self) -> &[f64] {
        &self.fallback
    }

    /// The action for `obs` of `episode` (when known), and whether it is the fallback (the
    /// policy could not act).
    fn act_flagged(&mut self, obs: &[f64], episode: Option<u32>) -> (Vec<f64>, bool) {
        let failed =
            self.policy
                .act_fail_safe(obs, &mut self.noise, &self.fallback, &mut self.action);
        if let Err(e) = &failed {
            self.fail(&e.to_string(), episode);
        }
        (self.action.clone(), failed.is_err())
    }

    /// Counts a failure and logs it, throttled: the first failure of each episode (or, without
    /// episodes, the first and every 1000th), with the count so far.
    fn fail(&mut self, why: &str, episode: Option<u32>) {
        self.failures += 1;
        if self.last_failure.as_deref() != Some(why) {
            self.last_failure = Some(why.to_owned());
        }
        let log_it = match episode {
            Some(e) => self.failing_episode.replace(e) != Some(e),
            None => self.failures == 1 || self.failures.is_multiple_of(1000),
        };
        if log_it {
            log::error!(
                "policy cannot act: {why}; sending the fallback {:?} ({} failure(s) so far{})",
                self.fallback,
                self.failures,
                episode.map_or_else(String::new, |e| format!(", first in episode {e}"))
            );
        }
    }

    /// The command answering `obs`.
    pub fn on_observation(&mut self, obs: &Observation) -> Command {
        let key = (obs.episode, obs.step);
        let (values, fallback) = match &self.last {
            Some((k, v, f)) if *k == key => (v.clone(), *f),
            _ => {
                let (v, f) = self.act_flagged(&obs.values, Some(obs.episode));
                self.last = Some((key, v.clone(), f));
                (v, f)
            }
        };
        Command {
            header: obs.header.clone(),
            episode: obs.episode,
            step: obs.step,
            names: self.names.clone(),
            values,
            attacked: false,
            fallback,
        }
    }

    /// The watchdog's fallback command.
    pub fn fallback_command(&self, last: Option<&Observation>) -> Command {
        Command {
            header: last.map(|o| o.header.clone()).unwrap_or_default(),
            episode: last.map_or(0, |o| o.episode),
            step: last.map_or(0, |o| o.step),
            names: self.names.clone(),
            values: self.fallback.clone(),
            attacked: false,
            fallback: true,
        }
    }

    /// Times the policy refused an observation.
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// Why the policy last refused an observation, if it ever did.
    pub fn last_failure(&self) -> Option<&str> {
        self.last_failure.as_deref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_policy_runtime::{Activation, Tensor};

    fn linear() -> FrozenPolicy {
        let (meta, t) = radar_policy_runtime::linear_policy(
            "lane_keeping",
            "test",
            Tensor::new(vec![1, 2], vec![1.0, 2.0]).expect("shape"),
            vec![0.5],
            Activation::Identity,
            10.0,
            (&[-1.0], &[3.0]),
        );
        FrozenPolicy::from_parts(meta, &t).expect("valid")
    }

    #[test]
    fn answers_with_the_policy_and_keeps_indices() {
        let mut s = PolicyStage::new(linear(), vec![], vec!["a".into()]).expect("valid");
        let o = Observation {
            episode: 2,
            step: 7,
            values: vec![0.25, 0.5],
            ..Observation::default()
        };
        let c = s.on_observation(&o);
        assert_eq!((c.episode, c.step), (2, 7));
        let mut expect = [0.0];
        linear().act(&o.values, &mut expect).expect("ok");
        assert_eq!(c.values, expect.to_vec());
        assert!(!c.fallback);
    }

    #[test]
    fn fallback_is_the_range_centre() {
        let s = PolicyStage::new(linear(), vec![], vec!["a".into()]).expect("valid");
        let c = s.fallback_command(None);
        assert!(c.fallback);
        assert_eq!(c.values, vec![1.0]);
        assert!(PolicyStage::new(linear(), vec![0.0, 0.0], vec![]).is_err());
    }

    #[test]
    fn an_observation_the_policy_cannot_take_gets_the_fallback_not_zeros() {
        // Zeros are inside the range [-1, 3] but are not the fallback: the centre, 1.
        let mut s = PolicyStage::new(linear(), vec![], vec!["a".into()]).expect("valid");
        for (step, values) in [(3, vec![f64::NAN, 0.0]), (4, vec![0.5]), (5, vec![0.0; 3])] {
            let o = Observation {
                step,
                values,
                ..Observation::default()
            };
            let c = s.on_observation(&o);
            assert_eq!(c.values, vec![1.0], "{:?}", o.values);
            assert!(c.fallback);
        }
        assert_eq!(s.failures(), 3);
        assert!(
            s.last_failure().is_some_and(|w| w.contains("3 entries")),
            "{:?}",
            s.last_failure()
        );
        let good = Observation {
            step: 6,
            values: vec![0.25, 0.5],
            ..Observation::default()
        };
        assert!(!s.on_observation(&good).fallback);
    }

    #[test]
    fn a_float64_multi_array_input_must_be_laid_out_as_a_vector() {
        use radar_msgs::std_msgs::{MultiArrayDimension, MultiArrayLayout};
        let mut s = PolicyStage::new(linear(), vec![], vec!["a".into()]).expect("valid");
        let good = Float64MultiArray::vector("obs", vec![0.25, 0.5]);
        let mut expect = [0.0];
        linear().act(&good.data, &mut expect).expect("ok");
        assert_eq!(s.act_on_array(&good), (expect.to_vec(), false));
        let dim = |size| MultiArrayDimension {
            label: "obs".into(),
            size,
            stride: size,
        };
        for layout in [
            MultiArrayLayout {
                dim: vec![dim(3)],
                data_offset: 0,
            },
            MultiArrayLayout {
                dim: vec![dim(2)],
                data_offset: 1,
            },
            MultiArrayLayout {
                dim: vec![dim(1), dim(2)],
                data_offset: 0,
            },
        ] {
            let bad = Float64MultiArray {
                layout,
                data: vec![0.25, 0.5],
            };
            assert_eq!(s.act_on_array(&bad), (vec![1.0], true), "{:?}", bad.layout);
        }
        assert_eq!(s.failures(), 3);
    }

    #[test]
    fn a_fallback_outside_the_action_range_is_refused() {
        assert!(PolicyStage::new(linear(), vec![3.0], vec![]).is_ok());
        for bad in [3.5, -1.5, f64::NAN] {
            let e = PolicyStage::new(linear(), vec![bad], vec![]).expect_err("outside");
            assert!(e.contains("inside the action range [-1, 3]"), "{e}");
        }
    }
}
