//! The `policy` node: a frozen policy (`policy.json` + `policy.safetensors`) answering each
//! attacked observation with a command, plus a real-time watchdog that sends a safe fallback
//! action when observations stop.

use std::time::{Duration, Instant};

use radar_envs::Env;
use radar_msgs::std_msgs::Float64MultiArray;
use radar_msgs::{Command, Observation, topics};
use radar_node_runtime::{Node, RuntimeError, WaitOutcome};
use radar_params::{Validate, Violation};
use radar_policy_runtime::FrozenPolicy;

/// Exit code: the policy could not be loaded.
pub const EXIT_POLICY: u8 = 30;
/// Exit code: the downstream node did not appear within `startup_timeout_s`.
pub const EXIT_STARTUP: u8 = 31;

/// Parameters of the `policy` node.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Path of `policy.json` (required).
    pub policy: String,
    /// Benchmark (for the fallback's action-range centre and the command names); `""` = use
    /// the policy's own action bounds.
    pub env: String,
    /// Real-time mode: the watchdog is armed. Default false.
    pub realtime: bool,
    /// Watchdog: seconds without an observation before the fallback is sent. Default 0.5.
    pub watchdog_timeout_s: f64,
    /// Fallback action; empty = the centre of the action range.
    pub fallback: Vec<f64>,
    /// `radar` (radar_msgs) or `float64_multi_array` (std_msgs/Float64MultiArray in and out).
    pub io: String,
    /// Seconds to wait for the downstream node (exit 31). Default 30.
    pub startup_timeout_s: f64,
    /// Seed of a smoothed policy's noise (`radar_policy_runtime::deployment_noise`); the
    /// evaluation seed, so the graph acts as `radar eval` does. Default 0.
    pub seed: u64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            policy: String::new(),
            env: String::new(),
            realtime: false,
            watchdog_timeout_s: 0.5,
            fallback: Vec::new(),
            io: "radar".into(),
            startup_timeout_s: 30.0,
            seed: 0,
        }
    }
}

impl Validate for Params {
    fn validate(&self) -> Result<(), Violation> {
        if self.policy.is_empty() {
            return Err(Violation {
                path: "policy".into(),
                value: "\"\"".into(),
                rule: "required: path of policy.json".into(),
            });
        }
        if !matches!(self.io.as_str(), "radar" | "float64_multi_array") {
            return Err(Violation {
                path: "io".into(),
                value: self.io.clone(),
                rule: "must be radar or float64_multi_array".into(),
            });
        }
        radar_params::check_range(
            "watchdog_timeout_s",
            self.watchdog_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )?;
        radar_params::check_range(
            "startup_timeout_s",
            self.startup_timeout_s,
            1e-3,
            1e6,
            "(s)",
        )
    }
}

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
}

/// An answered (episode, step), its action and whether that was the fallback.
type Answer = ((u32, u32), Vec<f64>, bool);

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
        let m = policy.meta();
        if fallback.len() != policy.act_dim() {
            return Err(format!(
                "fallback has {} values, the policy {} actions",
                fallback.len(),
                policy.act_dim()
            ));
        }
        // The fallback is what the plant gets when the policy cannot act: it must be a command
        // the actuator can take.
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
        Ok(PolicyStage {
            action: vec![0.0; policy.act_dim()],
            policy,
            fallback,
            names,
            failures: 0,
            noise: radar_policy_runtime::deployment_noise(0),
            last: None,
            failing_episode: None,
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
}

/// The node's body.
pub fn run_node(node: &mut Node) -> Result<(), RuntimeError> {
    let p: Params = node.params()?;
    let policy = FrozenPolicy::load(&p.policy)
        .map_err(|e| RuntimeError::fault(EXIT_POLICY, e.to_string()))?;
    let names = if p.env.is_empty() {
        (0..policy.act_dim()).map(|i| format!("a{i}")).collect()
    } else {
        radar_envs::build_env(&p.env, "")
            .map_err(|e| RuntimeError::fault(EXIT_POLICY, e.to_string()))?
            .spec()
            .action_names
            .clone()
    };
    let mut stage = PolicyStage::new(policy, p.fallback.clone(), names)
        .map_err(|e| RuntimeError::fault(EXIT_POLICY, e))?
        .with_seed(p.seed);
    let startup = Duration::from_secs_f64(p.startup_timeout_s);
    let watchdog = Duration::from_secs_f64(p.watchdog_timeout_s);
    if p.io == "float64_multi_array" {
        let obs = node.subscription_on::<Float64MultiArray>(
            topics::SENSOR_ATTACKED.name(),
            topics::SENSOR_ATTACKED.qos(),
        )?;
        let cmd =
            node.publisher_on::<Float64MultiArray>(topics::CMD_RAW.name(), topics::CMD_RAW.qos())?;
        let tick = if p.realtime {
            watchdog
        } else {
            Duration::from_millis(500)
        };
        let mut last_time = Instant::now();
        let mut tripped = false;
        while node.wait(tick)? != WaitOutcome::Shutdown {
            while let Some(o) = obs.take() {
                let (action, _) = stage.act_on_array(&o);
                cmd.publish(&Float64MultiArray::vector("action", action))?;
                last_time = Instant::now();
                if tripped {
                    log::info!("observations are back; watchdog released");
                    tripped = false;
                }
            }
            // The watchdog, as in the radar_msgs mode: a stopped input gets the fallback.
            if p.realtime && last_time.elapsed() >= watchdog {
                if !tripped {
                    log::warn!(
                        "watchdog: no observation on {} for {} s; sending the fallback action",
                        obs.topic(),
                        p.watchdog_timeout_s
                    );
                    tripped = true;
                }
                cmd.publish(&Float64MultiArray::vector(
                    "action",
                    stage.fallback().to_vec(),
                ))?;
            }
        }
        return Ok(());
    }
    let obs = node.subscription(topics::SENSOR_ATTACKED)?;
    let cmd = node.publisher(topics::CMD_RAW)?;
    if !cmd.wait_for_subscriptions(1, startup) {
        return Err(RuntimeError::fault(
            EXIT_STARTUP,
            format!(
                "no subscriber on {} after {} s",
                cmd.topic(),
                p.startup_timeout_s
            ),
        ));
    }
    let mut last_obs: Option<Observation> = None;
    let mut last_time = Instant::now();
    let mut tripped = false;
    loop {
        let timeout = if p.realtime {
            watchdog
        } else {
            Duration::from_millis(500)
        };
        if node.wait(timeout)? == WaitOutcome::Shutdown {
            return Ok(());
        }
        while let Some(o) = obs.take() {
            cmd.publish(&stage.on_observation(&o))?;
            last_obs = Some(o);
            last_time = Instant::now();
            if tripped {
                log::info!("observations are back; watchdog released");
                tripped = false;
            }
        }
        if p.realtime && last_time.elapsed() >= watchdog {
            if !tripped {
                log::warn!(
                    "watchdog: no observation on {} for {} s; sending the fallback action",
                    obs.topic(),
                    p.watchdog_timeout_s
                );
                tripped = true;
            }
            cmd.publish(&stage.fallback_command(last_obs.as_ref()))?;
            last_time = Instant::now();
        }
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
