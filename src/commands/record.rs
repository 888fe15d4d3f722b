//! `radar record -o DIR [-a | TOPIC…] [--duration S]` (SPEC §5.2): records RADAR topics of the
//! live graph into a bag, like `ros2 bag record`, until Ctrl-C / SIGTERM or the duration.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use clap::Args;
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
    /// Close a chunk (and hand it to the OS) once it is this many seconds old, as well as at
    /// 1 MiB: the most of the recording a crash or `kill -9` can lose.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    max_chunk_age: f64,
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
    if !(a.max_chunk_age.is_finite() && a.max_chunk_age > 0.0 && a.max_chunk_age <= 3600.0) {
        bail!(
            "--max-chunk-age must be a number of seconds in (0, 3600], got {}",
            a.max_chunk_age
        );
    }
    let mut node = NodeOptions::new("radar_record")
        .args(super::node_argv())
        .handle_signals(true)
        .parameter_services(false)
        .build()
        .context("starting the DDS participant")?;
    let options = LiveRecorder::options(Duration::from_secs_f64(a.max_chunk_age));
    let mut rec = LiveRecorder::create(&a.output, options).context("creating the bag")?;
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
