//! The one place where `radar_msgs::topics::Qos` becomes ros2-client's `QosProfile`.
//!
//! Every publisher and subscription of the runtime passes its QoS explicitly (ros2-client's
//! subscriber default, best effort / keep last 1, never applies). Reliable publishers wait up
//! to 100 ms for room in the send window before `publish` fails.

use radar_msgs::topics::{Durability, History, Qos, Reliability};
use ros2_client::QosProfile;
use ros2_client::qos;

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

#[cfg(test)]
mod tests {
    use super::*;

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
