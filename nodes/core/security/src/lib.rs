//! `radar-security`: DDS Security for RADAR, compatible with SROS2.
//!
//! * [`keystore`]: a keystore and its enclaves in the layout `ros2 security` creates (one CA
//!   in the identity and permissions CA roles, per-enclave identity certificate and key, the
//!   governance and permissions documents signed as S/MIME by the permissions CA), readable
//!   by rcl, rmw_cyclonedds and rmw_fastrtps as well as by RADAR's node runtime;
//! * [`documents`]: the governance and permissions XML of OMG DDS Security's builtin plugins;
//! * [`env`](mod@env): the `ROS_SECURITY_*` environment and the enclave lookup as rcl does
//!   them (`ROS_SECURITY_ENABLE`, `ROS_SECURITY_STRATEGY`, `ROS_SECURITY_KEYSTORE`,
//!   `ROS_SECURITY_ENCLAVE_OVERRIDE`, `--enclave`);
//! * [`pki`]: prime256v1 keys, X.509 certificates and S/MIME signing (OpenSSL).
//!
//! Nothing here talks DDS: the node runtime hands an enclave's files to RustDDS.
#![warn(missing_docs)]

use std::path::{Path, PathBuf};

pub mod documents;
pub mod env;
pub mod keystore;
pub mod pki;

pub use documents::{Domains, Permissions};
pub use env::{SecurityEnv, Strategy};
pub use keystore::Keystore;

/// The files a participant of an enclave needs, in its directory (rmw_dds_common's names).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// Why a keystore, an enclave or the security environment cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SecurityError {
    /// An environment variable has a value that cannot be used.
    #[error("environment variable {name}={value:?}: {message}")]
    Env {
        /// The variable.
        name: &'static str,
        /// Its value.
        value: String,
        /// The rule.
        message: String,
    },
    /// A file or directory the keystore or enclave needs is not there.
    #[error("{context}: missing {}", path.display())]
    Missing {
        /// The file.
        path: PathBuf,
        /// What needed it.
        context: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// A key, certificate or signature operation failed.
    #[error("{0}")]
    Crypto(String),
    /// A name or a keystore's contents are not valid.
    #[error("{0}")]
    Invalid(String),
}

impl SecurityError {
    /// The error with the file it concerns in front.
    pub fn at(self, path: &Path) -> Self {
        match self {
            Self::Crypto(m) => Self::Crypto(format!("{}: {m}", path.display())),
            other => other,
        }
    }
}

/// Checks an enclave name as rcl does: an absolute ROS namespace (`/`, `/radar/sim`): tokens of
/// letters, digits and `_`, none starting with a digit, no `__`, no empty token, no trailing
/// `/`.
pub fn validate_enclave_name(name: &str) -> Result<(), SecurityError> {
    let bad = |why: &str| {
        Err(SecurityError::Invalid(format!(
            "enclave name `{name}`: {why}"
        )))
    };
    let Some(rest) = name.strip_prefix('/') else {
        return bad("must be absolute (start with `/`)");
    };
    if rest.is_empty() {
        return Ok(());
    }
    if name.len() > 255 {
        return bad("is longer than 255 characters");
    }
    for token in rest.split('/') {
        if token.is_empty() {
            return bad("has an empty token (`//` or a trailing `/`)");
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return bad("may hold only letters, digits, `_` and `/`");
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return bad("has a token starting with a digit");
        }
        if token.contains("__") {
            return bad("contains `__`");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enclave_names() {
        for ok in ["/", "/radar", "/radar/sim", "/a_b/c1"] {
            assert!(validate_enclave_name(ok).is_ok(), "{ok}");
        }
        for bad in [
            "", "radar", "/radar/", "//", "/1a", "/a-b", "/a__b", "/a/../b",
        ] {
            let e = validate_enclave_name(bad).unwrap_err();
            assert!(e.to_string().contains("enclave name"), "{e}");
        }
    }
}
