//! `radar replay` (SPEC §5.2), in two modes.
//!
//! * `radar replay DIR [--rate R] [--loop] [--topics T…] [--clock | --no-clock]` republishes
//!   the bag over DDS like `ros2 bag play`: every message at its recorded log time (the deltas
//!   scaled by 1/R), on its recorded topic with its recorded type, with the QoS the bag's
//!   metadata says was offered, and `/clock` (rosgraph_msgs/Clock) from bag time.
//! * `radar replay DIR --policy POLICY.json [--json OUT]` re-runs the recorded observations
//!   (`/radar/sensor/attacked`) through a frozen policy and compares its actions with the
//!   recorded commands (`/radar/cmd/raw`) of the same episode and step.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use clap::Args;
use radar_bags::BagReader;
use radar_bags::metadata::parse_offered_qos_profiles;
use radar_msgs::builtin_interfaces::Time;
use radar_msgs::rosgraph_msgs::Clock;
use radar_msgs::topics::{self, Durability, History, Qos};
use radar_msgs::{Command, MsgError, Observation, RosMessage, TypeInfo, TypeVisitor};
use radar_node_runtime::{CDR_LE_HEADER, Node, NodeOptions, Publisher};
use radar_policy_runtime::FrozenPolicy;
use serde::Serialize;

use crate::output::write_atomic;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The bag directory (or one .mcap file).
    dir: PathBuf,
    /// Frozen policy (policy.json) to re-run the recorded observations through, instead of
    /// publishing the bag.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Also write the report as JSON (`-` = stdout): the policy comparison, or what the
    /// playback published.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Playback speed: 2 plays twice as fast, 0.5 at half speed (default 1).
    #[arg(long, conflicts_with = "policy")]
    rate: Option<f64>,
    /// Play the bag again and again until Ctrl-C / SIGTERM.
    #[arg(long = "loop", conflicts_with = "policy")]
    looping: bool,
    /// Publish only these topics of the bag (default: all of them).
    #[arg(long, num_args = 1.., value_name = "TOPIC", conflicts_with = "policy")]
    topics: Vec<String>,
    /// Publish /clock from bag time (the default; a /clock recorded in the bag is then not
    /// republished).
    #[arg(long, overrides_with = "no_clock")]
    clock: bool,
    /// Do not publish /clock (a recorded /clock is republished like any topic).
    #[arg(long, overrides_with = "clock", conflicts_with = "policy")]
    no_clock: bool,
    /// How often /clock is published, per second of wall time.
    #[arg(long, default_value_t = 100.0, value_name = "HZ")]
    clock_hz: f64,
    /// Before playing, wait up to this many seconds until every published topic has a
    /// subscriber (with volatile QoS, samples sent before a subscriber matched never reach it).
    #[arg(long, value_name = "SECONDS", conflicts_with = "policy")]
    wait_for_subscribers: Option<f64>,
    /// No progress lines on stderr.
    #[arg(long, short)]
    quiet: bool,
}

/// What a policy replay found.
#[derive(Debug, Serialize)]
struct ReplayReport {
    bag: String,
    policy: String,
    /// Matched (observation, command) pairs.
    steps: u64,
    /// Largest |policy(obs) − recorded command| over every matched pair and component.
    max_abs_action_diff: f64,
    /// Observations with no recorded command of the same episode and step.
    unmatched_observations: u64,
    /// Commands with no recorded observation of the same episode and step.
    unmatched_commands: u64,
}

pub fn run(a: &ReplayArgs) -> anyhow::Result<()> {
    if let Some(json) = &a.json {
        crate::output::check_output(json, "--json")?;
    }
    match &a.policy {
        Some(policy) => run_policy(a, policy),
        None => play(a),
    }
}

// ---- publishing a bag ------------------------------------------------------------------

/// Samples the writers keep for a slow reader on volatile topics: a playback burst (a high
/// --rate, a lockstep bag at several kHz) must not replace samples a reliable reader has not
/// acknowledged yet. Depth is not part of QoS matching, so every reader still matches.
const PLAY_DEPTH: u32 = 1000;

/// How long the player stays after the last sample so that reliable readers get their
/// retransmissions before the writers go away.
const LINGER: Duration = Duration::from_millis(500);

/// What the playback published.
#[derive(Debug, Serialize)]
struct PlayReport {
    bag: String,
    rate: f64,
    /// Passes over the bag (more than one with --loop).
    passes: u64,
    /// Messages published, over all passes (not counting /clock).
    messages: u64,
    /// Wall seconds from the first to the last message published.
    seconds: f64,
    /// messages / seconds.
    messages_per_second: f64,
    /// /clock messages published by the player.
    clock_messages: u64,
    /// Messages published per topic.
    topics: BTreeMap<String, u64>,
    /// Topics of the bag left out, with why.
    skipped: BTreeMap<String, String>,
}

/// A publisher for one bag topic, whatever its type.
trait Republisher {
    /// Publishes one recorded CDR payload (encapsulation header included).
    fn republish(&self, cdr: &[u8]) -> anyhow::Result<()>;
    /// Remote subscriptions matched now.
    fn subscribers(&self) -> usize;
}

impl<M: RosMessage> Republisher for Publisher<M> {
    fn republish(&self, cdr: &[u8]) -> anyhow::Result<()> {
        // Checked first: a payload that is not a valid M is not sent to the graph.
        let message = M::from_cdr(cdr)
            .with_context(|| format!("a recorded message is not a valid {}", M::TYPE_NAME))?;
        if cdr[..2] == CDR_LE_HEADER[..2] {
            // Little endian (what every ROS 2 writer sends): the recorded bytes, unchanged.
            self.publish_raw(cdr)?;
        } else {
            self.publish(&message)?;
        }
        Ok(())
    }

    fn subscribers(&self) -> usize {
        self.subscription_count()
    }
}

/// A publisher of one topic, with the Rust type of its type name.
struct Publish<'a> {
    node: &'a mut Node,
    topic: &'a str,
    qos: Qos,
}

impl TypeVisitor for Publish<'_> {
    type Output = anyhow::Result<Box<dyn Republisher>>;
    fn visit<M: RosMessage + 'static>(self, _: &'static TypeInfo) -> Self::Output {
        let p = self
            .node
            .publisher_on::<M>(self.topic, self.qos)
            .with_context(|| format!("creating a publisher on {}", self.topic))?;
        Ok(Box::new(p))
    }
}

/// A publisher for `type_name` (any form radar_msgs' registry knows), or `None` for a type
/// outside the registry.
fn republisher(
    node: &mut Node,
    topic: &str,
    type_name: &str,
    qos: Qos,
) -> anyhow::Result<Option<Box<dyn Republisher>>> {
    match radar_msgs::visit(type_name, Publish { node, topic, qos }) {
        Ok(p) => p.map(Some),
        Err(MsgError::UnknownType(_)) => Ok(None),
        Err(e) => Err(e.into()),
    }
}

/// The QoS to offer on `topic`: the first profile the bag recorded as offered; else the
/// RADAR topic's own; else the ROS 2 default. Volatile keep-last writers get at least
/// [`PLAY_DEPTH`] samples of history.
fn play_qos(topic: &str, type_name: &str, offered: &str) -> (Qos, &'static str) {
    let recorded = parse_offered_qos_profiles(offered)
        .ok()
        .and_then(|profiles| profiles.into_iter().flatten().next());
    let (qos, from) = match recorded {
        Some(q) => (q, "as recorded"),
        None => match topics::find(topic).filter(|t| {
            radar_msgs::type_info(type_name).is_some_and(|i| i.type_name == t.type_name)
        }) {
            Some(t) => (t.qos, "the RADAR topic's"),
            None => (Qos::DEFAULT, "the ROS 2 default"),
        },
    };
    let qos = match (qos.durability, qos.history) {
        (Durability::Volatile, History::KeepLast(d)) if d < PLAY_DEPTH => Qos {
            history: History::KeepLast(PLAY_DEPTH),
            ..qos
        },
        _ => qos,
    };
    (qos, from)
}

fn positive(name: &str, x: f64) -> anyhow::Result<f64> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        bail!("{name} must be a positive number, got {x}")
    }
}

fn play(a: &ReplayArgs) -> anyhow::Result<()> {
    let rate = positive("--rate", a.rate.unwrap_or(1.0))?;
    let clock_hz = positive("--clock-hz", a.clock_hz)?;
    if !(1e-3..=1e4).contains(&clock_hz) {
        bail!("--clock-hz must be between 0.001 and 10000, got {clock_hz}");
    }
    let wait = a
        .wait_for_subscribers
        .map(|s| {
            if s.is_finite() && s >= 0.0 {
                Ok(Duration::from_secs_f64(s))
            } else {
                bail!("--wait-for-subscribers must be a number of seconds ≥ 0, got {s}")
            }
        })
        .transpose()?;
    // --clock and --no-clock override each other: the one given last wins.
    let with_clock = a.clock || !a.no_clock;
    let reader =
        BagReader::open(&a.dir).with_context(|| format!("opening the bag {}", a.dir.display()))?;
    let info = reader
        .info()
        .with_context(|| format!("reading the summary of {}", a.dir.display()))?;
    for t in &a.topics {
        if !info.topics.iter().any(|i| &i.name == t) {
            let have: Vec<&str> = info.topics.iter().map(|i| i.name.as_str()).collect();
            bail!(
                "--topics {t}: the bag {} has no such topic (it has {})",
                a.dir.display(),
                have.join(", ")
            );
        }
    }
    let mut node = NodeOptions::new("radar_replay")
        .args(super::node_argv())
        .handle_signals(true)
        .parameter_services(false)
        .build()
        .context("starting the DDS participant")?;
    let mut skipped: BTreeMap<String, String> = BTreeMap::new();
    let mut pubs: BTreeMap<String, Box<dyn Republisher>> = BTreeMap::new();
    let mut total = 0u64;
    for t in &info.topics {
        if !a.topics.is_empty() && !a.topics.contains(&t.name) {
            continue;
        }
        if with_clock && t.name == topics::CLOCK.name() {
            skipped.insert(
                t.name.clone(),
                "the player publishes /clock from bag time (--no-clock republishes the recorded one)"
                    .into(),
            );
            continue;
        }
        if t.serialization_format != "cdr" {
            skipped.insert(
                t.name.clone(),
                format!("serialization format {} is not cdr", t.serialization_format),
            );
            continue;
        }
        let (qos, from) = play_qos(&t.name, &t.type_name, &t.offered_qos_profiles);
        match republisher(&mut node, &t.name, &t.type_name, qos)? {
            Some(p) => {
                if !a.quiet {
                    eprintln!(
                        "{} ({}, {} messages): QoS {from}, {qos:?}",
                        t.name, t.type_name, t.message_count
                    );
                }
                total += t.message_count;
                pubs.insert(t.name.clone(), p);
            }
            None => {
                skipped.insert(
                    t.name.clone(),
                    format!(
                        "type {} is not one of radar_msgs' registry (radar bag info lists the types)",
                        t.type_name
                    ),
                );
            }
        }
    }
    for (topic, why) in &skipped {
        eprintln!("not replaying {topic}: {why}");
    }
    if pubs.is_empty() {
        bail!(
            "nothing to replay from {}: no topic with a known type selected",
            a.dir.display()
        );
    }
    let clock_pub = if with_clock {
        Some(
            node.publisher(topics::CLOCK)
                .context("creating the /clock publisher")?,
        )
    } else {
        None
    };
    if let Some(wait) = wait {
        let until = Instant::now() + wait;
        loop {
            let missing: Vec<&str> = pubs
                .iter()
                .filter(|(_, p)| p.subscribers() == 0)
                .map(|(t, _)| t.as_str())
                .collect();
            if missing.is_empty() || !node.ok() {
                break;
            }
            if Instant::now() >= until {
                eprintln!(
                    "no subscriber after {:.1} s on {}; playing anyway",
                    wait.as_secs_f64(),
                    missing.join(", ")
                );
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let names: Vec<&str> = pubs.keys().map(String::as_str).collect();
    let clock_period = Duration::from_secs_f64(1.0 / clock_hz);
    let duration_ns = info.duration_ns;
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let (mut published, mut clock_messages, mut passes) = (0u64, 0u64, 0u64);
    let mut last_clock: Option<u64> = None;
    let mut publish_clock = |bag_ns: u64, n: &mut u64| -> anyhow::Result<()> {
        let Some(p) = &clock_pub else { return Ok(()) };
        // Never backwards: the clock of a later moment is at least the one sent before.
        let t = last_clock.map_or(bag_ns, |l| l.max(bag_ns));
        last_clock = Some(t);
        p.publish(&Clock {
            clock: Time::from_nanos(i64::try_from(t).unwrap_or(i64::MAX)),
        })
        .context("publishing /clock")?;
        *n += 1;
        Ok(())
    };
    let mut first_sent: Option<Instant> = None;
    let mut last_sent = Instant::now();
    let mut next_progress = Instant::now() + Duration::from_secs(1);
    'passes: loop {
        // Each pass's bag time continues after the previous one's, so /clock never goes back.
        let offset = passes * (duration_ns + clock_period.as_nanos() as u64);
        let start = Instant::now();
        let mut next_clock = start;
        let mut first_log: Option<u64> = None;
        let mut last_log: Option<u64> = None;
        let mut in_pass = 0u64;
        for m in reader.messages_on(&names) {
            let m = m.with_context(|| format!("reading {}", a.dir.display()))?;
            let t0 = *first_log.get_or_insert(m.log_time);
            last_log = Some(m.log_time);
            let since = m.log_time.saturating_sub(t0);
            // At most ~30 years ahead (a tiny --rate): Ctrl-C ends such a wait.
            let ahead = (since as f64 / 1e9 / rate).min(1e9);
            let due = start + Duration::from_secs_f64(ahead);
            loop {
                if !node.ok() {
                    break 'passes;
                }
                let now = Instant::now();
                if clock_pub.is_some() && now >= next_clock {
                    let elapsed = now.duration_since(start).as_secs_f64() * rate * 1e9;
                    let bag = t0 + (elapsed as u64).min(since);
                    publish_clock(bag + offset, &mut clock_messages)?;
                    next_clock += clock_period;
                    if next_clock < now {
                        next_clock = now + clock_period;
                    }
                }
                if now >= due {
                    break;
                }
                let mut nap = (due - now).min(Duration::from_millis(50));
                if clock_pub.is_some() {
                    nap = nap.min(next_clock.saturating_duration_since(now));
                }
                std::thread::sleep(nap);
            }
            let Some(p) = pubs.get(&*m.topic) else {
                continue;
            };
            p.republish(&m.data).with_context(|| {
                format!(
                    "republishing {} (log time {} ns) from {}",
                    m.topic,
                    m.log_time,
                    a.dir.display()
                )
            })?;
            last_sent = Instant::now();
            first_sent.get_or_insert(last_sent);
            published += 1;
            in_pass += 1;
            *counts.entry(m.topic.to_string()).or_insert(0) += 1;
            if !a.quiet && last_sent >= next_progress {
                next_progress = last_sent + Duration::from_secs(1);
                eprintln!(
                    "pass {}: {in_pass}/{total} messages, bag time {:.3} s of {:.3} s",
                    passes + 1,
                    since as f64 / 1e9,
                    duration_ns as f64 / 1e9
                );
            }
        }
        passes += 1;
        let Some(last) = last_log else {
            bail!(
                "the bag {} has no messages on {}",
                a.dir.display(),
                names.join(", ")
            );
        };
        // The pass ends at its last message's time.
        publish_clock(last + offset, &mut clock_messages)?;
        if !a.looping || !node.ok() {
            break;
        }
    }
    std::thread::sleep(LINGER);
    let seconds = first_sent.map_or(0.0, |f| last_sent.duration_since(f).as_secs_f64());
    let report = PlayReport {
        bag: a.dir.display().to_string(),
        rate,
        passes,
        messages: published,
        seconds,
        messages_per_second: if seconds > 0.0 {
            published as f64 / seconds
        } else {
            0.0
        },
        clock_messages,
        topics: counts,
        skipped,
    };
    println!(
        "replayed {} messages on {} topic(s) in {:.3} s ({} pass(es), rate {}): {:.0} messages/s; {} /clock messages",
        report.messages,
        report.topics.len(),
        report.seconds,
        report.passes,
        report.rate,
        report.messages_per_second,
        report.clock_messages
    );
    if let Some(path) = &a.json {
        write_json(path, &report)?;
    }
    Ok(())
}

fn write_json(path: &std::path::Path, report: &impl Serialize) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(report)?;
    text.push('\n');
    write_atomic(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

// ---- policy replay ---------------------------------------------------------------------

fn run_policy(a: &ReplayArgs, policy_path: &std::path::Path) -> anyhow::Result<()> {
    let policy = FrozenPolicy::load(policy_path)
        .with_context(|| format!("loading the policy {}", policy_path.display()))?;
    let reader =
        BagReader::open(&a.dir).with_context(|| format!("opening the bag {}", a.dir.display()))?;
    let (obs_topic, cmd_topic) = (topics::SENSOR_ATTACKED.name(), topics::CMD_RAW.name());
    let mut obs: BTreeMap<(u32, u32), Observation> = BTreeMap::new();
    let mut cmds: BTreeMap<(u32, u32), Command> = BTreeMap::new();
    let (mut saw_obs, mut saw_cmd) = (false, false);
    for m in reader.messages_on(&[obs_topic, cmd_topic]) {
        let m = m.with_context(|| format!("reading {}", a.dir.display()))?;
        if &*m.topic == obs_topic {
            saw_obs = true;
            let o: Observation = m.decode().context("decoding an observation")?;
            obs.insert((o.episode, o.step), o);
        } else if &*m.topic == cmd_topic {
            saw_cmd = true;
            let c: Command = m.decode().context("decoding a command")?;
            cmds.insert((c.episode, c.step), c);
        }
    }
    let missing: Vec<&str> = [(saw_obs, obs_topic), (saw_cmd, cmd_topic)]
        .into_iter()
        .filter(|(saw, _)| !saw)
        .map(|(_, t)| t)
        .collect();
    if !missing.is_empty() {
        bail!(
            "the bag {} has no messages on {} (record one with `radar launch … --record DIR`)",
            a.dir.display(),
            missing.join(" and ")
        );
    }
    let mut out = vec![0.0; policy.act_dim()];
    let (mut steps, mut max_diff, mut unmatched_obs) = (0u64, 0.0f64, 0u64);
    for (key, o) in &obs {
        let Some(c) = cmds.get(key) else {
            unmatched_obs += 1;
            continue;
        };
        policy.act(&o.values, &mut out).with_context(|| {
            format!(
                "policy on the observation of episode {} step {}",
                key.0, key.1
            )
        })?;
        if c.values.len() != out.len() {
            bail!(
                "episode {} step {}: the recorded command has {} values, the policy {}",
                key.0,
                key.1,
                c.values.len(),
                out.len()
            );
        }
        for (x, y) in out.iter().zip(&c.values) {
            let d = (x - y).abs();
            // NaN counts as an infinite difference.
            max_diff = if d.is_nan() {
                f64::INFINITY
            } else {
                max_diff.max(d)
            };
        }
        steps += 1;
    }
    let unmatched_cmds = cmds.keys().filter(|k| !obs.contains_key(k)).count() as u64;
    let report = ReplayReport {
        bag: a.dir.display().to_string(),
        policy: policy_path.display().to_string(),
        steps,
        max_abs_action_diff: max_diff,
        unmatched_observations: unmatched_obs,
        unmatched_commands: unmatched_cmds,
    };
    println!(
        "steps: {}\nmax_abs_action_diff: {:e}\nunmatched_observations: {}\nunmatched_commands: {}",
        report.steps,
        report.max_abs_action_diff,
        report.unmatched_observations,
        report.unmatched_commands
    );
    if let Some(path) = &a.json {
        write_json(path, &report)?;
    }
    if steps == 0 {
        bail!(
            "{}: compared nothing: no recorded /radar/sensor/attacked observation has a \
             /radar/cmd/raw command of the same (episode, step) ({} observation(s) and {} \
             command(s) unmatched); a regression check that checked nothing is not a pass",
            a.dir.display(),
            unmatched_obs,
            unmatched_cmds
        );
    }
    Ok(())
}
