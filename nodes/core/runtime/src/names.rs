//! ROS 2 names: node names, namespaces and topic names, their expansion (`~`, `{node}`,
//! `{ns}`, relative names) and the remapping rules of `-r from:=to`, as rcl applies them.
//!
//! The rules are those of rcl/rmw (design article "Topic and Service name mapping"):
//!
//! * a node name is `[A-Za-z_][A-Za-z0-9_]*`, at most 255 characters;
//! * a namespace is `/` or absolute `/tok(/tok)*`, tokens `[A-Za-z_][A-Za-z0-9_]*`, no trailing
//!   `/`, at most 244 characters;
//! * a topic name is `/`-separated tokens of letters, digits and `_` (a token does not start with a
//!   digit, no empty token, no trailing `/`, no `__`, as ros2-client also refuses it), may start
//!   with `~` (the node's private namespace, `~` or `~/rest`) and may hold `{node}`, `{ns}` and
//!   `{namespace}` substitutions.
//!
//! Expansion turns a name into a fully qualified one: substitutions are replaced, `~` becomes
//! the node's fully qualified name, and a relative name is put under the node's namespace.
//! Remapping (see [`RemapRule`]) compares *expanded* names: the first rule whose expanded
//! `from` equals the expanded topic name wins, and its `to` is expanded the same way.

use std::fmt;

/// Longest node name rmw accepts.
pub const MAX_NODE_NAME_LEN: usize = 255;
/// Longest namespace rmw accepts.
pub const MAX_NAMESPACE_LEN: usize = 244;
/// Longest fully qualified topic name rmw accepts (255 less the `rt` DDS prefix and slack).
pub const MAX_TOPIC_NAME_LEN: usize = radar_msgs::topics::MAX_TOPIC_NAME_LEN;

/// Why a name is invalid.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid {kind} `{name}`: {reason}")]
pub struct NameError {
    /// "node name", "namespace" or "topic name".
    pub kind: &'static str,
    /// The name as given.
    pub name: String,
    /// The rule it breaks.
    pub reason: String,
}

fn name_error(kind: &'static str, name: &str, reason: impl Into<String>) -> NameError {
    NameError {
        kind,
        name: name.to_owned(),
        reason: reason.into(),
    }
}

fn is_token_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Checks one `/`-separated token: non-empty, letters, digits and `_`, not starting with a
/// digit.
fn check_token(kind: &'static str, name: &str, token: &str) -> Result<(), NameError> {
    if token.is_empty() {
        return Err(name_error(
            kind,
            name,
            "has an empty token (`//` or a trailing `/`)",
        ));
    }
    if let Some(bad) = token.chars().find(|c| !is_token_char(*c)) {
        return Err(name_error(
            kind,
            name,
            format!("has the character {bad:?}; only letters, digits, `_` and `/` are allowed"),
        ));
    }
    if token.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(name_error(
            kind,
            name,
            format!("token `{token}` starts with a digit"),
        ));
    }
    Ok(())
}

/// Validates a node name (`echo`, `sensor_attack`).
pub fn validate_node_name(name: &str) -> Result<(), NameError> {
    const KIND: &str = "node name";
    if name.is_empty() {
        return Err(name_error(KIND, name, "is empty"));
    }
    if name.len() > MAX_NODE_NAME_LEN {
        return Err(name_error(
            KIND,
            name,
            format!("is longer than {MAX_NODE_NAME_LEN} characters"),
        ));
    }
    if name.contains('/') {
        return Err(name_error(
            KIND,
            name,
            "contains `/` (use the namespace for that)",
        ));
    }
    check_token(KIND, name, name)
}

/// Validates an absolute namespace (`/`, `/radar`, `/a/b`).
pub fn validate_namespace(namespace: &str) -> Result<(), NameError> {
    const KIND: &str = "namespace";
    if namespace.len() > MAX_NAMESPACE_LEN {
        return Err(name_error(
            KIND,
            namespace,
            format!("is longer than {MAX_NAMESPACE_LEN} characters"),
        ));
    }
    let Some(rest) = namespace.strip_prefix('/') else {
        return Err(name_error(
            KIND,
            namespace,
            "is not absolute (must start with `/`)",
        ));
    };
    if rest.is_empty() {
        return Ok(());
    }
    for token in rest.split('/') {
        check_token(KIND, namespace, token)?;
        if token.contains("__") {
            return Err(name_error(KIND, namespace, "contains `__`"));
        }
    }
    Ok(())
}

/// Validates a topic name as written by a user, before expansion: `~`, `~/x`, `{node}/x`,
/// relative or absolute.
pub fn validate_topic_name(name: &str) -> Result<(), NameError> {
    const KIND: &str = "topic name";
    if name.is_empty() {
        return Err(name_error(KIND, name, "is empty"));
    }
    if name.len() > MAX_TOPIC_NAME_LEN {
        return Err(name_error(
            KIND,
            name,
            format!("is longer than {MAX_TOPIC_NAME_LEN} characters"),
        ));
    }
    let body = if let Some(rest) = name.strip_prefix('~') {
        if rest.is_empty() {
            return Ok(());
        }
        match rest.strip_prefix('/') {
            Some(rest) => rest,
            None => return Err(name_error(KIND, name, "`~` must be followed by `/`")),
        }
    } else {
        name.strip_prefix('/').unwrap_or(name)
    };
    if body.is_empty() {
        return Err(name_error(KIND, name, "has no token after `/`"));
    }
    for token in body.split('/') {
        if token.is_empty() {
            return Err(name_error(
                KIND,
                name,
                "has an empty token (`//` or a trailing `/`)",
            ));
        }
        // A token may be a whole substitution, or contain substitutions among token chars.
        let mut rest = token;
        let mut first = true;
        while !rest.is_empty() {
            if let Some(after) = rest.strip_prefix('{') {
                let Some(end) = after.find('}') else {
                    return Err(name_error(KIND, name, "has an unbalanced `{`"));
                };
                let inner = &after[..end];
                if inner.is_empty() || !inner.chars().all(is_token_char) {
                    return Err(name_error(
                        KIND,
                        name,
                        format!("has an invalid substitution `{{{inner}}}`"),
                    ));
                }
                rest = &after[end + 1..];
            } else {
                let c = rest.chars().next().unwrap_or('?');
                if c == '}' {
                    return Err(name_error(KIND, name, "has an unbalanced `}`"));
                }
                if c == '~' {
                    return Err(name_error(KIND, name, "`~` is only allowed at the start"));
                }
                if !is_token_char(c) {
                    return Err(name_error(
                        KIND,
                        name,
                        format!(
                            "has the character {c:?}; only letters, digits, `_`, `/`, `~` and \
                             `{{}}` are allowed"
                        ),
                    ));
                }
                if first && c.is_ascii_digit() {
                    return Err(name_error(
                        KIND,
                        name,
                        format!("token `{token}` starts with a digit"),
                    ));
                }
                rest = &rest[c.len_utf8()..];
            }
            first = false;
        }
    }
    if name.contains("__") {
        return Err(name_error(KIND, name, "contains `__`"));
    }
    Ok(())
}

/// Validates a fully qualified topic name (absolute, no substitutions): what DDS will see.
pub fn validate_fully_qualified_topic_name(name: &str) -> Result<(), NameError> {
    const KIND: &str = "topic name";
    if !name.starts_with('/') {
        return Err(name_error(KIND, name, "is not fully qualified"));
    }
    if name.contains(['~', '{', '}']) {
        return Err(name_error(
            KIND,
            name,
            "still holds `~` or a `{}` substitution",
        ));
    }
    validate_topic_name(name)
}

/// A node's name and namespace, after `__node` and `__ns` remapping.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct NodeIdentity {
    name: String,
    namespace: String,
}

impl NodeIdentity {
    /// A validated identity.
    pub fn new(name: &str, namespace: &str) -> Result<Self, NameError> {
        validate_node_name(name)?;
        validate_namespace(namespace)?;
        Ok(Self {
            name: name.to_owned(),
            namespace: namespace.to_owned(),
        })
    }

    /// The node name, e.g. `echo`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The namespace, e.g. `/radar` (or `/`).
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The fully qualified name, e.g. `/radar/echo`.
    pub fn fully_qualified_name(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.name)
        } else {
            format!("{}/{}", self.namespace, self.name)
        }
    }

    /// The logger name rcl gives the node: the fully qualified name without the leading `/`,
    /// with `.` for `/` (`radar.echo`).
    pub fn logger_name(&self) -> String {
        self.fully_qualified_name()[1..].replace('/', ".")
    }

    /// Expands `name` (validated first) to a fully qualified topic name.
    pub fn expand_topic_name(&self, name: &str) -> Result<String, NameError> {
        validate_topic_name(name)?;
        let fqn = self.fully_qualified_name();
        let mut out = String::with_capacity(name.len() + fqn.len());
        let mut rest = name;
        if let Some(after) = rest.strip_prefix('~') {
            out.push_str(&fqn);
            rest = after;
        }
        while let Some(start) = rest.find('{') {
            out.push_str(&rest[..start]);
            let after = &rest[start + 1..];
            let end = after
                .find('}')
                .expect("internal bug: validate_topic_name checked the braces");
            let value = match &after[..end] {
                "node" => self.name.clone(),
                "ns" | "namespace" => {
                    if self.namespace == "/" {
                        String::new()
                    } else {
                        self.namespace.clone()
                    }
                }
                other => {
                    return Err(name_error(
                        "topic name",
                        name,
                        format!("unknown substitution `{{{other}}}` (known: node, ns, namespace)"),
                    ));
                }
            };
            out.push_str(&value);
            rest = &after[end + 1..];
        }
        out.push_str(rest);
        let expanded = if out.starts_with('/') {
            out
        } else if self.namespace == "/" {
            format!("/{out}")
        } else {
            format!("{}/{out}", self.namespace)
        };
        // Substituting `{ns}` into the middle can produce `//`; that and length are checked here.
        validate_fully_qualified_topic_name(&expanded).map_err(|e| {
            name_error(
                "topic name",
                name,
                format!("expands to `{expanded}`, which {}", e.reason),
            )
        })?;
        Ok(expanded)
    }
}

impl fmt::Display for NodeIdentity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.fully_qualified_name())
    }
}

/// What a remapping rule replaces.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RemapKind {
    /// A topic (and service, unless `rostopic://`/`rosservice://` narrowed it) name.
    Name {
        /// True unless the rule was written `rosservice://…`.
        topics: bool,
        /// The name matched, unexpanded.
        from: String,
        /// The replacement, unexpanded.
        to: String,
    },
    /// `__node:=name` (or `__name:=name`).
    NodeName(String),
    /// `__ns:=/namespace`.
    Namespace(String),
}

/// One `-r [node:]from:=to` rule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RemapRule {
    /// `node:` prefix: the rule applies only to the node of that (original) name.
    pub node: Option<String>,
    /// What the rule does.
    pub kind: RemapKind,
}

impl RemapRule {
    /// Parses the text after `-r`, e.g. `chatter:=/other`, `echo:__ns:=/x`, `__node:=n2`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let Some((lhs, to)) = text.split_once(":=") else {
            return Err("a remapping rule has the form `[node:]from:=to`".to_owned());
        };
        // `node:` prefix: a token then a single `:` (not the `:=` separator, not `rostopic://`).
        let (node, from) = match lhs.split_once(':') {
            Some((prefix, rest))
                if !rest.starts_with("//") && !prefix.is_empty() && !prefix.contains('/') =>
            {
                validate_node_name(prefix).map_err(|e| format!("node prefix: {e}"))?;
                (Some(prefix.to_owned()), rest)
            }
            _ => (None, lhs),
        };
        let kind = match from {
            "__node" | "__name" => {
                validate_node_name(to).map_err(|e| format!("`{from}:=`: {e}"))?;
                RemapKind::NodeName(to.to_owned())
            }
            "__ns" => {
                validate_namespace(to).map_err(|e| format!("`__ns:=`: {e}"))?;
                RemapKind::Namespace(to.to_owned())
            }
            _ => {
                let (topics, from) = if let Some(rest) = from.strip_prefix("rostopic://") {
                    (true, rest)
                } else if let Some(rest) = from.strip_prefix("rosservice://") {
                    (false, rest)
                } else {
                    (true, from)
                };
                if from.starts_with("__") {
                    return Err(format!(
                        "unknown special name `{from}` (known: __node, __name, __ns)"
                    ));
                }
                validate_topic_name(from).map_err(|e| format!("match side: {e}"))?;
                validate_topic_name(to).map_err(|e| format!("replacement side: {e}"))?;
                RemapKind::Name {
                    topics,
                    from: from.to_owned(),
                    to: to.to_owned(),
                }
            }
        };
        Ok(Self { node, kind })
    }

    fn applies_to(&self, original_node_name: &str) -> bool {
        self.node.as_deref().is_none_or(|n| n == original_node_name)
    }
}

/// Applies `__node` and `__ns` rules (first matching rule of each kind wins, as in rcl) to the
/// node's built-in name and namespace.
pub fn remap_node_identity(
    rules: &[RemapRule],
    name: &str,
    namespace: &str,
) -> Result<NodeIdentity, NameError> {
    let new_name = rules
        .iter()
        .filter(|r| r.applies_to(name))
        .find_map(|r| match &r.kind {
            RemapKind::NodeName(n) => Some(n.as_str()),
            _ => None,
        })
        .unwrap_or(name);
    let new_namespace = rules
        .iter()
        .filter(|r| r.applies_to(name))
        .find_map(|r| match &r.kind {
            RemapKind::Namespace(ns) => Some(ns.as_str()),
            _ => None,
        })
        .unwrap_or(namespace);
    NodeIdentity::new(new_name, new_namespace)
}

/// A topic of the node's built-in namespace as a name relative to the node's namespace:
/// RADAR's graph topics are declared under `/radar` (`/radar/state`), and a node built in
/// `/radar` creates them relative (`state`), so `-r __ns:=/car1` moves the node and all its
/// graph topics (`/car1/state`) as rclcpp's relative names move. Other names (`/clock`,
/// `/rosout`, a remapped target) and nodes built in `/` keep their names.
pub fn graph_relative<'a>(built_in_namespace: &str, topic: &'a str) -> &'a str {
    if built_in_namespace == "/" {
        return topic;
    }
    match topic
        .strip_prefix(built_in_namespace)
        .and_then(|rest| rest.strip_prefix('/'))
    {
        Some(rest) if !rest.is_empty() => rest,
        _ => topic,
    }
}

/// Expands `topic` for `node` and applies the first matching topic rule; returns the fully
/// qualified name DDS will use (without the `rt` prefix). `original_node_name` is the name
/// before `__node` remapping (what `node:` prefixes match).
pub fn resolve_topic_name(
    rules: &[RemapRule],
    node: &NodeIdentity,
    original_node_name: &str,
    topic: &str,
) -> Result<String, NameError> {
    let expanded = node.expand_topic_name(topic)?;
    for rule in rules.iter().filter(|r| r.applies_to(original_node_name)) {
        if let RemapKind::Name {
            topics: true,
            from,
            to,
        } = &rule.kind
            && node.expand_topic_name(from)? == expanded
        {
            return node.expand_topic_name(to);
        }
    }
    Ok(expanded)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(name: &str, ns: &str) -> NodeIdentity {
        NodeIdentity::new(name, ns).unwrap()
    }

    #[test]
    fn node_names_and_namespaces() {
        for good in ["echo", "_x", "a1", "A_b"] {
            assert!(validate_node_name(good).is_ok(), "{good}");
        }
        for bad in ["", "1a", "a-b", "a/b", "ä", "a b"] {
            assert!(validate_node_name(bad).is_err(), "{bad:?}");
        }
        assert!(validate_node_name(&"a".repeat(256)).is_err());
        for good in ["/", "/radar", "/a/b_c", "/A1"] {
            assert!(validate_namespace(good).is_ok(), "{good}");
        }
        for bad in [
            "", "radar", "/radar/", "//", "/a//b", "/1a", "/a-b", "/a__b",
        ] {
            assert!(validate_namespace(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn topic_names() {
        for good in [
            "/radar/state",
            "chatter",
            "~",
            "~/x",
            "{node}/x",
            "/a/{ns}x",
            "a1/b",
        ] {
            assert!(validate_topic_name(good).is_ok(), "{good}");
        }
        for bad in [
            "", "/", "//a", "/a/", "/1a", "a/2b", "/a b", "/a-b", "~x", "a~", "/{x", "/x}", "/{}",
            "/a__b", "/{no-de}",
        ] {
            assert!(validate_topic_name(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn expansion() {
        let n = id("echo", "/radar");
        assert_eq!(n.fully_qualified_name(), "/radar/echo");
        assert_eq!(n.logger_name(), "radar.echo");
        assert_eq!(n.expand_topic_name("/abs").unwrap(), "/abs");
        assert_eq!(n.expand_topic_name("rel/x").unwrap(), "/radar/rel/x");
        assert_eq!(n.expand_topic_name("~").unwrap(), "/radar/echo");
        assert_eq!(n.expand_topic_name("~/p").unwrap(), "/radar/echo/p");
        assert_eq!(n.expand_topic_name("{node}/x").unwrap(), "/radar/echo/x");
        assert_eq!(n.expand_topic_name("{ns}/x").unwrap(), "/radar/x");
        assert!(n.expand_topic_name("{bogus}").is_err());
        let root = id("n", "/");
        assert_eq!(root.fully_qualified_name(), "/n");
        assert_eq!(root.expand_topic_name("x").unwrap(), "/x");
        assert_eq!(root.expand_topic_name("~/x").unwrap(), "/n/x");
        // `{ns}` of the root namespace is empty: `{ns}/x` is `/x`, `a/{ns}` would be `a/`.
        assert_eq!(root.expand_topic_name("{ns}/x").unwrap(), "/x");
        assert!(root.expand_topic_name("a/{ns}").is_err());
    }

    #[test]
    fn remap_rules_parse() {
        let r = RemapRule::parse("chatter:=/other").unwrap();
        assert_eq!(r.node, None);
        assert!(matches!(r.kind, RemapKind::Name { topics: true, .. }));
        let r = RemapRule::parse("echo:__ns:=/x").unwrap();
        assert_eq!(r.node.as_deref(), Some("echo"));
        assert_eq!(r.kind, RemapKind::Namespace("/x".into()));
        assert_eq!(
            RemapRule::parse("__name:=n2").unwrap().kind,
            RemapKind::NodeName("n2".into())
        );
        assert!(matches!(
            RemapRule::parse("rosservice://srv:=other").unwrap().kind,
            RemapKind::Name { topics: false, .. }
        ));
        assert!(matches!(
            RemapRule::parse("rostopic://a:=b").unwrap().kind,
            RemapKind::Name { topics: true, .. }
        ));
        for bad in [
            "a",
            "a:=",
            ":=b",
            "__ns:=rel",
            "__node:=1x",
            "__bogus:=x",
            "a:=b:=c",
            "1x:a:=b",
            "a b:=c",
        ] {
            assert!(RemapRule::parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn graph_topics_are_relative_to_the_nodes_namespace() {
        assert_eq!(graph_relative("/radar", "/radar/state"), "state");
        assert_eq!(
            graph_relative("/radar", "/radar/attack/sensor"),
            "attack/sensor"
        );
        assert_eq!(graph_relative("/radar", "/clock"), "/clock");
        assert_eq!(graph_relative("/radar", "/radarx/state"), "/radarx/state");
        assert_eq!(graph_relative("/radar", "/radar"), "/radar");
        assert_eq!(graph_relative("/", "/radar/state"), "/radar/state");
        let moved = id("sim", "/car1");
        assert_eq!(
            resolve_topic_name(&[], &moved, "sim", graph_relative("/radar", "/radar/state"))
                .unwrap(),
            "/car1/state"
        );
    }

    #[test]
    fn remapping_applies_first_match_on_expanded_names() {
        let rules: Vec<RemapRule> = [
            "other:/radar/state:=/nope",
            "state:=/first",
            "/radar/state:=/second",
            "__ns:=/x",
            "__ns:=/y",
            "echo:__node:=renamed",
        ]
        .iter()
        .map(|r| RemapRule::parse(r).unwrap())
        .collect();
        let node = remap_node_identity(&rules, "echo", "/radar").unwrap();
        assert_eq!(node.fully_qualified_name(), "/x/renamed");
        // With namespace /x, `state` expands to /x/state, so only the absolute rule matches.
        assert_eq!(
            resolve_topic_name(&rules, &node, "echo", "/radar/state").unwrap(),
            "/second"
        );
        assert_eq!(
            resolve_topic_name(&rules, &node, "echo", "state").unwrap(),
            "/first"
        );
        assert_eq!(
            resolve_topic_name(&rules, &node, "echo", "/untouched").unwrap(),
            "/untouched"
        );
        // A rule for another node is ignored.
        let other = remap_node_identity(&rules, "other", "/radar").unwrap();
        assert_eq!(other.fully_qualified_name(), "/x/other");
        assert_eq!(
            resolve_topic_name(&rules, &other, "other", "/radar/state").unwrap(),
            "/nope"
        );
        // `~` rules use the remapped identity.
        let rules = vec![RemapRule::parse("~/p:=/q").unwrap()];
        let node = id("echo", "/radar");
        assert_eq!(
            resolve_topic_name(&rules, &node, "echo", "/radar/echo/p").unwrap(),
            "/q"
        );
    }
}
