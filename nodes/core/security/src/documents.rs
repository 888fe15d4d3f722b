//! The two XML documents of OMG DDS Security's builtin access control, written as
//! `ros2 security` writes them (before they are signed):
//!
//! * the **governance** (one per keystore, `enclaves/governance.xml`): SROS2's defaults — no
//!   unauthenticated participants, join access control on, discovery and liveliness
//!   encrypted, every RTPS message signed, and for every topic (`*`) read and write access
//!   control and its submessages (`metadata_protection_kind`: the whole DATA submessage,
//!   serialized payload included) encrypted with AES-GCM — with one difference:
//!   `data_protection_kind` is `NONE` where SROS2 writes `ENCRYPT`. That second, payload-only
//!   encryption layer inside the already encrypted submessage does not work between RustDDS
//!   0.15 participants (every payload fails to decrypt, "ring … Unspecified"); the samples
//!   are encrypted on the wire either way (see the README's threat model);
//! * the **permissions** of an enclave (`permissions.xml`): one grant for the subject
//!   `CN=<enclave>`, valid while the enclave's certificate is, allowing what
//!   [`Permissions`] lists and denying everything else.
//!
//! Topic names in a permissions document are DDS names, as rmw maps ROS names: topic `/x/y`
//! is `rt/x/y`, a service `/s` is `rq/sRequest` and `rr/sReply`; `ros_discovery_info` is the
//! ROS graph's own topic. They may be `fnmatch` patterns (`rt/*`).

use crate::pki::xsd_datetime;

/// The largest domain id [`Domains::All`] covers.
pub const MAX_SECURE_DOMAIN: u16 = 230;

/// The DDS domains a document covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Domains {
    /// Every domain 0–230 (an `id_range`): a keystore that works whatever `ROS_DOMAIN_ID` a
    /// run uses. ROS allows 231 and 232 too, but Cyclone DDS's access control refuses a
    /// document naming a domain above 230 (it cannot parse it), so those two stay outside.
    All,
    /// One domain (`<id>`), as `ros2 security` writes from `ROS_DOMAIN_ID`.
    One(u16),
}

impl Domains {
    fn xml(self, indent: &str) -> String {
        match self {
            Self::All => format!(
                "{indent}<domains>\n{indent}  <id_range>\n{indent}    <min>0</min>\n{indent}    \
                 <max>{MAX_SECURE_DOMAIN}</max>\n{indent}  </id_range>\n{indent}</domains>\n"
            ),
            Self::One(id) => {
                format!("{indent}<domains>\n{indent}  <id>{id}</id>\n{indent}</domains>\n")
            }
        }
    }
}

/// The DDS topics an enclave may publish and subscribe to (DDS names or patterns, see the
/// module documentation).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Permissions {
    /// Topics the enclave may write.
    pub publish: Vec<String>,
    /// Topics the enclave may read.
    pub subscribe: Vec<String>,
}

/// The DDS topic of the ROS topic `name` (`/radar/state` → `rt/radar/state`).
pub fn dds_topic(ros_name: &str) -> String {
    format!("rt{ros_name}")
}

impl Permissions {
    /// What `ros2 security create-enclave` grants by default: every topic, service and action
    /// both ways, and the ROS graph topic.
    pub fn everything() -> Self {
        let all = vec![
            "rt/*".to_owned(),
            "rq/*".to_owned(),
            "rr/*".to_owned(),
            "ros_discovery_info".to_owned(),
        ];
        Self {
            publish: all.clone(),
            subscribe: all,
        }
    }

    /// What every ROS 2 node called `fqn` (`/radar/sim`) needs of the graph: announcing
    /// itself on `ros_discovery_info` (and reading it), logging to `/rosout`, its
    /// `/parameter_events`, and serving its own parameter services.
    pub fn node(fqn: &str) -> Self {
        let fqn = fqn.trim_end_matches('/');
        Self {
            publish: vec![
                "ros_discovery_info".to_owned(),
                dds_topic("/rosout"),
                dds_topic("/parameter_events"),
                format!("rr{fqn}/*Reply"),
            ],
            subscribe: vec!["ros_discovery_info".to_owned(), format!("rq{fqn}/*Request")],
        }
    }

    /// Adds publishing on the ROS topic `ros_name`.
    #[must_use]
    pub fn publishing(mut self, ros_name: &str) -> Self {
        push_unique(&mut self.publish, dds_topic(ros_name));
        self
    }

    /// Adds subscribing to the ROS topic `ros_name`.
    #[must_use]
    pub fn subscribing(mut self, ros_name: &str) -> Self {
        push_unique(&mut self.subscribe, dds_topic(ros_name));
        self
    }
}

fn push_unique(v: &mut Vec<String>, s: String) {
    if !v.contains(&s) {
        v.push(s);
    }
}

/// XML text escaping (names are validated before they get here; this keeps a document
/// well-formed whatever they hold).
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The keystore's governance document (see the module documentation).
pub fn governance_xml(domains: Domains) -> String {
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x.push_str(
        "<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" \
         xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd\">\n",
    );
    x.push_str("  <domain_access_rules>\n    <domain_rule>\n");
    x.push_str(&domains.xml("      "));
    for (k, v) in [
        ("allow_unauthenticated_participants", "false"),
        ("enable_join_access_control", "true"),
        ("discovery_protection_kind", "ENCRYPT"),
        ("liveliness_protection_kind", "ENCRYPT"),
        ("rtps_protection_kind", "SIGN"),
    ] {
        x.push_str(&format!("      <{k}>{v}</{k}>\n"));
    }
    x.push_str("      <topic_access_rules>\n        <topic_rule>\n");
    for (k, v) in [
        ("topic_expression", "*"),
        ("enable_discovery_protection", "true"),
        ("enable_liveliness_protection", "true"),
        ("enable_read_access_control", "true"),
        ("enable_write_access_control", "true"),
        ("metadata_protection_kind", "ENCRYPT"),
        // Not ENCRYPT: see the module documentation.
        ("data_protection_kind", "NONE"),
    ] {
        x.push_str(&format!("          <{k}>{v}</{k}>\n"));
    }
    x.push_str("        </topic_rule>\n      </topic_access_rules>\n");
    x.push_str("    </domain_rule>\n  </domain_access_rules>\n</dds>\n");
    x
}

/// The permissions document of `enclave` (see the module documentation); `validity` is the
/// enclave certificate's (Unix seconds).
pub fn permissions_xml(
    enclave: &str,
    validity: (i64, i64),
    domains: Domains,
    permissions: &Permissions,
) -> String {
    let enclave = esc(enclave);
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x.push_str(
        "<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" \
         xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd\">\n",
    );
    x.push_str("  <permissions>\n");
    x.push_str(&format!("    <grant name=\"{enclave}\">\n"));
    x.push_str(&format!(
        "      <subject_name>CN={enclave}</subject_name>\n"
    ));
    x.push_str(&format!(
        "      <validity>\n        <not_before>{}</not_before>\n        <not_after>{}</not_after>\n      </validity>\n",
        xsd_datetime(validity.0),
        xsd_datetime(validity.1)
    ));
    if !permissions.publish.is_empty() || !permissions.subscribe.is_empty() {
        x.push_str("      <allow_rule>\n");
        x.push_str(&domains.xml("        "));
        for (kind, topics) in [
            ("publish", &permissions.publish),
            ("subscribe", &permissions.subscribe),
        ] {
            if topics.is_empty() {
                continue;
            }
            x.push_str(&format!("        <{kind}>\n          <topics>\n"));
            for t in topics {
                x.push_str(&format!("            <topic>{}</topic>\n", esc(t)));
            }
            x.push_str(&format!("          </topics>\n        </{kind}>\n"));
        }
        x.push_str("      </allow_rule>\n");
    } else {
        // A grant holds at least one rule: deny everything explicitly.
        x.push_str("      <deny_rule>\n");
        x.push_str(&domains.xml("        "));
        for kind in ["publish", "subscribe"] {
            x.push_str(&format!(
                "        <{kind}>\n          <topics>\n            <topic>*</topic>\n          </topics>\n        </{kind}>\n"
            ));
        }
        x.push_str("      </deny_rule>\n");
    }
    x.push_str("      <default>DENY</default>\n    </grant>\n  </permissions>\n</dds>\n");
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn governance_is_sros2s() {
        let g = governance_xml(Domains::All);
        assert!(
            g.contains("<min>0</min>") && g.contains("<max>230</max>"),
            "{g}"
        );
        assert!(g.contains("<rtps_protection_kind>SIGN</rtps_protection_kind>"));
        assert!(g.contains("<metadata_protection_kind>ENCRYPT</metadata_protection_kind>"));
        assert!(g.contains("<data_protection_kind>NONE</data_protection_kind>"));
        assert!(g.contains(
            "<allow_unauthenticated_participants>false</allow_unauthenticated_participants>"
        ));
        let g = governance_xml(Domains::One(7));
        assert!(g.contains("<id>7</id>"), "{g}");
    }

    #[test]
    fn permissions_grant_what_is_listed() {
        let p = Permissions::node("/radar/sim")
            .publishing("/radar/state")
            .subscribing("/radar/cmd/attacked")
            .publishing("/radar/state");
        assert_eq!(
            p.publish.iter().filter(|t| *t == "rt/radar/state").count(),
            1
        );
        assert!(p.publish.contains(&"rr/radar/sim/*Reply".to_owned()));
        assert!(p.subscribe.contains(&"rq/radar/sim/*Request".to_owned()));
        let x = permissions_xml("/radar/sim", (0, 86_400), Domains::All, &p);
        assert!(
            x.contains("<subject_name>CN=/radar/sim</subject_name>"),
            "{x}"
        );
        assert!(
            x.contains("<not_before>1970-01-01T00:00:00</not_before>"),
            "{x}"
        );
        assert!(
            x.contains("<not_after>1970-01-02T00:00:00</not_after>"),
            "{x}"
        );
        // Publish before subscribe (the schema's order), then the default.
        let (p_at, s_at) = (
            x.find("<publish>").unwrap_or(0),
            x.find("<subscribe>").unwrap_or(0),
        );
        assert!(0 < p_at && p_at < s_at, "{x}");
        assert!(
            x.trim_end()
                .ends_with("<default>DENY</default>\n    </grant>\n  </permissions>\n</dds>")
        );
        // Nothing allowed: an explicit deny rule (a grant needs one), no allow rule.
        let x = permissions_xml("/x", (0, 1), Domains::One(3), &Permissions::default());
        assert!(
            !x.contains("allow_rule") && x.contains("<deny_rule>"),
            "{x}"
        );
    }
}
