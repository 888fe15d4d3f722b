//! Deterministic sample messages of every type in `radar_msgs`' registry, and the sample bag
//! built from them (`examples/write_sample_bag.rs`, the interop tests, the benches).
//!
//! Values are generated from each type's field list, so a type added to the registry is
//! covered without changes here: numbers from the step and field position (exact in binary
//! floating point), strings naming field and step, two-element arrays, nested messages
//! recursively.

use radar_msgs::registry::{self, TypeInfo};
use radar_msgs::topics;
use serde_json::{Map, Value, json};

use crate::{BagError, BagMetadata, BagWriter, TopicSpec, WriterOptions};

/// Log time of the sample bag's first message: 2023-11-14T22:13:20Z, ns.
pub const SAMPLE_START_NS: u64 = 1_700_000_000_000_000_000;
/// Time between steps of the sample bag, ns (10 ms).
pub const SAMPLE_STEP_NS: u64 = 10_000_000;

/// One message of the sample bag.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleMessage {
    /// Topic name.
    pub topic: String,
    /// Message type, `package/msg/Type`.
    pub type_name: &'static str,
    /// Receive time, ns.
    pub log_time: u64,
    /// Send time, ns (1 ms before the receive time).
    pub publish_time: u64,
    /// The message as JSON (what `radar bag echo` prints).
    pub json: Value,
    /// Its CDR encoding, header included.
    pub cdr: Vec<u8>,
}

/// The sample bag's topics: every RADAR topic of [`radar_msgs::topics::ALL`], then one
/// `/radar/sample/<type>` topic for each registry type no RADAR topic carries.
pub fn sample_topics() -> Vec<TopicSpec> {
    let mut specs: Vec<TopicSpec> = topics::ALL.iter().map(TopicSpec::from_info).collect();
    for info in registry::types() {
        if !specs.iter().any(|s| s.type_name == info.type_name) {
            let name = format!(
                "/radar/sample/{}",
                snake_case(info.type_name.rsplit('/').next().unwrap_or("x"))
            );
            let spec = TopicSpec::new(&name, info.type_name)
                .expect("internal bug: every registry type has a schema");
            specs.push(spec);
        }
    }
    specs
}

fn snake_case(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                out.push('_');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// A JSON value of type `info` for step `step` (`salt` varies nested values).
pub fn sample_json(info: &TypeInfo, step: u32, salt: u32) -> Value {
    let mut map = Map::new();
    for (i, field) in info.fields().iter().enumerate() {
        let k = salt.wrapping_mul(31).wrapping_add(i as u32);
        map.insert(
            field.name.to_owned(),
            sample_value(&field.ros_type, field.name, step, k, 0),
        );
    }
    Value::Object(map)
}

fn sample_value(ros_type: &str, field: &str, step: u32, k: u32, depth: u32) -> Value {
    // Sequences `T[]`, bounded `T[<=N]` and fixed `T[N]` arrays.
    if let Some((element, bound)) = ros_type.strip_suffix(']').and_then(|t| t.rsplit_once('[')) {
        let len = match bound.strip_prefix("<=").unwrap_or(bound).parse::<u32>() {
            Ok(n) if !bound.starts_with("<=") => n,
            Ok(n) => n.min(2),
            Err(_) => 2,
        };
        return Value::Array(
            (0..len)
                .map(|j| sample_value(element, field, step, k.wrapping_add(7 * (j + 1)), depth + 1))
                .collect(),
        );
    }
    // Bounded strings `string<=N`: keep within the bound.
    if let Some(bound) = ros_type
        .strip_prefix("string<=")
        .and_then(|b| b.parse::<usize>().ok())
    {
        let text: String = format!("{field}-{step}-{k}").chars().take(bound).collect();
        return json!(text);
    }
    let n = step.wrapping_add(k);
    match ros_type {
        "byte" | "char" => json!(n % 100),
        "bool" => json!(step.wrapping_add(k).is_multiple_of(2)),
        "uint8" | "int8" => json!(n % 100),
        "uint16" | "int16" => json!(n % 30_000),
        "uint32" | "int32" => json!(n % 1_000_000),
        "uint64" | "int64" => json!(u64::from(n) * 1_000_003),
        // Multiples of 1/8: exact in f32 and f64, and in the JSON text.
        "float32" | "float64" => json!(f64::from(n) * 0.125 - 2.0),
        "string" | "wstring" => json!(format!("{field}-{step}-{k}")),
        other => match registry::type_info(other) {
            Some(info) if depth < 8 => sample_json(info, step, k),
            _ => Value::Null,
        },
    }
}

/// `steps` rounds of messages, one per topic of [`sample_topics`] per step, in log-time
/// order.
pub fn sample_messages(steps: u32) -> Vec<SampleMessage> {
    let specs = sample_topics();
    let mut out = Vec::with_capacity(specs.len() * steps as usize);
    for step in 0..steps {
        for (i, spec) in specs.iter().enumerate() {
            let info = registry::type_info(&spec.type_name)
                .expect("internal bug: sample topics have registry types");
            let json = sample_json(info, step, i as u32);
            let cdr = info
                .json_to_cdr(&json)
                .expect("internal bug: sample JSON has the type's shape");
            // Back through the decoder, so the JSON is exactly what a reader prints.
            let json = info
                .decode_to_json(&cdr)
                .expect("internal bug: sample CDR decodes");
            let log_time = SAMPLE_START_NS + u64::from(step) * SAMPLE_STEP_NS + i as u64 * 1_000;
            out.push(SampleMessage {
                topic: spec.name.clone(),
                type_name: info.type_name,
                log_time,
                publish_time: log_time - 1_000_000,
                json,
                cdr,
            });
        }
    }
    out
}

/// Writes the sample bag: every topic of [`sample_topics`] registered up front, then
/// [`sample_messages`]`(steps)`.
pub fn write_sample_bag(
    dir: impl AsRef<std::path::Path>,
    options: WriterOptions,
    steps: u32,
) -> Result<(BagMetadata, Vec<SampleMessage>), BagError> {
    let mut bag = BagWriter::create(dir, options)?;
    for spec in sample_topics() {
        bag.add_topic(spec)?;
    }
    let messages = sample_messages(steps);
    for m in &messages {
        bag.write_raw(&m.topic, m.type_name, &m.cdr, m.log_time, m.publish_time)?;
    }
    Ok((bag.finish()?, messages))
}
