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

/// One DDS domain per test that talks DDS, in one table: nextest runs the test binaries of
/// every crate side by side, and two tests on one domain hear each other's graphs. A test
/// takes its domain from here (`radar_test_support::domains::FORGED`, a `&str` as
/// `ROS_DOMAIN_ID` takes it; [`domains::id`] for the number), never as a literal, and the unit
/// tests below check that the ids differ and that no test file names one as a literal. The
/// Python peers' step runs after the Rust tests, on domains of its own (40–219).
pub mod domains {
    macro_rules! table {
        ($($(#[$doc:meta])* $name:ident = $id:literal;)*) => {
            $($(#[$doc])* pub const $name: &str = stringify!($id);)*
            /// Every entry: (name, id).
            pub const ALL: &[(&str, u16)] = &[$((stringify!($name), $id)),*];
        };
    }

    table! {
        /// tests/security.rs: the open graph beside an unauthenticated injector.
        SECURITY_OPEN = 21;
        /// tests/security.rs: the secure graph beside the injector.
        SECURITY_ENFORCED = 22;
        /// tests/security.rs: enclaves without a permission, or missing.
        SECURITY_PERMISSIONS = 23;
        /// radar-node-runtime loopback: talker and listener.
        LOOPBACK_TALK = 31;
        /// radar-node-runtime loopback: a late-joining subscriber.
        LOOPBACK_LATE = 32;
        /// radar-node-runtime loopback: malformed samples.
        LOOPBACK_MALFORMED = 33;
        /// radar-node-runtime loopback: remapping and sim time.
        LOOPBACK_REMAP = 34;
        /// radar-node-runtime loopback: names, parameters and stop.
        LOOPBACK_NAMES = 35;
        /// radar-node-runtime loopback: a best-effort /clock.
        LOOPBACK_CLOCK = 36;
        /// radar-launch graph: lane keeping, no attack.
        GRAPH_LANE_NONE = 60;
        /// radar-launch graph: lane keeping, random.
        GRAPH_LANE_RANDOM = 61;
        /// radar-launch graph: lane keeping, ou.
        GRAPH_LANE_OU = 62;
        /// radar-launch graph: voltage control, no attack.
        GRAPH_GRID_NONE = 63;
        /// radar-launch graph: voltage control, random.
        GRAPH_GRID_RANDOM = 64;
        /// radar-launch graph: voltage control, ou.
        GRAPH_GRID_OU = 65;
        /// radar-launch graph: a dying node is named.
        GRAPH_DYING_NODE = 66;
        /// radar-launch graph: a learned adversary checked before the graph starts.
        GRAPH_ADVERSARY_CHECK = 67;
        /// radar-launch graph: lane keeping, sensor target.
        GRAPH_LANE_SENSOR = 68;
        /// radar-launch graph: lockstep throughput.
        GRAPH_THROUGHPUT = 69;
        /// radar-launch graph: lane keeping, bias.
        GRAPH_LANE_BIAS = 70;
        /// radar-launch graph: voltage control, bias.
        GRAPH_GRID_BIAS = 71;
        /// radar-launch graph: lane keeping, lstm on the actuator.
        GRAPH_LANE_LSTM = 72;
        /// radar-launch graph: voltage control, lstm on the sensors.
        GRAPH_GRID_LSTM = 73;
        /// radar-launch graph: lane keeping, mlp on the sensors.
        GRAPH_LANE_MLP = 74;
        /// radar-launch graph: re-sent steps.
        GRAPH_RESEND = 75;
        /// radar-launch graph: a smoothed policy.
        GRAPH_SMOOTHED = 76;
        /// tests/topic_echo.rs.
        TOPIC_ECHO = 77;
        /// tests/cli.rs: `radar launch` against `radar eval`.
        CLI_LAUNCH = 78;
        /// tests/replay.rs: launch, record, replay.
        REPLAY_LAUNCH = 79;
        /// radar-launch graph: a real-time run.
        GRAPH_REALTIME = 80;
        /// radar-trainer's node test.
        TRAINER_NODE = 81;
        /// tests/replay.rs: `radar record`.
        REPLAY_RECORD = 82;
        /// tests/node_params_files.rs.
        NODE_PARAMS_FILES = 83;
        /// tests/replay_dds.rs: record and play.
        REPLAY_DDS = 84;
        /// tests/replay_dds.rs: lockstep replay.
        REPLAY_DDS_LOCKSTEP = 85;
        /// tests/replay_dds.rs: a replay loop.
        REPLAY_DDS_LOOP = 86;
        /// tests/replay_dds.rs: a recorder stopped by a signal.
        REPLAY_DDS_STATES = 87;
        /// tests/supervise.rs: SIGTERM.
        SUPERVISE_TERM = 88;
        /// tests/supervise.rs: SIGINT.
        SUPERVISE_INT = 89;
        /// tests/supervise.rs: SIGKILL of the launcher.
        SUPERVISE_KILL = 90;
        /// tests/replay_dds.rs: a second recorder test.
        REPLAY_DDS_STATES_2 = 91;
        /// tests/forged.rs.
        FORGED = 92;
        /// radar-sim: the command timeout.
        SIM_COMMAND_TIMEOUT = 93;
        /// radar-safety-monitor: liveness.
        MONITOR_LIVENESS = 94;
        /// radar-policy: the Ackermann adapter.
        POLICY_ACKERMANN = 221;
        /// radar-policy: the forward-command adapter.
        POLICY_FORWARD = 222;
        /// radar-policy: the radar output.
        POLICY_RADAR_OUT = 223;
        /// radar-safety-monitor: /diagnostics.
        MONITOR_DIAGNOSTICS = 224;
        /// radar-policy: the adapters' watchdog.
        POLICY_ADAPTER_WATCHDOG = 225;
        /// radar-policy: bad adapter parameters.
        POLICY_BAD_PARAMS = 226;
        /// radar-policy: float64 I/O under the watchdog.
        POLICY_F64_WATCHDOG = 228;
        /// radar-policy: float64 I/O.
        POLICY_F64_IO = 229;
        /// radar-policy: the in-process watchdog.
        POLICY_WATCHDOG = 230;
    }

    /// The number of a domain of the table (`opts.domain_id = id(GRAPH_REALTIME)`).
    pub fn id(domain: &str) -> u16 {
        domain
            .parse()
            .unwrap_or_else(|_| panic!("{domain:?} is not a domain of the table"))
    }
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

    /// Every domain of the table is a valid ROS 2 domain id, named once, used once.
    #[test]
    fn every_test_has_a_domain_of_its_own() {
        let mut ids = std::collections::BTreeMap::new();
        for (name, id) in domains::ALL {
            assert!(*id <= 232, "{name} = {id}: ROS 2 domain ids are 0-232");
            if let Some(other) = ids.insert(*id, *name) {
                panic!("{name} and {other} share DDS domain {id}");
            }
        }
        let names: std::collections::BTreeSet<_> = domains::ALL.iter().map(|(n, _)| n).collect();
        assert_eq!(names.len(), domains::ALL.len());
        assert_eq!(domains::id(domains::FORGED), 92);
    }

    /// The workspace's integration-test sources (`tests/` of the root and of every crate).
    fn test_sources() -> Vec<std::path::PathBuf> {
        fn walk(dir: &std::path::Path, under_tests: bool, out: &mut Vec<std::path::PathBuf>) {
            let Ok(entries) = std::fs::read_dir(dir) else {
                return;
            };
            for e in entries.flatten() {
                let path = e.path();
                let name = e.file_name().to_string_lossy().into_owned();
                if path.is_dir() {
                    if !name.starts_with('.') && name != "target" && name != "python" {
                        walk(&path, under_tests || name == "tests", out);
                    }
                } else if under_tests && name.ends_with(".rs") {
                    out.push(path);
                }
            }
        }
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../..");
        let mut out = Vec::new();
        walk(&root.join("tests"), true, &mut out);
        walk(&root.join("nodes"), false, &mut out);
        out
    }

    /// A string literal of one to three digits at the start of `text` with a value that could
    /// be a domain (0-232: a test of a bad id may name 233 and above).
    fn domain_literal(text: &str) -> Option<&str> {
        let rest = text.strip_prefix('"')?;
        let end = rest.find('"')?;
        let lit = &rest[..end];
        let ok = (1..=3).contains(&lit.len())
            && lit.bytes().all(|b| b.is_ascii_digit())
            && lit.parse::<u16>().is_ok_and(|v| v <= 232);
        ok.then_some(lit)
    }

    /// Which argument of a helper is its domain.
    #[derive(Clone, Copy)]
    enum Position {
        First,
        Last,
        Any,
    }

    /// Where a test names a DDS domain as a literal instead of taking it from the table, in a
    /// source with all whitespace removed: `domain_id = N`, a `…DOMAIN…: &str = "N"`
    /// constant, `"ROS_DOMAIN_ID", "N"`, or a digit string in the arguments (up to the first
    /// `)`) of the helpers that take a domain.
    fn literal_domains(src: &str) -> Vec<String> {
        let text: String = src
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .flat_map(str::chars)
            .filter(|c| !c.is_whitespace())
            .collect();
        let mut found = Vec::new();
        for (i, _) in text.match_indices("domain_id=") {
            if text[i + 10..].starts_with(|c: char| c.is_ascii_digit()) {
                found.push(text[i..(i + 14).min(text.len())].to_owned());
            }
        }
        for (i, _) in text.match_indices("\"ROS_DOMAIN_ID\",") {
            if let Some(lit) = domain_literal(&text[i + 16..]) {
                found.push(format!("ROS_DOMAIN_ID {lit}"));
            }
        }
        for (i, _) in text.match_indices(":&str=") {
            let before = &text[..i];
            let name_start = before
                .rfind(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .map_or(0, |p| p + 1);
            if before[name_start..].contains("DOMAIN")
                && let Some(lit) = domain_literal(&text[i + 6..])
            {
                found.push(format!("{} = {lit}", &before[name_start..]));
            }
        }
        // The helpers that take a domain, and where: its first argument, its last, or any.
        const TAKES_A_DOMAIN: [(&str, Position); 14] = [
            ("radar_on(", Position::First),
            ("injector(", Position::First),
            ("record_states(", Position::First),
            ("start(", Position::First),
            ("spawn_policy(", Position::First),
            ("probe(", Position::First),
            ("launch(", Position::First),
            ("node(", Position::Last),
            ("loopback(", Position::Last),
            ("loopback_command(", Position::Last),
            ("stops_everything_on(", Position::Last),
            ("check(", Position::Last),
            ("check_with(", Position::Any),
            ("check_full(", Position::Any),
        ];
        for (f, at) in TAKES_A_DOMAIN {
            for (i, _) in text.match_indices(f) {
                let args = &text[i + f.len()..];
                let args = &args[..args.find(')').unwrap_or(args.len())];
                let pieces: Vec<&str> = args.split(',').filter(|p| !p.is_empty()).collect();
                let looked_at: Vec<&str> = match at {
                    Position::First => pieces.first().copied().into_iter().collect(),
                    Position::Last => pieces.last().copied().into_iter().collect(),
                    Position::Any => pieces,
                };
                for p in looked_at {
                    if let Some(lit) = domain_literal(p)
                        && p.len() == lit.len() + 2
                    {
                        found.push(format!("{f}…\"{lit}\"…"));
                    }
                }
            }
        }
        found
    }

    #[test]
    fn the_literal_scan_finds_what_it_looks_for() {
        let bad = r#"
            const LOOP_DOMAIN: &str = "86";
            opts.domain_id = 66;
            let o = radar_on(
                "79",
                &["launch"],
            );
            let n = node("probe", &[], "225");
            cmd.env("ROS_DOMAIN_ID", "31");
            check(EnvKind::LaneKeeping, AttackKind::None, 2, 11, "60");
        "#;
        assert_eq!(literal_domains(bad).len(), 6, "{:?}", literal_domains(bad));
        let good = r#"
            const DOMAIN: &str = domains::FORGED;
            opts.domain_id = domains::id(domains::GRAPH_REALTIME);
            let o = radar_on(DOMAIN, &["eval", "--episodes", "20"]);
            // radar_on("79", ...) in a comment is fine
            (build(&["p"], &[("ROS_DOMAIN_ID", "233")]), "ROS_DOMAIN_ID");
            assert!(!stdout.contains("200"));
        "#;
        assert!(
            literal_domains(good).is_empty(),
            "{:?}",
            literal_domains(good)
        );
    }

    /// No integration test names its DDS domain as a literal: every one comes from the table.
    #[test]
    fn no_test_names_a_domain_outside_the_table() {
        let files = test_sources();
        assert!(files.len() > 20, "found only {} test sources", files.len());
        let mut bad = Vec::new();
        for f in files {
            let src = std::fs::read_to_string(&f).unwrap();
            for hit in literal_domains(&src) {
                bad.push(format!("{}: {hit}", f.display()));
            }
        }
        assert!(
            bad.is_empty(),
            "DDS domains named as literals (take them from radar_test_support::domains):\n{}",
            bad.join("\n")
        );
    }
}
