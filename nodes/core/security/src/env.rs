//! The security environment, read as rcl reads it, and the lookup of a node's enclave.
//!
//! | variable | values | default |
//! | --- | --- | --- |
//! | `ROS_SECURITY_ENABLE` | `true` turns security on; `false` (or empty) leaves it off | off |
//! | `ROS_SECURITY_STRATEGY` | `Enforce`: a node without its enclave's files fails to start; `Permissive`: it runs unsecured, with a warning | `Permissive` |
//! | `ROS_SECURITY_KEYSTORE` | the keystore directory | — |
//! | `ROS_SECURITY_ENCLAVE_OVERRIDE` | an enclave name used instead of `--enclave` | — |
//!
//! A node's enclave is `--ros-args --enclave NAME` (default `/`, as in rcl), unless
//! `ROS_SECURITY_ENCLAVE_OVERRIDE` names another; its files are in
//! `$ROS_SECURITY_KEYSTORE/enclaves/<NAME>` ([`crate::ENCLAVE_FILES`]). rcl reads any value of
//! `ROS_SECURITY_ENABLE` other than `true`, and of `ROS_SECURITY_STRATEGY` other than
//! `Enforce`, as "off" and "permissive"; here a value that is neither a documented one nor
//! empty is an error naming the variable (`1`, `yes` or `enforce` are most likely meant to
//! secure the node, and running it unsecured would hide the mistake).

use std::path::PathBuf;

use crate::keystore::Keystore;
use crate::{ENCLAVE_FILES, SecurityError, validate_enclave_name};

/// What happens when a node's enclave files are missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// The node fails to start (exit 2), naming the missing file.
    Enforce,
    /// The node runs without security, with a warning.
    Permissive,
}

/// The `ROS_SECURITY_*` variables.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SecurityEnv {
    /// `ROS_SECURITY_ENABLE=true`.
    pub enabled: bool,
    /// `ROS_SECURITY_STRATEGY`.
    pub strategy: Strategy,
    /// `ROS_SECURITY_KEYSTORE` (unset or empty: `None`).
    pub keystore: Option<PathBuf>,
    /// `ROS_SECURITY_ENCLAVE_OVERRIDE` (unset or empty: `None`).
    pub enclave_override: Option<String>,
}

/// How a node joins the domain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Resolution {
    /// Security is off.
    Off,
    /// Secured with the enclave `enclave`, whose files are in `dir`.
    Secure {
        /// The enclave name.
        enclave: String,
        /// Its directory (every [`ENCLAVE_FILES`] file is there).
        dir: PathBuf,
    },
    /// Security was asked for under `Permissive` but the enclave cannot be used: the node
    /// runs unsecured (`reason` is for the warning).
    Unsecured {
        /// Why.
        reason: String,
    },
}

impl SecurityEnv {
    /// Reads the process environment.
    pub fn from_process() -> Result<Self, SecurityError> {
        Self::from_lookup(|name| std::env::var(name).ok())
    }

    /// Reads the variables through `lookup`.
    pub fn from_lookup(lookup: impl Fn(&str) -> Option<String>) -> Result<Self, SecurityError> {
        let nonempty = |name: &str| lookup(name).filter(|v| !v.trim().is_empty());
        let enabled = match nonempty("ROS_SECURITY_ENABLE") {
            None => false,
            Some(v) => match v.trim() {
                "true" => true,
                "false" => false,
                _ => {
                    return Err(SecurityError::Env {
                        name: "ROS_SECURITY_ENABLE",
                        value: v,
                        message: "must be `true` or `false`".into(),
                    });
                }
            },
        };
        let strategy = match nonempty("ROS_SECURITY_STRATEGY") {
            None => Strategy::Permissive,
            Some(v) => match v.trim() {
                "Enforce" => Strategy::Enforce,
                "Permissive" => Strategy::Permissive,
                _ => {
                    return Err(SecurityError::Env {
                        name: "ROS_SECURITY_STRATEGY",
                        value: v,
                        message: "must be `Enforce` or `Permissive`".into(),
                    });
                }
            },
        };
        let enclave_override = nonempty("ROS_SECURITY_ENCLAVE_OVERRIDE");
        if let Some(name) = &enclave_override {
            validate_enclave_name(name).map_err(|e| SecurityError::Env {
                name: "ROS_SECURITY_ENCLAVE_OVERRIDE",
                value: name.clone(),
                message: e.to_string(),
            })?;
        }
        Ok(Self {
            enabled,
            strategy,
            keystore: nonempty("ROS_SECURITY_KEYSTORE").map(PathBuf::from),
            enclave_override,
        })
    }

    /// How a node with `--enclave enclave` (`None`: not given, `/`) joins the domain. Under
    /// `Enforce` a missing keystore or enclave file is an error naming it; under
    /// `Permissive`, [`Resolution::Unsecured`].
    pub fn resolve(&self, enclave: Option<&str>) -> Result<Resolution, SecurityError> {
        if let Some(e) = enclave {
            validate_enclave_name(e)?;
        }
        if !self.enabled {
            return Ok(Resolution::Off);
        }
        let name = self
            .enclave_override
            .as_deref()
            .or(enclave)
            .unwrap_or("/")
            .to_owned();
        let problem = match &self.keystore {
            None => SecurityError::Env {
                name: "ROS_SECURITY_KEYSTORE",
                value: String::new(),
                message: "ROS_SECURITY_ENABLE=true needs the keystore directory".into(),
            },
            Some(root) => {
                let ks = Keystore::at(root);
                let dir = ks.enclave_dir(&name);
                let missing = if !root.is_dir() || !dir.is_dir() {
                    Some(if root.is_dir() {
                        dir.clone()
                    } else {
                        root.clone()
                    })
                } else {
                    ENCLAVE_FILES
                        .iter()
                        .map(|f| dir.join(f))
                        .find(|p| !p.is_file())
                };
                match missing {
                    None => return Ok(Resolution::Secure { enclave: name, dir }),
                    Some(path) => SecurityError::Missing {
                        path,
                        context: format!(
                            "enclave {name} of keystore {} (create it: radar security \
                             create-enclave {} {name})",
                            root.display(),
                            root.display()
                        ),
                    },
                }
            }
        };
        match self.strategy {
            Strategy::Enforce => Err(problem),
            Strategy::Permissive => Ok(Resolution::Unsecured {
                reason: problem.to_string(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;
    use std::collections::HashMap;

    fn env(vars: &[(&str, &str)]) -> Result<SecurityEnv, SecurityError> {
        let map: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        SecurityEnv::from_lookup(|k| map.get(k).cloned())
    }

    #[test]
    fn values_and_errors() {
        let e = env(&[]).unwrap();
        assert!(!e.enabled);
        assert_eq!(e.strategy, Strategy::Permissive);
        assert_eq!(e.resolve(Some("/radar/sim")).unwrap(), Resolution::Off);
        let e = env(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
        ])
        .unwrap();
        assert!(e.enabled);
        assert_eq!(e.strategy, Strategy::Enforce);
        let err = e.resolve(Some("/radar/sim")).unwrap_err();
        assert!(err.to_string().contains("ROS_SECURITY_KEYSTORE"), "{err}");
        for (var, bad) in [
            ("ROS_SECURITY_ENABLE", "1"),
            ("ROS_SECURITY_ENABLE", "TRUE"),
            ("ROS_SECURITY_STRATEGY", "enforce"),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "radar"),
        ] {
            let err = env(&[(var, bad)]).unwrap_err();
            assert!(err.to_string().contains(var), "{err}");
        }
        // A bad --enclave is an error even with security off.
        assert!(env(&[]).unwrap().resolve(Some("x")).is_err());
    }

    #[test]
    fn lookup_enforce_and_permissive() {
        let root = std::env::temp_dir().join(format!("radar-security-env-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let ks = Keystore::create(&root, crate::Domains::All).unwrap();
        ks.create_enclave(
            "/radar/sim",
            &crate::Permissions::everything(),
            crate::Domains::All,
        )
        .unwrap();
        let r = root.to_str().unwrap();
        let enforce = env(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
            ("ROS_SECURITY_KEYSTORE", r),
        ])
        .unwrap();
        assert_eq!(
            enforce.resolve(Some("/radar/sim")).unwrap(),
            Resolution::Secure {
                enclave: "/radar/sim".into(),
                dir: root.join("enclaves/radar/sim")
            }
        );
        // The default enclave `/` has no identity: a clear error naming the file.
        let err = enforce.resolve(None).unwrap_err();
        assert!(err.to_string().contains("cert.pem"), "{err}");
        // An enclave that was never created: its directory is named.
        let err = enforce.resolve(Some("/radar/nope")).unwrap_err();
        assert!(
            err.to_string().ends_with(&format!(
                "missing {}",
                root.join("enclaves/radar/nope").display()
            )),
            "{err}"
        );
        std::fs::remove_file(root.join("enclaves/radar/sim/permissions.p7s")).unwrap();
        let err = enforce.resolve(Some("/radar/sim")).unwrap_err();
        assert!(
            err.to_string().contains(
                &root
                    .join("enclaves/radar/sim/permissions.p7s")
                    .display()
                    .to_string()
            ),
            "{err}"
        );
        let permissive = SecurityEnv {
            strategy: Strategy::Permissive,
            ..enforce.clone()
        };
        assert!(matches!(
            permissive.resolve(Some("/radar/sim")).unwrap(),
            Resolution::Unsecured { .. }
        ));
        // The override wins over --enclave.
        let over = SecurityEnv {
            enclave_override: Some("/nope".into()),
            ..enforce
        };
        let err = over.resolve(Some("/radar/sim")).unwrap_err();
        assert!(err.to_string().contains("enclave /nope"), "{err}");
        let _ = std::fs::remove_dir_all(&root);
    }
}
