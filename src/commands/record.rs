//! `radar record -o DIR [-a | TOPIC…] [--duration S]` (SPEC §5.2): records RADAR topics of the
//! live graph into a bag, like `ros2 bag record`, until Ctrl-C / SIGTERM or the duration.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use clap::Args;
use radar_bags::WriterOptions;
use radar_launch::LiveRecorder;
use radar_msgs::topics::{self, TopicInfo};
use radar_node_runtime::{NodeOptions, WaitOutcome};

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The bag directory to create (must not exist, or be empty).
    #[arg(short = 'o', long)]
    output: PathBuf,
    /// Record every RADAR topic.
    #[arg(short = 'a', long, conflicts_with = "topics")]
    all: bool,
    /// Topics to record (RADAR topics, e.g. /radar/state).
    topics: Vec<String>,
    /// Stop after this many seconds (default: until Ctrl-C / SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
}

pub fn run(a: &RecordArgs) -> anyhow::Result<()> {
    let infos: Vec<&'static TopicInfo> = if a.all {
        topics::ALL.iter().collect()
    } else if a.topics.is_empty() {
        bail!("radar record: give -a (every RADAR topic) or the topics to record");
    } else {
        let mut v: Vec<&'static TopicInfo> = Vec::new();
        for t in &a.topics {
            let info = topics::find(t).with_context(|| {
                let known: Vec<&str> = topics::ALL.iter().map(|i| i.name).collect();
                format!("unknown topic {t} (RADAR topics: {})", known.join(", "))
            })?;
            if !v.iter().any(|i| i.name == info.name) {
                v.push(info);
            }
        }
        v
    };
    if let Some(d) = a.duration
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration must be a positive number of seconds, got {d}");
    }
    let mut node = NodeOptions::new("radar_record")
        .args(["radar"])
        .handle_signals(true)
        .build()
        .context("starting the DDS participant")?;
    let mut rec =
        LiveRecorder::create(&a.output, WriterOptions::default()).context("creating the bag")?;
    for info in &infos {
        rec.record(&mut node, info)?;
    }
    eprintln!(
        "recording {} topic(s) into {} (domain {}); Ctrl-C to stop",
        infos.len(),
        a.output.display(),
        node.domain_id()
    );
    let until = a
        .duration
        .map(|d| Instant::now() + Duration::from_secs_f64(d));
    let mut result = Ok(());
    loop {
        let wait = until.map_or(Duration::from_millis(100), |u| {
            u.saturating_duration_since(Instant::now())
                .min(Duration::from_millis(100))
        });
        let shutdown = match node.wait(wait) {
            Ok(o) => o == WaitOutcome::Shutdown,
            Err(e) => {
                result = Err(anyhow::Error::from(e).context("waiting for messages"));
                true
            }
        };
        if let Err(e) = rec.drain() {
            result = Err(e.into());
        }
        if shutdown || result.is_err() || until.is_some_and(|u| Instant::now() >= u) {
            break;
        }
    }
    let count = rec
        .finish()
        .with_context(|| format!("finishing the bag {}", a.output.display()))?;
    result?;
    eprintln!("recorded {count} message(s) into {}", a.output.display());
    Ok(())
}
