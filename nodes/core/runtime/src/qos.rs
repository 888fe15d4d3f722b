//! The one place where `radar_msgs::topics::Qos` becomes ros2-client's `QosProfile`.
//!
//! Every publisher and subscription of the runtime passes its QoS explicitly (ros2-client's
//! subscriber default, best effort / keep last 1, never applies). Reliable publishers wait up
//! to 100 ms for room in the send window before `publish` fails.

use radar_msgs::topics::{Durability, History, Qos, Reliability};
use ros2_client::QosProfile;
use ros2_client::qos;

use crate::params::{NodeParams, ParamValue, ParamsError};

/// How long a reliable `publish` waits for room in a full send window.
pub const RELIABLE_MAX_BLOCKING: std::time::Duration = std::time::Duration::from_millis(100);

/// The ros2-client profile for a RADAR topic QoS (deadline, lifespan and liveliness lease
/// infinite, liveliness automatic: ROS 2's defaults).
pub fn to_profile(q: Qos) -> QosProfile {
    QosProfile::publisher_default()
        .reliability(match q.reliability {
            Reliability::Reliable => qos::Reliability::Reliable {
                when_full: qos::WhenFull::Wait(RELIABLE_MAX_BLOCKING),
            },
            Reliability::BestEffort => qos::Reliability::BestEffort,
        })
        .durability(match q.durability {
            Durability::Volatile => qos::Durability::Volatile,
            Durability::TransientLocal => qos::Durability::TransientLocal,
        })
        .history(match q.history {
            History::KeepLast(depth) => qos::History::KeepLast {
                // rmw treats depth 0 as 1 for keep-last.
                depth: usize::try_from(depth.max(1)).unwrap_or(usize::MAX),
            },
            History::KeepAll => qos::History::KeepAll,
        })
        .deadline(None)
        .lifespan(None)
        .liveliness(qos::Liveliness::Automatic)
        .liveliness_lease(None)
}

/// Which end of a topic a `qos_overrides` entry is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// `qos_overrides.<topic>.publisher.<policy>`.
    Publisher,
    /// `qos_overrides.<topic>.subscription.<policy>`.
    Subscription,
}

/// One policy of one endpoint's QoS, as rclcpp's `qos_overrides` parameters set it.
#[derive(Debug, Clone, PartialEq)]
pub struct QosOverride {
    /// The fully qualified topic name, e.g. `/radar/sensor/attacked`.
    pub topic: String,
    /// Publisher or subscription.
    pub endpoint: Endpoint,
    /// The policy set.
    pub policy: Policy,
}

/// A policy value of a `qos_overrides` entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Policy {
    /// `reliability: reliable | best_effort`.
    Reliability(Reliability),
    /// `durability: volatile | transient_local`.
    Durability(Durability),
    /// `history: keep_last | keep_all` (keep last keeps the depth).
    History {
        /// `keep_all`.
        keep_all: bool,
    },
    /// `depth: N` (N >= 1).
    Depth(u32),
}

/// Every `qos_overrides.<topic>.<publisher|subscription>.<reliability|durability|history|depth>`
/// parameter of `params`, checked (a misspelled policy or value is an error naming it and
/// where it was set; `system_default` keeps the node's choice).
pub fn overrides(params: &NodeParams) -> Result<Vec<QosOverride>, ParamsError> {
    let mut out = Vec::new();
    for (name, p) in params.values() {
        let Some(rest) = name.strip_prefix("qos_overrides.") else {
            continue;
        };
        let bad = |message: String| ParamsError::Reserved {
            name: name.clone(),
            origin: p.origin.clone(),
            message,
        };
        let mut parts = rest.rsplitn(3, '.');
        let (policy, endpoint, topic) = match (parts.next(), parts.next(), parts.next()) {
            (Some(policy), Some(endpoint), Some(topic)) => (policy, endpoint, topic),
            _ => {
                return Err(bad(
                    "expected qos_overrides.<topic>.<publisher|subscription>.<policy>".into(),
                ));
            }
        };
        let endpoint = match endpoint {
            "publisher" => Endpoint::Publisher,
            "subscription" => Endpoint::Subscription,
            other => {
                return Err(bad(format!(
                    "`{other}`: the endpoint is `publisher` or `subscription`"
                )));
            }
        };
        if !topic.starts_with('/') {
            return Err(bad(format!(
                "`{topic}`: the topic must be fully qualified (start with `/`), as rclcpp writes it"
            )));
        }
        let text = match &p.value {
            ParamValue::String(s) => Some(s.as_str()),
            _ => None,
        };
        let policy = match (policy, text, &p.value) {
            (_, Some("system_default"), _) => continue,
            ("reliability", Some("reliable"), _) => Policy::Reliability(Reliability::Reliable),
            ("reliability", Some("best_effort"), _) => Policy::Reliability(Reliability::BestEffort),
            ("durability", Some("volatile"), _) => Policy::Durability(Durability::Volatile),
            ("durability", Some("transient_local"), _) => {
                Policy::Durability(Durability::TransientLocal)
            }
            ("history", Some("keep_last"), _) => Policy::History { keep_all: false },
            ("history", Some("keep_all"), _) => Policy::History { keep_all: true },
            ("depth", _, ParamValue::Integer(n)) if (1..=i64::from(u32::MAX)).contains(n) => {
                Policy::Depth(*n as u32)
            }
            ("reliability" | "durability" | "history" | "depth", _, v) => {
                let allowed = match policy {
                    "reliability" => "reliable, best_effort or system_default",
                    "durability" => "volatile, transient_local or system_default",
                    "history" => "keep_last, keep_all or system_default",
                    _ => "an integer >= 1",
                };
                return Err(bad(format!("{v}: must be {allowed}")));
            }
            (other, _, _) => {
                return Err(bad(format!(
                    "`{other}`: the policies are reliability, durability, history and depth"
                )));
            }
        };
        out.push(QosOverride {
            topic: topic.to_owned(),
            endpoint,
            policy,
        });
    }
    Ok(out)
}

/// `qos` with the overrides of `endpoint` on `topic` applied.
pub fn apply(overrides: &[QosOverride], topic: &str, endpoint: Endpoint, mut qos: Qos) -> Qos {
    let mut keep_all = None;
    let mut depth = None;
    for o in overrides
        .iter()
        .filter(|o| o.topic == topic && o.endpoint == endpoint)
    {
        match o.policy {
            Policy::Reliability(r) => qos.reliability = r,
            Policy::Durability(d) => qos.durability = d,
            Policy::History { keep_all: k } => keep_all = Some(k),
            Policy::Depth(n) => depth = Some(n),
        }
    }
    let old_depth = qos.depth();
    qos.history = match (keep_all, &qos.history) {
        (Some(true), _) => History::KeepAll,
        (Some(false), _) | (None, History::KeepLast(_)) => {
            History::KeepLast(depth.unwrap_or(old_depth.max(1)))
        }
        (None, History::KeepAll) => History::KeepAll,
    };
    qos
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(entries: &[(&str, ParamValue)]) -> NodeParams {
        NodeParams::from_entries(
            entries
                .iter()
                .map(|(k, v)| ("/**".into(), (*k).into(), v.clone(), "-p".into()))
                .collect(),
            "/radar/policy",
        )
    }

    #[test]
    fn qos_overrides_are_rclcpps_and_checked() {
        let s = |v: &str| ParamValue::String(v.into());
        let p = params(&[
            (
                "qos_overrides./radar/sensor/attacked.subscription.reliability",
                s("best_effort"),
            ),
            (
                "qos_overrides./radar/sensor/attacked.subscription.depth",
                ParamValue::Integer(3),
            ),
            (
                "qos_overrides./radar/cmd/raw.publisher.durability",
                s("transient_local"),
            ),
            (
                "qos_overrides./radar/cmd/raw.publisher.history",
                s("system_default"),
            ),
        ]);
        let o = overrides(&p).expect("valid");
        let sub = apply(
            &o,
            "/radar/sensor/attacked",
            Endpoint::Subscription,
            Qos::DEFAULT,
        );
        assert_eq!(sub.reliability, Reliability::BestEffort);
        assert_eq!(sub.history, History::KeepLast(3));
        // The publisher of the same topic and other topics keep their QoS.
        let publ = apply(
            &o,
            "/radar/sensor/attacked",
            Endpoint::Publisher,
            Qos::DEFAULT,
        );
        assert_eq!(publ, Qos::DEFAULT);
        let cmd = apply(&o, "/radar/cmd/raw", Endpoint::Publisher, Qos::DEFAULT);
        assert_eq!(cmd.durability, Durability::TransientLocal);
        for (key, value, needle) in [
            (
                "qos_overrides./a.subscription.reliability",
                s("sometimes"),
                "sometimes: must be reliable, best_effort",
            ),
            (
                "qos_overrides./a.reader.depth",
                ParamValue::Integer(1),
                "`reader`: the endpoint",
            ),
            (
                "qos_overrides./a.publisher.deadline",
                s("1"),
                "`deadline`: the policies",
            ),
            (
                "qos_overrides./a.publisher.depth",
                ParamValue::Integer(0),
                "0: must be an integer >= 1",
            ),
            (
                "qos_overrides.a.publisher.depth",
                ParamValue::Integer(1),
                "must be fully qualified",
            ),
        ] {
            let e = overrides(&params(&[(key, value)]))
                .expect_err(key)
                .to_string();
            assert!(e.contains(key) && e.contains(needle), "{e}");
        }
    }

    #[test]
    fn conversions() {
        let p = to_profile(Qos::DEFAULT);
        assert!(matches!(p.reliability, qos::Reliability::Reliable { .. }));
        assert_eq!(p.durability, qos::Durability::Volatile);
        assert_eq!(p.history, qos::History::KeepLast { depth: 10 });
        let p = to_profile(Qos::latched(1));
        assert_eq!(p.durability, qos::Durability::TransientLocal);
        assert_eq!(p.history, qos::History::KeepLast { depth: 1 });
        let p = to_profile(Qos {
            reliability: Reliability::BestEffort,
            durability: Durability::Volatile,
            history: History::KeepAll,
        });
        assert_eq!(p.reliability, qos::Reliability::BestEffort);
        assert_eq!(p.history, qos::History::KeepAll);
    }
}
