//! Property tests: CDR round trips for every type, and no decoder panics on any bytes.

use proptest::collection::vec;
use proptest::prelude::*;

use crate::ackermann_msgs::{AckermannDrive, AckermannDriveStamped};
use crate::builtin_interfaces::Time;
use crate::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use crate::msg::*;
use crate::registry;
use crate::rosgraph_msgs::Clock;
use crate::std_msgs::{Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout};
use crate::{RosMessage, cdr};

/// Encode, decode, encode again: same bytes, and the same value (compared by `Debug`, which
/// also holds for NaN). JSON and back gives the same bytes when every float is finite.
fn round_trip<M: RosMessage>(message: &M) -> Result<(), TestCaseError> {
    let bytes = message.to_cdr();
    prop_assert_eq!(&bytes[..4], &cdr::ENCAPSULATION_CDR_LE[..]);
    let decoded = M::from_cdr(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(format!("{decoded:?}"), format!("{message:?}"));
    prop_assert_eq!(decoded.to_cdr(), bytes.clone());
    // Up to 3 bytes of padding are accepted, 4 are not.
    let mut padded = bytes.clone();
    padded.extend_from_slice(&[0, 0, 0]);
    prop_assert!(M::from_cdr(&padded).is_ok());
    padded.push(0);
    prop_assert!(M::from_cdr(&padded).is_err());
    // Every strict prefix is truncated, never a panic or a success... unless what is cut
    // is only padding, which encoding never writes: so every prefix fails.
    for len in [0, 3, 4, bytes.len() / 2, bytes.len().saturating_sub(1)] {
        if len < bytes.len() {
            prop_assert!(M::from_cdr(&bytes[..len]).is_err());
        }
    }
    let json = registry::decode_to_json(M::TYPE_NAME, &bytes)
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    if !json.to_string().contains("null") {
        let again = registry::json_to_cdr(M::TYPE_NAME, &json)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(again, bytes);
    }
    Ok(())
}

/// Every decoder on `data`: errors are fine, panics are not.
fn decode_all(data: &[u8]) {
    for info in registry::types() {
        let _ = info.decode_to_json(data);
    }
}

macro_rules! round_trips {
    ($($test:ident: $ty:ty),* $(,)?) => {
        proptest! {
            #![proptest_config(ProptestConfig::with_cases(64))]
            $(
                #[test]
                fn $test(message in any::<$ty>()) {
                    round_trip(&message)?;
                }
            )*
        }
    };
}

round_trips!(
    round_trip_observation: Observation,
    round_trip_command: Command,
    round_trip_perturbation: Perturbation,
    round_trip_plant_state: PlantState,
    round_trip_safety_status: SafetyStatus,
    round_trip_episode_summary: EpisodeSummary,
    round_trip_training_stats: TrainingStats,
    round_trip_time: Time,
    round_trip_header: Header,
    round_trip_clock: Clock,
    round_trip_multi_array_dimension: MultiArrayDimension,
    round_trip_multi_array_layout: MultiArrayLayout,
    round_trip_float64_multi_array: Float64MultiArray,
    round_trip_key_value: KeyValue,
    round_trip_diagnostic_status: DiagnosticStatus,
    round_trip_diagnostic_array: DiagnosticArray,
    round_trip_ackermann_drive: AckermannDrive,
    round_trip_ackermann_drive_stamped: AckermannDriveStamped,
);

/// Bytes that get past the header: a valid message of some type, damaged.
fn damaged() -> impl Strategy<Value = Vec<u8>> {
    let valid = prop_oneof![
        any::<Observation>().prop_map(|m| m.to_cdr()),
        any::<Command>().prop_map(|m| m.to_cdr()),
        any::<Perturbation>().prop_map(|m| m.to_cdr()),
        any::<PlantState>().prop_map(|m| m.to_cdr()),
        any::<SafetyStatus>().prop_map(|m| m.to_cdr()),
        any::<EpisodeSummary>().prop_map(|m| m.to_cdr()),
        any::<TrainingStats>().prop_map(|m| m.to_cdr()),
        any::<Float64MultiArray>().prop_map(|m| m.to_cdr()),
        any::<DiagnosticArray>().prop_map(|m| m.to_cdr()),
        any::<AckermannDriveStamped>().prop_map(|m| m.to_cdr()),
    ];
    (
        valid,
        vec((any::<prop::sample::Index>(), any::<u8>()), 0..6),
        any::<prop::sample::Index>(),
    )
        .prop_map(|(mut bytes, edits, cut)| {
            for (at, value) in edits {
                let at = at.index(bytes.len());
                bytes[at] = value;
            }
            let len = bytes.len();
            bytes.truncate(cut.index(len + 1).max(len / 2));
            bytes
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic(data in vec(any::<u8>(), 0..512)) {
        decode_all(&data);
    }

    #[test]
    fn arbitrary_payloads_never_panic(
        big_endian in any::<bool>(),
        payload in vec(any::<u8>(), 0..512),
    ) {
        let mut data = vec![0, u8::from(!big_endian), 0, 0];
        data.extend_from_slice(&payload);
        decode_all(&data);
    }

    #[test]
    fn damaged_messages_never_panic(data in damaged()) {
        decode_all(&data);
    }

    #[test]
    fn huge_counts_are_rejected_without_allocating(count in 1u32 << 20.., tail in vec(any::<u8>(), 0..64)) {
        // An Observation whose `names` claims `count` strings in a few bytes.
        let mut bytes = cdr::ENCAPSULATION_CDR_LE.to_vec();
        bytes.extend_from_slice(&[0; 8]); // stamp
        bytes.extend_from_slice(&[1, 0, 0, 0, 0]); // frame_id ""
        bytes.extend_from_slice(&[0; 3]); // padding
        bytes.extend_from_slice(&[0; 8]); // episode, step
        bytes.extend_from_slice(&[1, 0, 0, 0, 0]); // env ""
        bytes.extend_from_slice(&[0; 3]); // padding
        bytes.extend_from_slice(&count.to_le_bytes()); // names: count
        bytes.extend_from_slice(&tail);
        let result = Observation::from_cdr(&bytes);
        let too_long = matches!(result, Err(crate::MsgError::SequenceTooLong { .. }));
        prop_assert!(too_long, "{:?}", result);
    }
}
