//! Helpers shared by the workspace's integration tests (a dev-dependency only).

use std::ffi::OsStr;
use std::process::Command;

/// Prefixes and names of the variables cargo sets for a test process (and not for a build).
const TEST_PROCESS_VARS: [&str; 7] = [
    "CARGO_MANIFEST_",
    "CARGO_PKG_",
    "CARGO_CRATE_",
    "CARGO_BIN_",
    "CARGO_PRIMARY_PACKAGE",
    "CARGO_TARGET_TMPDIR",
    "CARGO_RUSTC_CURRENT_DIR",
];

/// Whether `key` is one of the variables cargo sets for a test process.
fn is_test_process_var(key: &OsStr) -> bool {
    let k = key.to_string_lossy();
    TEST_PROCESS_VARS.iter().any(|p| k.starts_with(p))
}

/// `cargo build --workspace --all-targets` (quiet, with `extra` arguments) as a test starts
/// it to build the node binaries beside its own: the whole workspace, all targets — the
/// selection, and so the features, of the test build, so only the executables themselves are
/// built (`-p` selections resolve other features and rebuild most dependencies) — and without
/// the variables cargo sets for the test process. A build script that watches one of those
/// (ring's watches `CARGO_MANIFEST_DIR`, which differs per test crate) would otherwise see it
/// change, rebuild its crate and everything above it, and relink the binaries under the tests
/// running them.
pub fn workspace_build(cargo: &str, extra: &[&str]) -> Command {
    let mut cmd = Command::new(cargo);
    for (key, _) in std::env::vars_os() {
        if is_test_process_var(&key) {
            cmd.env_remove(&key);
        }
    }
    cmd.args(["build", "--quiet", "--workspace", "--all-targets"])
        .args(extra);
    cmd
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_what_cargo_sets_for_tests_and_keeps_the_rest() {
        for k in [
            "CARGO_MANIFEST_DIR",
            "CARGO_PKG_NAME",
            "CARGO_CRATE_NAME",
            "CARGO_BIN_EXE_radar",
            "CARGO_PRIMARY_PACKAGE",
            "CARGO_TARGET_TMPDIR",
            "CARGO_RUSTC_CURRENT_DIR",
        ] {
            assert!(is_test_process_var(OsStr::new(k)), "{k}");
        }
        for k in [
            "CARGO",
            "CARGO_HOME",
            "CARGO_TARGET_DIR",
            "PATH",
            "LIBTORCH",
        ] {
            assert!(!is_test_process_var(OsStr::new(k)), "{k}");
        }
        let cmd = workspace_build("cargo", &["--release"]);
        let args: Vec<_> = cmd.get_args().collect();
        assert_eq!(
            args,
            [
                "build",
                "--quiet",
                "--workspace",
                "--all-targets",
                "--release"
            ]
        );
        // Cargo sets CARGO_MANIFEST_DIR for this test process too: the command drops it.
        assert!(std::env::var_os("CARGO_MANIFEST_DIR").is_some());
        assert!(
            cmd.get_envs()
                .any(|(k, v)| k == "CARGO_MANIFEST_DIR" && v.is_none())
        );
    }
}
