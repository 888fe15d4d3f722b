//! The secure graph: each node's enclave and its least-privilege permissions.
//!
//! Enclaves are named after the nodes' fully qualified names, as SROS2 does: `/radar/sim`,
//! `/radar/sensor_attack`, `/radar/actuator_attack`, `/radar/policy`,
//! `/radar/safety_monitor`, the launcher's own `/radar/launch` and its recorder's
//! `/radar/launch_recorder` (with `--namespace /car1`:
//! `/car1/sim`, …). Each enclave may publish only the topics its node writes and subscribe
//! only to those it reads, besides what every ROS 2 node needs ([`Permissions::node`]): the
//! policy cannot write the commands the plant applies, an attack node cannot write the plant's
//! state, and no node but the actuator attack can write `/radar/cmd/attacked`.

use std::path::{Path, PathBuf};

use radar_msgs::topics;
use radar_security::{Domains, Keystore, Permissions, SecurityError};

/// Where a secure launch gets its keystore.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeystoreChoice {
    /// A fresh keystore for this run only, in a private temporary directory removed when the
    /// run ends: the graph is authenticated and encrypted, and nothing outside it can join.
    Ephemeral,
    /// The keystore in this directory, created when it holds none; the graph's enclaves that
    /// are missing are created in it (existing ones are used as they are), so other tools
    /// can join with enclaves of the same keystore.
    Dir(PathBuf),
}

/// The graph's nodes that [`graph_permissions`] knows, besides the launcher.
const PROFILED: [&str; 8] = [
    "sim",
    "sensor_attack",
    "actuator_attack",
    "policy",
    "safety_monitor",
    "launch",
    "launch_recorder",
    "trainer",
];

/// The permissions of the RADAR node `node` (`sim`, `sensor_attack`, `actuator_attack`,
/// `policy`, `safety_monitor`, the launcher `launch`, `trainer`) in the namespace `ns`
/// (`/radar`, or the one `--namespace` gives), or `None` for another name.
pub fn node_permissions(ns: &str, node: &str) -> Option<Permissions> {
    if !PROFILED.contains(&node) {
        return None;
    }
    let ns = ns.trim_end_matches('/');
    // The graph's topics are relative to the node namespace (`/radar` by default).
    let t = |topic: &topics::TopicInfo| match topic.name.strip_prefix("/radar/") {
        Some(rest) => format!("{ns}/{rest}"),
        None => topic.name.to_owned(),
    };
    // The sim's clock: `/clock`, moved beside the topics in another namespace.
    let clock = if ns == "/radar" {
        topics::CLOCK.name().to_owned()
    } else {
        format!("{ns}/clock")
    };
    let fqn = format!("{ns}/{node}");
    // Every node may follow the clock (`use_sim_time`).
    let mut p = Permissions::node(&fqn).subscribing(&clock);
    let pubs: Vec<topics::TopicInfo>;
    let subs: Vec<topics::TopicInfo>;
    match node {
        "sim" => {
            pubs = vec![topics::SENSOR_RAW.info(), topics::STATE.info()];
            subs = vec![topics::CMD_ATTACKED.info()];
            p = p.publishing(&clock);
        }
        "sensor_attack" => {
            pubs = vec![topics::SENSOR_ATTACKED.info(), topics::ATTACK_SENSOR.info()];
            // A learned sensor adversary follows the applied commands.
            subs = vec![topics::SENSOR_RAW.info(), topics::CMD_ATTACKED.info()];
        }
        "actuator_attack" => {
            pubs = vec![topics::CMD_ATTACKED.info(), topics::ATTACK_ACTUATOR.info()];
            subs = vec![topics::CMD_RAW.info()];
        }
        "policy" => {
            pubs = vec![topics::CMD_RAW.info(), topics::DIAGNOSTICS.info()];
            subs = vec![topics::SENSOR_ATTACKED.info()];
        }
        "safety_monitor" => {
            pubs = vec![
                topics::SAFETY_STATUS.info(),
                topics::EPISODE.info(),
                topics::DIAGNOSTICS.info(),
            ];
            subs = vec![
                topics::STATE.info(),
                topics::SENSOR_RAW.info(),
                topics::ATTACK_SENSOR.info(),
                topics::CMD_RAW.info(),
                topics::ATTACK_ACTUATOR.info(),
            ];
        }
        "launch" | "launch_recorder" => {
            // The launcher reads the states and summaries, and (its recorder, a participant of
            // its own) records every graph topic.
            pubs = Vec::new();
            subs = crate::GRAPH_RECORDED
                .iter()
                .map(|t| **t)
                .chain([topics::EPISODE.info()])
                .collect();
        }
        _ => {
            pubs = vec![topics::TRAINING_STATS.info()];
            subs = Vec::new();
        }
    }
    for topic in &pubs {
        p = p.publishing(&t(topic));
    }
    for topic in &subs {
        p = p.subscribing(&t(topic));
    }
    Some(p)
}

/// The permissions an enclave called `enclave` gets by default: a RADAR node's
/// ([`node_permissions`], the enclave's last token the node, the rest its namespace:
/// `/car1/sim` is the sim in `/car1`), else everything, as `ros2 security create-enclave`
/// grants.
pub fn default_permissions(enclave: &str) -> Permissions {
    match enclave.rsplit_once('/') {
        Some((ns, node)) if !ns.is_empty() => {
            node_permissions(ns, node).unwrap_or_else(Permissions::everything)
        }
        _ => Permissions::everything(),
    }
}

/// The enclave names of a launch in namespace `ns`: the five nodes', the launcher's and its
/// recorder's.
pub fn graph_enclaves(ns: &str) -> Vec<(&'static str, String)> {
    let ns = ns.trim_end_matches('/');
    crate::NODES
        .iter()
        .map(|(name, _)| *name)
        .chain(["launch", "launch_recorder"])
        .map(|name| (name, format!("{ns}/{name}")))
        .collect()
}

/// Opens (or creates) the keystore at `root` and creates the graph's enclaves of namespace
/// `ns` that it lacks.
pub fn prepare_keystore(root: &Path, ns: &str) -> Result<Keystore, SecurityError> {
    let ks = if Keystore::exists(root) {
        Keystore::open(root)?
    } else {
        Keystore::create(root, Domains::All)?
    };
    for (_, enclave) in graph_enclaves(ns) {
        let dir = ks.enclave_dir(&enclave);
        if radar_security::ENCLAVE_FILES
            .iter()
            .all(|f| dir.join(f).is_file())
        {
            continue;
        }
        ks.create_enclave(&enclave, &default_permissions(&enclave), Domains::All)?;
    }
    Ok(ks)
}

/// A private temporary directory, removed when dropped (the ephemeral keystore).
#[derive(Debug)]
pub(crate) struct TempDir(pub(crate) PathBuf);

impl TempDir {
    pub(crate) fn new(tag: &str) -> Result<Self, std::io::Error> {
        use std::os::unix::fs::DirBuilderExt as _;
        let base = std::env::temp_dir();
        for i in 0..100u32 {
            let p = base.join(format!("radar-{tag}-{}-{i}", std::process::id()));
            match std::fs::DirBuilder::new().mode(0o700).create(&p) {
                Ok(()) => return Ok(Self(p)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(e),
            }
        }
        Err(std::io::Error::other("no free temporary directory name"))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;

    #[test]
    fn least_privilege() {
        let sim = node_permissions("/radar", "sim").unwrap();
        assert!(sim.publish.contains(&"rt/radar/state".to_owned()));
        assert!(sim.publish.contains(&"rt/clock".to_owned()));
        assert!(sim.subscribe.contains(&"rt/radar/cmd/attacked".to_owned()));
        assert!(!sim.publish.contains(&"rt/radar/cmd/attacked".to_owned()));
        let policy = node_permissions("/radar", "policy").unwrap();
        assert!(policy.publish.contains(&"rt/radar/cmd/raw".to_owned()));
        assert!(!policy.publish.iter().any(|t| t.contains("attacked")));
        // Only the actuator attack writes the applied commands.
        for node in PROFILED {
            let p = node_permissions("/radar", node).unwrap();
            assert_eq!(
                p.publish.contains(&"rt/radar/cmd/attacked".to_owned()),
                node == "actuator_attack",
                "{node}"
            );
            assert!(
                !p.publish
                    .iter()
                    .any(|t| t.contains('*') && !t.starts_with("rr/"))
            );
        }
        let car = node_permissions("/car1", "sim").unwrap();
        assert!(car.publish.contains(&"rt/car1/state".to_owned()));
        assert!(car.publish.contains(&"rt/car1/clock".to_owned()));
        assert!(car.publish.contains(&"rr/car1/sim/*Reply".to_owned()));
        let launch = node_permissions("/radar", "launch").unwrap();
        assert!(launch.subscribe.contains(&"rt/radar/episode".to_owned()));
        assert!(!launch.publish.iter().any(|t| t.starts_with("rt/radar")));
        assert_eq!(
            default_permissions("/car1/policy"),
            node_permissions("/car1", "policy").unwrap()
        );
        assert_eq!(default_permissions("/observer"), Permissions::everything());
        assert_eq!(
            default_permissions("/radar/observer"),
            Permissions::everything()
        );
    }
}
