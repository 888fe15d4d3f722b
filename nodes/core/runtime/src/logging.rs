//! Logging: a `log` facade backend writing rcutils-style lines to stderr and publishing the
//! node's own records on `/rosout` (`rcl_interfaces/msg/Log`).
//!
//! Console lines look like rclcpp's: `[INFO] [1700000000.123456789] [radar.echo]: message`.
//! Records from the node's code carry the node's logger name (`radar.echo`); those of the DDS
//! libraries (`rustdds`, `ros2_client`, `cdr_encoding`, `mio`, …) carry their module path, are
//! never sent to `/rosout` (that could recurse into the writer), and are shown from `error` up
//! unless a `--log-level rustdds:=warn` rule says otherwise. The default level is `info`.
//! Nodes log with `log::info!` etc. and never print to stdout.

use std::cell::Cell;
use std::io::Write as _;
use std::sync::{Mutex, OnceLock, RwLock};

use log::{Level, LevelFilter, Log, Metadata, Record};
use ros2_client::RosoutRaw as _;
use ros2_client::dds::NodeLoggingHandle;
use ros2_client::ros2::LogLevel;

use crate::args::LogLevelRule;

/// Log targets of third-party crates (prefixes); their default level is `error`.
pub const EXTERNAL_TARGETS: &[&str] = &[
    "rustdds",
    "ros2_client",
    "cdr_encoding",
    "mio",
    "polling",
    "async_io",
    "netdev",
    "socket2",
];

/// What the logger does; replaced whenever a node is built.
#[derive(Debug, Clone)]
pub struct LogConfig {
    /// The node's logger name (`radar.echo`), shown for the node's own records.
    pub node_logger: String,
    /// Level of the node's own records.
    pub default_level: LevelFilter,
    /// Level of the third-party crates in [`EXTERNAL_TARGETS`].
    pub external_level: LevelFilter,
    /// `--log-level NAME:=LEVEL` rules: target prefix (with `::`) and level.
    pub rules: Vec<(String, LevelFilter)>,
    /// Write to stderr.
    pub console: bool,
    /// Publish the node's own records on `/rosout`.
    pub rosout: bool,
}

impl LogConfig {
    /// The configuration for node `node_logger` with the command line's `--log-level` rules
    /// (the last rule for a logger wins, as rcl applies them in order).
    pub fn new(node_logger: &str, rules: &[LogLevelRule]) -> Self {
        let mut config = Self {
            node_logger: node_logger.to_owned(),
            default_level: LevelFilter::Info,
            external_level: LevelFilter::Error,
            rules: Vec::new(),
            console: true,
            rosout: true,
        };
        for rule in rules {
            let level = rule.severity.level_filter();
            match rule.logger.as_deref() {
                None => config.default_level = level,
                Some(name) if name == node_logger => config.default_level = level,
                Some(name) => {
                    let prefix = name.replace('.', "::");
                    config.rules.retain(|(p, _)| *p != prefix);
                    config.rules.push((prefix, level));
                }
            }
        }
        config
    }

    fn is_external(target: &str) -> bool {
        EXTERNAL_TARGETS
            .iter()
            .any(|p| target == *p || target.starts_with(&format!("{p}::")))
    }

    /// The level that applies to `target`.
    pub fn level_for(&self, target: &str) -> LevelFilter {
        let rule = self
            .rules
            .iter()
            .filter(|(p, _)| target == p || target.starts_with(&format!("{p}::")))
            .max_by_key(|(p, _)| p.len());
        match rule {
            Some((_, level)) => *level,
            None if Self::is_external(target) => self.external_level,
            None => self.default_level,
        }
    }

    fn max_level(&self) -> LevelFilter {
        self.rules
            .iter()
            .map(|(_, l)| *l)
            .chain([self.default_level, self.external_level])
            .max()
            .unwrap_or(LevelFilter::Info)
    }
}

struct RadarLogger {
    config: RwLock<LogConfig>,
    rosout: Mutex<Option<(u64, NodeLoggingHandle)>>,
}

static LOGGER: OnceLock<RadarLogger> = OnceLock::new();

thread_local! {
    static IN_LOGGER: Cell<bool> = const { Cell::new(false) };
}

/// Installs the logger (once per process) or replaces its configuration.
pub fn init(config: LogConfig) {
    let max = config.max_level();
    let logger = LOGGER.get_or_init(|| RadarLogger {
        config: RwLock::new(config.clone()),
        rosout: Mutex::new(None),
    });
    match logger.config.write() {
        Ok(mut c) => *c = config,
        Err(poisoned) => *poisoned.into_inner() = config,
    }
    // Fails only if a logger is already installed (ours, or another one that then stays in
    // charge).
    let _ = log::set_logger(logger);
    log::set_max_level(max);
}

/// Sends the node's records to `/rosout` through `handle` (node `id`).
pub(crate) fn attach_rosout(id: u64, handle: NodeLoggingHandle) {
    if let Some(logger) = LOGGER.get()
        && let Ok(mut slot) = logger.rosout.lock()
    {
        *slot = Some((id, handle));
    }
}

/// Stops publishing to `/rosout` for node `id` (when it is dropped).
pub(crate) fn detach_rosout(id: u64) {
    if let Some(logger) = LOGGER.get()
        && let Ok(mut slot) = logger.rosout.lock()
        && slot.as_ref().is_some_and(|(owner, _)| *owner == id)
    {
        *slot = None;
    }
}

/// Messages of the DDS libraries that are errors in their eyes but expected here: RustDDS
/// leaves multicast groups it never joined when a loopback-only participant closes, and a
/// subscription or publication dropped after its participant's event loop has stopped cannot
/// unregister from it (both only at shutdown); under DDS Security, an acknowledgement or heartbeat for an
/// endpoint whose crypto tokens have not arrived yet cannot be encoded (only while a remote
/// endpoint is being matched; it is sent again once they have).
fn is_benign(record: &Record<'_>) -> bool {
    const NO_CRYPTO_YET: &str = "Could not find a remote EndpointCryptoHandle";
    let starts = |prefix: &str| {
        record.args().as_str().map_or_else(
            || record.args().to_string().starts_with(prefix),
            |s| s.starts_with(prefix),
        )
    };
    let target = record.target();
    (target.starts_with("rustdds::network::udp_listener") && starts("leave_multicast_group"))
        || (target.starts_with("rustdds::dds::pubsub")
            && (starts("Cannot remove Reader GUID") || starts("Cannot remove Writer GUID")))
        || (target.starts_with("rustdds::security::security_plugins") && starts(NO_CRYPTO_YET))
        || ((target.starts_with("rustdds::rtps::reader")
            || target.starts_with("rustdds::rtps::writer"))
            && starts("Failed to send message to")
            && record.args().to_string().contains(NO_CRYPTO_YET))
}

fn level_name(level: Level) -> &'static str {
    match level {
        Level::Error => "ERROR",
        Level::Warn => "WARN",
        Level::Info => "INFO",
        Level::Debug | Level::Trace => "DEBUG",
    }
}

fn ros_level(level: Level) -> LogLevel {
    match level {
        Level::Error => LogLevel::Error,
        Level::Warn => LogLevel::Warn,
        Level::Info => LogLevel::Info,
        Level::Debug | Level::Trace => LogLevel::Debug,
    }
}

impl Log for RadarLogger {
    fn enabled(&self, metadata: &Metadata<'_>) -> bool {
        self.config
            .read()
            .map(|c| metadata.level() <= c.level_for(metadata.target()))
            .unwrap_or(true)
    }

    fn log(&self, record: &Record<'_>) {
        let Ok(config) = self.config.read() else {
            return;
        };
        let target = record.target();
        let level = if is_benign(record) {
            Level::Debug
        } else {
            record.level()
        };
        if level > config.level_for(target) {
            return;
        }
        let external = LogConfig::is_external(target);
        let name = if external {
            target
        } else {
            config.node_logger.as_str()
        };
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        if config.console {
            let line = format!(
                "[{}] [{}.{:09}] [{}]: {}\n",
                level_name(level),
                now.as_secs(),
                now.subsec_nanos(),
                name,
                record.args()
            );
            // One write per line so that lines of different threads do not interleave.
            let _ = std::io::stderr().lock().write_all(line.as_bytes());
        }
        if config.rosout && !external && !IN_LOGGER.with(Cell::get) {
            IN_LOGGER.with(|f| f.set(true));
            if let Ok(slot) = self.rosout.lock()
                && let Some((_, handle)) = slot.as_ref()
            {
                let stamp = ros2_client::builtin_interfaces::Time::now();
                handle.rosout_raw(
                    stamp,
                    ros_level(level),
                    name,
                    &record.args().to_string(),
                    record.file().unwrap_or(""),
                    record.module_path().unwrap_or(""),
                    record.line().unwrap_or(0),
                );
            }
            IN_LOGGER.with(|f| f.set(false));
        }
    }

    fn flush(&self) {
        let _ = std::io::stderr().flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::args::Severity;

    #[test]
    fn levels() {
        let rules = [
            LogLevelRule {
                logger: None,
                severity: Severity::Warn,
            },
            LogLevelRule {
                logger: Some("rustdds".into()),
                severity: Severity::Info,
            },
            LogLevelRule {
                logger: Some("rustdds.discovery".into()),
                severity: Severity::Debug,
            },
            LogLevelRule {
                logger: Some("radar.echo".into()),
                severity: Severity::Debug,
            },
        ];
        let c = LogConfig::new("radar.echo", &rules);
        assert_eq!(c.default_level, LevelFilter::Debug);
        assert_eq!(c.level_for("echo_node"), LevelFilter::Debug);
        assert_eq!(c.level_for("rustdds::network"), LevelFilter::Info);
        assert_eq!(c.level_for("rustdds::discovery::x"), LevelFilter::Debug);
        assert_eq!(c.level_for("ros2_client::node"), LevelFilter::Error);
        assert_eq!(c.level_for("rustdds_other"), LevelFilter::Debug);
        assert_eq!(c.max_level(), LevelFilter::Debug);
        let c = LogConfig::new("n", &rules[..1]);
        assert_eq!(c.level_for("anything"), LevelFilter::Warn);
    }
}
