//! `builtin_interfaces`: the standard ROS 2 time type.

use crate::message::ros_message;

ros_message! {
    /// `builtin_interfaces/msg/Time`: a point in ROS time (seconds and nanoseconds).
    pub struct Time in "builtin_interfaces",
        definition include_str!("../std_interfaces/builtin_interfaces/msg/Time.msg");
    {
        /// Seconds component, valid over all `int32` values.
        pub sec: i32,
        /// Nanoseconds component, in `[0, 1e9)`, added to `sec`.
        pub nanosec: u32,
    }
}

impl Time {
    /// The time `nanos` nanoseconds from the epoch (negative before it), saturating at the
    /// `int32` seconds range.
    pub fn from_nanos(nanos: i64) -> Self {
        let sec = nanos.div_euclid(1_000_000_000);
        let nanosec = nanos.rem_euclid(1_000_000_000);
        match i32::try_from(sec) {
            // rem_euclid of a positive modulus is in [0, 1e9), which fits in u32.
            Ok(sec) => Self {
                sec,
                nanosec: u32::try_from(nanosec).unwrap_or(0),
            },
            Err(_) if sec < 0 => Self {
                sec: i32::MIN,
                nanosec: 0,
            },
            Err(_) => Self {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        }
    }

    /// The wall-clock time now (the epoch when the system clock is before it).
    pub fn now() -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
        Self::from_nanos(nanos)
    }

    /// The time `seconds` from the epoch, rounded to the nanosecond (NaN maps to 0).
    pub fn from_secs_f64(seconds: f64) -> Self {
        // `as` saturates, and maps NaN to 0.
        Self::from_nanos((seconds * 1e9).round() as i64)
    }

    /// Nanoseconds from the epoch.
    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// Seconds from the epoch.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions() {
        assert_eq!(
            Time::from_nanos(-1_700_000_000),
            Time {
                sec: -2,
                nanosec: 300_000_000
            }
        );
        assert_eq!(
            Time::from_nanos(1_700_000_000),
            Time {
                sec: 1,
                nanosec: 700_000_000
            }
        );
        assert_eq!(Time::from_secs_f64(0.25).as_nanos(), 250_000_000);
        assert_eq!(Time::from_nanos(i64::MAX).sec, i32::MAX);
        assert_eq!(Time::from_nanos(i64::MIN).sec, i32::MIN);
        assert!(
            (Time {
                sec: 3,
                nanosec: 500_000_000
            }
            .as_secs_f64()
                - 3.5)
                .abs()
                < 1e-12
        );
    }
}
