//! `diagnostic_msgs`: the statuses nodes publish on `/diagnostics` (REP 107's diagnostics
//! system: `diagnostic_aggregator`, `rqt_robot_monitor` and Foxglove read them).

use crate::message::{Byte, ros_message};
use crate::std_msgs::Header;

ros_message! {
    /// `diagnostic_msgs/msg/KeyValue`: one labelled value of a status.
    pub struct KeyValue in "diagnostic_msgs",
        definition include_str!("../std_interfaces/diagnostic_msgs/msg/KeyValue.msg");
    {
        /// The label.
        pub key: String,
        /// The value, as text.
        pub value: String,
    }
}

impl KeyValue {
    /// The pair `key`, `value` (anything printable).
    pub fn new(key: impl Into<String>, value: impl std::fmt::Display) -> Self {
        Self {
            key: key.into(),
            value: value.to_string(),
        }
    }
}

ros_message! {
    /// `diagnostic_msgs/msg/DiagnosticStatus`: the state of one component.
    pub struct DiagnosticStatus in "diagnostic_msgs",
        definition include_str!("../std_interfaces/diagnostic_msgs/msg/DiagnosticStatus.msg");
    {
        /// [`DiagnosticStatus::OK`], `WARN`, `ERROR` or `STALE`.
        pub level: Byte,
        /// What is reported on; by convention `node: task` (`radar/policy: watchdog`).
        pub name: String,
        /// The state in words.
        pub message: String,
        /// Unique id of the device reported on (`none` for software).
        pub hardware_id: String,
        /// The measurements behind the state.
        pub values: Vec<KeyValue>,
    }
    constants {
        /// Working as intended.
        OK: Byte = Byte(0),
        /// Working, but something needs attention.
        WARN: Byte = Byte(1),
        /// Not working as intended.
        ERROR: Byte = Byte(2),
        /// The information is out of date.
        STALE: Byte = Byte(3),
    }
}

impl DiagnosticStatus {
    /// The value labelled `key`, if any.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.values
            .iter()
            .find(|kv| kv.key == key)
            .map(|kv| kv.value.as_str())
    }
}

ros_message! {
    /// `diagnostic_msgs/msg/DiagnosticArray`: statuses of one or more components.
    pub struct DiagnosticArray in "diagnostic_msgs",
        definition include_str!("../std_interfaces/diagnostic_msgs/msg/DiagnosticArray.msg");
    {
        /// When the statuses were taken.
        pub header: Header,
        /// One entry per component.
        pub status: Vec<DiagnosticStatus>,
    }
}
