//! The [`RosMessage`] trait every message type implements, and its static descriptors.

use std::borrow::Cow;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::MsgError;
use crate::cdr::{CdrDecode, CdrEncode};

/// The ROS interface type a Rust type stands for, as written in a `.msg` field:
/// `float64`, `string`, `float64[]`, `std_msgs/Header`.
pub trait RosType {
    /// The type in `.msg` syntax (message types in `package/Type` form).
    fn ros_type() -> Cow<'static, str>;
}

macro_rules! ros_primitive {
    ($($ty:ty => $name:literal),* $(,)?) => {$(
        impl RosType for $ty {
            fn ros_type() -> Cow<'static, str> {
                Cow::Borrowed($name)
            }
        }
    )*};
}

ros_primitive!(
    bool => "bool",
    u8 => "uint8",
    i8 => "int8",
    u16 => "uint16",
    i16 => "int16",
    u32 => "uint32",
    i32 => "int32",
    u64 => "uint64",
    i64 => "int64",
    f32 => "float32",
    f64 => "float64",
    String => "string",
    &'static str => "string",
);

/// The `.msg` type `byte` (an IDL `octet`): one unsigned byte on the wire, like `uint8`, but
/// a type of its own in definitions (`diagnostic_msgs/DiagnosticStatus.level`), so that the
/// Rust field says `byte` as the `.msg` file does. A number in JSON.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Byte(pub u8);

impl RosType for Byte {
    fn ros_type() -> Cow<'static, str> {
        Cow::Borrowed("byte")
    }
}

impl std::fmt::Display for Byte {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl CdrEncode for Byte {
    fn encode(&self, writer: &mut crate::cdr::CdrWriter) {
        self.0.encode(writer);
    }
}

impl CdrDecode for Byte {
    const MIN_SIZE: usize = 1;
    fn decode(reader: &mut crate::cdr::CdrReader<'_>) -> Result<Self, MsgError> {
        u8::decode(reader).map(Byte)
    }
}

#[cfg(any(test, feature = "proptest"))]
impl proptest::arbitrary::Arbitrary for Byte {
    type Parameters = ();
    type Strategy = proptest::strategy::Map<proptest::num::u8::Any, fn(u8) -> Byte>;

    fn arbitrary_with((): ()) -> Self::Strategy {
        use proptest::strategy::Strategy as _;
        proptest::num::u8::ANY.prop_map(Byte)
    }
}

impl<T: RosType> RosType for Vec<T> {
    fn ros_type() -> Cow<'static, str> {
        Cow::Owned(format!("{}[]", T::ros_type()))
    }
}

/// One field of a message: its name and its type in `.msg` syntax.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldDesc {
    /// Field name, e.g. `values`.
    pub name: &'static str,
    /// Field type, e.g. `float64[]` or `std_msgs/Header`.
    pub ros_type: Cow<'static, str>,
}

/// One constant of a message: type, name and value as a `.msg` file states them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConstantDesc {
    /// Constant name, e.g. `VIOLATION`.
    pub name: &'static str,
    /// Constant type, e.g. `uint8`.
    pub ros_type: Cow<'static, str>,
    /// The value, unquoted for strings, e.g. `2` or `sensor`.
    pub value: String,
}

/// A ROS 2 message type: its names, its `.msg` definition, its fields, and CDR and JSON forms.
///
/// Implemented by every message type of this crate; the descriptors come from the Rust
/// struct itself, and a test checks them against the `.msg` files.
pub trait RosMessage:
    CdrEncode + CdrDecode + RosType + Serialize + DeserializeOwned + Clone + Default + std::fmt::Debug
{
    /// The ROS 2 type name, e.g. `radar_msgs/msg/Observation` (as rosbag2 and MCAP name it).
    const TYPE_NAME: &'static str;
    /// The DDS type name, e.g. `radar_msgs::msg::dds_::Observation_`.
    const DDS_TYPE_NAME: &'static str;
    /// The `.msg` file's text, verbatim.
    const MSG_DEFINITION: &'static str;

    /// The fields, in definition (and CDR) order.
    fn fields() -> Vec<FieldDesc>;

    /// The constants, in definition order.
    fn constants() -> Vec<ConstantDesc>;

    /// The complete `ros2msg` definition MCAP and rosbag2 store for this type: the `.msg`
    /// text, then every dependency once, each after a line of 80 `=` and a `MSG: pkg/Type`
    /// line (see [`crate::schema`]).
    fn schema_text() -> String {
        crate::schema::schema_text(Self::TYPE_NAME)
            .expect("internal bug: every dependency of a known type is known")
    }

    /// Encodes the message as CDR, header included.
    ///
    /// # Panics
    /// If a string or sequence has 2^32 or more bytes or elements.
    fn to_cdr(&self) -> Vec<u8> {
        crate::cdr::to_cdr(self)
    }

    /// Decodes a CDR message, header included (see [`crate::cdr`] for what is accepted).
    fn from_cdr(data: &[u8]) -> Result<Self, MsgError> {
        crate::cdr::from_cdr(data)
    }

    /// `(episode, step)` of a per-step graph message (observation, command, perturbation,
    /// state, safety status); `None` for every other type. A recorder writes each step once
    /// by it (a lockstep sim re-sends a late step, and the stages answer it again).
    fn episode_step(&self) -> Option<(u32, u32)>;
}

/// Declares a message struct and implements [`RosType`], the CDR traits, [`RosMessage`]
/// (and proptest's `Arbitrary` under `cfg(test)` or the `proptest` feature) from one list of
/// fields, so that the descriptors cannot drift from the struct.
macro_rules! ros_message {
    (
        $(#[$meta:meta])*
        pub struct $name:ident in $pkg:literal, definition $def:expr $(, $per_step:ident)?;
        {
            $( $(#[$fmeta:meta])* pub $field:ident : $fty:ty ),* $(,)?
        }
        $( constants {
            $( $(#[$cmeta:meta])* $cname:ident : $cty:ty = $cval:expr ),* $(,)?
        } )?
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $fty, )*
        }

        $(
            impl $name {
                $( $(#[$cmeta])* pub const $cname: $cty = $cval; )*
            }
        )?

        impl $crate::message::RosType for $name {
            fn ros_type() -> std::borrow::Cow<'static, str> {
                std::borrow::Cow::Borrowed(concat!($pkg, "/", stringify!($name)))
            }
        }

        impl $crate::cdr::CdrEncode for $name {
            fn encode(&self, writer: &mut $crate::cdr::CdrWriter) {
                $( $crate::cdr::CdrEncode::encode(&self.$field, writer); )*
            }
        }

        impl $crate::cdr::CdrDecode for $name {
            const MIN_SIZE: usize = 1;
            fn decode(reader: &mut $crate::cdr::CdrReader<'_>) -> Result<Self, $crate::MsgError> {
                // Struct expressions evaluate their fields in the order written: CDR order.
                Ok(Self {
                    $( $field: $crate::cdr::CdrDecode::decode(reader)?, )*
                })
            }
        }

        impl $crate::message::RosMessage for $name {
            const TYPE_NAME: &'static str = concat!($pkg, "/msg/", stringify!($name));
            const DDS_TYPE_NAME: &'static str =
                concat!($pkg, "::msg::dds_::", stringify!($name), "_");
            const MSG_DEFINITION: &'static str = $def;

            fn fields() -> Vec<$crate::message::FieldDesc> {
                vec![$(
                    $crate::message::FieldDesc {
                        name: stringify!($field),
                        ros_type: <$fty as $crate::message::RosType>::ros_type(),
                    },
                )*]
            }

            #[allow(unreachable_code)]
            fn episode_step(&self) -> Option<(u32, u32)> {
                $(
                    let _: &str = stringify!($per_step);
                    return Some((self.episode, self.step));
                )?
                None
            }

            fn constants() -> Vec<$crate::message::ConstantDesc> {
                vec![$($(
                    $crate::message::ConstantDesc {
                        name: stringify!($cname),
                        ros_type: <$cty as $crate::message::RosType>::ros_type(),
                        value: $name::$cname.to_string(),
                    },
                )*)?]
            }
        }

        #[cfg(any(test, feature = "proptest"))]
        impl proptest::arbitrary::Arbitrary for $name {
            type Parameters = ();
            type Strategy = proptest::strategy::BoxedStrategy<Self>;

            fn arbitrary_with((): ()) -> Self::Strategy {
                use proptest::strategy::Strategy as _;
                let strategy = proptest::strategy::Just(Self::default()).boxed();
                $(
                    let strategy = (strategy, proptest::arbitrary::any::<$fty>())
                        .prop_map(|(mut message, value)| {
                            message.$field = value;
                            message
                        })
                        .boxed();
                )*
                strategy
            }
        }
    };
}

pub(crate) use ros_message;
