//! The launcher's recorder: one subscription per graph topic on the launcher's own node,
//! every received message written to a [`BagWriter`] — each step once: in lockstep the sim
//! re-sends a step whose command is late (and the nodes downstream answer it again), so a
//! message for the same (episode, step) as the last one recorded on its topic is a re-send
//! and is not written again.

use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use radar_bags::{BagWriter, TopicSpec, WriterOptions};
use radar_msgs::topics::{History, Qos};
use radar_msgs::{RosMessage, topics};
use radar_node_runtime::{Node, Subscription};

use crate::LaunchError;

/// History depth of the recorder's readers.
const READER_DEPTH: u32 = 4096;

fn io(e: impl std::fmt::Display) -> LaunchError {
    LaunchError::Io(e.to_string())
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// A per-step graph message: its (episode, step).
trait Stepped {
    fn episode_step(&self) -> (u32, u32);
}

macro_rules! stepped {
    ($($t:ty),*) => {$(
        impl Stepped for $t {
            fn episode_step(&self) -> (u32, u32) {
                (self.episode, self.step)
            }
        }
    )*};
}

stepped!(
    radar_msgs::Observation,
    radar_msgs::Perturbation,
    radar_msgs::Command,
    radar_msgs::PlantState,
    radar_msgs::SafetyStatus
);

struct Tap<M> {
    name: &'static str,
    sub: Subscription<M>,
    /// (episode, step) of the last message written.
    last: Option<(u32, u32)>,
}

impl<M: RosMessage + Stepped + 'static> Tap<M> {
    fn new(
        node: &mut Node,
        topic: topics::Topic<M>,
        bag: &mut BagWriter,
    ) -> Result<Self, LaunchError> {
        bag.add_topic(TopicSpec::from_topic(&topic).with_qos(&[topic.qos()]))
            .map_err(io)?;
        Ok(Tap {
            name: topic.name(),
            // A deep reader history: the drain runs between waits, nothing may be replaced.
            sub: node
                .subscription_on::<M>(
                    topic.name(),
                    Qos {
                        history: History::KeepLast(READER_DEPTH),
                        ..topic.qos()
                    },
                )
                .map_err(io)?,
            last: None,
        })
    }

    fn drain(&mut self, bag: &mut BagWriter) -> Result<(), LaunchError> {
        while let Some(r) = self.sub.take_received() {
            let at = Some(r.message.episode_step());
            if at == self.last {
                continue;
            }
            self.last = at;
            let log = r
                .received_timestamp_ns
                .filter(|&t| t > 0)
                .map(|t| t as u64)
                .unwrap_or_else(now_ns);
            let publish = r
                .source_timestamp_ns
                .filter(|&t| t > 0)
                .map(|t| t as u64)
                .unwrap_or(log);
            bag.write(self.name, &r.message, log, publish)
                .map_err(|e| LaunchError::Io(format!("recording {}: {e}", self.name)))?;
        }
        Ok(())
    }

    fn matched(&self) -> bool {
        self.sub.publisher_count() > 0
    }
}

/// Records every graph topic (except `/radar/episode`, whose subscription the launcher
/// already has: it hands those summaries in through [`Recorder::write_episode`]).
pub(crate) struct Recorder {
    bag: Option<BagWriter>,
    sensor_raw: Tap<radar_msgs::Observation>,
    sensor_attacked: Tap<radar_msgs::Observation>,
    attack_sensor: Tap<radar_msgs::Perturbation>,
    cmd_raw: Tap<radar_msgs::Command>,
    cmd_attacked: Tap<radar_msgs::Command>,
    attack_actuator: Tap<radar_msgs::Perturbation>,
    state: Tap<radar_msgs::PlantState>,
    safety: Tap<radar_msgs::SafetyStatus>,
}

impl Recorder {
    /// Creates the bag `dir` and the subscriptions.
    pub(crate) fn new(node: &mut Node, dir: &Path) -> Result<Self, LaunchError> {
        let mut bag = BagWriter::create(dir, WriterOptions::default())
            .map_err(|e| LaunchError::Io(format!("--record {}: {e}", dir.display())))?;
        let b = &mut bag;
        let sensor_raw = Tap::new(node, topics::SENSOR_RAW, b)?;
        let sensor_attacked = Tap::new(node, topics::SENSOR_ATTACKED, b)?;
        let attack_sensor = Tap::new(node, topics::ATTACK_SENSOR, b)?;
        let cmd_raw = Tap::new(node, topics::CMD_RAW, b)?;
        let cmd_attacked = Tap::new(node, topics::CMD_ATTACKED, b)?;
        let attack_actuator = Tap::new(node, topics::ATTACK_ACTUATOR, b)?;
        let state = Tap::new(node, topics::STATE, b)?;
        let safety = Tap::new(node, topics::SAFETY_STATUS, b)?;
        let e = topics::EPISODE;
        bag.add_topic(TopicSpec::from_topic(&e).with_qos(&[e.qos()]))
            .map_err(io)?;
        Ok(Recorder {
            bag: Some(bag),
            sensor_raw,
            sensor_attacked,
            attack_sensor,
            cmd_raw,
            cmd_attacked,
            attack_actuator,
            state,
            safety,
        })
    }

    /// Writes every message waiting.
    pub(crate) fn drain(&mut self) -> Result<(), LaunchError> {
        let Some(bag) = self.bag.as_mut() else {
            return Ok(());
        };
        self.sensor_raw.drain(bag)?;
        self.sensor_attacked.drain(bag)?;
        self.attack_sensor.drain(bag)?;
        self.cmd_raw.drain(bag)?;
        self.cmd_attacked.drain(bag)?;
        self.attack_actuator.drain(bag)?;
        self.state.drain(bag)?;
        self.safety.drain(bag)
    }

    /// Writes one episode summary received by the launcher.
    pub(crate) fn write_episode(
        &mut self,
        r: &radar_node_runtime::Received<radar_msgs::EpisodeSummary>,
    ) -> Result<(), LaunchError> {
        let Some(bag) = self.bag.as_mut() else {
            return Ok(());
        };
        let log = r
            .received_timestamp_ns
            .filter(|&t| t > 0)
            .map(|t| t as u64)
            .unwrap_or_else(now_ns);
        let publish = r
            .source_timestamp_ns
            .filter(|&t| t > 0)
            .map(|t| t as u64)
            .unwrap_or(log);
        bag.write(topics::EPISODE.name(), &r.message, log, publish)
            .map_err(|e| LaunchError::Io(format!("recording /radar/episode: {e}")))
    }

    /// The topics among `names` whose publishers the recorder does not see yet.
    fn unmatched<'a>(&self, names: &[&'a str]) -> Vec<&'a str> {
        let all = [
            (self.sensor_raw.matched(), self.sensor_raw.name),
            (self.sensor_attacked.matched(), self.sensor_attacked.name),
            (self.attack_sensor.matched(), self.attack_sensor.name),
            (self.cmd_raw.matched(), self.cmd_raw.name),
            (self.cmd_attacked.matched(), self.cmd_attacked.name),
            (self.attack_actuator.matched(), self.attack_actuator.name),
            (self.state.matched(), self.state.name),
            (self.safety.matched(), self.safety.name),
        ];
        names
            .iter()
            .copied()
            .filter(|n| !all.iter().any(|(m, name)| *m && name == n))
            .collect()
    }

    /// Waits until the recorder sees a publisher on each of `names`.
    pub(crate) fn wait_matched(
        &self,
        names: &[&str],
        until: Instant,
        mut alive: impl FnMut() -> Result<(), LaunchError>,
    ) -> Result<(), LaunchError> {
        loop {
            let missing = self.unmatched(names);
            if missing.is_empty() {
                return Ok(());
            }
            alive()?;
            if Instant::now() > until {
                return Err(LaunchError::Timeout(format!(
                    "recorder: no publisher matched on {}",
                    missing.join(", ")
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Drains what is left and finishes the bag.
    pub(crate) fn finish(&mut self) -> Result<(), LaunchError> {
        let drained = self.drain();
        let finished = match self.bag.take() {
            Some(bag) => bag
                .finish()
                .map(|_| ())
                .map_err(|e| LaunchError::Io(format!("finishing the bag: {e}"))),
            None => Ok(()),
        };
        drained.and(finished)
    }
}
