//! Writes the sample bag: every RADAR topic plus one topic per other registry type, `--steps`
//! messages each, and prints every message written as a JSON line (topic, type, times,
//! message) for the interop tests to compare with what other readers decode.
//!
//!     cargo run -p radar-bags --example write_sample_bag -- DIR [--steps N]
//!         [--max-bag-size BYTES] [--chunk-size BYTES] [--compression zstd|lz4|none] [--quiet]

use std::io::Write as _;
use std::process::ExitCode;

use anyhow::{Context, bail};
use radar_bags::{Compression, WriterOptions, sample};

fn run() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let mut dir = None;
    let mut steps = 3u32;
    let mut quiet = false;
    let mut options = WriterOptions::default();
    while let Some(arg) = args.next() {
        let mut value = |name: &str| args.next().with_context(|| format!("{name} needs a value"));
        match arg.as_str() {
            "--steps" => steps = value("--steps")?.parse().context("--steps")?,
            "--max-bag-size" => {
                options.max_bag_size =
                    Some(value("--max-bag-size")?.parse().context("--max-bag-size")?)
            }
            "--chunk-size" => {
                options.chunk_size = value("--chunk-size")?.parse().context("--chunk-size")?
            }
            "--compression" => {
                options.compression = match value("--compression")?.as_str() {
                    "zstd" => Compression::Zstd,
                    "lz4" => Compression::Lz4,
                    "none" => Compression::None,
                    other => bail!("--compression {other}: expected zstd, lz4 or none"),
                }
            }
            "--quiet" => quiet = true,
            flag if flag.starts_with("--") => bail!("unknown option {flag}"),
            path if dir.is_none() => dir = Some(path.to_owned()),
            extra => bail!("unexpected argument {extra}"),
        }
    }
    let Some(dir) = dir else {
        bail!(
            "usage: write_sample_bag DIR [--steps N] [--max-bag-size BYTES] [--chunk-size BYTES] [--compression zstd|lz4|none] [--quiet]"
        );
    };
    let (meta, messages) = sample::write_sample_bag(&dir, options, steps)
        .with_context(|| format!("writing the sample bag {dir}"))?;
    if !quiet {
        let mut out = std::io::BufWriter::new(std::io::stdout().lock());
        for m in &messages {
            let line = serde_json::json!({
                "topic": m.topic,
                "type": m.type_name,
                "log_time": m.log_time,
                "publish_time": m.publish_time,
                "message": m.json,
            });
            writeln!(out, "{line}")?;
        }
        out.flush()?;
    }
    eprintln!(
        "wrote {dir}: {} messages on {} topics in {} file(s)",
        meta.message_count,
        meta.topics.len(),
        meta.files.len()
    );
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("write_sample_bag: {e:#}");
            ExitCode::FAILURE
        }
    }
}
