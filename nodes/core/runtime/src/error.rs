//! The runtime's error type and the exit codes of every node binary.
//!
//! | code | meaning |
//! | --- | --- |
//! | 0 | success, including a shutdown by SIGINT/SIGTERM/SIGHUP |
//! | 1 | runtime error (DDS setup or I/O failed, a publish failed, …) |
//! | 2 | usage error: bad `--ros-args`, environment variable, parameters file or parameter value; under `ROS_SECURITY_STRATEGY=Enforce`, a missing keystore or enclave file |
//! | 3–9 | reserved for the runtime |
//! | 10–63 | node-specific faults ([`RuntimeError::fault`]); each node documents its own |
//! | 130 | a second signal forced the process down |

use crate::args::ArgError;
use crate::env::EnvError;
use crate::names::NameError;
use crate::params::ParamsError;
use radar_security::SecurityError;

/// Exit codes (see the module documentation).
pub mod exit_code {
    /// Success, also after a signal asked for shutdown.
    pub const OK: u8 = 0;
    /// A runtime error.
    pub const ERROR: u8 = 1;
    /// A usage error (arguments, environment, parameters).
    pub const USAGE: u8 = 2;
    /// The first code nodes may use for their own faults.
    pub const NODE_FAULT_FIRST: u8 = 10;
    /// The last code nodes may use for their own faults.
    pub const NODE_FAULT_LAST: u8 = 63;
    /// A second signal forced the process down.
    pub const FORCED: u8 = 130;
}

/// Everything that can go wrong in a node built on the runtime.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// The command line is invalid.
    #[error(transparent)]
    Args(#[from] ArgError),
    /// An environment variable is invalid.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// A node, namespace or topic name is invalid (after remapping).
    #[error(transparent)]
    Name(#[from] NameError),
    /// Parameters could not be read or do not fit the node.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// DDS Security is asked for and the node's enclave cannot be used (or the
    /// `ROS_SECURITY_*` environment is invalid).
    #[error("DDS Security: {0}")]
    Security(SecurityError),
    /// The middleware failed (participant, topic, reader or writer creation).
    #[error("DDS: {0}")]
    Dds(String),
    /// Publishing failed.
    #[error("publish on {topic}: {reason}")]
    Publish {
        /// The topic.
        topic: String,
        /// What failed.
        reason: String,
    },
    /// A node-specific fault with its own exit code (10–63).
    #[error("{message}")]
    Fault {
        /// The exit code, in 10–63.
        code: u8,
        /// What happened.
        message: String,
    },
    /// Any other failure.
    #[error("{0}")]
    Other(String),
}

impl From<SecurityError> for RuntimeError {
    fn from(e: SecurityError) -> Self {
        Self::Security(e)
    }
}

impl RuntimeError {
    /// A node-specific fault; `code` outside 10–63 is clamped into that range.
    pub fn fault(code: u8, message: impl Into<String>) -> Self {
        Self::Fault {
            code: code.clamp(exit_code::NODE_FAULT_FIRST, exit_code::NODE_FAULT_LAST),
            message: message.into(),
        }
    }

    /// Any other failure, with a message.
    pub fn other(message: impl Into<String>) -> Self {
        Self::Other(message.into())
    }

    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Args(_) | Self::Env(_) | Self::Name(_) | Self::Params(_) | Self::Security(_) => {
                exit_code::USAGE
            }
            Self::Fault { code, .. } => *code,
            Self::Dds(_) | Self::Publish { .. } | Self::Other(_) => exit_code::ERROR,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes() {
        assert_eq!(RuntimeError::fault(3, "x").exit_code(), 10);
        assert_eq!(RuntimeError::fault(99, "x").exit_code(), 63);
        assert_eq!(RuntimeError::fault(42, "x").exit_code(), 42);
        assert_eq!(RuntimeError::Dds("x".into()).exit_code(), 1);
        let e: RuntimeError = ArgError {
            index: 1,
            arg: "x".into(),
            message: "y".into(),
        }
        .into();
        assert_eq!(e.exit_code(), 2);
    }
}
