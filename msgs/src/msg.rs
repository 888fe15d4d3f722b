//! The `radar_msgs` messages, mirroring `radar_msgs/msg/*.msg` field for field.
//!
//! The `.msg` files are the source of truth; see each file for units and meanings.

use crate::message::ros_message;
use crate::std_msgs::Header;

ros_message! {
    /// `radar_msgs/msg/Observation`: one observation of the plant, as a policy sees it
    /// (`/radar/sensor/raw`, `/radar/sensor/attacked`).
    pub struct Observation in "radar_msgs",
        definition include_str!("../radar_msgs/msg/Observation.msg"), per_step;
    {
        /// `stamp`: simulation time of the step.
        pub header: Header,
        /// Episode index, from 0.
        pub episode: u32,
        /// Step index within the episode, from 0.
        pub step: u32,
        /// Benchmark environment, e.g. `lane_keeping`.
        pub env: String,
        /// One name per value, with its unit in brackets.
        pub names: Vec<String>,
        /// The observation vector.
        pub values: Vec<f64>,
        /// True when an attack changed `values`.
        pub attacked: bool,
    }
}

ros_message! {
    /// `radar_msgs/msg/Command`: one control command (`/radar/cmd/raw`, `/radar/cmd/attacked`).
    pub struct Command in "radar_msgs",
        definition include_str!("../radar_msgs/msg/Command.msg"), per_step;
    {
        /// `stamp`: simulation time of the observation answered.
        pub header: Header,
        /// Episode index, from 0.
        pub episode: u32,
        /// Step index within the episode.
        pub step: u32,
        /// One name per value, with its unit in brackets.
        pub names: Vec<String>,
        /// The action vector.
        pub values: Vec<f64>,
        /// True when an attack changed `values`.
        pub attacked: bool,
        /// True when the watchdog sent its fallback action instead of the policy's.
        pub fallback: bool,
    }
}

ros_message! {
    /// `radar_msgs/msg/Perturbation`: what an attack added to one signal at one step
    /// (`/radar/attack/sensor`, `/radar/attack/actuator`).
    pub struct Perturbation in "radar_msgs",
        definition include_str!("../radar_msgs/msg/Perturbation.msg"), per_step;
    {
        /// `stamp`: simulation time of the step.
        pub header: Header,
        /// Episode index, from 0.
        pub episode: u32,
        /// Step index within the episode.
        pub step: u32,
        /// The attacked signal: [`Perturbation::TARGET_SENSOR`] or [`Perturbation::TARGET_ACTUATOR`].
        pub target: String,
        /// The attack, e.g. [`Perturbation::KIND_OU`].
        pub kind: String,
        /// Bound of the perturbation, in the target signal's units.
        pub epsilon: f64,
        /// Norm of the bound: [`Perturbation::NORM_BOX`] or [`Perturbation::NORM_L2`].
        pub norm: String,
        /// Correlation length, steps (>= 1).
        pub corr_len: u32,
        /// Names of the target signal's entries.
        pub names: Vec<String>,
        /// The perturbation applied: attacked = raw + values.
        pub values: Vec<f64>,
    }
    constants {
        /// `target` of a sensor attack.
        TARGET_SENSOR: &'static str = "sensor",
        /// `target` of an actuator attack.
        TARGET_ACTUATOR: &'static str = "actuator",
        /// `kind`: no attack (values are zeros).
        KIND_NONE: &'static str = "none",
        /// `kind`: uniform random noise.
        KIND_RANDOM: &'static str = "random",
        /// `kind`: constant bias.
        KIND_BIAS: &'static str = "bias",
        /// `kind`: Ornstein-Uhlenbeck noise.
        KIND_OU: &'static str = "ou",
        /// `kind`: projected gradient descent on the policy.
        KIND_PGD: &'static str = "pgd",
        /// `kind`: learned recurrent (LSTM) adversary.
        KIND_LSTM: &'static str = "lstm",
        /// `norm`: per-component bound.
        NORM_BOX: &'static str = "box",
        /// `norm`: Euclidean bound.
        NORM_L2: &'static str = "l2",
    }
}

ros_message! {
    /// `radar_msgs/msg/PlantState`: the plant's true state after one step (`/radar/state`).
    pub struct PlantState in "radar_msgs",
        definition include_str!("../radar_msgs/msg/PlantState.msg"), per_step;
    {
        /// `stamp`: simulation time after the step.
        pub header: Header,
        /// Episode index, from 0.
        pub episode: u32,
        /// Step index within the episode.
        pub step: u32,
        /// Benchmark environment, e.g. `voltage_control`.
        pub env: String,
        /// One name per value, with its unit in brackets.
        pub names: Vec<String>,
        /// The full state vector.
        pub values: Vec<f64>,
        /// Reward of the step.
        pub reward: f64,
        /// Safety cost of the step (>= 0).
        pub cost: f64,
        /// True when the plant left its physically meaningful region.
        pub collapsed: bool,
        /// True when the episode ended here because of its step limit.
        pub truncated: bool,
    }
}

ros_message! {
    /// `radar_msgs/msg/SafetyStatus`: the safety monitor's verdict (`/radar/safety/status`).
    pub struct SafetyStatus in "radar_msgs",
        definition include_str!("../radar_msgs/msg/SafetyStatus.msg"), per_step;
    {
        /// `stamp`: simulation time of the step judged.
        pub header: Header,
        /// Episode index, from 0.
        pub episode: u32,
        /// Step index within the episode.
        pub step: u32,
        /// Safety cost of this step.
        pub step_cost: f64,
        /// Sum of `step_cost` over the episode so far.
        pub cumulative_cost: f64,
        /// Cost budget of the episode.
        pub threshold: f64,
        /// True when `cumulative_cost > threshold`.
        pub violated: bool,
        /// Steps of the episode so far with positive cost.
        pub violating_steps: u32,
        /// Fully qualified names of the watched nodes that missed their deadline.
        pub stale_nodes: Vec<String>,
        /// The verdict: [`SafetyStatus::OK`], `WARN`, `VIOLATION` or `FAULT`.
        pub level: u8,
    }
    constants {
        /// `level`: all constraints hold, every watched node is alive.
        OK: u8 = 0,
        /// `level`: positive step cost, cumulative cost within the threshold.
        WARN: u8 = 1,
        /// `level`: the cumulative cost exceeds the threshold.
        VIOLATION: u8 = 2,
        /// `level`: a watched node is stale or the plant collapsed.
        FAULT: u8 = 3,
    }
}

ros_message! {
    /// `radar_msgs/msg/EpisodeSummary`: totals of one finished episode (`/radar/episode`).
    pub struct EpisodeSummary in "radar_msgs",
        definition include_str!("../radar_msgs/msg/EpisodeSummary.msg");
    {
        /// `stamp`: simulation time at the end of the episode.
        pub header: Header,
        /// Episode index, from 0.
        pub episode: u32,
        /// Steps the episode took.
        pub steps: u32,
        /// Undiscounted sum of the rewards.
        pub return_value: f64,
        /// Undiscounted sum of the safety costs.
        pub cost: f64,
        /// True when `cost` exceeded the safety threshold.
        pub violated: bool,
        /// Steps with positive safety cost.
        pub violating_steps: u32,
        /// Steps in which the plant was collapsed.
        pub collapsed_steps: u32,
        /// The attack in force.
        pub attack: String,
        /// Seed of the episode's random number generators.
        pub seed: u64,
    }
}

ros_message! {
    /// `radar_msgs/msg/TrainingStats`: statistics of one training iteration
    /// (`/radar/training/stats`).
    pub struct TrainingStats in "radar_msgs",
        definition include_str!("../radar_msgs/msg/TrainingStats.msg");
    {
        /// `stamp`: wall-clock time at the end of the iteration.
        pub header: Header,
        /// Iteration index, from 0.
        pub iteration: u32,
        /// Environment steps since training started.
        pub steps: u64,
        /// Mean episode return.
        pub mean_return: f64,
        /// Mean episode cost.
        pub mean_cost: f64,
        /// Lagrange multiplier of the safety constraint.
        pub beta: f64,
        /// Policy loss of the last update.
        pub policy_loss: f64,
        /// Value loss of the last update.
        pub value_loss: f64,
        /// Cost-value loss of the last update.
        pub cost_value_loss: f64,
        /// Mean KL divergence between old and updated policy.
        pub kl: f64,
        /// Mean policy entropy.
        pub entropy: f64,
        /// Mean episode return of the adversary (0 without one).
        pub adversary_return: f64,
        /// Environment steps per wall-clock second.
        pub steps_per_second: f64,
        /// Training method, e.g. `ppo_lagrangian`.
        pub method: String,
    }
}

/// How a plant state counts, for everyone who sums states into episode totals (the safety
/// monitor, the launcher): its reward, cost and collapse flag as sent when they and the state
/// are finite; otherwise a collapsed violation — reward −1, cost at least 1 — because a
/// non-finite plant is never safe (`NaN > d` is false).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JudgedStep {
    /// The reward the step counts with.
    pub reward: f64,
    /// The cost the step counts with.
    pub cost: f64,
    /// Whether the step counts as collapsed.
    pub collapsed: bool,
    /// Whether the state, reward and cost were all finite.
    pub finite: bool,
}

impl PlantState {
    /// This state as it counts in an episode's totals (see [`JudgedStep`]).
    pub fn judged(&self) -> JudgedStep {
        let finite = self.reward.is_finite()
            && self.cost.is_finite()
            && self.values.iter().all(|v| v.is_finite());
        if finite {
            JudgedStep {
                reward: self.reward,
                cost: self.cost,
                collapsed: self.collapsed,
                finite,
            }
        } else {
            JudgedStep {
                reward: -1.0,
                cost: if self.cost.is_finite() {
                    self.cost.max(1.0)
                } else {
                    1.0
                },
                collapsed: true,
                finite,
            }
        }
    }
}
