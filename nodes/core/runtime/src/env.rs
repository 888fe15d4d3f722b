//! The environment variables the runtime honours: `ROS_DOMAIN_ID`,
//! `ROS_AUTOMATIC_DISCOVERY_RANGE` (and the older `ROS_LOCALHOST_ONLY`).
//!
//! | variable | values | default |
//! | --- | --- | --- |
//! | `ROS_DOMAIN_ID` | integer 0–232 | 0 |
//! | `ROS_AUTOMATIC_DISCOVERY_RANGE` | `SUBNET`, `LOCALHOST`, `OFF`, `SYSTEM_DEFAULT` | `SUBNET` |
//! | `ROS_LOCALHOST_ONLY` | `1` means `LOCALHOST` when the range is unset (pre-Jazzy) | unset |
//!
//! `LOCALHOST` restricts the participant to the loopback interface: no multicast socket is
//! opened anywhere, only 127.0.0.1 locators are announced, and discovery goes by unicast to
//! the well-known SPDP ports on 127.0.0.1. `OFF` additionally stops announcing to those, so the
//! participant discovers nothing. Anything else is an error naming the variable.
//! `ROS_STATIC_PEERS` is not supported (a warning is logged when it is set).

use std::fmt;

/// A command for a node process on the loopback interface of DDS domain `domain`
/// (`ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, no `ROS_LOCALHOST_ONLY`): the
/// child-process twin of `NodeOptions::loopback`, for tests and tools that start nodes.
pub fn loopback_command(
    program: impl AsRef<std::ffi::OsStr>,
    domain: &str,
) -> std::process::Command {
    let mut cmd = std::process::Command::new(program);
    cmd.env("ROS_DOMAIN_ID", domain)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("ROS_LOCALHOST_ONLY");
    cmd
}

/// Largest `ROS_DOMAIN_ID` (DDS port arithmetic overflows beyond it).
pub const MAX_DOMAIN_ID: u16 = 232;

/// How far automatic discovery reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DiscoveryRange {
    /// Every interface (multicast where the interface has it): ROS 2's default.
    Subnet,
    /// Loopback only.
    Localhost,
    /// No automatic discovery at all.
    Off,
}

impl fmt::Display for DiscoveryRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Subnet => "SUBNET",
            Self::Localhost => "LOCALHOST",
            Self::Off => "OFF",
        })
    }
}

/// A variable with a value the runtime cannot use.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("environment variable {name}={value:?}: {message}")]
pub struct EnvError {
    /// The variable.
    pub name: &'static str,
    /// Its value.
    pub value: String,
    /// The rule.
    pub message: String,
}

/// The DDS settings read from the environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DdsEnv {
    /// `ROS_DOMAIN_ID`.
    pub domain_id: u16,
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE`.
    pub range: DiscoveryRange,
}

impl DdsEnv {
    /// Reads the process environment.
    pub fn from_process() -> Result<Self, EnvError> {
        Self::from_lookup(|name| std::env::var(name).ok())
    }

    /// Reads variables through `lookup` (for tests and embedding).
    pub fn from_lookup(lookup: impl Fn(&str) -> Option<String>) -> Result<Self, EnvError> {
        let domain_id = match lookup("ROS_DOMAIN_ID") {
            None => 0,
            Some(v) if v.trim().is_empty() => 0,
            Some(v) => match v.trim().parse::<u16>() {
                Ok(id) if id <= MAX_DOMAIN_ID => id,
                _ => {
                    return Err(EnvError {
                        name: "ROS_DOMAIN_ID",
                        value: v,
                        message: format!("must be an integer from 0 to {MAX_DOMAIN_ID}"),
                    });
                }
            },
        };
        let range = match lookup("ROS_AUTOMATIC_DISCOVERY_RANGE") {
            Some(v) if !v.is_empty() => match v.as_str() {
                "SUBNET" | "SYSTEM_DEFAULT" => DiscoveryRange::Subnet,
                "LOCALHOST" => DiscoveryRange::Localhost,
                "OFF" => DiscoveryRange::Off,
                _ => {
                    return Err(EnvError {
                        name: "ROS_AUTOMATIC_DISCOVERY_RANGE",
                        value: v,
                        message: "must be SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT".into(),
                    });
                }
            },
            _ => match lookup("ROS_LOCALHOST_ONLY").as_deref() {
                Some("1") => DiscoveryRange::Localhost,
                None | Some("" | "0") => DiscoveryRange::Subnet,
                Some(other) => {
                    return Err(EnvError {
                        name: "ROS_LOCALHOST_ONLY",
                        value: other.to_owned(),
                        message: "must be 0 or 1".into(),
                    });
                }
            },
        };
        Ok(Self { domain_id, range })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(vars: &[(&str, &str)]) -> Result<DdsEnv, EnvError> {
        let map: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        DdsEnv::from_lookup(|k| map.get(k).cloned())
    }

    #[test]
    fn defaults_and_values() {
        assert_eq!(
            env(&[]).unwrap(),
            DdsEnv {
                domain_id: 0,
                range: DiscoveryRange::Subnet
            }
        );
        assert_eq!(env(&[("ROS_DOMAIN_ID", "232")]).unwrap().domain_id, 232);
        assert_eq!(env(&[("ROS_DOMAIN_ID", " 7 ")]).unwrap().domain_id, 7);
        assert_eq!(env(&[("ROS_DOMAIN_ID", "")]).unwrap().domain_id, 0);
        let r = |v| env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", v)]).map(|e| e.range);
        assert_eq!(r("LOCALHOST"), Ok(DiscoveryRange::Localhost));
        assert_eq!(r("OFF"), Ok(DiscoveryRange::Off));
        assert_eq!(r("SUBNET"), Ok(DiscoveryRange::Subnet));
        assert_eq!(r("SYSTEM_DEFAULT"), Ok(DiscoveryRange::Subnet));
        assert_eq!(
            env(&[("ROS_LOCALHOST_ONLY", "1")]).unwrap().range,
            DiscoveryRange::Localhost
        );
        // The range wins over the older variable.
        assert_eq!(
            env(&[
                ("ROS_LOCALHOST_ONLY", "1"),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
            ])
            .unwrap()
            .range,
            DiscoveryRange::Subnet
        );
    }

    #[test]
    fn errors_name_the_variable() {
        for bad in ["233", "-1", "x", "1.5", "65536"] {
            let e = env(&[("ROS_DOMAIN_ID", bad)]).unwrap_err();
            assert_eq!(e.name, "ROS_DOMAIN_ID");
            assert!(e.to_string().contains("0 to 232"), "{e}");
        }
        let e = env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost")]).unwrap_err();
        assert!(
            e.to_string().contains("ROS_AUTOMATIC_DISCOVERY_RANGE"),
            "{e}"
        );
        assert!(env(&[("ROS_LOCALHOST_ONLY", "yes")]).is_err());
    }
}
