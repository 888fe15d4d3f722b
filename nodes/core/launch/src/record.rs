//! The one recorder of the live graph, behind `radar launch --record` and `radar record`: one
//! subscription per recorded topic on the caller's node (its type chosen by name through
//! `radar_msgs::visit`), every received message written to a [`BagWriter`] — each step once:
//! in lockstep the sim re-sends a step whose command is late (and the stages downstream answer
//! it again), so a per-step message for the same (episode, step) as the last one recorded on
//! its topic is a re-send and is not written again.

use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use radar_bags::{BagWriter, TopicSpec, WriterOptions};
use radar_msgs::topics::{History, Qos, TopicInfo};
use radar_msgs::{RosMessage, TypeInfo, TypeVisitor};
use radar_node_runtime::{Node, Received, Subscription};

use crate::LaunchError;

/// History depth of the recorder's readers (it drains between waits: nothing may be replaced).
const READER_DEPTH: u32 = 4096;

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Log and publish times of a received sample: the reception time (now when the middleware
/// did not say) and the publisher's time (the log time when it did not say).
fn times<M>(r: &Received<M>) -> (u64, u64) {
    let log = r
        .received_timestamp_ns
        .filter(|&t| t > 0)
        .map_or_else(now_ns, |t| t as u64);
    let publish = r
        .source_timestamp_ns
        .filter(|&t| t > 0)
        .map_or(log, |t| t as u64);
    (log, publish)
}

/// One recorded topic.
trait Tap {
    fn name(&self) -> &str;
    fn matched(&self) -> bool;
    /// Writes every message waiting; returns how many were written.
    fn drain(&mut self, bag: &mut BagWriter) -> Result<u64, LaunchError>;
}

struct Typed<M> {
    name: String,
    sub: Subscription<M>,
    /// (episode, step) of the last per-step message written.
    last: Option<(u32, u32)>,
}

impl<M: RosMessage + 'static> Tap for Typed<M> {
    fn name(&self) -> &str {
        &self.name
    }

    fn matched(&self) -> bool {
        self.sub.publisher_count() > 0
    }

    fn drain(&mut self, bag: &mut BagWriter) -> Result<u64, LaunchError> {
        let mut n = 0;
        while let Some(r) = self.sub.take_received() {
            if let Some(at) = r.message.episode_step() {
                if self.last == Some(at) {
                    continue;
                }
                self.last = Some(at);
            }
            let (log, publish) = times(&r);
            bag.write(&self.name, &r.message, log, publish)
                .map_err(|e| LaunchError::Io(format!("recording {}: {e}", self.name)))?;
            n += 1;
        }
        Ok(n)
    }
}

/// Subscribes to one topic with the Rust type of its type name.
struct Subscribe<'a> {
    node: &'a mut Node,
    name: &'a str,
    qos: Qos,
}

impl TypeVisitor for Subscribe<'_> {
    type Output = Result<Box<dyn Tap>, LaunchError>;

    fn visit<M: RosMessage + 'static>(self, _: &'static TypeInfo) -> Self::Output {
        let qos = Qos {
            history: History::KeepLast(READER_DEPTH),
            ..self.qos
        };
        let sub = self
            .node
            .subscription_on::<M>(self.name, qos)
            .map_err(|e| LaunchError::Io(format!("subscribing to {}: {e}", self.name)))?;
        Ok(Box::new(Typed::<M> {
            name: self.name.to_owned(),
            sub,
            last: None,
        }))
    }
}

/// The default age at which a live recorder closes a chunk: a crash (`kill -9`, power loss
/// after the OS wrote it) loses at most about this much of the recording.
pub const LIVE_CHUNK_MAX_AGE: Duration = Duration::from_secs(1);

/// Records topics of the live graph into a bag.
pub struct LiveRecorder {
    bag: Option<BagWriter>,
    taps: Vec<Box<dyn Tap>>,
}

impl std::fmt::Debug for LiveRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let topics: Vec<&str> = self.taps.iter().map(|t| t.name()).collect();
        f.debug_struct("LiveRecorder")
            .field("topics", &topics)
            .field("messages", &self.message_count())
            .field("finished", &self.bag.is_none())
            .finish()
    }
}

impl LiveRecorder {
    /// The writer options of a live recording: the defaults, with chunks closed at
    /// `max_chunk_age` (see [`LIVE_CHUNK_MAX_AGE`]) as well as at 1 MiB.
    pub fn options(max_chunk_age: Duration) -> WriterOptions {
        WriterOptions {
            chunk_max_age: Some(max_chunk_age),
            ..WriterOptions::default()
        }
    }

    /// Creates the bag `dir` (it must not exist, or be empty); no topic yet.
    pub fn create(dir: &Path, options: WriterOptions) -> Result<Self, LaunchError> {
        let bag = BagWriter::create(dir, options)
            .map_err(|e| LaunchError::Io(format!("{}: {e}", dir.display())))?;
        Ok(LiveRecorder {
            bag: Some(bag),
            taps: Vec::new(),
        })
    }

    fn bag(&mut self) -> Result<&mut BagWriter, LaunchError> {
        self.bag
            .as_mut()
            .ok_or_else(|| LaunchError::Io("the bag is already finished".into()))
    }

    /// Subscribes to `info` on `node` and records what arrives.
    pub fn record(&mut self, node: &mut Node, info: &TopicInfo) -> Result<(), LaunchError> {
        self.add(info)?;
        let tap = radar_msgs::visit(
            info.type_name,
            Subscribe {
                node,
                name: info.name,
                qos: info.qos,
            },
        )
        .map_err(|e| LaunchError::Input(format!("{}: {e}", info.name)))??;
        self.taps.push(tap);
        Ok(())
    }

    /// Adds `info` to the bag without subscribing: the caller already reads it and hands its
    /// messages in through [`LiveRecorder::write`].
    pub fn add(&mut self, info: &TopicInfo) -> Result<(), LaunchError> {
        self.bag()?
            .add_topic(TopicSpec::from_info(info).with_qos(&[info.qos]))
            .map_err(|e| LaunchError::Io(format!("adding {} to the bag: {e}", info.name)))
    }

    /// Writes one message the caller received on `topic` (added with [`LiveRecorder::add`]).
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        r: &Received<M>,
    ) -> Result<(), LaunchError> {
        let (log, publish) = times(r);
        self.bag()?
            .write(topic, &r.message, log, publish)
            .map_err(|e| LaunchError::Io(format!("recording {topic}: {e}")))
    }

    /// Writes every message waiting, then closes the open chunk if it is older than the
    /// options' `chunk_max_age`; returns how many messages were written. Call it between
    /// waits.
    pub fn drain(&mut self) -> Result<u64, LaunchError> {
        let Some(bag) = self.bag.as_mut() else {
            return Ok(0);
        };
        let mut n = 0;
        for t in &mut self.taps {
            n += t.drain(bag)?;
        }
        bag.tick()
            .map_err(|e| LaunchError::Io(format!("closing a chunk: {e}")))?;
        Ok(n)
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.bag.as_ref().map_or(0, BagWriter::message_count)
    }

    /// The topics among `names` on which the recorder does not see a publisher yet.
    pub fn unmatched<'a>(&self, names: &[&'a str]) -> Vec<&'a str> {
        names
            .iter()
            .copied()
            .filter(|n| !self.taps.iter().any(|t| t.name() == *n && t.matched()))
            .collect()
    }

    /// Waits until the recorder sees a publisher on each of `names`; `alive` is polled in
    /// between (an error there ends the wait).
    pub fn wait_matched(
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

    /// Drains what is left and finishes the bag (also when draining failed); returns the
    /// number of messages written. A second call does nothing.
    pub fn finish(&mut self) -> Result<u64, LaunchError> {
        let drained = self.drain();
        let count = self.message_count();
        let finished = match self.bag.take() {
            Some(bag) => bag
                .finish()
                .map(|_| ())
                .map_err(|e| LaunchError::Io(format!("finishing the bag: {e}"))),
            None => Ok(()),
        };
        drained.and(finished).map(|_| count)
    }
}
