//! `radar topic list` and `radar topic echo TOPIC`: inspect the live graph where no ROS 2 is
//! installed (what `ros2 topic list` / `ros2 topic echo` show), over the node runtime.
//!
//! DDS settings come from the environment as for every node: `ROS_DOMAIN_ID`, and
//! `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` for a loopback-only participant.

use std::io::Write as _;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use clap::Subcommand;
use radar_msgs::topics::{self, Qos};
use radar_msgs::{MsgError, RosMessage, TypeInfo, TypeVisitor};
use radar_node_runtime::{Node, NodeOptions, WaitOutcome};

#[derive(Debug, Subcommand)]
pub enum TopicCommand {
    /// The RADAR graph's topics with their types and QoS; with --wait, also how many
    /// publishers each has right now.
    List {
        /// Seconds to listen for publishers before printing (0: do not touch DDS).
        #[arg(long, default_value_t = 0.0)]
        wait: f64,
    },
    /// Print the messages arriving on a topic as JSON lines (like `ros2 topic echo`).
    Echo {
        /// Topic name, e.g. /radar/attack/actuator.
        topic: String,
        /// Message type for topics outside the RADAR graph (e.g. std_msgs/msg/Float64MultiArray
        /// on a remapped policy input).
        #[arg(long = "type")]
        type_name: Option<String>,
        /// Exit after this many messages.
        #[arg(long, short = 'n')]
        limit: Option<u64>,
        /// Fail if nothing arrives within this many seconds (0: wait forever).
        #[arg(long, default_value_t = 0.0)]
        timeout: f64,
    },
}

fn node(name: &str) -> anyhow::Result<Node> {
    NodeOptions::new(name)
        .args(super::node_argv())
        .handle_signals(true)
        .parameter_services(false)
        .build()
        .context("starting the DDS participant")
}

fn echo<M: RosMessage + 'static>(
    topic: &str,
    qos: Qos,
    limit: Option<u64>,
    timeout: f64,
) -> anyhow::Result<()> {
    let mut node = node("radar_topic_echo")?;
    let sub = node.subscription_on::<M>(topic, qos)?;
    let started = Instant::now();
    let mut seen = 0u64;
    let mut out = std::io::stdout().lock();
    loop {
        if node.wait(Duration::from_millis(100))? == WaitOutcome::Shutdown {
            return Ok(());
        }
        while let Some(r) = sub.take_received() {
            let line = serde_json::json!({
                "topic": topic,
                "type": M::TYPE_NAME,
                "source_timestamp_ns": r.source_timestamp_ns,
                "message": r.message,
            });
            if writeln!(out, "{line}").is_err() {
                return Ok(());
            }
            seen += 1;
            if limit.is_some_and(|n| seen >= n) {
                return Ok(());
            }
        }
        if seen == 0 && timeout > 0.0 && started.elapsed().as_secs_f64() > timeout {
            bail!(
                "no message on {topic} within {timeout} s (domain {}; is the graph running, with the same ROS_DOMAIN_ID?)",
                node.domain_id()
            );
        }
    }
}

pub fn run(cmd: TopicCommand) -> anyhow::Result<()> {
    match cmd {
        TopicCommand::List { wait } => {
            if !(wait.is_finite() && (0.0..=3600.0).contains(&wait)) {
                bail!("--wait must be a number of seconds in [0, 3600], got {wait}");
            }
            let counts: Vec<Option<usize>> = if wait > 0.0 {
                let mut n = node("radar_topic_list")?;
                let mut probes = Vec::new();
                for t in topics::ALL {
                    probes.push(publisher_probe(&mut n, t.name, t.type_name, t.qos)?);
                }
                std::thread::sleep(Duration::from_secs_f64(wait));
                probes.iter().map(|p| Some(p())).collect()
            } else {
                vec![None; topics::ALL.len()]
            };
            for (t, c) in topics::ALL.iter().zip(counts) {
                let pubs = c.map_or(String::new(), |c| format!("  [{c} publisher(s)]"));
                println!("{:<26} {:<34} {}{pubs}", t.name, t.type_name, t.description);
            }
            Ok(())
        }
        TopicCommand::Echo {
            topic,
            type_name,
            limit,
            timeout,
        } => {
            let (ty, qos) = match (topics::find(&topic), type_name) {
                (_, Some(ty)) => (ty, topics::find(&topic).map_or(Qos::DEFAULT, |t| t.qos)),
                (Some(t), None) => (t.type_name.to_string(), t.qos),
                (None, None) => bail!(
                    "{topic} is not a RADAR topic (see `radar topic list`); give its type with --type"
                ),
            };
            let echo = Echo {
                topic: &topic,
                qos,
                limit,
                timeout,
            };
            radar_msgs::visit(&ty, echo).map_err(|e| match e {
                MsgError::UnknownType(t) => anyhow::anyhow!(
                    "cannot decode type `{t}`: radar topic echo knows {}",
                    known_types()
                ),
                e => e.into(),
            })?
        }
    }
}

/// The types `radar topic echo` decodes, for error messages.
fn known_types() -> String {
    let names: Vec<&str> = radar_msgs::registry::types()
        .iter()
        .map(|t| t.type_name)
        .collect();
    names.join(", ")
}

/// `radar topic echo` of one topic, with the Rust type of its type name.
struct Echo<'a> {
    topic: &'a str,
    qos: Qos,
    limit: Option<u64>,
    timeout: f64,
}

impl TypeVisitor for Echo<'_> {
    type Output = anyhow::Result<()>;
    fn visit<M: RosMessage + 'static>(self, _: &'static TypeInfo) -> Self::Output {
        echo::<M>(self.topic, self.qos, self.limit, self.timeout)
    }
}

/// Counts the publishers of a topic through a subscription of its type.
struct Probe<'a> {
    node: &'a mut Node,
    name: &'a str,
    qos: Qos,
}

impl TypeVisitor for Probe<'_> {
    type Output = anyhow::Result<Box<dyn Fn() -> usize>>;
    fn visit<M: RosMessage + 'static>(self, _: &'static TypeInfo) -> Self::Output {
        let s = self.node.subscription_on::<M>(self.name, self.qos)?;
        Ok(Box::new(move || s.publisher_count()))
    }
}

/// A subscription used only to count the publishers of a topic.
fn publisher_probe(
    node: &mut Node,
    name: &str,
    type_name: &str,
    qos: Qos,
) -> anyhow::Result<Box<dyn Fn() -> usize>> {
    radar_msgs::visit(type_name, Probe { node, name, qos })?
}
