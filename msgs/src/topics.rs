//! The RADAR topic graph: every topic's name, message type and QoS, in one place.
//!
//! ```text
//! sim ──/radar/sensor/raw──▶ sensor_attack ──/radar/sensor/attacked──▶ policy
//!  ▲                              └──/radar/attack/sensor (Perturbation)
//!  │                                                                    │
//!  └──/radar/cmd/attacked── actuator_attack ◀──/radar/cmd/raw───────────┘
//!                               └──/radar/attack/actuator (Perturbation)
//! sim ──/radar/state──▶ monitor ──/radar/safety/status, /radar/episode
//! sim ──/clock        learner ──/radar/training/stats
//! policy, monitor ──/diagnostics (diagnostic_msgs/DiagnosticArray)
//! ```
//!
//! Nodes take topic names and QoS from here only. QoS is a plain [`Qos`] (this crate does
//! not depend on a ROS client library; the node runtime converts it). Defaults: reliable,
//! volatile, keep last 10; topics a late joiner must see (safety status, episode summaries)
//! are transient local.

use std::borrow::Cow;
use std::fmt;
use std::marker::PhantomData;

use crate::MsgError;
use crate::diagnostic_msgs::DiagnosticArray;
use crate::message::RosMessage;
use crate::msg::{
    Command, EpisodeSummary, Observation, Perturbation, PlantState, SafetyStatus, TrainingStats,
};
use crate::registry::{self, TypeInfo};
use crate::rosgraph_msgs::Clock;

/// Longest topic name the middleware accepts (rmw's 255 less the DDS topic prefix).
pub const MAX_TOPIC_NAME_LEN: usize = 247;

/// A valid ROS 2 topic name: absolute (`/radar/state`) or relative (`radar/state`), with
/// `/`-separated tokens of letters, digits and `_`, no token starting with a digit, no empty
/// token, no trailing `/`. Substitutions (`~`, `{node}`) must be expanded before.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TopicName(Cow<'static, str>);

impl TopicName {
    /// Validates `name`.
    pub fn new(name: impl Into<String>) -> Result<Self, MsgError> {
        let name = name.into();
        match validate_topic_name(&name) {
            Ok(()) => Ok(Self(Cow::Owned(name))),
            Err(reason) => Err(MsgError::InvalidName { name, reason }),
        }
    }

    /// A name known at compile time; an invalid one fails compilation in a `const`.
    ///
    /// # Panics
    /// If `name` is invalid.
    pub const fn from_static(name: &'static str) -> Self {
        match validate_topic_name(name) {
            Ok(()) => Self(Cow::Borrowed(name)),
            Err(reason) => panic!("{}", reason),
        }
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// True for a name starting with `/`.
    pub fn is_absolute(&self) -> bool {
        self.0.starts_with('/')
    }
}

impl fmt::Display for TopicName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl AsRef<str> for TopicName {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

impl std::str::FromStr for TopicName {
    type Err = MsgError;
    fn from_str(s: &str) -> Result<Self, MsgError> {
        Self::new(s)
    }
}

impl TryFrom<String> for TopicName {
    type Error = MsgError;
    fn try_from(s: String) -> Result<Self, MsgError> {
        Self::new(s)
    }
}

impl serde::Serialize for TopicName {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.0)
    }
}

impl<'de> serde::Deserialize<'de> for TopicName {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = String::deserialize(deserializer)?;
        Self::new(name).map_err(serde::de::Error::custom)
    }
}

/// Checks the rules of [`TopicName`]; `Err` says which one `name` breaks.
pub const fn validate_topic_name(name: &str) -> Result<(), &'static str> {
    let bytes = name.as_bytes();
    if bytes.is_empty() {
        return Err("a topic name is not empty");
    }
    if bytes.len() > MAX_TOPIC_NAME_LEN {
        return Err("a topic name has at most 247 characters");
    }
    let mut i = if bytes[0] == b'/' { 1 } else { 0 };
    if i == bytes.len() {
        return Err("a topic name is more than `/`");
    }
    let mut token_start = true;
    while i < bytes.len() {
        let c = bytes[i];
        if c == b'/' {
            if token_start {
                return Err("a topic name has no empty token (`//`)");
            }
            token_start = true;
        } else if c.is_ascii_digit() {
            if token_start {
                return Err("no token of a topic name starts with a digit");
            }
        } else if c.is_ascii_alphabetic() || c == b'_' {
            token_start = false;
        } else if c == b'~' || c == b'{' || c == b'}' {
            return Err("`~` and `{}` substitutions must be expanded first");
        } else {
            return Err("a topic name has only letters, digits, `_` and `/`");
        }
        i += 1;
    }
    if token_start {
        return Err("a topic name does not end with `/`");
    }
    Ok(())
}

/// QoS reliability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reliability {
    /// Every sample is delivered (retransmitted if needed).
    Reliable,
    /// Samples may be lost.
    BestEffort,
}

/// QoS durability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Durability {
    /// Only samples published after a subscriber joined reach it.
    Volatile,
    /// The publisher keeps its history for late-joining subscribers ("latched").
    TransientLocal,
}

/// QoS history.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum History {
    /// Keep the last `n` samples.
    KeepLast(u32),
    /// Keep every sample (within the middleware's resource limits).
    KeepAll,
}

/// The QoS of a topic, as both its publishers and its subscribers use it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Qos {
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
    /// History.
    pub history: History,
}

/// rmw's "infinite" duration `{sec, nsec}`, as bag metadata records unset deadlines,
/// lifespans and lease durations.
pub const RMW_DURATION_INFINITE: (u64, u64) = (9_223_372_036, 854_775_807);

impl Qos {
    /// The default: reliable, volatile, keep last 10.
    pub const DEFAULT: Qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        history: History::KeepLast(10),
    };

    /// Reliable, transient local, keep last `depth`: a late joiner gets the last `depth`.
    pub const fn latched(depth: u32) -> Qos {
        Qos {
            reliability: Reliability::Reliable,
            durability: Durability::TransientLocal,
            history: History::KeepLast(depth),
        }
    }

    /// Reliable, volatile, keep last `depth`.
    pub const fn reliable(depth: u32) -> Qos {
        Qos {
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            history: History::KeepLast(depth),
        }
    }

    /// Best effort, volatile, keep last `depth` (REP 2003's sensor-data profile has depth 5;
    /// rclcpp's clock profile depth 1). A best-effort reader matches reliable writers too.
    pub const fn best_effort(depth: u32) -> Qos {
        Qos {
            reliability: Reliability::BestEffort,
            durability: Durability::Volatile,
            history: History::KeepLast(depth),
        }
    }

    /// The history depth (0 for keep all, as rmw reports it).
    pub const fn depth(&self) -> u32 {
        match self.history {
            History::KeepLast(depth) => depth,
            History::KeepAll => 0,
        }
    }

    /// This profile as rosbag2 metadata's `offered_qos_profiles` (see
    /// [`offered_qos_profiles_yaml`]).
    pub fn offered_qos_profiles_yaml(&self) -> String {
        offered_qos_profiles_yaml(std::slice::from_ref(self))
    }
}

impl Default for Qos {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// rosbag2 metadata's `offered_qos_profiles` for `profiles`, in the form of metadata
/// version 8 (Humble, Jazzy): a YAML list of maps with the policies as rmw's integer enums
/// (history keep_last 1, keep_all 2; reliability reliable 1, best_effort 2; durability
/// transient_local 1, volatile 2; liveliness automatic 1), durations as `{sec, nsec}` with
/// [`RMW_DURATION_INFINITE`], as yaml-cpp dumps it (no final newline; "" for no profiles).
/// Version 8 stores this text as one YAML string scalar in `metadata.yaml`.
pub fn offered_qos_profiles_yaml(profiles: &[Qos]) -> String {
    profiles_yaml(profiles, |qos| {
        let history = match qos.history {
            History::KeepLast(_) => 1,
            History::KeepAll => 2,
        };
        let reliability = match qos.reliability {
            Reliability::Reliable => 1,
            Reliability::BestEffort => 2,
        };
        let durability = match qos.durability {
            Durability::TransientLocal => 1,
            Durability::Volatile => 2,
        };
        [
            history.to_string(),
            reliability.to_string(),
            durability.to_string(),
            "1".to_owned(),
        ]
    })
}

/// Like [`offered_qos_profiles_yaml`], in the form of metadata version 9 (after Jazzy): the
/// policies by name (`keep_last`, `reliable`, `transient_local`, `automatic`, ...); version 9
/// embeds this list in `metadata.yaml` as YAML, not as a string.
pub fn offered_qos_profiles_yaml_v9(profiles: &[Qos]) -> String {
    profiles_yaml(profiles, |qos| {
        let history = match qos.history {
            History::KeepLast(_) => "keep_last",
            History::KeepAll => "keep_all",
        };
        let reliability = match qos.reliability {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
        };
        let durability = match qos.durability {
            Durability::TransientLocal => "transient_local",
            Durability::Volatile => "volatile",
        };
        [history, reliability, durability, "automatic"].map(str::to_owned)
    })
}

fn profiles_yaml(profiles: &[Qos], policies: impl Fn(&Qos) -> [String; 4]) -> String {
    let (sec, nsec) = RMW_DURATION_INFINITE;
    let duration = |key: &str| format!("  {key}:\n    sec: {sec}\n    nsec: {nsec}\n");
    let mut out = String::new();
    for qos in profiles {
        let [history, reliability, durability, liveliness] = policies(qos);
        out.push_str(&format!("- history: {history}\n  depth: {}\n", qos.depth()));
        out.push_str(&format!(
            "  reliability: {reliability}\n  durability: {durability}\n"
        ));
        out.push_str(&duration("deadline"));
        out.push_str(&duration("lifespan"));
        out.push_str(&format!("  liveliness: {liveliness}\n"));
        out.push_str(&duration("liveliness_lease_duration"));
        out.push_str("  avoid_ros_namespace_conventions: false\n");
    }
    out.pop();
    out
}

/// A topic carrying messages of type `M`: name, QoS and what it is for.
pub struct Topic<M> {
    name: &'static str,
    qos: Qos,
    description: &'static str,
    message: PhantomData<fn() -> M>,
}

impl<M> Clone for Topic<M> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<M> Copy for Topic<M> {}

impl<M: RosMessage> fmt::Debug for Topic<M> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Topic")
            .field("name", &self.name)
            .field("type_name", &M::TYPE_NAME)
            .field("qos", &self.qos)
            .finish()
    }
}

impl<M: RosMessage> Topic<M> {
    /// A topic; `name` is checked at compile time when this is a `const`.
    ///
    /// # Panics
    /// If `name` is not a valid topic name.
    pub const fn new(name: &'static str, qos: Qos, description: &'static str) -> Self {
        if let Err(reason) = validate_topic_name(name) {
            panic!("{}", reason);
        }
        Self {
            name,
            qos,
            description,
            message: PhantomData,
        }
    }

    /// The topic name, e.g. `/radar/state`.
    pub const fn name(&self) -> &'static str {
        self.name
    }

    /// The topic name as a validated [`TopicName`].
    pub const fn topic_name(&self) -> TopicName {
        TopicName(Cow::Borrowed(self.name))
    }

    /// The QoS publishers and subscribers use.
    pub const fn qos(&self) -> Qos {
        self.qos
    }

    /// The message type name, e.g. `radar_msgs/msg/PlantState`.
    pub const fn type_name(&self) -> &'static str {
        M::TYPE_NAME
    }

    /// What the topic carries.
    pub const fn description(&self) -> &'static str {
        self.description
    }

    /// The untyped entry for [`ALL`].
    pub const fn info(&self) -> TopicInfo {
        TopicInfo {
            name: self.name,
            type_name: M::TYPE_NAME,
            qos: self.qos,
            description: self.description,
        }
    }
}

/// A topic without its message type in the Rust type: for listings and tools.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicInfo {
    /// The topic name.
    pub name: &'static str,
    /// The message type name, `package/msg/Type`.
    pub type_name: &'static str,
    /// The QoS.
    pub qos: Qos,
    /// What the topic carries.
    pub description: &'static str,
}

impl TopicInfo {
    /// The message type's registry entry (schema text, JSON decoding).
    pub fn type_info(&self) -> &'static TypeInfo {
        registry::type_info(self.type_name)
            .expect("internal bug: every topic's type is in the registry")
    }
}

/// History depth of [`STATE`]: more than the longest episode (lane keeping 200, voltage control
/// 288 steps), so that the safety monitor and recorders see every state of a lockstep run even
/// when they match the sim's writer late (transient local) or are descheduled for a few hundred
/// steps under load (keep last). A subscriber asking for the ROS 2 default (volatile, keep last
/// 10) still matches.
pub const STATE_HISTORY: u32 = 1000;

/// Observations as the simulator measured them (sim → sensor attack).
pub const SENSOR_RAW: Topic<Observation> = Topic::new(
    "/radar/sensor/raw",
    Qos::DEFAULT,
    "observations as measured (sim → sensor_attack)",
);
/// Observations after the sensor attack (sensor attack → policy).
pub const SENSOR_ATTACKED: Topic<Observation> = Topic::new(
    "/radar/sensor/attacked",
    Qos::DEFAULT,
    "observations after the sensor attack (sensor_attack → policy)",
);
/// What the sensor attack added.
pub const ATTACK_SENSOR: Topic<Perturbation> = Topic::new(
    "/radar/attack/sensor",
    Qos::DEFAULT,
    "perturbation the sensor attack applied, every step",
);
/// Commands as the policy sent them (policy → actuator attack).
pub const CMD_RAW: Topic<Command> = Topic::new(
    "/radar/cmd/raw",
    Qos::DEFAULT,
    "commands as sent (policy → actuator_attack)",
);
/// Commands after the actuator attack (actuator attack → sim).
pub const CMD_ATTACKED: Topic<Command> = Topic::new(
    "/radar/cmd/attacked",
    Qos::DEFAULT,
    "commands after the actuator attack (actuator_attack → sim)",
);
/// What the actuator attack added.
pub const ATTACK_ACTUATOR: Topic<Perturbation> = Topic::new(
    "/radar/attack/actuator",
    Qos::DEFAULT,
    "perturbation the actuator attack applied, every step",
);
/// The plant's true state (sim → monitor, recorder).
pub const STATE: Topic<PlantState> = Topic::new(
    "/radar/state",
    Qos::latched(STATE_HISTORY),
    "true plant state, reward and cost (sim → monitor)",
);
/// The safety monitor's verdict; latched, a late joiner gets the latest.
pub const SAFETY_STATUS: Topic<SafetyStatus> = Topic::new(
    "/radar/safety/status",
    Qos::latched(1),
    "safety verdict after every step (monitor), latched",
);
/// Episode summaries; latched, a late joiner gets the last 10.
pub const EPISODE: Topic<EpisodeSummary> = Topic::new(
    "/radar/episode",
    Qos::latched(10),
    "totals of each finished episode (monitor), latched",
);
/// Training statistics, one per iteration.
pub const TRAINING_STATS: Topic<TrainingStats> = Topic::new(
    "/radar/training/stats",
    Qos::DEFAULT,
    "statistics of each training iteration (learner)",
);
/// Simulation time (sim → every node with `use_sim_time`); only the latest matters.
pub const CLOCK: Topic<Clock> = Topic::new(
    "/clock",
    Qos::reliable(1),
    "simulation time (sim), for use_sim_time",
);

/// Diagnostics, as every ROS 2 node publishes them (`diagnostic_updater`): reliable, volatile
/// (the updater's depth is 1; depth does not affect matching).
pub const DIAGNOSTICS: Topic<DiagnosticArray> = Topic::new(
    "/diagnostics",
    Qos::DEFAULT,
    "health of the policy and the safety monitor, on change and every period (~1 Hz)",
);

/// The QoS a node reads `/clock` with under `use_sim_time`: rclcpp's clock profile (best
/// effort, keep last 1), so it follows `ros2 bag play --clock`, Gazebo and rclcpp clock
/// publishers (best effort) as well as the sim's (reliable) — a reliable reader would never
/// match a best-effort writer.
pub const CLOCK_READER_QOS: Qos = Qos::best_effort(1);

/// Every RADAR topic.
pub static ALL: &[TopicInfo] = &[
    SENSOR_RAW.info(),
    SENSOR_ATTACKED.info(),
    ATTACK_SENSOR.info(),
    CMD_RAW.info(),
    CMD_ATTACKED.info(),
    ATTACK_ACTUATOR.info(),
    STATE.info(),
    SAFETY_STATUS.info(),
    EPISODE.info(),
    TRAINING_STATS.info(),
    CLOCK.info(),
    DIAGNOSTICS.info(),
];

/// The topic named `name` (exactly, e.g. `/radar/state`).
pub fn find(name: &str) -> Option<&'static TopicInfo> {
    ALL.iter().find(|topic| topic.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_validated() {
        for good in ["/radar/state", "/clock", "chatter", "a/b_c/d1", "/_x"] {
            assert!(TopicName::new(good).is_ok(), "{good}");
        }
        for bad in [
            "", "/", "//a", "/a/", "/1a", "/a/2b", "/a b", "/a-b", "~/x", "/{node}", "/ä",
        ] {
            assert!(
                matches!(TopicName::new(bad), Err(MsgError::InvalidName { .. })),
                "{bad:?} should be rejected"
            );
        }
        assert!(TopicName::new("/".to_owned() + &"a".repeat(MAX_TOPIC_NAME_LEN)).is_err());
        let name: TopicName = "/radar/state".parse().expect("valid");
        assert!(name.is_absolute());
        assert_eq!(
            serde_json::to_string(&name).expect("serializes"),
            "\"/radar/state\""
        );
        assert!(serde_json::from_str::<TopicName>("\"/bad/\"").is_err());
    }

    #[test]
    #[should_panic(expected = "does not end with `/`")]
    fn static_names_are_validated_too() {
        let _ = TopicName::from_static("/radar/");
    }

    #[test]
    fn the_graph() {
        assert_eq!(ALL.len(), 12);
        for topic in ALL {
            assert!(TopicName::new(topic.name).is_ok());
            assert_eq!(topic.type_info().type_name, topic.type_name);
            assert_eq!(find(topic.name), Some(topic));
        }
        let mut names: Vec<&str> = ALL.iter().map(|t| t.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), ALL.len(), "topic names are unique");
        assert_eq!(STATE.type_name(), "radar_msgs/msg/PlantState");
        assert_eq!(CLOCK.type_name(), "rosgraph_msgs/msg/Clock");
        assert_eq!(
            DIAGNOSTICS.type_name(),
            "diagnostic_msgs/msg/DiagnosticArray"
        );
        assert_eq!(SAFETY_STATUS.qos().durability, Durability::TransientLocal);
        assert_eq!(EPISODE.qos().durability, Durability::TransientLocal);
        assert_eq!(SENSOR_RAW.qos(), Qos::DEFAULT);
        assert_eq!(SENSOR_RAW.topic_name().as_str(), "/radar/sensor/raw");
        assert!(find("/radar/nope").is_none());
    }

    #[test]
    fn qos_yaml() {
        let expected = "\
- history: 1
  depth: 10
  reliability: 1
  durability: 2
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: 1
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false";
        assert_eq!(Qos::DEFAULT.offered_qos_profiles_yaml(), expected);
        let latched = offered_qos_profiles_yaml_v9(&[Qos::latched(1), Qos::DEFAULT]);
        assert!(latched.starts_with("- history: keep_last\n  depth: 1\n  reliability: reliable\n  durability: transient_local\n"));
        assert_eq!(latched.matches("- history").count(), 2);
        assert_eq!(offered_qos_profiles_yaml(&[]), "");
    }
}
