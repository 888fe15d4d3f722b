//! Every message type this crate knows, by name: lookup, schema text, CDR to JSON and back.
//!
//! For inspection tools (`radar topic echo`, `radar bag echo`) that get a type name and CDR
//! bytes from the graph or a bag.

use serde_json::Value;

use crate::MsgError;
use crate::ackermann_msgs::{AckermannDrive, AckermannDriveStamped};
use crate::builtin_interfaces::Time;
use crate::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use crate::message::{ConstantDesc, FieldDesc, RosMessage};
use crate::msg::{
    Command, EpisodeSummary, Observation, Perturbation, PlantState, SafetyStatus, TrainingStats,
};
use crate::rosgraph_msgs::Clock;
use crate::std_msgs::{Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout};

/// A known message type, with its descriptors and type-erased codecs.
#[derive(Debug, Clone, Copy)]
pub struct TypeInfo {
    /// ROS 2 type name, `package/msg/Type`.
    pub type_name: &'static str,
    /// DDS type name, `package::msg::dds_::Type_`.
    pub dds_type_name: &'static str,
    /// The `.msg` text.
    pub msg_definition: &'static str,
    fields: fn() -> Vec<FieldDesc>,
    constants: fn() -> Vec<ConstantDesc>,
    schema_text: fn() -> String,
    decode_json: fn(&[u8]) -> Result<Value, MsgError>,
    json_to_cdr: fn(&Value) -> Result<Vec<u8>, MsgError>,
}

impl TypeInfo {
    /// The entry for `M`.
    pub const fn of<M: RosMessage>() -> Self {
        Self {
            type_name: M::TYPE_NAME,
            dds_type_name: M::DDS_TYPE_NAME,
            msg_definition: M::MSG_DEFINITION,
            fields: M::fields,
            constants: M::constants,
            schema_text: M::schema_text,
            decode_json: decode_json_as::<M>,
            json_to_cdr: json_to_cdr_as::<M>,
        }
    }

    /// The fields, in order.
    pub fn fields(&self) -> Vec<FieldDesc> {
        (self.fields)()
    }

    /// The constants, in order.
    pub fn constants(&self) -> Vec<ConstantDesc> {
        (self.constants)()
    }

    /// The complete `ros2msg` definition (see [`crate::schema`]).
    pub fn schema_text(&self) -> String {
        (self.schema_text)()
    }

    /// Decodes CDR bytes of this type into JSON (NaN and infinities become `null`).
    pub fn decode_to_json(&self, cdr: &[u8]) -> Result<Value, MsgError> {
        (self.decode_json)(cdr)
    }

    /// Encodes a JSON value of this type's shape (as [`TypeInfo::decode_to_json`] gives) as CDR.
    pub fn json_to_cdr(&self, value: &Value) -> Result<Vec<u8>, MsgError> {
        (self.json_to_cdr)(value)
    }

    /// `package/Type`, the form `.msg` files and schema texts use.
    pub fn short_name(&self) -> String {
        self.type_name.replacen("/msg/", "/", 1)
    }
}

fn decode_json_as<M: RosMessage>(cdr: &[u8]) -> Result<Value, MsgError> {
    let message = M::from_cdr(cdr)?;
    serde_json::to_value(&message).map_err(|e| MsgError::Json(e.to_string()))
}

fn json_to_cdr_as<M: RosMessage>(value: &Value) -> Result<Vec<u8>, MsgError> {
    let message = M::deserialize(value).map_err(|e| MsgError::Json(e.to_string()))?;
    Ok(message.to_cdr())
}

/// What to do with a message type chosen at run time by name: [`visit`] calls `visit::<M>`
/// with the Rust type `M` of that name, so a recorder, a republisher or an echo is written
/// once, generically, and covers every known type.
pub trait TypeVisitor {
    /// The result.
    type Output;
    /// Called with the named type.
    fn visit<M: RosMessage + 'static>(self, info: &'static TypeInfo) -> Self::Output;
}

/// The one list of known types: the registry's table and [`visit`]'s dispatch.
macro_rules! known_types {
    ($($t:ty),* $(,)?) => {
        static TYPES: &[TypeInfo] = &[$(TypeInfo::of::<$t>()),*];

        /// Calls `visitor` with the type named `type_name` (any form [`type_info`] accepts);
        /// an unknown type is [`MsgError::UnknownType`].
        pub fn visit<V: TypeVisitor>(type_name: &str, visitor: V) -> Result<V::Output, MsgError> {
            let info = type_info(type_name)
                .ok_or_else(|| MsgError::UnknownType(type_name.to_owned()))?;
            $(
                if info.type_name == <$t as RosMessage>::TYPE_NAME {
                    return Ok(visitor.visit::<$t>(info));
                }
            )*
            Err(MsgError::UnknownType(type_name.to_owned()))
        }
    };
}

known_types!(
    Observation,
    Command,
    Perturbation,
    PlantState,
    SafetyStatus,
    EpisodeSummary,
    TrainingStats,
    Time,
    Header,
    Clock,
    MultiArrayDimension,
    MultiArrayLayout,
    Float64MultiArray,
    KeyValue,
    DiagnosticStatus,
    DiagnosticArray,
    AckermannDrive,
    AckermannDriveStamped,
);

/// Every known type: the `radar_msgs` ones first, then the standard ones they use, then the
/// standard ones of the adapters (diagnostics, Ackermann drive).
pub fn types() -> &'static [TypeInfo] {
    TYPES
}

/// The type named `name`: `package/msg/Type`, `package/Type` or `package::msg::dds_::Type_`.
pub fn type_info(name: &str) -> Option<&'static TypeInfo> {
    let full = match name.split('/').collect::<Vec<_>>().as_slice() {
        [package, type_name] => Some(format!("{package}/msg/{type_name}")),
        _ => None,
    };
    let full = full.as_deref().unwrap_or(name);
    TYPES
        .iter()
        .find(|info| info.type_name == full || info.dds_type_name == name)
}

/// Decodes `cdr` (header included) as the type `type_name` (any form [`type_info`] accepts)
/// into JSON, for `radar topic echo` and `radar bag echo`.
pub fn decode_to_json(type_name: &str, cdr: &[u8]) -> Result<Value, MsgError> {
    type_info(type_name)
        .ok_or_else(|| MsgError::UnknownType(type_name.to_owned()))?
        .decode_to_json(cdr)
}

/// Encodes a JSON value as the type `type_name` in CDR (header included), e.g. for
/// publishing a message typed on the command line.
pub fn json_to_cdr(type_name: &str, value: &Value) -> Result<Vec<u8>, MsgError> {
    type_info(type_name)
        .ok_or_else(|| MsgError::UnknownType(type_name.to_owned()))?
        .json_to_cdr(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Round-trips a default message of the visited type and reports its name and step.
    struct RoundTrip;
    impl TypeVisitor for RoundTrip {
        type Output = (&'static str, Option<(u32, u32)>);
        fn visit<M: RosMessage + 'static>(self, info: &'static TypeInfo) -> Self::Output {
            let m = M::default();
            assert_eq!(
                M::from_cdr(&m.to_cdr()).expect("round trip").to_cdr(),
                m.to_cdr()
            );
            assert_eq!(info.type_name, M::TYPE_NAME);
            (M::TYPE_NAME, m.episode_step())
        }
    }

    #[test]
    fn visit_reaches_every_known_type_by_any_of_its_names() {
        for info in types() {
            for name in [
                info.type_name.to_string(),
                info.short_name(),
                info.dds_type_name.into(),
            ] {
                let (visited, _) = visit(&name, RoundTrip).expect("known");
                assert_eq!(visited, info.type_name, "{name}");
            }
        }
        let e = visit("geometry_msgs/msg/Twist", RoundTrip).unwrap_err();
        assert!(matches!(e, MsgError::UnknownType(ref t) if t == "geometry_msgs/msg/Twist"));
    }

    #[test]
    fn exactly_the_per_step_graph_messages_have_an_episode_step() {
        let stepped: Vec<&str> = types()
            .iter()
            .filter(|i| visit(i.type_name, RoundTrip).expect("known").1.is_some())
            .map(|i| i.type_name)
            .collect();
        assert_eq!(
            stepped,
            [
                Observation::TYPE_NAME,
                Command::TYPE_NAME,
                Perturbation::TYPE_NAME,
                PlantState::TYPE_NAME,
                SafetyStatus::TYPE_NAME
            ]
        );
        let o = Observation {
            episode: 3,
            step: 7,
            ..Observation::default()
        };
        assert_eq!(o.episode_step(), Some((3, 7)));
    }
}
