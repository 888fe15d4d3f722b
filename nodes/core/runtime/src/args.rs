//! The command line: program arguments and the ROS 2 arguments after `--ros-args`.
//!
//! As rcl splits them: everything before `--ros-args` (and after a `--` that ends a ROS
//! section) belongs to the program; `--ros-args` starts a ROS section, which a lone `--`
//! ends; there may be several sections. Inside a section:
//!
//! | argument | meaning |
//! | --- | --- |
//! | `-r RULE`, `--remap RULE` | `[node:]from:=to`, `__ns:=/ns`, `__node:=name` (see [`crate::names`]) |
//! | `-p NAME:=VALUE`, `--param NAME:=VALUE` | parameter, `NAME` dotted, `VALUE` YAML; optional `node:` prefix |
//! | `--params-file FILE` | a ROS 2 parameters file (see [`crate::params`]) |
//! | `--log-level LEVEL` or `--log-level NAME:=LEVEL` | `debug`, `info`, `warn`, `error`, `fatal` (any case) |
//! | `--enable-rosout-logs`, `--disable-rosout-logs` | log to `/rosout` (default on) |
//! | `--enable-stdout-logs`, `--disable-stdout-logs` | log to the console, stderr as rcutils does (default on) |
//! | `--enable-external-lib-logs`, `--disable-external-lib-logs` | accepted, no effect |
//! | `-e NAME`, `--enclave NAME` | the DDS Security enclave (`/radar/sim`), see [`radar_security::env`] |
//!
//! Any other argument inside a section is an error, as `rclcpp` makes it one; so are the rcl
//! flags this runtime does not implement (`--log-config-file`, `--log-file-name`). Errors name
//! the argument and its position.

use std::fmt;
use std::path::PathBuf;

use crate::names::RemapRule;
use crate::params::{ParamValue, parse_param_name};

/// A logging severity, as rcutils names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    /// `debug`.
    Debug,
    /// `info`.
    Info,
    /// `warn` (also `warning`).
    Warn,
    /// `error`.
    Error,
    /// `fatal`.
    Fatal,
}

impl Severity {
    /// Parses a severity name, case-insensitively (`unset` is not supported).
    pub fn parse(text: &str) -> Option<Self> {
        match text.to_ascii_lowercase().as_str() {
            "debug" => Some(Self::Debug),
            "info" => Some(Self::Info),
            "warn" | "warning" => Some(Self::Warn),
            "error" => Some(Self::Error),
            "fatal" => Some(Self::Fatal),
            _ => None,
        }
    }

    /// The `log` crate's filter that lets this severity and worse through.
    pub fn level_filter(self) -> log::LevelFilter {
        match self {
            Self::Debug => log::LevelFilter::Debug,
            Self::Info => log::LevelFilter::Info,
            Self::Warn => log::LevelFilter::Warn,
            Self::Error | Self::Fatal => log::LevelFilter::Error,
        }
    }
}

impl fmt::Display for Severity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Debug => "debug",
            Self::Info => "info",
            Self::Warn => "warn",
            Self::Error => "error",
            Self::Fatal => "fatal",
        })
    }
}

/// `--log-level [NAME:=]LEVEL`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLevelRule {
    /// The logger: `None` for the default level, else a logger name (`radar.echo`) or a
    /// Rust module path prefix (`rustdds`, `ros2_client::node`, dots allowed for `::`).
    pub logger: Option<String>,
    /// The severity.
    pub severity: Severity,
}

/// One `-p [node:]name:=value`.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamOverride {
    /// The node the value is for: `/**` (every node) unless a `node:` prefix named one, which
    /// rcl turns into `/node`.
    pub node_key: String,
    /// The dotted parameter name.
    pub name: String,
    /// The value, typed from YAML.
    pub value: ParamValue,
}

/// A parameter source, in command-line order (later ones override earlier ones).
#[derive(Debug, Clone, PartialEq)]
pub enum ParamSource {
    /// `-p` / `--param`.
    Override(ParamOverride),
    /// `--params-file`.
    File(PathBuf),
}

/// Why the command line is invalid: the argument, its position in argv, and the rule.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("ROS argument #{index} `{arg}`: {message}")]
pub struct ArgError {
    /// Position in argv (0 is the program name).
    pub index: usize,
    /// The argument (for a flag's value, `flag value`).
    pub arg: String,
    /// What is wrong.
    pub message: String,
}

/// The parsed command line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosArgs {
    /// argv\[0\] and every argument outside the ROS sections, in order (ready for clap's
    /// `parse_from`).
    pub program: Vec<String>,
    /// `-r` rules, in order.
    pub remaps: Vec<RemapRule>,
    /// `-p` and `--params-file`, in order.
    pub params: Vec<ParamSource>,
    /// `--log-level` rules, in order.
    pub log_levels: Vec<LogLevelRule>,
    /// `--enable/--disable-rosout-logs`; `None` if not given.
    pub rosout_logs: Option<bool>,
    /// `--enable/--disable-stdout-logs`; `None` if not given.
    pub stdout_logs: Option<bool>,
    /// `--enclave` (the last one); `None` if not given.
    pub enclave: Option<String>,
}

const UNSUPPORTED: &[&str] = &["--log-config-file", "--log-file-name"];

impl RosArgs {
    /// Parses a whole argv (`argv[0]` is the program name). Never panics.
    pub fn parse<S: AsRef<str>>(argv: &[S]) -> Result<Self, ArgError> {
        let mut out = RosArgs::default();
        let mut in_ros = false;
        let mut i = 0;
        while i < argv.len() {
            let arg = argv[i].as_ref();
            if i == 0 {
                out.program.push(arg.to_owned());
                i += 1;
                continue;
            }
            if !in_ros {
                if arg == "--ros-args" {
                    in_ros = true;
                } else {
                    out.program.push(arg.to_owned());
                }
                i += 1;
                continue;
            }
            let error = |index: usize, arg: String, message: String| ArgError {
                index,
                arg,
                message,
            };
            match arg {
                "--" => in_ros = false,
                "--ros-args" => {}
                "-r" | "--remap" | "-p" | "--param" | "--params-file" | "--log-level" | "-e"
                | "--enclave" => {
                    let Some(value) = argv.get(i + 1).map(AsRef::as_ref) else {
                        return Err(error(i, arg.to_owned(), "expects a value after it".into()));
                    };
                    let whole = format!("{arg} {value}");
                    match arg {
                        "-r" | "--remap" => {
                            let rule =
                                RemapRule::parse(value).map_err(|m| error(i + 1, whole, m))?;
                            out.remaps.push(rule);
                        }
                        "-p" | "--param" => {
                            let p =
                                parse_param_override(value).map_err(|m| error(i + 1, whole, m))?;
                            out.params.push(ParamSource::Override(p));
                        }
                        "-e" | "--enclave" => {
                            radar_security::validate_enclave_name(value)
                                .map_err(|e| error(i + 1, whole, e.to_string()))?;
                            out.enclave = Some(value.to_owned());
                        }
                        "--params-file" => {
                            if value.is_empty() {
                                return Err(error(i + 1, whole, "the file name is empty".into()));
                            }
                            out.params.push(ParamSource::File(PathBuf::from(value)));
                        }
                        _ => {
                            let rule =
                                parse_log_level(value).map_err(|m| error(i + 1, whole, m))?;
                            out.log_levels.push(rule);
                        }
                    }
                    i += 1;
                }
                "--enable-rosout-logs" => out.rosout_logs = Some(true),
                "--disable-rosout-logs" => out.rosout_logs = Some(false),
                "--enable-stdout-logs" => out.stdout_logs = Some(true),
                "--disable-stdout-logs" => out.stdout_logs = Some(false),
                "--enable-external-lib-logs" | "--disable-external-lib-logs" => {}
                _ if UNSUPPORTED.contains(&arg) => {
                    return Err(error(
                        i,
                        arg.to_owned(),
                        "is a ROS 2 argument this runtime does not support".into(),
                    ));
                }
                _ => {
                    let hint = if arg.starts_with('-') {
                        "unknown ROS argument"
                    } else {
                        "unknown ROS argument (program arguments go before `--ros-args` or \
                         after `--`)"
                    };
                    return Err(error(i, arg.to_owned(), hint.into()));
                }
            }
            i += 1;
        }
        Ok(out)
    }

    /// The default `--log-level` (the last one without a logger name), if any.
    pub fn default_log_level(&self) -> Option<Severity> {
        self.log_levels
            .iter()
            .rev()
            .find(|r| r.logger.is_none())
            .map(|r| r.severity)
    }
}

/// Parses the text after `-p`: `[node:]name:=value`.
fn parse_param_override(text: &str) -> Result<ParamOverride, String> {
    let Some((lhs, value)) = text.split_once(":=") else {
        return Err("a parameter has the form `[node:]name:=value`".into());
    };
    let (node_key, name) = match lhs.split_once(':') {
        Some((node, name)) => {
            crate::names::validate_node_name(node).map_err(|e| format!("node prefix: {e}"))?;
            (format!("/{node}"), name)
        }
        None => ("/**".to_owned(), lhs),
    };
    let name = parse_param_name(name)?;
    let value =
        ParamValue::from_yaml_text(value).map_err(|e| format!("parameter `{name}`: {e}"))?;
    Ok(ParamOverride {
        node_key,
        name,
        value,
    })
}

fn parse_log_level(text: &str) -> Result<LogLevelRule, String> {
    let (logger, level) = match text.split_once(":=") {
        Some((logger, level)) => {
            if logger.is_empty()
                || !logger
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | ':'))
            {
                return Err(format!(
                    "`{logger}` is not a logger name (letters, digits, `_`, `.`)"
                ));
            }
            (Some(logger.to_owned()), level)
        }
        None => (None, text),
    };
    let severity = Severity::parse(level)
        .ok_or_else(|| format!("`{level}` is not a severity (debug, info, warn, error, fatal)"))?;
    Ok(LogLevelRule { logger, severity })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<RosArgs, ArgError> {
        let mut argv = vec!["prog"];
        argv.extend_from_slice(args);
        RosArgs::parse(&argv)
    }

    #[test]
    fn program_and_ros_sections() {
        let a = parse(&[
            "--env",
            "x",
            "--ros-args",
            "-r",
            "a:=b",
            "--remap",
            "__ns:=/n",
            "-p",
            "gain:=2.5",
            "--param",
            "g.n:=[1, 2]",
            "--params-file",
            "f.yaml",
            "--log-level",
            "DEBUG",
            "--log-level",
            "rustdds:=warn",
            "--disable-rosout-logs",
            "--",
            "after",
            "--ros-args",
            "-p",
            "echo:s:=hi",
        ])
        .unwrap();
        assert_eq!(a.program, ["prog", "--env", "x", "after"]);
        assert_eq!(a.remaps.len(), 2);
        assert_eq!(a.params.len(), 4);
        assert_eq!(
            a.params[0],
            ParamSource::Override(ParamOverride {
                node_key: "/**".into(),
                name: "gain".into(),
                value: ParamValue::Double(2.5)
            })
        );
        assert_eq!(
            a.params[1],
            ParamSource::Override(ParamOverride {
                node_key: "/**".into(),
                name: "g.n".into(),
                value: ParamValue::IntegerArray(vec![1, 2])
            })
        );
        assert_eq!(a.params[2], ParamSource::File("f.yaml".into()));
        assert_eq!(
            a.params[3],
            ParamSource::Override(ParamOverride {
                node_key: "/echo".into(),
                name: "s".into(),
                value: ParamValue::String("hi".into())
            })
        );
        assert_eq!(a.default_log_level(), Some(Severity::Debug));
        assert_eq!(a.log_levels[1].logger.as_deref(), Some("rustdds"));
        assert_eq!(a.rosout_logs, Some(false));
        assert_eq!(a.stdout_logs, None);
    }

    #[test]
    fn no_ros_args_is_all_program() {
        let a = parse(&["-p", "x", "--", "y"]).unwrap();
        assert_eq!(a.program, ["prog", "-p", "x", "--", "y"]);
        assert!(RosArgs::parse::<&str>(&[]).unwrap().program.is_empty());
        // A trailing `--ros-args` with nothing after it is fine.
        assert!(parse(&["--ros-args"]).is_ok());
    }

    #[test]
    fn errors_name_the_argument() {
        let e = parse(&["--ros-args", "-r"]).unwrap_err();
        assert_eq!(e.index, 2);
        assert!(e.to_string().contains("`-r`"), "{e}");
        assert!(e.to_string().contains("expects a value"), "{e}");
        let e = parse(&["--ros-args", "-r", "nope"]).unwrap_err();
        assert_eq!(e.index, 3);
        assert!(e.to_string().contains("`-r nope`"), "{e}");
        let e = parse(&["--ros-args", "-p", "x:=[1, 2.5]"]).unwrap_err();
        assert!(e.to_string().contains("parameter `x`"), "{e}");
        let e = parse(&["--ros-args", "--log-level", "loud"]).unwrap_err();
        assert!(e.to_string().contains("not a severity"), "{e}");
        let e = parse(&["--ros-args", "--bogus"]).unwrap_err();
        assert!(e.to_string().contains("unknown ROS argument"), "{e}");
        let e = parse(&["--ros-args", "stray"]).unwrap_err();
        assert!(e.to_string().contains("after `--`"), "{e}");
        let e = parse(&["--ros-args", "--log-file-name", "x"]).unwrap_err();
        assert!(e.to_string().contains("does not support"), "{e}");
        let e = parse(&["--ros-args", "--enclave", "x"]).unwrap_err();
        assert!(e.to_string().contains("`--enclave x`"), "{e}");
        assert!(e.to_string().contains("absolute"), "{e}");
        let e = parse(&["--ros-args", "-e"]).unwrap_err();
        assert!(e.to_string().contains("expects a value"), "{e}");
        let a = parse(&["--ros-args", "--enclave", "/a", "-e", "/radar/sim"]).unwrap();
        assert_eq!(a.enclave.as_deref(), Some("/radar/sim"));
        let e = parse(&["--ros-args", "-p", "a..b:=1"]).unwrap_err();
        assert!(e.to_string().contains("a..b"), "{e}");
        let e = parse(&["--ros-args", "--params-file", ""]).unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
    }
}
