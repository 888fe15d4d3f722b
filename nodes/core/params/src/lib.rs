//! ROS 2 parameter files (`<node>: ros__parameters: {...}`) read into typed, validated structs.
//!
//! The layout is the one `ros2 run … --ros-args --params-file FILE` reads: a map whose single
//! key is a node name (or the `/**` wildcard) holding `ros__parameters`. Unknown keys are errors
//! (every `Params` struct is `deny_unknown_fields`), and every error names the file, the dotted
//! key path, the offending value and the rule it broke.
//!
//! ```no_run
//! use radar_params::{Validate, Violation, check_positive, load_ros_yaml};
//!
//! #[derive(serde::Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct Params { dt_s: f64 }
//! impl Validate for Params {
//!     fn validate(&self) -> Result<(), Violation> { check_positive("dt_s", self.dt_s, "(s)") }
//! }
//! let p: Params = load_ros_yaml(std::path::Path::new("params/x.yaml")).expect("valid file");
//! ```

#![warn(missing_docs)]

use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// Where a parameter set came from; used to prefix every error message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// A file on disk.
    File(PathBuf),
    /// Built-in defaults or an in-memory document.
    Inline(String),
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Source::File(p) => write!(f, "{}", p.display()),
            Source::Inline(s) => write!(f, "{s}"),
        }
    }
}

/// A parameter error: source, dotted key path, value and the rule that was broken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// The file could not be read.
    #[error("{source_name}: cannot read: {message}")]
    Io {
        /// The file.
        source_name: String,
        /// The OS error.
        message: String,
    },
    /// The YAML is malformed or does not have the ROS 2 layout.
    #[error("{source_name}: {message}")]
    Layout {
        /// The file.
        source_name: String,
        /// What is wrong.
        message: String,
    },
    /// A key is unknown, has the wrong type, or is missing.
    #[error("{source_name}: {path}: {message}")]
    Schema {
        /// The file.
        source_name: String,
        /// Dotted key path, starting at the node name.
        path: String,
        /// serde's description (names the expected type or the known keys).
        message: String,
    },
    /// A value is out of its range.
    #[error("{source_name}: {path} = {value}: {rule}")]
    Invalid {
        /// The file.
        source_name: String,
        /// Dotted key path, starting at the node name.
        path: String,
        /// The offending value, as written.
        value: String,
        /// The rule, with units.
        rule: String,
    },
}

/// A value-range violation found by `validate()`, before the source and node prefix are known.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    /// Dotted key path inside `ros__parameters`.
    pub path: String,
    /// The offending value.
    pub value: String,
    /// The rule, with units.
    pub rule: String,
}

/// Implemented by every parameter struct: range checks that serde cannot express.
pub trait Validate {
    /// Returns the first violated rule, if any.
    fn validate(&self) -> Result<(), Violation>;
}

/// A number as an error message shows it: as written for everyday magnitudes, in scientific
/// notation below 1e-4 and from 1e7 on (`1e308`, not 309 digits).
pub fn show_number(value: f64) -> String {
    let a = value.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e7).contains(&a) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

/// Checks `lo <= value <= hi` (and finiteness) for a named key.
pub fn check_range(path: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), Violation> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(Violation {
            path: path.to_string(),
            value: show_number(value),
            rule: format!(
                "must be finite and in [{}, {}] {unit}",
                show_number(lo),
                show_number(hi)
            )
            .trim_end()
            .to_string(),
        })
    }
}

/// Checks `value > 0` (and finiteness) for a named key.
pub fn check_positive(path: &str, value: f64, unit: &str) -> Result<(), Violation> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Violation {
            path: path.to_string(),
            value: show_number(value),
            rule: format!("must be finite and > 0 {unit}")
                .trim_end()
                .to_string(),
        })
    }
}

/// Checks that `lo < hi` for a `[lo, hi]` pair.
pub fn check_interval(path: &str, v: [f64; 2], unit: &str) -> Result<(), Violation> {
    if v[0].is_finite() && v[1].is_finite() && v[0] <= v[1] {
        Ok(())
    } else {
        Err(Violation {
            path: path.to_string(),
            value: format!("[{}, {}]", show_number(v[0]), show_number(v[1])),
            rule: format!("must be a finite interval [low, high] with low <= high {unit}")
                .trim_end()
                .to_string(),
        })
    }
}

/// Parses a ROS 2 parameter document into `T` and validates it.
///
/// The document must be a map with exactly one node key (`sim`, `/**`, …) holding
/// `ros__parameters`. Missing keys take the defaults of `T` (SPEC values) when `T` uses
/// `#[serde(default)]`.
pub fn from_ros_yaml<T>(text: &str, source: &Source) -> Result<T, ParamError>
where
    T: DeserializeOwned + Validate,
{
    let source_name = source.to_string();
    let layout = |message: String| ParamError::Layout {
        source_name: source_name.clone(),
        message,
    };
    let doc: serde_yaml::Value =
        serde_yaml::from_str(text).map_err(|e| layout(format!("not valid YAML: {e}")))?;
    let map = doc
        .as_mapping()
        .ok_or_else(|| layout("expected a map `<node>: {ros__parameters: {...}}`".into()))?;
    if map.len() != 1 {
        return Err(layout(format!(
            "expected exactly one node key (e.g. `/**:`) at the top level, found {}",
            map.len()
        )));
    }
    let (node, body) = map
        .iter()
        .next()
        .ok_or_else(|| layout("empty document".into()))?;
    let node = node
        .as_str()
        .ok_or_else(|| layout("the node key must be a string".into()))?
        .to_string();
    let body = body
        .as_mapping()
        .ok_or_else(|| layout(format!("{node}: expected a map with `ros__parameters`")))?;
    let mut params = None;
    for (k, v) in body {
        match k.as_str() {
            Some("ros__parameters") => params = Some(v.clone()),
            other => {
                return Err(layout(format!(
                    "{node}.{}: unknown key (only `ros__parameters` is allowed here)",
                    other.unwrap_or("<non-string key>")
                )));
            }
        }
    }
    let params = params.ok_or_else(|| layout(format!("{node}: missing `ros__parameters`")))?;
    let prefix = format!("{node}.ros__parameters");
    let value: T = serde_path_to_error::deserialize(params).map_err(|e| {
        let inner = e.path().to_string();
        ParamError::Schema {
            source_name: source_name.clone(),
            path: if inner == "." {
                prefix.clone()
            } else {
                format!("{prefix}.{inner}")
            },
            message: e.into_inner().to_string(),
        }
    })?;
    value.validate().map_err(|v| ParamError::Invalid {
        source_name,
        path: format!("{prefix}.{}", v.path),
        value: v.value,
        rule: v.rule,
    })?;
    Ok(value)
}

/// Reads a ROS 2 parameter file into `T` (see [`from_ros_yaml`]).
pub fn load_ros_yaml<T>(path: &Path) -> Result<T, ParamError>
where
    T: DeserializeOwned + Validate,
{
    let text = std::fs::read_to_string(path).map_err(|e| ParamError::Io {
        source_name: path.display().to_string(),
        message: e.to_string(),
    })?;
    from_ros_yaml(&text, &Source::File(path.to_path_buf()))
}

/// Applies `key=value` overrides (dotted keys inside `ros__parameters`, YAML values) to a
/// serialisable parameter struct, then re-validates it. Used by `-p key=value`.
pub fn apply_overrides<T>(base: &T, overrides: &[(String, String)]) -> Result<T, ParamError>
where
    T: DeserializeOwned + serde::Serialize + Validate,
{
    let source = Source::Inline("-p".into());
    let mut value = serde_yaml::to_value(base).map_err(|e| ParamError::Layout {
        source_name: source.to_string(),
        message: format!("internal bug: parameters do not serialise: {e}"),
    })?;
    for (key, raw) in overrides {
        let parsed: serde_yaml::Value =
            serde_yaml::from_str(raw).map_err(|e| ParamError::Invalid {
                source_name: source.to_string(),
                path: key.clone(),
                value: raw.clone(),
                rule: format!("not a YAML value: {e}"),
            })?;
        let mut slot = &mut value;
        for part in key.split('.') {
            let map = slot.as_mapping_mut().ok_or_else(|| ParamError::Schema {
                source_name: source.to_string(),
                path: key.clone(),
                message: format!("`{part}` is not inside a group of parameters"),
            })?;
            let k = serde_yaml::Value::String(part.to_string());
            if !map.contains_key(&k) {
                let known: Vec<String> = map
                    .keys()
                    .filter_map(|k| k.as_str().map(str::to_string))
                    .collect();
                return Err(ParamError::Schema {
                    source_name: source.to_string(),
                    path: key.clone(),
                    message: format!("unknown key `{part}`, expected one of {}", known.join(", ")),
                });
            }
            slot = map
                .get_mut(&k)
                .expect("internal bug: key checked just above");
        }
        *slot = parsed;
    }
    let out: T = serde_path_to_error::deserialize(value).map_err(|e| ParamError::Schema {
        source_name: source.to_string(),
        path: e.path().to_string(),
        message: e.into_inner().to_string(),
    })?;
    out.validate().map_err(|v| ParamError::Invalid {
        source_name: source.to_string(),
        path: v.path,
        value: v.value,
        rule: v.rule,
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::{Deserialize, Serialize};

    #[derive(Debug, Deserialize, Serialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct P {
        dt: f64,
        group: G,
    }
    #[derive(Debug, Deserialize, Serialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct G {
        n: u32,
    }
    impl Default for P {
        fn default() -> Self {
            P {
                dt: 0.05,
                group: G::default(),
            }
        }
    }
    impl Default for G {
        fn default() -> Self {
            G { n: 3 }
        }
    }
    impl Validate for P {
        fn validate(&self) -> Result<(), Violation> {
            check_positive("dt", self.dt, "(seconds)")
        }
    }

    fn parse(text: &str) -> Result<P, ParamError> {
        from_ros_yaml(text, &Source::Inline("t.yaml".into()))
    }

    #[test]
    fn reads_ros2_layout_with_defaults() {
        let p = parse("/**:\n  ros__parameters:\n    dt: 0.1\n").unwrap();
        assert_eq!(p.dt, 0.1);
        assert_eq!(p.group.n, 3);
    }

    #[test]
    fn unknown_key_names_its_path() {
        let e = parse("sim:\n  ros__parameters:\n    group:\n      m: 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.yaml"), "{e}");
        assert!(e.contains("sim.ros__parameters.group"), "{e}");
        assert!(e.contains("unknown field `m`"), "{e}");
    }

    #[test]
    fn out_of_range_names_file_key_value_rule() {
        let e = parse("sim:\n  ros__parameters:\n    dt: -0.05\n")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "t.yaml: sim.ros__parameters.dt = -0.05: must be finite and > 0 (seconds)"
        );
    }

    #[test]
    fn wrong_layout_is_an_error() {
        assert!(matches!(
            parse("dt: 0.1\n"),
            Err(ParamError::Schema { .. } | ParamError::Layout { .. })
        ));
        assert!(matches!(
            parse("a: {ros__parameters: {}}\nb: {ros__parameters: {}}\n"),
            Err(ParamError::Layout { .. })
        ));
        assert!(matches!(parse(": : :"), Err(ParamError::Layout { .. })));
    }

    #[test]
    fn overrides_apply_and_validate() {
        let p = P::default();
        let q = apply_overrides(&p, &[("group.n".into(), "7".into())]).unwrap();
        assert_eq!(q.group.n, 7);
        let e = apply_overrides(&p, &[("group.x".into(), "7".into())]).unwrap_err();
        assert!(e.to_string().contains("unknown key `x`"), "{e}");
        let e = apply_overrides(&p, &[("dt".into(), "0".into())]).unwrap_err();
        assert!(e.to_string().contains("dt = 0"), "{e}");
    }
}
