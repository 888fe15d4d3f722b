//! `metadata.yaml`: rosbag2's description of a bag directory.
//!
//! Written as rosbag2 metadata version 8, which Humble and Jazzy both read: QoS policies as
//! integer enums, the nested `offered_qos_profiles` YAML stored as one double-quoted string
//! with `\n` escapes (a single-quoted multi-line scalar breaks rosbag2's parser), plus
//! `type_description_hash`, `custom_data` and `ros_distro`. Read leniently: versions up to 9
//! (where `offered_qos_profiles` is a YAML list, as rosbags writes it), missing optional keys.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde_yaml::Value;

use crate::BagError;

/// The file name rosbag2 uses.
pub const METADATA_FILE: &str = "metadata.yaml";

/// The metadata version this crate writes.
pub const METADATA_VERSION: u32 = 8;

/// One topic of a bag, as `topics_with_message_count` lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicMetadata {
    /// Topic name, e.g. `/radar/state`.
    pub name: String,
    /// Message type, `package/msg/Type`.
    pub type_name: String,
    /// `cdr`.
    pub serialization_format: String,
    /// The offered QoS profiles as YAML text (version 8 form: integer enums).
    pub offered_qos_profiles: String,
    /// RIHS01 type hash, or empty.
    pub type_description_hash: String,
    /// Messages on the topic in the whole bag.
    pub message_count: u64,
}

/// One storage file of a bag, as `files` lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileMetadata {
    /// Path relative to the bag directory.
    pub path: String,
    /// Log time of the file's first message, ns since the epoch (0 when it has none).
    pub starting_time_ns: u64,
    /// Last minus first log time, ns.
    pub duration_ns: u64,
    /// Messages in the file.
    pub message_count: u64,
}

/// The contents of `metadata.yaml` (`rosbag2_bagfile_information`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMetadata {
    /// Metadata format version (8 when written here).
    pub version: u32,
    /// Storage plugin: `mcap`.
    pub storage_identifier: String,
    /// Log time of the bag's first message, ns since the epoch (0 when it has none).
    pub starting_time_ns: u64,
    /// Last minus first log time, ns.
    pub duration_ns: u64,
    /// Messages in the bag.
    pub message_count: u64,
    /// The topics, in the order they were registered.
    pub topics: Vec<TopicMetadata>,
    /// rosbag2 file/message compression format (`""`: none; MCAP chunk compression is
    /// not this).
    pub compression_format: String,
    /// rosbag2 compression mode (`""`, `file` or `message`).
    pub compression_mode: String,
    /// The storage files, in order.
    pub relative_file_paths: Vec<String>,
    /// Per file details, in order.
    pub files: Vec<FileMetadata>,
    /// Free-form key/value pairs.
    pub custom_data: BTreeMap<String, String>,
    /// The ROS distribution that recorded the bag, e.g. `jazzy`.
    pub ros_distro: String,
}

impl Default for BagMetadata {
    fn default() -> Self {
        Self {
            version: METADATA_VERSION,
            storage_identifier: "mcap".to_owned(),
            starting_time_ns: 0,
            duration_ns: 0,
            message_count: 0,
            topics: Vec::new(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: Vec::new(),
            files: Vec::new(),
            custom_data: BTreeMap::new(),
            ros_distro: crate::DEFAULT_ROS_DISTRO.to_owned(),
        }
    }
}

/// A YAML double-quoted scalar. JSON string syntax is a subset of YAML's double-quoted style,
/// so serde_json's escaping (`\n`, `\"`, `\\`, `\u00XX`) is exactly what is needed.
fn quoted(s: &str) -> String {
    serde_json::to_string(s).expect("internal bug: a string always serializes to JSON")
}

impl BagMetadata {
    /// The YAML text, as rosbag2 writes it (two-space indent, top key
    /// `rosbag2_bagfile_information`), ending with a newline.
    pub fn to_yaml(&self) -> String {
        let mut y = String::new();
        // `writeln!` into a String cannot fail.
        macro_rules! line {
            ($($arg:tt)*) => {{ let _ = writeln!(y, $($arg)*); }};
        }
        line!("rosbag2_bagfile_information:");
        line!("  version: {}", self.version);
        line!("  storage_identifier: {}", quoted(&self.storage_identifier));
        line!("  duration:");
        line!("    nanoseconds: {}", self.duration_ns);
        line!("  starting_time:");
        line!("    nanoseconds_since_epoch: {}", self.starting_time_ns);
        line!("  message_count: {}", self.message_count);
        if self.topics.is_empty() {
            line!("  topics_with_message_count: []");
        } else {
            line!("  topics_with_message_count:");
            for t in &self.topics {
                line!("    - topic_metadata:");
                line!("        name: {}", quoted(&t.name));
                line!("        type: {}", quoted(&t.type_name));
                line!(
                    "        serialization_format: {}",
                    quoted(&t.serialization_format)
                );
                line!(
                    "        offered_qos_profiles: {}",
                    quoted(&t.offered_qos_profiles)
                );
                line!(
                    "        type_description_hash: {}",
                    quoted(&t.type_description_hash)
                );
                line!("      message_count: {}", t.message_count);
            }
        }
        line!("  compression_format: {}", quoted(&self.compression_format));
        line!("  compression_mode: {}", quoted(&self.compression_mode));
        if self.relative_file_paths.is_empty() {
            line!("  relative_file_paths: []");
        } else {
            line!("  relative_file_paths:");
            for p in &self.relative_file_paths {
                line!("    - {}", quoted(p));
            }
        }
        if self.files.is_empty() {
            line!("  files: []");
        } else {
            line!("  files:");
            for f in &self.files {
                line!("    - path: {}", quoted(&f.path));
                line!("      starting_time:");
                line!("        nanoseconds_since_epoch: {}", f.starting_time_ns);
                line!("      duration:");
                line!("        nanoseconds: {}", f.duration_ns);
                line!("      message_count: {}", f.message_count);
            }
        }
        if self.custom_data.is_empty() {
            // As rosbag2 writes an empty map.
            line!("  custom_data: ~");
        } else {
            line!("  custom_data:");
            for (k, v) in &self.custom_data {
                line!("    {}: {}", quoted(k), quoted(v));
            }
        }
        line!("  ros_distro: {}", quoted(&self.ros_distro));
        y
    }

    /// Parses `metadata.yaml` text; `path` names it in errors.
    pub fn from_yaml(text: &str, path: &Path) -> Result<Self, BagError> {
        let err = |reason: String| BagError::Metadata {
            path: path.to_owned(),
            reason,
        };
        let root: Value =
            serde_yaml::from_str(text).map_err(|e| err(format!("not valid YAML: {e}")))?;
        let info = root.get("rosbag2_bagfile_information").ok_or_else(|| {
            err("no rosbag2_bagfile_information key: not a rosbag2 metadata file".into())
        })?;
        let p = Fields {
            path,
            prefix: "rosbag2_bagfile_information".into(),
        };
        let version = p.u64(info, "version")?;
        if version > 9 {
            return Err(err(format!(
                "rosbag2_bagfile_information.version = {version}: versions up to 9 are supported"
            )));
        }
        let mut topics = Vec::new();
        if let Some(list) = p.opt_seq(info, "topics_with_message_count")? {
            for (i, item) in list.iter().enumerate() {
                let ip = p.child(&format!("topics_with_message_count[{i}]"));
                let tm = item
                    .get("topic_metadata")
                    .ok_or_else(|| ip.missing("topic_metadata"))?;
                let tp = ip.child("topic_metadata");
                let qos = match tm.get("offered_qos_profiles") {
                    None | Some(Value::Null) => String::new(),
                    Some(Value::String(s)) => s.clone(),
                    // Version 9 embeds the list itself.
                    Some(list @ Value::Sequence(seq)) => {
                        if seq.is_empty() {
                            String::new()
                        } else {
                            serde_yaml::to_string(list)
                                .map_err(|e| tp.bad("offered_qos_profiles", &e.to_string()))?
                                .trim_end()
                                .to_owned()
                        }
                    }
                    Some(_) => return Err(tp.bad("offered_qos_profiles", "not a string or list")),
                };
                topics.push(TopicMetadata {
                    name: tp.string(tm, "name")?,
                    type_name: tp.string(tm, "type")?,
                    serialization_format: tp
                        .opt_string(tm, "serialization_format")?
                        .unwrap_or_default(),
                    offered_qos_profiles: qos,
                    type_description_hash: tp
                        .opt_string(tm, "type_description_hash")?
                        .unwrap_or_default(),
                    message_count: ip.opt_u64(item, "message_count")?.unwrap_or(0),
                });
            }
        }
        let mut relative_file_paths = Vec::new();
        if let Some(list) = p.opt_seq(info, "relative_file_paths")? {
            for (i, item) in list.iter().enumerate() {
                let key = format!("relative_file_paths[{i}]");
                let name = item.as_str().ok_or_else(|| p.bad(&key, "not a string"))?;
                check_relative(name).map_err(|why| p.bad(&key, &format!("`{name}` {why}")))?;
                relative_file_paths.push(name.to_owned());
            }
        }
        let mut files = Vec::new();
        if let Some(list) = p.opt_seq(info, "files")? {
            for (i, item) in list.iter().enumerate() {
                let fp = p.child(&format!("files[{i}]"));
                let path = fp.string(item, "path")?;
                check_relative(&path).map_err(|why| fp.bad("path", &format!("`{path}` {why}")))?;
                files.push(FileMetadata {
                    path,
                    starting_time_ns: fp.nested_u64(
                        item,
                        "starting_time",
                        "nanoseconds_since_epoch",
                    )?,
                    duration_ns: fp.nested_u64(item, "duration", "nanoseconds")?,
                    message_count: fp.opt_u64(item, "message_count")?.unwrap_or(0),
                });
            }
        }
        let mut custom_data = BTreeMap::new();
        match info.get("custom_data") {
            None | Some(Value::Null) => {}
            Some(Value::Mapping(map)) => {
                for (k, v) in map {
                    let key = scalar_text(k)
                        .ok_or_else(|| p.bad("custom_data", "a key is not a scalar"))?;
                    let value = scalar_text(v)
                        .ok_or_else(|| p.bad(&format!("custom_data.{key}"), "not a scalar"))?;
                    custom_data.insert(key, value);
                }
            }
            Some(_) => return Err(p.bad("custom_data", "not a map")),
        }
        Ok(Self {
            version: u32::try_from(version).unwrap_or(u32::MAX),
            storage_identifier: p
                .opt_string(info, "storage_identifier")?
                .unwrap_or_default(),
            starting_time_ns: p.nested_u64(info, "starting_time", "nanoseconds_since_epoch")?,
            duration_ns: p.nested_u64(info, "duration", "nanoseconds")?,
            message_count: p.opt_u64(info, "message_count")?.unwrap_or(0),
            topics,
            compression_format: p
                .opt_string(info, "compression_format")?
                .unwrap_or_default(),
            compression_mode: p.opt_string(info, "compression_mode")?.unwrap_or_default(),
            relative_file_paths,
            files,
            custom_data,
            ros_distro: p.opt_string(info, "ros_distro")?.unwrap_or_default(),
        })
    }

    /// Reads `DIR/metadata.yaml`.
    pub fn read(dir: &Path) -> Result<Self, BagError> {
        let path = dir.join(METADATA_FILE);
        let text = fs::read_to_string(&path).map_err(|e| BagError::io(&path, e))?;
        Self::from_yaml(&text, &path)
    }

    /// Writes `DIR/metadata.yaml` atomically: a temporary file, synced, then renamed over it,
    /// so a reader (or a crash) sees the old or the new file, never half of one.
    pub fn write_atomic(&self, dir: &Path) -> Result<PathBuf, BagError> {
        let path = dir.join(METADATA_FILE);
        let tmp = dir.join(".metadata.yaml.tmp");
        let write = || -> std::io::Result<()> {
            let mut file = fs::File::create(&tmp)?;
            file.write_all(self.to_yaml().as_bytes())?;
            file.sync_all()?;
            fs::rename(&tmp, &path)
        };
        write().map_err(|e| BagError::io(&path, e))?;
        Ok(path)
    }
}

fn scalar_text(v: &Value) -> Option<String> {
    match v {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        Value::Bool(b) => Some(b.to_string()),
        _ => None,
    }
}

/// Field access with the key path in every error message.
struct Fields<'a> {
    path: &'a Path,
    prefix: String,
}

impl Fields<'_> {
    fn child(&self, key: &str) -> Fields<'_> {
        Fields {
            path: self.path,
            prefix: format!("{}.{key}", self.prefix),
        }
    }

    fn missing(&self, key: &str) -> BagError {
        BagError::Metadata {
            path: self.path.to_owned(),
            reason: format!("{}.{key}: missing", self.prefix),
        }
    }

    fn bad(&self, key: &str, why: &str) -> BagError {
        BagError::Metadata {
            path: self.path.to_owned(),
            reason: format!("{}.{key}: {why}", self.prefix),
        }
    }

    fn opt_u64(&self, v: &Value, key: &str) -> Result<Option<u64>, BagError> {
        match v.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(Value::Number(n)) => match (n.as_u64(), n.as_i64()) {
                (Some(u), _) => Ok(Some(u)),
                // rosbag2 stores times as signed; a negative one means "unset".
                (None, Some(_)) => Ok(Some(0)),
                _ => Err(self.bad(key, &format!("{n} is not an integer"))),
            },
            Some(other) => Err(self.bad(key, &format!("{other:?} is not an integer"))),
        }
    }

    fn u64(&self, v: &Value, key: &str) -> Result<u64, BagError> {
        self.opt_u64(v, key)?.ok_or_else(|| self.missing(key))
    }

    fn nested_u64(&self, v: &Value, outer: &str, inner: &str) -> Result<u64, BagError> {
        match v.get(outer) {
            None | Some(Value::Null) => Ok(0),
            Some(o) => Ok(self.child(outer).opt_u64(o, inner)?.unwrap_or(0)),
        }
    }

    fn opt_string(&self, v: &Value, key: &str) -> Result<Option<String>, BagError> {
        match v.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(s) => scalar_text(s)
                .map(Some)
                .ok_or_else(|| self.bad(key, "not a string")),
        }
    }

    fn string(&self, v: &Value, key: &str) -> Result<String, BagError> {
        self.opt_string(v, key)?.ok_or_else(|| self.missing(key))
    }

    fn opt_seq<'v>(&self, v: &'v Value, key: &str) -> Result<Option<&'v Vec<Value>>, BagError> {
        match v.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(Value::Sequence(s)) => Ok(Some(s)),
            Some(_) => Err(self.bad(key, "not a list")),
        }
    }
}

/// Parses `offered_qos_profiles` text as bags hold it (metadata versions 8 and 9, channel
/// metadata): a YAML list of maps whose `history`, `reliability` and `durability` are rmw's
/// integer enums (version 8: keep_last 1, keep_all 2; reliable 1, best_effort 2;
/// transient_local 1, volatile 2) or their names (version 9), with `depth`. Empty text is an
/// empty list. A profile whose policy is `system_default` (0), unknown or missing is `None`
/// in its place, so a caller can choose its own default; text that is not such a list is an
/// error naming what is wrong.
pub fn parse_offered_qos_profiles(
    text: &str,
) -> Result<Vec<Option<radar_msgs::topics::Qos>>, String> {
    use radar_msgs::topics::{Durability, History, Qos, Reliability};
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    let root: Value = serde_yaml::from_str(text).map_err(|e| format!("not valid YAML: {e}"))?;
    let Value::Sequence(list) = root else {
        return Err("not a YAML list of QoS profiles".into());
    };
    // A policy as its integer enum or its name, lower case; None for a missing key.
    fn policy(map: &Value, key: &str) -> Option<String> {
        match map.get(key)? {
            Value::Number(n) => n.as_u64().map(|n| n.to_string()),
            Value::String(s) => Some(s.to_ascii_lowercase()),
            _ => None,
        }
    }
    let mut out = Vec::with_capacity(list.len());
    for (i, item) in list.iter().enumerate() {
        if !item.is_mapping() {
            return Err(format!("profile {i} is not a map"));
        }
        let depth = match item.get("depth") {
            None | Some(Value::Null) => 0,
            Some(v) => v
                .as_u64()
                .and_then(|d| u32::try_from(d).ok())
                .ok_or_else(|| format!("profile {i}: depth {v:?} is not a count"))?,
        };
        let history = match policy(item, "history").as_deref() {
            Some("1" | "keep_last") => Some(History::KeepLast(depth.max(1))),
            Some("2" | "keep_all") => Some(History::KeepAll),
            _ => None,
        };
        let reliability = match policy(item, "reliability").as_deref() {
            Some("1" | "reliable") => Some(Reliability::Reliable),
            Some("2" | "best_effort") => Some(Reliability::BestEffort),
            _ => None,
        };
        let durability = match policy(item, "durability").as_deref() {
            Some("1" | "transient_local") => Some(Durability::TransientLocal),
            Some("2" | "volatile") => Some(Durability::Volatile),
            _ => None,
        };
        out.push(match (history, reliability, durability) {
            (Some(history), Some(reliability), Some(durability)) => Some(Qos {
                reliability,
                durability,
                history,
            }),
            _ => None,
        });
    }
    Ok(out)
}

/// Checks that a file name from `metadata.yaml` stays inside the bag directory: relative,
/// not empty, no `..`, no root or drive prefix. Returns why not.
pub(crate) fn check_relative(name: &str) -> Result<(), &'static str> {
    use std::path::Component;
    if name.is_empty() {
        return Err("is empty");
    }
    for c in Path::new(name).components() {
        match c {
            Component::Normal(_) | Component::CurDir => {}
            Component::ParentDir => return Err("leaves the bag directory (`..`)"),
            Component::RootDir | Component::Prefix(_) => {
                return Err("is an absolute path; files must lie inside the bag directory");
            }
        }
    }
    Ok(())
}

/// The path of the bag file `name` inside `dir`, refusing one that leaves it: lexically (see
/// [`check_relative`]) or through a symbolic link. A name that does not exist yet is returned
/// as is (the caller reports it missing).
pub(crate) fn inside_bag(dir: &Path, name: &str) -> Result<PathBuf, BagError> {
    let outside = |reason: String| BagError::OutsideBag {
        dir: dir.to_owned(),
        name: name.to_owned(),
        reason,
    };
    check_relative(name).map_err(|why| outside(why.to_owned()))?;
    let path = dir.join(name);
    if fs::symlink_metadata(&path).is_err() {
        return Ok(path);
    }
    let real = fs::canonicalize(&path).map_err(|e| BagError::io(&path, e))?;
    let root = fs::canonicalize(dir).map_err(|e| BagError::io(dir, e))?;
    if !real.starts_with(&root) {
        return Err(outside(format!("it leads to {}", real.display())));
    }
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> BagMetadata {
        BagMetadata {
            starting_time_ns: 1_700_000_000_000_000_000,
            duration_ns: 2_500_000_000,
            message_count: 3,
            topics: vec![TopicMetadata {
                name: "/radar/state".into(),
                type_name: "radar_msgs/msg/PlantState".into(),
                serialization_format: "cdr".into(),
                offered_qos_profiles: radar_msgs::topics::Qos::DEFAULT.offered_qos_profiles_yaml(),
                type_description_hash: String::new(),
                message_count: 3,
            }],
            relative_file_paths: vec!["run_0.mcap".into()],
            files: vec![FileMetadata {
                path: "run_0.mcap".into(),
                starting_time_ns: 1_700_000_000_000_000_000,
                duration_ns: 2_500_000_000,
                message_count: 3,
            }],
            ..BagMetadata::default()
        }
    }

    #[test]
    fn yaml_round_trip_and_shape() {
        let meta = sample();
        let yaml = meta.to_yaml();
        // DESIGN.md: the nested QoS YAML is one double-quoted scalar with \n escapes.
        assert!(yaml.contains("        offered_qos_profiles: \"- history: 1\\n  depth: 10\\n"));
        assert!(yaml.contains("  custom_data: ~\n  ros_distro: \"jazzy\"\n"));
        assert!(yaml.contains("  version: 8\n"));
        let back = BagMetadata::from_yaml(&yaml, Path::new("metadata.yaml")).expect("parses");
        assert_eq!(back, meta);
        // The QoS string parses as the YAML list it stands for.
        let qos: Value = serde_yaml::from_str(&back.topics[0].offered_qos_profiles).expect("yaml");
        assert_eq!(qos[0]["reliability"], Value::from(1));
    }

    #[test]
    fn custom_data_and_odd_strings_round_trip() {
        let mut meta = sample();
        meta.custom_data
            .insert("run".into(), "seed: 1 \"quoted\"\n#x".into());
        meta.topics[0].name = "/a: b".into();
        let back = BagMetadata::from_yaml(&meta.to_yaml(), Path::new("m.yaml")).expect("parses");
        assert_eq!(back, meta);
    }

    #[test]
    fn version_9_lists_are_read() {
        let yaml = "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  \
            duration: {nanoseconds: 5}\n  starting_time: {nanoseconds_since_epoch: 7}\n  \
            message_count: 1\n  topics_with_message_count:\n  - message_count: 1\n    \
            topic_metadata:\n      name: /x\n      type: std_msgs/msg/Header\n      \
            serialization_format: cdr\n      offered_qos_profiles:\n      - history: keep_last\n        \
            depth: 10\n      type_description_hash: RIHS01_ab\n  relative_file_paths: [x_0.mcap]\n  \
            custom_data: null\n  ros_distro: rosbags\n";
        let meta = BagMetadata::from_yaml(yaml, Path::new("m.yaml")).expect("parses");
        assert_eq!(meta.version, 9);
        assert_eq!(meta.topics[0].type_description_hash, "RIHS01_ab");
        assert!(
            meta.topics[0]
                .offered_qos_profiles
                .contains("history: keep_last")
        );
        assert_eq!(meta.relative_file_paths, ["x_0.mcap"]);
        assert!(meta.files.is_empty());
    }

    #[test]
    fn errors_name_the_key() {
        let err = BagMetadata::from_yaml(
            "rosbag2_bagfile_information:\n  version: x\n",
            Path::new("m.yaml"),
        )
        .expect_err("bad version");
        assert!(
            err.to_string()
                .contains("rosbag2_bagfile_information.version"),
            "{err}"
        );
        let err = BagMetadata::from_yaml(
            "rosbag2_bagfile_information:\n  version: 8\n  topics_with_message_count:\n  - topic_metadata: {type: a/msg/B}\n",
            Path::new("m.yaml"),
        )
        .expect_err("no name");
        assert!(
            err.to_string()
                .contains("topics_with_message_count[0].topic_metadata.name: missing"),
            "{err}"
        );
        assert!(BagMetadata::from_yaml("[1, 2", Path::new("m.yaml")).is_err());
        assert!(BagMetadata::from_yaml("other: 1", Path::new("m.yaml")).is_err());
        assert!(
            BagMetadata::from_yaml(
                "rosbag2_bagfile_information:\n  version: 10\n",
                Path::new("m.yaml")
            )
            .is_err()
        );
    }

    #[test]
    fn offered_qos_profiles_parse_in_both_versions() {
        use radar_msgs::topics::{self, Qos};
        for qos in [
            topics::STATE.qos(),
            topics::SENSOR_RAW.qos(),
            topics::SAFETY_STATUS.qos(),
        ] {
            let v8 = qos.offered_qos_profiles_yaml();
            assert_eq!(parse_offered_qos_profiles(&v8), Ok(vec![Some(qos)]), "{v8}");
            let v9 = topics::offered_qos_profiles_yaml_v9(&[qos]);
            assert_eq!(parse_offered_qos_profiles(&v9), Ok(vec![Some(qos)]), "{v9}");
        }
        let two = topics::offered_qos_profiles_yaml(&[Qos::DEFAULT, Qos::latched(3)]);
        assert_eq!(
            parse_offered_qos_profiles(&two),
            Ok(vec![Some(Qos::DEFAULT), Some(Qos::latched(3))])
        );
        assert_eq!(parse_offered_qos_profiles(""), Ok(vec![]));
        let system_default = "- history: 0\n  depth: 0\n  reliability: 0\n  durability: 0";
        assert_eq!(parse_offered_qos_profiles(system_default), Ok(vec![None]));
        assert!(parse_offered_qos_profiles("history: 1").is_err());
        assert!(parse_offered_qos_profiles("- 3").is_err());
        assert!(parse_offered_qos_profiles("- {history: 1, depth: -1}").is_err());
    }
}
