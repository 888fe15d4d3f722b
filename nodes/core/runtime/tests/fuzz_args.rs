//! Arbitrary command lines and parameters files: always `Ok` or `Err`, never a panic.

use proptest::prelude::*;
use radar_node_runtime::names::{NodeIdentity, remap_node_identity, resolve_topic_name};
use radar_node_runtime::params::{NodeParams, ParamsFile};
use radar_node_runtime::{ParamValue, RosArgs};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
#[allow(dead_code)]
struct Params {
    gain: f64,
    n: u32,
    name: String,
    group: Group,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
#[allow(dead_code)]
struct Group {
    values: Vec<f64>,
    flag: bool,
}

impl radar_params::Validate for Params {
    fn validate(&self) -> Result<(), radar_params::Violation> {
        radar_params::check_range("gain", self.gain, -1.0, 1.0, "")
    }
}

/// Pieces that make interesting ROS command lines.
fn piece() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("--ros-args".to_owned()),
        Just("--".to_owned()),
        Just("-r".to_owned()),
        Just("--remap".to_owned()),
        Just("-p".to_owned()),
        Just("--param".to_owned()),
        Just("--log-level".to_owned()),
        Just("--params-file".to_owned()),
        Just("--disable-rosout-logs".to_owned()),
        Just("__ns:=/x".to_owned()),
        Just("__node:=n".to_owned()),
        Just("echo:__ns:=/y/z".to_owned()),
        Just("a:=b".to_owned()),
        Just("~/a:={node}/b".to_owned()),
        Just("rostopic://a:=/b".to_owned()),
        Just("gain:=0.5".to_owned()),
        Just("group.values:=[1.0, 2.0]".to_owned()),
        Just("echo:n:=3".to_owned()),
        Just("use_sim_time:=true".to_owned()),
        Just("x:=[1, a]".to_owned()),
        Just("debug".to_owned()),
        Just("rustdds:=warn".to_owned()),
        "[-_:=~{}/.a-z0-9\\[\\], ]{0,12}",
        any::<String>(),
    ]
}

fn topic() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("/radar/state".to_owned()),
        Just("a".to_owned()),
        Just("~".to_owned()),
        Just("~/p".to_owned()),
        Just("{ns}/{node}".to_owned()),
        "[~{}/a-z_0-9]{0,10}",
        any::<String>(),
    ]
}

/// YAML-ish documents built from node keys, nesting and values.
fn params_text() -> impl Strategy<Value = String> {
    let key = prop_oneof![
        Just("/**".to_owned()),
        Just("/radar/echo".to_owned()),
        Just("echo".to_owned()),
        Just("/radar".to_owned()),
        Just("/*/echo".to_owned()),
        Just("ros__parameters".to_owned()),
        Just("gain".to_owned()),
        Just("group".to_owned()),
        Just("values".to_owned()),
        "[a-z_*/.]{1,6}",
    ];
    let value = prop_oneof![
        Just("0.5".to_owned()),
        Just("3".to_owned()),
        Just("true".to_owned()),
        Just("x".to_owned()),
        Just("[1.0, 2.0]".to_owned()),
        Just("[1, 2.0]".to_owned()),
        Just("[]".to_owned()),
        Just("~".to_owned()),
        Just("{}".to_owned()),
        Just("*a".to_owned()),
        Just("&a 1".to_owned()),
        Just("99999999999999999999".to_owned()),
        "[ -~]{0,8}",
    ];
    proptest::collection::vec((0usize..6, key, value, any::<bool>()), 0..16).prop_map(|lines| {
        let mut text = String::new();
        for (indent, key, value, leaf) in lines {
            text.push_str(&"  ".repeat(indent));
            text.push_str(&key);
            text.push(':');
            if leaf {
                text.push(' ');
                text.push_str(&value);
            }
            text.push('\n');
        }
        text
    })
}

fn exercise(argv: &[String], topics: &[String]) {
    if let Ok(args) = RosArgs::parse(argv) {
        let _ = args.default_log_level();
        if let Ok(node) = remap_node_identity(&args.remaps, "echo", "/radar") {
            for t in topics {
                let _ = resolve_topic_name(&args.remaps, &node, "echo", t);
            }
            // Files named on such command lines do not exist: that is an error, not a panic.
            if let Ok(params) = NodeParams::resolve(&args.params, &node.fully_qualified_name()) {
                let _ = params.use_sim_time();
                let _ = params.parse::<Params>();
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn arbitrary_argv(mut argv in proptest::collection::vec(any::<String>(), 0..12),
                      topics in proptest::collection::vec(topic(), 0..4)) {
        argv.insert(0, "prog".to_owned());
        exercise(&argv, &topics);
    }

    #[test]
    fn structured_argv(mut argv in proptest::collection::vec(piece(), 0..16),
                       topics in proptest::collection::vec(topic(), 0..4)) {
        argv.insert(0, "prog".to_owned());
        exercise(&argv, &topics);
    }

    #[test]
    fn arbitrary_params_files(text in any::<String>()) {
        let _ = ParamsFile::parse(&text, "fuzz.yaml");
    }

    #[test]
    fn structured_params_files(text in params_text(), fqn in "/[a-z]{1,3}(/[a-z]{1,3}){0,2}") {
        if let Ok(file) = ParamsFile::parse(&text, "fuzz.yaml") {
            let entries = file
                .entries
                .into_iter()
                .map(|(k, n, v)| (k, n, v, "fuzz.yaml".to_owned()))
                .collect();
            for node in [fqn.as_str(), "/radar/echo"] {
                let params = NodeParams::from_entries(Vec::clone(&entries), node);
                let _ = params.to_yaml_tree();
                let _ = params.parse::<Params>();
            }
        }
    }

    #[test]
    fn arbitrary_names(name in any::<String>(), ns in any::<String>(), t in topic()) {
        if let Ok(node) = NodeIdentity::new(&name, &ns) {
            let _ = node.expand_topic_name(&t);
            let _ = node.logger_name();
        }
        let _ = ParamValue::from_yaml_text(&t);
    }
}

#[test]
fn deep_nesting_is_an_error_not_a_crash() {
    let mut text = String::new();
    for depth in 0..200 {
        text.push_str(&"  ".repeat(depth));
        text.push_str("a:\n");
    }
    assert!(ParamsFile::parse(&text, "deep.yaml").is_err());
    let flow = format!("{}1{}", "[".repeat(10_000), "]".repeat(10_000));
    assert!(ParamsFile::parse(&flow, "flow.yaml").is_err());
    assert!(ParamValue::from_yaml_text(&flow).is_err());
}
