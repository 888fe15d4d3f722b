//! Parameters: values from `-p` and `--params-file`, resolved for one node as rcl does, and
//! read into a typed, validated struct through [`radar_params`].
//!
//! A parameters file is the layout `ros2 run … --params-file` reads:
//!
//! ```yaml
//! /**:                     # every node
//!   ros__parameters:
//!     gain: -1.0
//! /radar/echo:             # one node, by fully qualified name (`echo:` means `/echo`)
//!   ros__parameters:
//!     group: {n: 3}        # nested maps are dotted names: group.n
//! /radar:                  # namespaces may also nest
//!   echo:
//!     ros__parameters: {}
//! ```
//!
//! Node keys may use the wildcards `*` (one name token) and `**` (any number of tokens), as
//! in `/**`, `/*/echo`, `/radar/*`. Values are YAML scalars (bool, int64, float64, string)
//! or arrays of one scalar type; maps inside arrays, mixed arrays, empty arrays, nulls and
//! integers out of int64 range are errors.
//!
//! Resolution for a node follows rclcpp: every source is applied in command-line order,
//! later values overriding earlier ones, but all wildcard entries first and then the entries
//! that name the node exactly, so a node-specific value wins over a wildcard one even when
//! the wildcard came later. `-p name:=value` is a wildcard (`/**`) entry; `-p node:name:=value`
//! is an exact one for the node `/node`.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde_yaml::Value;

use crate::args::ParamSource;

/// Largest parameters file read.
pub const MAX_PARAMS_FILE_BYTES: u64 = 4 << 20;
/// Deepest nesting of namespaces and parameter groups accepted in a file.
pub const MAX_NESTING: usize = 32;
/// The parameter the runtime itself reads (simulation time from `/clock`); it is not handed to
/// the node's parameter struct.
pub const USE_SIM_TIME: &str = "use_sim_time";

/// A parameter value, typed as ROS 2 types it.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// `bool`.
    Bool(bool),
    /// `int64`.
    Integer(i64),
    /// `float64`.
    Double(f64),
    /// `string`.
    String(String),
    /// `bool[]`.
    BoolArray(Vec<bool>),
    /// `int64[]`.
    IntegerArray(Vec<i64>),
    /// `float64[]`.
    DoubleArray(Vec<f64>),
    /// `string[]`.
    StringArray(Vec<String>),
}

impl ParamValue {
    /// Parses a YAML value as `-p name:=VALUE` gives it.
    pub fn from_yaml_text(text: &str) -> Result<Self, String> {
        let value: Value =
            serde_yaml::from_str(text).map_err(|e| format!("`{text}` is not a YAML value: {e}"))?;
        Self::from_yaml(&value)
    }

    /// Converts a YAML value, enforcing ROS 2's parameter types.
    pub fn from_yaml(value: &Value) -> Result<Self, String> {
        match value {
            Value::Sequence(items) => {
                let Some(first) = items.first() else {
                    return Err("an empty array has no ROS 2 type; omit the key instead".into());
                };
                let scalars = items
                    .iter()
                    .map(scalar)
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| format!("array element: {e}"))?;
                let kind = scalar(first)?;
                let mixed = || {
                    "an array holds values of one type (bool, integer, float or string)".to_owned()
                };
                Ok(match kind {
                    Scalar::Bool(_) => Self::BoolArray(
                        scalars
                            .into_iter()
                            .map(|s| match s {
                                Scalar::Bool(b) => Ok(b),
                                _ => Err(mixed()),
                            })
                            .collect::<Result<_, _>>()?,
                    ),
                    Scalar::Integer(_) => Self::IntegerArray(
                        scalars
                            .into_iter()
                            .map(|s| match s {
                                Scalar::Integer(i) => Ok(i),
                                _ => Err(mixed()),
                            })
                            .collect::<Result<_, _>>()?,
                    ),
                    Scalar::Double(_) => Self::DoubleArray(
                        scalars
                            .into_iter()
                            .map(|s| match s {
                                Scalar::Double(d) => Ok(d),
                                _ => Err(mixed()),
                            })
                            .collect::<Result<_, _>>()?,
                    ),
                    Scalar::String(_) => Self::StringArray(
                        scalars
                            .into_iter()
                            .map(|s| match s {
                                Scalar::String(s) => Ok(s),
                                _ => Err(mixed()),
                            })
                            .collect::<Result<_, _>>()?,
                    ),
                })
            }
            other => Ok(match scalar(other)? {
                Scalar::Bool(b) => Self::Bool(b),
                Scalar::Integer(i) => Self::Integer(i),
                Scalar::Double(d) => Self::Double(d),
                Scalar::String(s) => Self::String(s),
            }),
        }
    }

    /// The value as YAML (for deserializing into a parameter struct).
    pub fn to_yaml(&self) -> Value {
        fn seq<T>(items: &[T], f: impl Fn(&T) -> Value) -> Value {
            Value::Sequence(items.iter().map(f).collect())
        }
        match self {
            Self::Bool(b) => Value::Bool(*b),
            Self::Integer(i) => Value::Number((*i).into()),
            Self::Double(d) => Value::Number((*d).into()),
            Self::String(s) => Value::String(s.clone()),
            Self::BoolArray(v) => seq(v, |b| Value::Bool(*b)),
            Self::IntegerArray(v) => seq(v, |i| Value::Number((*i).into())),
            Self::DoubleArray(v) => seq(v, |d| Value::Number((*d).into())),
            Self::StringArray(v) => seq(v, |s| Value::String(s.clone())),
        }
    }

    /// The ROS 2 type name, e.g. `double` or `string_array`.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Bool(_) => "bool",
            Self::Integer(_) => "integer",
            Self::Double(_) => "double",
            Self::String(_) => "string",
            Self::BoolArray(_) => "bool_array",
            Self::IntegerArray(_) => "integer_array",
            Self::DoubleArray(_) => "double_array",
            Self::StringArray(_) => "string_array",
        }
    }
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = serde_yaml::to_string(&self.to_yaml()).unwrap_or_default();
        f.write_str(text.trim_end())
    }
}

enum Scalar {
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
}

fn scalar(value: &Value) -> Result<Scalar, String> {
    match value {
        Value::Bool(b) => Ok(Scalar::Bool(*b)),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                Ok(Scalar::Integer(i))
            } else if n.is_u64() {
                Err(format!("{n} is out of the int64 range"))
            } else if let Some(d) = n.as_f64() {
                Ok(Scalar::Double(d))
            } else {
                Err(format!("{n} is not a number ROS 2 can hold"))
            }
        }
        Value::String(s) => Ok(Scalar::String(s.clone())),
        Value::Null => Err("no value (null)".into()),
        Value::Sequence(_) => Err("nested arrays are not ROS 2 parameters".into()),
        Value::Mapping(_) => Err("a map is not a value here".into()),
        Value::Tagged(t) => Err(format!("YAML tag `{}` is not supported", t.tag)),
    }
}

/// Checks a dotted parameter name (`gain`, `group.n`): non-empty parts of letters, digits, `_`
/// and `/` (as in `qos_overrides./clock.depth`), and returns it.
pub fn parse_param_name(name: &str) -> Result<String, String> {
    if name.is_empty() {
        return Err("the parameter name is empty".into());
    }
    for part in name.split('.') {
        if part.is_empty() {
            return Err(format!(
                "parameter name `{name}` has an empty part (`..` or an end `.`)"
            ));
        }
        if let Some(bad) = part
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '/')))
        {
            return Err(format!(
                "parameter name `{name}` has the character {bad:?} (letters, digits, `_`, `/`, `.`)"
            ));
        }
    }
    Ok(name.to_owned())
}

/// Why parameters could not be read or do not fit the node.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// A parameters file could not be read.
    #[error("--params-file {file}: cannot read: {message}")]
    Io {
        /// The file.
        file: String,
        /// The OS error.
        message: String,
    },
    /// A parameters file is not in the ROS 2 layout or holds a value ROS 2 cannot type.
    #[error("--params-file {file}: {path}: {message}")]
    File {
        /// The file.
        file: String,
        /// Where in the file (`/radar/echo.ros__parameters.gain`, or `top level`).
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Two resolved parameters clash: one is a value, the other a group under it.
    #[error(
        "parameters `{value}` (from {value_origin}) and `{group}` (from {group_origin}) clash: one is a value, the other a group inside it"
    )]
    Clash {
        /// The value's name.
        value: String,
        /// Where it came from.
        value_origin: String,
        /// The group member's name.
        group: String,
        /// Where it came from.
        group_origin: String,
    },
    /// The runtime's own parameter has the wrong type.
    #[error("parameter `{name}` (from {origin}): {message}")]
    Reserved {
        /// The parameter.
        name: String,
        /// Where it came from.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// The parameters do not fit the node's parameter struct (unknown key, wrong type, out of
    /// range); `origin` says where the offending key was set.
    #[error("{error}{}", origin.as_ref().map(|o| format!(" (set by {o})")).unwrap_or_default())]
    Invalid {
        /// radar-params' error (file = the node, path = the dotted key, value and rule).
        error: radar_params::ParamError,
        /// Where the offending key came from, if it was set at all.
        origin: Option<String>,
    },
}

/// The entries of one parameters file: `(node key, dotted name, value)` in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsFile {
    /// The file name, for messages.
    pub file: String,
    /// Node key (`/**`, `/radar/echo`), parameter name, value.
    pub entries: Vec<(String, String, ParamValue)>,
}

impl ParamsFile {
    /// Reads and parses a parameters file.
    pub fn load(path: &Path) -> Result<Self, ParamsError> {
        let file = path.display().to_string();
        let io = |message: String| ParamsError::Io {
            file: file.clone(),
            message,
        };
        use std::io::Read as _;
        let handle = std::fs::File::open(path).map_err(|e| io(e.to_string()))?;
        let meta = handle.metadata().map_err(|e| io(e.to_string()))?;
        if !meta.is_file() {
            return Err(io("not a regular file".into()));
        }
        let mut text = String::new();
        handle
            .take(MAX_PARAMS_FILE_BYTES + 1)
            .read_to_string(&mut text)
            .map_err(|e| io(e.to_string()))?;
        if text.len() as u64 > MAX_PARAMS_FILE_BYTES {
            return Err(io(format!(
                "larger than the {MAX_PARAMS_FILE_BYTES} bytes accepted"
            )));
        }
        Self::parse(&text, &file)
    }

    /// Parses the text of a parameters file named `file`. Never panics.
    pub fn parse(text: &str, file: &str) -> Result<Self, ParamsError> {
        let err = |path: &str, message: String| ParamsError::File {
            file: file.to_owned(),
            path: path.to_owned(),
            message,
        };
        let doc: Value =
            serde_yaml::from_str(text).map_err(|e| err("top level", format!("not YAML: {e}")))?;
        let Value::Mapping(map) = doc else {
            return Err(err(
                "top level",
                "expected a map of node names, e.g. `/**: {ros__parameters: {…}}`".into(),
            ));
        };
        let mut out = ParamsFile {
            file: file.to_owned(),
            entries: Vec::new(),
        };
        walk_nodes(&map, "", 0, &mut out, &err)?;
        Ok(out)
    }
}

fn key_text(key: &Value) -> Option<String> {
    match key {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        Value::Bool(b) => Some(b.to_string()),
        _ => None,
    }
}

fn join_node_path(prefix: &str, key: &str) -> String {
    let mut path = String::from(prefix);
    for token in key.split('/').filter(|t| !t.is_empty()) {
        path.push('/');
        path.push_str(token);
    }
    path
}

fn walk_nodes(
    map: &serde_yaml::Mapping,
    prefix: &str,
    depth: usize,
    out: &mut ParamsFile,
    err: &dyn Fn(&str, String) -> ParamsError,
) -> Result<(), ParamsError> {
    let here = if prefix.is_empty() {
        "top level"
    } else {
        prefix
    };
    if depth > MAX_NESTING {
        return Err(err(here, format!("nested more than {MAX_NESTING} levels")));
    }
    for (key, body) in map {
        let Some(key) = key_text(key) else {
            return Err(err(here, "a node or namespace key must be a string".into()));
        };
        let path = join_node_path(prefix, &key);
        if path.is_empty() {
            return Err(err(here, format!("`{key}` is not a node name")));
        }
        validate_node_key(&path).map_err(|m| err(&path, m))?;
        let Value::Mapping(body) = body else {
            return Err(err(
                &path,
                "expected a map holding `ros__parameters` (or nested node names)".into(),
            ));
        };
        let params_key = Value::String("ros__parameters".into());
        if let Some(params) = body.get(&params_key) {
            if body.len() != 1 {
                return Err(err(
                    &path,
                    "only `ros__parameters` may stand beside a node's parameters".into(),
                ));
            }
            let location = format!("{path}.ros__parameters");
            match params {
                Value::Mapping(params) => {
                    walk_params(params, &path, "", depth + 1, out, &|p, m| {
                        err(
                            &format!("{location}{}{p}", if p.is_empty() { "" } else { "." }),
                            m,
                        )
                    })?;
                }
                Value::Null => {}
                _ => return Err(err(&location, "expected a map of parameters".into())),
            }
        } else {
            walk_nodes(body, &path, depth + 1, out, err)?;
        }
    }
    Ok(())
}

fn walk_params(
    map: &serde_yaml::Mapping,
    node: &str,
    prefix: &str,
    depth: usize,
    out: &mut ParamsFile,
    err: &dyn Fn(&str, String) -> ParamsError,
) -> Result<(), ParamsError> {
    if depth > MAX_NESTING {
        return Err(err(
            prefix,
            format!("nested more than {MAX_NESTING} levels"),
        ));
    }
    for (key, value) in map {
        let Some(key) = key_text(key) else {
            return Err(err(prefix, "a parameter name must be a string".into()));
        };
        let name = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        parse_param_name(&name).map_err(|m| err(&name, m))?;
        match value {
            Value::Mapping(inner) => walk_params(inner, node, &name, depth + 1, out, err)?,
            other => {
                let value = ParamValue::from_yaml(other).map_err(|m| err(&name, m))?;
                out.entries.push((node.to_owned(), name, value));
            }
        }
    }
    Ok(())
}

/// Checks a node key after joining: `/`-separated tokens of name characters or wildcards.
fn validate_node_key(path: &str) -> Result<(), String> {
    for token in path.split('/').skip(1) {
        let ok = token == "*"
            || token == "**"
            || (!token.is_empty() && token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
        if !ok {
            return Err(format!(
                "`{token}` is not a node name token or a wildcard (`*`, `**`)"
            ));
        }
    }
    Ok(())
}

/// True if the node key (`/**`, `/radar/*`, `/radar/echo`) names `fqn`.
pub fn node_key_matches(key: &str, fqn: &str) -> bool {
    let pattern: Vec<&str> = key.split('/').filter(|t| !t.is_empty()).collect();
    let name: Vec<&str> = fqn.split('/').filter(|t| !t.is_empty()).collect();
    glob(&pattern, &name)
}

fn glob(pattern: &[&str], name: &[&str]) -> bool {
    match pattern.split_first() {
        None => name.is_empty(),
        Some((&"**", rest)) => (0..=name.len()).any(|skip| glob(rest, &name[skip..])),
        Some((&"*", rest)) => !name.is_empty() && glob(rest, &name[1..]),
        Some((token, rest)) => name.first() == Some(token) && glob(rest, &name[1..]),
    }
}

fn is_wildcard_key(key: &str) -> bool {
    key.split('/').any(|t| t == "*" || t == "**")
}

/// One resolved parameter: its value and where it was set.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedParam {
    /// The value.
    pub value: ParamValue,
    /// `-p` or `--params-file FILE` (with the node key).
    pub origin: String,
    /// Set by a wildcard section of a parameters file (`/**`, `/radar/*`): a file shared by
    /// several nodes, whose keys need not all be this node's. An unknown key from such a
    /// section is ignored (as rclcpp ignores undeclared parameters); an unknown key of this
    /// node's own section or of `-p` stays an error.
    pub shared: bool,
}

/// The parameters of one node, resolved from the command line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NodeParams {
    fqn: String,
    values: BTreeMap<String, ResolvedParam>,
}

impl NodeParams {
    /// Loads every `--params-file` of `sources` and resolves the values for node `fqn`.
    pub fn resolve(sources: &[ParamSource], fqn: &str) -> Result<Self, ParamsError> {
        let mut entries: Vec<(String, String, ParamValue, String)> = Vec::new();
        for source in sources {
            match source {
                ParamSource::Override(p) => entries.push((
                    p.node_key.clone(),
                    p.name.clone(),
                    p.value.clone(),
                    format!("-p {}:={}", p.name, p.value),
                )),
                ParamSource::File(path) => {
                    let file = ParamsFile::load(path)?;
                    for (key, name, value) in file.entries {
                        let origin = format!("--params-file {} ({key})", file.file);
                        entries.push((key, name, value, origin));
                    }
                }
            }
        }
        Ok(Self::from_entries(entries, fqn))
    }

    /// Resolves already parsed `(node key, name, value, origin)` entries for node `fqn`.
    pub fn from_entries(entries: Vec<(String, String, ParamValue, String)>, fqn: &str) -> Self {
        let mut values = BTreeMap::new();
        for wildcard_pass in [true, false] {
            for (key, name, value, origin) in &entries {
                if is_wildcard_key(key) != wildcard_pass {
                    continue;
                }
                let matches = if wildcard_pass {
                    node_key_matches(key, fqn)
                } else {
                    key == fqn
                };
                if matches {
                    values.insert(
                        name.clone(),
                        ResolvedParam {
                            value: value.clone(),
                            origin: origin.clone(),
                            shared: wildcard_pass && origin.starts_with("--params-file"),
                        },
                    );
                }
            }
        }
        Self {
            fqn: fqn.to_owned(),
            values,
        }
    }

    /// The node these are for.
    pub fn node(&self) -> &str {
        &self.fqn
    }

    /// Every resolved parameter by dotted name.
    pub fn values(&self) -> &BTreeMap<String, ResolvedParam> {
        &self.values
    }

    /// One parameter.
    pub fn get(&self, name: &str) -> Option<&ParamValue> {
        self.values.get(name).map(|p| &p.value)
    }

    /// `use_sim_time` (false unless set; an error unless a bool).
    pub fn use_sim_time(&self) -> Result<bool, ParamsError> {
        match self.values.get(USE_SIM_TIME) {
            None => Ok(false),
            Some(ResolvedParam {
                value: ParamValue::Bool(b),
                ..
            }) => Ok(*b),
            Some(p) => Err(ParamsError::Reserved {
                name: USE_SIM_TIME.into(),
                origin: p.origin.clone(),
                message: format!("must be a bool, not {} `{}`", p.value.type_name(), p.value),
            }),
        }
    }

    /// The parameters (less `use_sim_time`) as the nested YAML map of `ros__parameters`.
    pub fn to_yaml_tree(&self) -> Result<serde_yaml::Mapping, ParamsError> {
        let mut root = serde_yaml::Mapping::new();
        // Which name put a value (or group) at each prefix, to report clashes.
        let mut owners: BTreeMap<String, (String, bool)> = BTreeMap::new();
        for (name, param) in &self.values {
            if name == USE_SIM_TIME {
                continue;
            }
            let parts: Vec<&str> = name.split('.').collect();
            let mut prefix = String::new();
            let mut slot = &mut root;
            for (i, part) in parts.iter().enumerate() {
                if !prefix.is_empty() {
                    prefix.push('.');
                }
                prefix.push_str(part);
                let last = i + 1 == parts.len();
                if let Some((owner, is_value)) = owners.get(&prefix) {
                    if *is_value || last {
                        let (value, group) = if *is_value {
                            (prefix.clone(), name.clone())
                        } else {
                            (name.clone(), owner.clone())
                        };
                        let origin = |n: &str| {
                            self.values
                                .get(n)
                                .map(|p| p.origin.clone())
                                .unwrap_or_default()
                        };
                        return Err(ParamsError::Clash {
                            value_origin: origin(&value),
                            group_origin: origin(&group),
                            value,
                            group,
                        });
                    }
                } else {
                    owners.insert(prefix.clone(), (name.clone(), last));
                }
                let key = Value::String((*part).to_owned());
                if last {
                    slot.insert(key, param.value.to_yaml());
                } else {
                    let entry = slot
                        .entry(key)
                        .or_insert_with(|| Value::Mapping(serde_yaml::Mapping::new()));
                    slot = match entry {
                        Value::Mapping(m) => m,
                        _ => unreachable!("internal bug: owners tracks every value prefix"),
                    };
                }
            }
        }
        Ok(root)
    }

    /// Reads the parameters into `T` and validates it (unknown keys, types and ranges are
    /// errors naming the key and where it was set); keys not set take `T`'s defaults.
    pub fn parse<T: DeserializeOwned + radar_params::Validate>(&self) -> Result<T, ParamsError> {
        // rclcpp-style files: `qos_overrides.<topic>.…` entries are the runtime's (applied to
        // the endpoints, see `qos::overrides`), and unknown keys of shared sections are other
        // nodes' parameters.
        let mut own = self.clone();
        own.values.retain(|k, _| !k.starts_with("qos_overrides."));
        for _ in 0..=own.values.len() {
            match own.parse_once::<T>() {
                Err(ParamsError::Invalid {
                    error: radar_params::ParamError::Schema { path, message, .. },
                    ..
                }) if message.contains("unknown field") && own.drop_shared(&path, &message) => {}
                other => return other,
            }
        }
        own.parse_once::<T>()
    }

    /// Removes the shared (wildcard-section) parameters an unknown-field error at `path`
    /// points at; returns whether there were any.
    fn drop_shared(&mut self, path: &str, message: &str) -> bool {
        // The path names the unknown key itself (`<node>.ros__parameters.group.key`); serde's
        // message names it too ("unknown field `key`, expected …").
        let prefix = format!("{}.ros__parameters.", self.fqn);
        let field = message.split('`').nth(1).unwrap_or_default();
        let key = match path.strip_prefix(&prefix) {
            Some(k) if !k.is_empty() => k.to_owned(),
            _ if !field.is_empty() => field.to_owned(),
            _ => return false,
        };
        let under = format!("{key}.");
        let doomed: Vec<String> = self
            .values
            .iter()
            .filter(|(name, p)| p.shared && (*name == &key || name.starts_with(&under)))
            .map(|(name, _)| name.clone())
            .collect();
        if doomed.is_empty() {
            return false;
        }
        for name in &doomed {
            log::warn!(
                "{}: {name} ({}) is not a parameter of this node; ignored (a shared section)",
                self.fqn,
                self.values[name].origin
            );
            self.values.remove(name);
        }
        true
    }

    fn parse_once<T: DeserializeOwned + radar_params::Validate>(&self) -> Result<T, ParamsError> {
        let tree = self.to_yaml_tree()?;
        let mut doc = serde_yaml::Mapping::new();
        let mut body = serde_yaml::Mapping::new();
        body.insert(
            Value::String("ros__parameters".into()),
            Value::Mapping(tree),
        );
        doc.insert(Value::String(self.fqn.clone()), Value::Mapping(body));
        let text =
            serde_yaml::to_string(&Value::Mapping(doc)).map_err(|e| ParamsError::Reserved {
                name: "*".into(),
                origin: "internal".into(),
                message: format!("internal bug: parameters do not serialise: {e}"),
            })?;
        let source = radar_params::Source::Inline(format!("parameters of {}", self.fqn));
        radar_params::from_ros_yaml(&text, &source).map_err(|error| {
            let origin = self.origin_of_error(&error);
            ParamsError::Invalid { error, origin }
        })
    }

    fn origin_of_error(&self, error: &radar_params::ParamError) -> Option<String> {
        let path = match error {
            radar_params::ParamError::Schema { path, .. }
            | radar_params::ParamError::Invalid { path, .. } => path,
            _ => return None,
        };
        let prefix = format!("{}.ros__parameters.", self.fqn);
        let key = path.strip_prefix(&prefix).unwrap_or(path);
        // The key itself, or the longest set parameter under it (a group), or above it.
        if let Some(p) = self.values.get(key) {
            return Some(p.origin.clone());
        }
        let group = format!("{key}.");
        self.values
            .iter()
            .find(|(name, _)| name.starts_with(&group))
            .map(|(_, p)| p.origin.clone())
            .or_else(|| {
                let mut k = key;
                while let Some((head, _)) = k.rsplit_once('.') {
                    if let Some(p) = self.values.get(head) {
                        return Some(p.origin.clone());
                    }
                    k = head;
                }
                None
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    fn file(text: &str) -> Result<ParamsFile, ParamsError> {
        ParamsFile::parse(text, "p.yaml")
    }

    fn entries(sources: &[(&str, &str)]) -> Vec<(String, String, ParamValue, String)> {
        let mut out = Vec::new();
        for (name, text) in sources {
            for (key, n, v) in file(text).unwrap().entries {
                out.push((key, n, v, (*name).to_owned()));
            }
        }
        out
    }

    #[test]
    fn values_are_typed_as_ros_does() {
        let v = |t: &str| ParamValue::from_yaml_text(t);
        assert_eq!(v("true"), Ok(ParamValue::Bool(true)));
        assert_eq!(v("5"), Ok(ParamValue::Integer(5)));
        assert_eq!(v("-5"), Ok(ParamValue::Integer(-5)));
        assert_eq!(v("2.5"), Ok(ParamValue::Double(2.5)));
        assert_eq!(v("1e3"), Ok(ParamValue::Double(1000.0)));
        assert_eq!(v("hello"), Ok(ParamValue::String("hello".into())));
        assert_eq!(v("'5'"), Ok(ParamValue::String("5".into())));
        assert_eq!(v("[1, 2]"), Ok(ParamValue::IntegerArray(vec![1, 2])));
        assert_eq!(v("[1.0, 2.5]"), Ok(ParamValue::DoubleArray(vec![1.0, 2.5])));
        assert_eq!(
            v("[a, b]"),
            Ok(ParamValue::StringArray(vec!["a".into(), "b".into()]))
        );
        assert_eq!(v("[true]"), Ok(ParamValue::BoolArray(vec![true])));
        assert!(matches!(v(".nan"), Ok(ParamValue::Double(d)) if d.is_nan()));
        for bad in [
            "[1, 2.5]",
            "[]",
            "~",
            "",
            "{a: 1}",
            "[[1]]",
            "[{a: 1}]",
            "18446744073709551615",
            "[",
            "!foo 1",
        ] {
            assert!(v(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn files_in_the_ros_layout() {
        let f = file(
            "/**:\n  ros__parameters:\n    gain: 1.5\n    group:\n      n: 3\n\
             /radar:\n  echo:\n    ros__parameters:\n      gain: 2.0\n\
             echo:\n  ros__parameters:\n    s: x\n\
             empty:\n  ros__parameters:\n",
        )
        .unwrap();
        assert_eq!(
            f.entries,
            vec![
                ("/**".into(), "gain".into(), ParamValue::Double(1.5)),
                ("/**".into(), "group.n".into(), ParamValue::Integer(3)),
                ("/radar/echo".into(), "gain".into(), ParamValue::Double(2.0)),
                ("/echo".into(), "s".into(), ParamValue::String("x".into())),
            ]
        );
    }

    #[test]
    fn file_errors_name_file_and_key() {
        let e = file("/**:\n  ros__parameters:\n    g:\n      x: [1, a]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.yaml"), "{e}");
        assert!(e.contains("/**.ros__parameters.g.x"), "{e}");
        for bad in [
            "",
            "[1]",
            "a: 1",
            "a:\n  ros__parameters: 1\n",
            "a:\n  ros__parameters: {}\n  other: 1\n",
            "a b:\n  ros__parameters: {}\n",
            "/:\n  ros__parameters: {}\n",
            "a:\n  ros__parameters:\n    x: ~\n",
            "a:\n  ros__parameters:\n    'x y': 1\n",
            ": : :",
        ] {
            assert!(file(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn wildcards() {
        assert!(node_key_matches("/**", "/radar/echo"));
        assert!(node_key_matches("/**", "/echo"));
        assert!(node_key_matches("/**/echo", "/radar/echo"));
        assert!(node_key_matches("/**/echo", "/echo"));
        assert!(node_key_matches("/*/echo", "/radar/echo"));
        assert!(!node_key_matches("/*/echo", "/echo"));
        assert!(node_key_matches("/radar/*", "/radar/echo"));
        assert!(!node_key_matches("/radar/*", "/radar/a/echo"));
        assert!(node_key_matches("/radar/**", "/radar/a/echo"));
        assert!(!node_key_matches("/other/**", "/radar/echo"));
        assert!(node_key_matches("/radar/echo", "/radar/echo"));
    }

    #[test]
    fn node_specific_wins_over_wildcards_whatever_the_order() {
        let e = entries(&[
            (
                "first",
                "/radar/echo:\n  ros__parameters:\n    a: 1\n    b: 1\n",
            ),
            ("second", "/**:\n  ros__parameters:\n    a: 2\n    c: 2\n"),
            ("third", "/radar/*:\n  ros__parameters:\n    c: 3\n"),
            ("fourth", "/other:\n  ros__parameters:\n    b: 4\n"),
        ]);
        let p = NodeParams::from_entries(e, "/radar/echo");
        assert_eq!(p.get("a"), Some(&ParamValue::Integer(1)));
        assert_eq!(p.get("b"), Some(&ParamValue::Integer(1)));
        assert_eq!(p.get("c"), Some(&ParamValue::Integer(3)));
        assert_eq!(p.values()["a"].origin, "first");
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct P {
        gain: f64,
        group: G,
    }
    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields, default)]
    struct G {
        n: u32,
        names: Vec<String>,
    }
    impl Default for P {
        fn default() -> Self {
            Self {
                gain: -1.0,
                group: G::default(),
            }
        }
    }
    impl Default for G {
        fn default() -> Self {
            Self {
                n: 3,
                names: vec![],
            }
        }
    }
    impl radar_params::Validate for P {
        fn validate(&self) -> Result<(), radar_params::Violation> {
            radar_params::check_range("gain", self.gain, -10.0, 10.0, "")
        }
    }

    /// rclcpp-style shared files: a `/**` section may hold other nodes' keys and
    /// `qos_overrides`; this node's own section and `-p` stay strict.
    #[test]
    fn shared_sections_may_hold_other_nodes_keys() {
        let from_file = |key: &str, name: &str, v: ParamValue| {
            (
                key.to_owned(),
                name.to_owned(),
                v,
                format!("--params-file shared.yaml ({key})"),
            )
        };
        let shared = vec![
            from_file("/**", "gain", ParamValue::Double(2.0)),
            from_file("/**", "watchdog_timeout_s", ParamValue::Double(0.5)),
            from_file("/**", "group.other", ParamValue::Integer(1)),
            from_file(
                "/**",
                "qos_overrides./radar/state.subscription.depth",
                ParamValue::Integer(5),
            ),
            from_file("/radar/echo", "group.n", ParamValue::Integer(7)),
        ];
        let p = NodeParams::from_entries(shared.clone(), "/radar/echo");
        let parsed: P = p.parse().expect("other nodes' keys are ignored");
        assert_eq!((parsed.gain, parsed.group.n), (2.0, 7));
        // A misspelled key in the node's own section is still an error naming it.
        let mut own = shared.clone();
        own.push(from_file("/radar/echo", "gian", ParamValue::Double(1.0)));
        let e = NodeParams::from_entries(own, "/radar/echo")
            .parse::<P>()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown field `gian`") && e.contains("shared.yaml"),
            "{e}"
        );
        // And so is one given with -p.
        let mut cli = shared;
        cli.push((
            "/**".into(),
            "gian".into(),
            ParamValue::Double(1.0),
            "-p gian:=1".into(),
        ));
        let e = NodeParams::from_entries(cli, "/radar/echo")
            .parse::<P>()
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `gian`"), "{e}");
    }

    #[test]
    fn typed_parameters() {
        let p = NodeParams::from_entries(
            entries(&[(
                "f.yaml",
                "/**:\n  ros__parameters:\n    gain: 2\n    use_sim_time: true\n    group:\n      names: [a]\n",
            )]),
            "/radar/echo",
        );
        assert!(p.use_sim_time().unwrap());
        let parsed: P = p.parse().unwrap();
        assert_eq!(parsed.gain, 2.0);
        assert_eq!(parsed.group.n, 3);
        assert_eq!(parsed.group.names, ["a"]);

        let bad = NodeParams::from_entries(
            entries(&[("f.yaml", "/**:\n  ros__parameters:\n    gain: 20.0\n")]),
            "/radar/echo",
        );
        let e = bad.parse::<P>().unwrap_err().to_string();
        assert!(e.contains("gain = 20"), "{e}");
        assert!(e.contains("(set by f.yaml)"), "{e}");

        let unknown = NodeParams::from_entries(
            entries(&[(
                "g.yaml",
                "/**:\n  ros__parameters:\n    group:\n      m: 1\n",
            )]),
            "/radar/echo",
        );
        let e = unknown.parse::<P>().unwrap_err().to_string();
        assert!(e.contains("unknown field `m`"), "{e}");
        assert!(e.contains("g.yaml"), "{e}");

        let clash = NodeParams::from_entries(
            vec![
                (
                    "/**".into(),
                    "group".into(),
                    ParamValue::Integer(1),
                    "-p".into(),
                ),
                (
                    "/**".into(),
                    "group.n".into(),
                    ParamValue::Integer(1),
                    "f".into(),
                ),
            ],
            "/x",
        );
        assert!(matches!(clash.parse::<P>(), Err(ParamsError::Clash { .. })));

        let sim = NodeParams::from_entries(
            vec![(
                "/**".into(),
                "use_sim_time".into(),
                ParamValue::Integer(1),
                "-p".into(),
            )],
            "/x",
        );
        assert!(sim.use_sim_time().is_err());
    }
}
