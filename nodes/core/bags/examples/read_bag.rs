//! Reads a bag (directory or `.mcap`) with radar-bags and prints it, for the interop tests:
//!
//!     cargo run -p radar-bags --example read_bag -- DIR            # one JSON line per message
//!     cargo run -p radar-bags --example read_bag -- --info DIR     # BagInfo as JSON
//!     cargo run -p radar-bags --example read_bag -- --verify DIR   # VerifyReport as JSON
//!     cargo run -p radar-bags --example read_bag -- --recover DIR  # RecoverReport as JSON
//!
//! Message lines hold topic, type, log_time, publish_time, sequence, the CDR payload as hex
//! and the message decoded by radar_msgs (`null` for a type outside its registry). Exit
//! status 1 on any error (message on stderr), 2 on bad usage; `--verify` exits 1 when the bag
//! has problems.

use std::io::Write as _;
use std::process::ExitCode;

use anyhow::Context;
use radar_bags::{BagReader, recover, verify};

fn hex(data: &[u8]) -> String {
    data.iter().map(|b| format!("{b:02x}")).collect()
}

fn run(mode: &str, path: &str) -> anyhow::Result<bool> {
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    match mode {
        "--info" => {
            let bag = BagReader::open(path)?;
            writeln!(out, "{}", serde_json::to_string(&bag.info()?)?)?;
        }
        "--verify" => {
            let report = verify(path)?;
            writeln!(out, "{}", serde_json::to_string(&report)?)?;
            out.flush()?;
            return Ok(report.is_ok());
        }
        "--recover" => {
            let report = recover(path)?;
            writeln!(out, "{}", serde_json::to_string(&report)?)?;
        }
        _ => {
            let bag = BagReader::open(path)?;
            for message in bag.messages() {
                let m = message?;
                let decoded = if radar_msgs::type_info(&m.type_name).is_some() {
                    m.to_json()
                        .with_context(|| format!("decoding {} at {}", m.topic, m.log_time))?
                } else {
                    serde_json::Value::Null
                };
                let line = serde_json::json!({
                    "topic": &*m.topic,
                    "type": &*m.type_name,
                    "log_time": m.log_time,
                    "publish_time": m.publish_time,
                    "sequence": m.sequence,
                    "cdr": hex(&m.data),
                    "message": decoded,
                });
                writeln!(out, "{line}")?;
            }
        }
    }
    out.flush()?;
    Ok(true)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mode, path) = match args.as_slice() {
        [path] if !path.starts_with("--") => ("", path.as_str()),
        [mode, path] if ["--info", "--verify", "--recover"].contains(&mode.as_str()) => {
            (mode.as_str(), path.as_str())
        }
        _ => {
            eprintln!("usage: read_bag [--info|--verify|--recover] DIR");
            return ExitCode::from(2);
        }
    };
    match run(mode, path) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("read_bag: {path}: {e:#}");
            ExitCode::FAILURE
        }
    }
}
