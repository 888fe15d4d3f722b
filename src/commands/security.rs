//! `radar security`: keystores and enclaves for DDS Security, in the layout `ros2 security`
//! creates (see `radar_security::keystore`).

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use clap::Subcommand;
use radar_security::{Domains, Keystore, Permissions};

#[derive(Debug, Subcommand)]
pub enum SecurityCommand {
    /// Create a keystore: one CA in the identity and permissions CA roles, and the governance
    /// document (SROS2's: authenticated, access-controlled, encrypted), signed, covering
    /// every domain 0–230 (the most Cyclone DDS's security accepts).
    CreateKeystore {
        /// The keystore directory (may exist; must not hold a keystore).
        dir: PathBuf,
    },
    /// Create (or update) an enclave: its identity (certificate and key, issued by the
    /// identity CA) unless it has one, and its permissions, signed by the permissions CA.
    ///
    /// Permissions: with --publish / --subscribe, exactly those topics (and what every ROS 2
    /// node needs: the graph topic, /rosout, /parameter_events, its parameter services);
    /// otherwise an enclave named like a RADAR node (/radar/sim, /car1/policy, …) gets that
    /// node's least-privilege permissions, and any other enclave every topic, as
    /// `ros2 security create-enclave` grants.
    CreateEnclave {
        /// The keystore directory.
        keystore: PathBuf,
        /// The enclave, e.g. /radar/sim (the node's fully qualified name by convention).
        name: String,
        /// A ROS topic (or fnmatch pattern: /radar/*) the enclave may publish; repeatable.
        #[arg(long, value_name = "TOPIC")]
        publish: Vec<String>,
        /// A ROS topic (or fnmatch pattern) the enclave may subscribe to; repeatable.
        #[arg(long, value_name = "TOPIC")]
        subscribe: Vec<String>,
    },
    /// List the keystore's enclaves.
    ListEnclaves {
        /// The keystore directory.
        keystore: PathBuf,
    },
}

fn check_topic(flag: &str, t: &str) -> anyhow::Result<()> {
    let ok = t.starts_with('/')
        && t.len() > 1
        && t.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '/' | '*' | '?'));
    if !ok {
        bail!(
            "{flag} {t}: a topic is an absolute ROS name (/radar/state), `*` and `?` allowed as \
             patterns"
        );
    }
    Ok(())
}

pub fn run(c: SecurityCommand) -> anyhow::Result<()> {
    match c {
        SecurityCommand::CreateKeystore { dir } => {
            Keystore::create(&dir, Domains::All)?;
            println!("created keystore {}", dir.display());
        }
        SecurityCommand::CreateEnclave {
            keystore,
            name,
            publish,
            subscribe,
        } => {
            radar_security::validate_enclave_name(&name)?;
            let ks = Keystore::open(&keystore)?;
            let permissions = if publish.is_empty() && subscribe.is_empty() {
                radar_launch::secure::default_permissions(&name)
            } else {
                let mut p = Permissions::node(&name);
                for t in &publish {
                    check_topic("--publish", t)?;
                    p = p.publishing(t);
                }
                for t in &subscribe {
                    check_topic("--subscribe", t)?;
                    p = p.subscribing(t);
                }
                p
            };
            let dir = ks
                .create_enclave(&name, &permissions, Domains::All)
                .with_context(|| format!("creating enclave {name}"))?;
            println!("created enclave {name} in {}", dir.display());
        }
        SecurityCommand::ListEnclaves { keystore } => {
            for e in Keystore::open(&keystore)?.enclaves()? {
                println!("{e}");
            }
        }
    }
    Ok(())
}
