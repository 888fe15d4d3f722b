//! ROS 2 parameter services as rclcpp serves them, so `ros2 param list/get/describe/set` and
//! rqt's parameter plugin work on every node: `list_parameters`, `get_parameters`,
//! `get_parameter_types`, `describe_parameters`, `set_parameters`, `set_parameters_atomically`
//! under `<node>/`, and `rcl_interfaces/msg/ParameterEvent` on `/parameter_events`.
//!
//! The requests and replies carry the header rmw_cyclonedds puts in front of them (the client's
//! 64-bit id and a sequence number, ros2-client's `ServiceMapping::Cyclone`); ros2-client's own
//! parameter server (its `Spinner`) is not used: it speaks another mapping and would take the
//! participant's status events from the runtime.
//!
//! What is declared: `use_sim_time` and every key of the node's parameter struct with its
//! effective value ([`crate::Node::params`]). Every parameter is read-only unless the node
//! allows run-time updates of it ([`crate::Node::allow_parameter_updates`]); a set is refused,
//! with rclcpp's reason, for an undeclared or read-only name, another type, or a value the
//! node's check rejects. Undeclared names in a get, get-types or describe request give an empty
//! answer, as rclcpp's.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token, Waker};
use ros2_client::dds::{Publisher, Server, ServiceMapping};
use ros2_client::parameters::raw::{self, ParameterType};
use ros2_client::qos::{History, QosProfile};
use ros2_client::rcl_interfaces as ri;
use ros2_client::{Message, Name, ServiceTypeName};

use crate::params::ParamValue;

/// A node's check of a run-time update: `Err(reason)` refuses it with that reason.
pub(crate) type Check = dyn Fn(&str, &ParamValue) -> Result<(), String> + Send + Sync;

#[derive(Debug, Clone)]
struct Entry {
    value: ParamValue,
    writable: bool,
}

/// The declared parameters, the node's check and the accepted updates not yet taken.
pub(crate) struct Store {
    fqn: String,
    entries: Mutex<BTreeMap<String, Entry>>,
    check: Mutex<Option<Box<Check>>>,
    updates: Mutex<Vec<(String, ParamValue)>>,
    /// Wakes the node's wait when an update arrives.
    node_waker: Arc<Waker>,
    events: Mutex<Option<Publisher<raw::ParameterEvent>>>,
}

fn type_code(v: &ParamValue) -> u8 {
    match v {
        ParamValue::Bool(_) => ParameterType::BOOL,
        ParamValue::Integer(_) => ParameterType::INTEGER,
        ParamValue::Double(_) => ParameterType::DOUBLE,
        ParamValue::String(_) => ParameterType::STRING,
        ParamValue::BoolArray(_) => ParameterType::BOOL_ARRAY,
        ParamValue::IntegerArray(_) => ParameterType::INTEGER_ARRAY,
        ParamValue::DoubleArray(_) => ParameterType::DOUBLE_ARRAY,
        ParamValue::StringArray(_) => ParameterType::STRING_ARRAY,
    }
}

/// The wire form of a value.
pub(crate) fn to_raw(v: &ParamValue) -> raw::ParameterValue {
    let mut r = raw::ParameterValue {
        ptype: type_code(v),
        boolean_value: false,
        int_value: 0,
        double_value: 0.0,
        string_value: String::new(),
        byte_array: Vec::new(),
        bool_array: Vec::new(),
        int_array: Vec::new(),
        double_array: Vec::new(),
        string_array: Vec::new(),
    };
    match v {
        ParamValue::Bool(b) => r.boolean_value = *b,
        ParamValue::Integer(i) => r.int_value = *i,
        ParamValue::Double(d) => r.double_value = *d,
        ParamValue::String(s) => r.string_value.clone_from(s),
        ParamValue::BoolArray(a) => r.bool_array.clone_from(a),
        ParamValue::IntegerArray(a) => r.int_array.clone_from(a),
        ParamValue::DoubleArray(a) => r.double_array.clone_from(a),
        ParamValue::StringArray(a) => r.string_array.clone_from(a),
    }
    r
}

/// A received value, or why it cannot be a parameter value here.
fn from_raw(r: raw::ParameterValue) -> Result<ParamValue, &'static str> {
    Ok(match r.ptype {
        ParameterType::BOOL => ParamValue::Bool(r.boolean_value),
        ParameterType::INTEGER => ParamValue::Integer(r.int_value),
        ParameterType::DOUBLE => ParamValue::Double(r.double_value),
        ParameterType::STRING => ParamValue::String(r.string_value),
        ParameterType::BOOL_ARRAY => ParamValue::BoolArray(r.bool_array),
        ParameterType::INTEGER_ARRAY => ParamValue::IntegerArray(r.int_array),
        ParameterType::DOUBLE_ARRAY => ParamValue::DoubleArray(r.double_array),
        ParameterType::STRING_ARRAY => ParamValue::StringArray(r.string_array),
        ParameterType::NOT_SET => return Err("cannot undeclare a statically typed parameter"),
        ParameterType::BYTE_ARRAY => return Err("byte arrays are not parameters of this node"),
        _ => return Err("unknown parameter type"),
    })
}

fn parameter(name: &str, value: &ParamValue) -> raw::Parameter {
    raw::Parameter {
        name: name.to_owned(),
        value: to_raw(value),
    }
}

impl Store {
    pub(crate) fn new(fqn: &str, node_waker: Arc<Waker>) -> Self {
        Store {
            fqn: fqn.to_owned(),
            entries: Mutex::new(BTreeMap::new()),
            check: Mutex::new(None),
            updates: Mutex::new(Vec::new()),
            node_waker,
            events: Mutex::new(None),
        }
    }

    fn entries(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, Entry>> {
        // A poisoned lock only means a panic elsewhere mid-update; the map is still whole.
        self.entries.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn publish(&self, new: Vec<raw::Parameter>, changed: Vec<raw::Parameter>) {
        if new.is_empty() && changed.is_empty() {
            return;
        }
        let events = self.events.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(events) = events.as_ref() {
            let event = raw::ParameterEvent {
                stamp: ros2_client::builtin_interfaces::Time::from_nanos(
                    radar_msgs::builtin_interfaces::Time::now().as_nanos(),
                ),
                node: self.fqn.clone(),
                new_parameters: new,
                changed_parameters: changed,
                deleted_parameters: Vec::new(),
            };
            if let Err(e) = events.publish(event) {
                log::warn!("cannot publish on /parameter_events: {e:?}");
            }
        }
    }

    /// Declares `values` (read-only, keeping the writability of ones already declared) and
    /// announces the new ones on `/parameter_events`.
    pub(crate) fn declare(&self, values: Vec<(String, ParamValue)>) {
        let mut new = Vec::new();
        {
            let mut entries = self.entries();
            for (name, value) in values {
                match entries.get_mut(&name) {
                    Some(e) => e.value = value,
                    None => {
                        new.push(parameter(&name, &value));
                        entries.insert(
                            name,
                            Entry {
                                value,
                                writable: false,
                            },
                        );
                    }
                }
            }
        }
        self.publish(new, Vec::new());
    }

    /// Makes `keys` settable at run time (declaring them with the given value and type) and
    /// installs the node's check.
    pub(crate) fn allow(&self, keys: &[(&str, ParamValue)], check: Box<Check>) {
        let mut new = Vec::new();
        {
            let mut entries = self.entries();
            for (name, value) in keys {
                if !entries.contains_key(*name) {
                    new.push(parameter(name, value));
                }
                entries.insert(
                    (*name).to_owned(),
                    Entry {
                        value: value.clone(),
                        writable: true,
                    },
                );
            }
        }
        *self.check.lock().unwrap_or_else(|e| e.into_inner()) = Some(check);
        self.publish(new, Vec::new());
    }

    pub(crate) fn take_updates(&self) -> Vec<(String, ParamValue)> {
        std::mem::take(&mut *self.updates.lock().unwrap_or_else(|e| e.into_inner()))
    }

    fn list(&self, req: &ri::ListParametersRequest) -> ri::ListParametersResponse {
        let depth = req.depth as usize;
        let dots = |s: &str| s.matches('.').count();
        let entries = self.entries();
        let mut names = Vec::new();
        let mut prefixes: Vec<String> = Vec::new();
        for name in entries.keys() {
            let all = req.prefixes.is_empty() && (depth == 0 || dots(name) < depth);
            let under = req.prefixes.iter().any(|p| {
                name == p
                    || name
                        .strip_prefix(p.as_str())
                        .and_then(|r| r.strip_prefix('.'))
                        .is_some_and(|rest| depth == 0 || dots(rest) < depth)
            });
            if all || under {
                names.push(name.clone());
                if let Some((prefix, _)) = name.rsplit_once('.')
                    && !prefixes.iter().any(|p| p == prefix)
                {
                    prefixes.push(prefix.to_owned());
                }
            }
        }
        ri::ListParametersResponse {
            result: ri::ListParametersResult { names, prefixes },
        }
    }

    /// The entries of `names`, `None` when one is not declared (rclcpp answers nothing then).
    fn lookup(&self, names: &[String]) -> Option<Vec<Entry>> {
        let entries = self.entries();
        names.iter().map(|n| entries.get(n).cloned()).collect()
    }

    fn get(&self, req: &ri::GetParametersRequest) -> ri::GetParametersResponse {
        let values = self
            .lookup(&req.names)
            .map(|es| es.iter().map(|e| to_raw(&e.value)).collect())
            .unwrap_or_default();
        ri::GetParametersResponse { values }
    }

    fn get_types(&self, req: &ri::GetParameterTypesRequest) -> ri::GetParameterTypesResponse {
        let values = self
            .lookup(&req.names)
            .map(|es| es.iter().map(|e| type_code(&e.value)).collect())
            .unwrap_or_default();
        ri::GetParameterTypesResponse { values }
    }

    fn describe(&self, req: &ri::DescribeParametersRequest) -> ri::DescribeParametersResponse {
        let values = self
            .lookup(&req.names)
            .map(|es| {
                es.iter()
                    .zip(&req.names)
                    .map(|(e, name)| raw::ParameterDescriptor {
                        name: name.clone(),
                        r#type: type_code(&e.value),
                        description: String::new(),
                        additional_constraints: if e.writable {
                            "settable at run time; the node checks each new value".into()
                        } else {
                            "read-only: set it when the node starts".into()
                        },
                        read_only: !e.writable,
                        dynamic_typing: false,
                        floating_point_range: Vec::new(),
                        integer_range: Vec::new(),
                    })
                    .collect()
            })
            .unwrap_or_default();
        ri::DescribeParametersResponse { values }
    }

    /// Whether `p` may be set: its name and value, or rclcpp's reason for refusing it.
    fn check_one(
        &self,
        entries: &BTreeMap<String, Entry>,
        p: &raw::Parameter,
    ) -> Result<ParamValue, String> {
        let name = &p.name;
        let value = from_raw(p.value.clone())
            .map_err(|why| format!("parameter '{name}' cannot be set: {why}"))?;
        let Some(entry) = entries.get(name) else {
            return Err(format!(
                "parameter '{name}' cannot be set because it was not declared"
            ));
        };
        if !entry.writable {
            return Err(format!(
                "parameter '{name}' cannot be set because it is read-only"
            ));
        }
        if type_code(&entry.value) != type_code(&value) {
            return Err(format!(
                "Wrong parameter type, parameter {{{name}}} is of type {{{}}}, setting it to {{{}}} is not allowed.",
                entry.value.type_name(),
                value.type_name()
            ));
        }
        if let Some(check) = self
            .check
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
        {
            check(name, &value)?;
        }
        Ok(value)
    }

    fn apply(&self, entries: &mut BTreeMap<String, Entry>, name: &str, value: ParamValue) {
        if let Some(e) = entries.get_mut(name) {
            e.value = value.clone();
        }
        self.updates
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push((name.to_owned(), value));
    }

    fn set(&self, req: ri::SetParametersRequest) -> ri::SetParametersResponse {
        let mut results = Vec::new();
        let mut changed = Vec::new();
        {
            let mut entries = self.entries();
            for p in &req.parameter {
                let r = self.check_one(&entries, p).map(|value| {
                    self.apply(&mut entries, &p.name, value);
                    changed.push(p.clone());
                });
                if let Err(why) = &r {
                    log::warn!("refused a parameter update: {why}");
                }
                results.push(raw::SetParametersResult::from(r));
            }
        }
        self.notify(changed);
        ri::SetParametersResponse { results }
    }

    fn set_atomically(&self, req: ri::SetParametersRequest) -> ri::SetParametersAtomicallyResponse {
        let mut changed = Vec::new();
        let result = {
            let mut entries = self.entries();
            let checked: Result<Vec<ParamValue>, String> = req
                .parameter
                .iter()
                .map(|p| self.check_one(&entries, p))
                .collect();
            checked.map(|values| {
                for (p, value) in req.parameter.iter().zip(values) {
                    self.apply(&mut entries, &p.name, value);
                    changed.push(p.clone());
                }
            })
        };
        if let Err(why) = &result {
            log::warn!("refused an atomic parameter update: {why}");
        }
        self.notify(changed);
        ri::SetParametersAtomicallyResponse {
            result: raw::SetParametersResult::from(result),
        }
    }

    fn notify(&self, changed: Vec<raw::Parameter>) {
        if !changed.is_empty() {
            let _ = self.node_waker.wake();
            self.publish(Vec::new(), changed);
        }
    }
}

const STOP: Token = Token(usize::MAX);

/// The six services' thread; stops when dropped.
pub(crate) struct Services {
    stop: Arc<AtomicBool>,
    waker: Arc<Waker>,
    thread: Option<JoinHandle<()>>,
}

fn qos() -> QosProfile {
    // rclcpp's service profile (reliable, volatile) with its parameter services' depth.
    QosProfile::publisher_default().history(History::KeepLast { depth: 1000 })
}

fn server<Req, Resp>(
    ros: &mut ros2_client::Node,
    fqn: &str,
    service: &str,
    type_name: &str,
) -> Result<Server<Req, Resp>, String>
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    let name = Name::new(fqn, service).map_err(|e| format!("service {fqn}/{service}: {e}"))?;
    ros.create_server::<Req, Resp>(
        ServiceMapping::Cyclone,
        &name,
        &ServiceTypeName::new("rcl_interfaces", type_name),
        qos(),
        qos(),
    )
    .map_err(|e| format!("cannot create the service {fqn}/{service}: {e:?}"))
}

/// Answers every pending request of `server` with `answer`.
fn serve<Req, Resp>(server: &Server<Req, Resp>, service: &str, answer: impl Fn(Req) -> Resp)
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    // A malformed request is an error that consumes it; the bound keeps a flood from starving
    // the other services.
    for _ in 0..256 {
        match server.receive_request() {
            Ok(Some((id, req))) => {
                if let Err(e) = server.send_response(id, answer(req)) {
                    log::warn!("{service}: cannot send the reply: {e:?}");
                }
            }
            Ok(None) => return,
            Err(e) => log::warn!("{service}: skipped a malformed request: {e:?}"),
        }
    }
}

impl Services {
    /// Creates the services and `/parameter_events` on `ros` and starts answering.
    pub(crate) fn start(
        ros: &mut ros2_client::Node,
        context: &ros2_client::dds::Context,
        store: Arc<Store>,
    ) -> Result<Self, String> {
        let fqn = store.fqn.clone();
        let mut list = server::<ri::ListParametersRequest, ri::ListParametersResponse>(
            ros,
            &fqn,
            "list_parameters",
            "ListParameters",
        )?;
        let mut get = server::<ri::GetParametersRequest, ri::GetParametersResponse>(
            ros,
            &fqn,
            "get_parameters",
            "GetParameters",
        )?;
        let mut types = server::<ri::GetParameterTypesRequest, ri::GetParameterTypesResponse>(
            ros,
            &fqn,
            "get_parameter_types",
            "GetParameterTypes",
        )?;
        let mut describe = server::<ri::DescribeParametersRequest, ri::DescribeParametersResponse>(
            ros,
            &fqn,
            "describe_parameters",
            "DescribeParameters",
        )?;
        let mut set = server::<ri::SetParametersRequest, ri::SetParametersResponse>(
            ros,
            &fqn,
            "set_parameters",
            "SetParameters",
        )?;
        let mut atomic = server::<ri::SetParametersRequest, ri::SetParametersAtomicallyResponse>(
            ros,
            &fqn,
            "set_parameters_atomically",
            "SetParametersAtomically",
        )?;
        // rclcpp's events profile is volatile, keep last 1000; transient local on top matches
        // those readers too and lets a late transient-local one see the declarations.
        let events_qos = qos().durability(ros2_client::qos::Durability::TransientLocal);
        let events = ros
            .create_publisher::<raw::ParameterEvent>(
                &context.get_parameter_events_topic(),
                Some(events_qos),
            )
            .map_err(|e| format!("cannot create the /parameter_events writer: {e:?}"))?;
        *store.events.lock().unwrap_or_else(|e| e.into_inner()) = Some(events);

        let poll = Poll::new().map_err(|e| format!("cannot create a poll: {e}"))?;
        let registry = poll.registry();
        let register = |source: &mut dyn ros2_client::dds::rustdds::mio1::event::Source,
                        token: usize| {
            registry
                .register(source, Token(token), Interest::READABLE)
                .map_err(|e| format!("cannot watch a parameter service: {e}"))
        };
        register(&mut list, 0)?;
        register(&mut get, 1)?;
        register(&mut types, 2)?;
        register(&mut describe, 3)?;
        register(&mut set, 4)?;
        register(&mut atomic, 5)?;
        let waker = Arc::new(
            Waker::new(registry, STOP).map_err(|e| format!("cannot create a waker: {e}"))?,
        );
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let stop = stop.clone();
            std::thread::Builder::new()
                .name("radar-param-services".into())
                .spawn(move || {
                    let mut poll = poll;
                    let mut events = Events::with_capacity(16);
                    while !stop.load(Ordering::SeqCst) {
                        // The timeout also covers an edge missed while answering.
                        if poll
                            .poll(&mut events, Some(Duration::from_millis(200)))
                            .is_err()
                        {
                            std::thread::sleep(Duration::from_millis(50));
                        }
                        serve(&list, "list_parameters", |r| store.list(&r));
                        serve(&get, "get_parameters", |r| store.get(&r));
                        serve(&types, "get_parameter_types", |r| store.get_types(&r));
                        serve(&describe, "describe_parameters", |r| store.describe(&r));
                        serve(&set, "set_parameters", |r| store.set(r));
                        serve(&atomic, "set_parameters_atomically", |r| {
                            store.set_atomically(r)
                        });
                    }
                })
                .map_err(|e| format!("cannot start the parameter services: {e}"))?
        };
        Ok(Services {
            stop,
            waker,
            thread: Some(thread),
        })
    }
}

impl Drop for Services {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.waker.wake();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The leaves of a serialized parameter struct as dotted names and ROS 2 values (a leaf ROS 2
/// cannot type, e.g. an empty list, is left out).
pub(crate) fn flatten(value: &serde_yaml::Value) -> Vec<(String, ParamValue)> {
    fn walk(prefix: &str, v: &serde_yaml::Value, out: &mut Vec<(String, ParamValue)>) {
        match v {
            serde_yaml::Value::Mapping(m) => {
                for (k, child) in m {
                    let Some(k) = k.as_str() else { continue };
                    let name = if prefix.is_empty() {
                        k.to_owned()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&name, child, out);
                }
            }
            leaf => {
                if let Ok(p) = ParamValue::from_yaml(leaf) {
                    out.push((prefix.to_owned(), p));
                }
            }
        }
    }
    let mut out = Vec::new();
    walk("", value, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> Store {
        let poll = Poll::new().expect("poll");
        let waker = Arc::new(Waker::new(poll.registry(), Token(0)).expect("waker"));
        let s = Store::new("/radar/policy", waker);
        s.declare(vec![
            ("use_sim_time".into(), ParamValue::Bool(false)),
            ("watchdog_timeout_s".into(), ParamValue::Double(0.5)),
            ("group.a".into(), ParamValue::Integer(1)),
            ("group.sub.b".into(), ParamValue::String("x".into())),
        ]);
        s.allow(
            &[("watchdog_timeout_s", ParamValue::Double(0.5))],
            Box::new(|_, v| match v {
                ParamValue::Double(d) if *d > 0.0 => Ok(()),
                _ => Err("watchdog_timeout_s must be > 0".into()),
            }),
        );
        s
    }

    fn set(s: &Store, name: &str, v: ParamValue) -> raw::SetParametersResult {
        let req = ri::SetParametersRequest {
            parameter: vec![parameter(name, &v)],
        };
        s.set(req).results.remove(0)
    }

    #[test]
    fn list_follows_rclcpp_prefixes_and_depth() {
        let s = store();
        let all = s.list(&ri::ListParametersRequest {
            prefixes: vec![],
            depth: 0,
        });
        assert_eq!(all.result.names.len(), 4);
        assert_eq!(all.result.prefixes, ["group", "group.sub"]);
        let top = s.list(&ri::ListParametersRequest {
            prefixes: vec![],
            depth: 1,
        });
        assert_eq!(top.result.names, ["use_sim_time", "watchdog_timeout_s"]);
        let group = s.list(&ri::ListParametersRequest {
            prefixes: vec!["group".into()],
            depth: 1,
        });
        assert_eq!(group.result.names, ["group.a"]);
    }

    #[test]
    fn a_set_is_checked_like_rclcpp_and_reaches_the_node() {
        let s = store();
        let ok = set(&s, "watchdog_timeout_s", ParamValue::Double(0.25));
        assert!(ok.successful, "{}", ok.reason);
        assert_eq!(
            s.take_updates(),
            [("watchdog_timeout_s".to_owned(), ParamValue::Double(0.25))]
        );
        let refused = set(&s, "watchdog_timeout_s", ParamValue::Double(-1.0));
        assert!(!refused.successful);
        assert_eq!(refused.reason, "watchdog_timeout_s must be > 0");
        let typed = set(&s, "watchdog_timeout_s", ParamValue::Integer(1));
        assert_eq!(
            typed.reason,
            "Wrong parameter type, parameter {watchdog_timeout_s} is of type {double}, setting it to {integer} is not allowed."
        );
        let ro = set(&s, "group.a", ParamValue::Integer(2));
        assert_eq!(
            ro.reason,
            "parameter 'group.a' cannot be set because it is read-only"
        );
        let undeclared = set(&s, "nope", ParamValue::Integer(2));
        assert_eq!(
            undeclared.reason,
            "parameter 'nope' cannot be set because it was not declared"
        );
        assert!(s.take_updates().is_empty(), "refused sets change nothing");
        let got = s.get(&ri::GetParametersRequest {
            names: vec!["watchdog_timeout_s".into()],
        });
        assert_eq!(got.values[0].double_value, 0.25);
        let none = s.get(&ri::GetParametersRequest {
            names: vec!["watchdog_timeout_s".into(), "nope".into()],
        });
        assert!(none.values.is_empty(), "an undeclared name: no answer");
    }

    #[test]
    fn an_atomic_set_applies_all_or_nothing() {
        let s = store();
        let req = ri::SetParametersRequest {
            parameter: vec![
                parameter("watchdog_timeout_s", &ParamValue::Double(0.1)),
                parameter("group.a", &ParamValue::Integer(3)),
            ],
        };
        assert!(!s.set_atomically(req).result.successful);
        assert!(s.take_updates().is_empty());
        let d = s.describe(&ri::DescribeParametersRequest {
            names: vec!["watchdog_timeout_s".into(), "group.a".into()],
        });
        assert!(!d.values[0].read_only && d.values[1].read_only);
        assert_eq!(d.values[0].r#type, ParameterType::DOUBLE);
    }

    #[test]
    fn a_parameter_struct_flattens_to_dotted_names() {
        let v: serde_yaml::Value =
            serde_yaml::from_str("a: 1\nb: {c: 2.5, d: [1.0, 2.0]}\ne: []\n").expect("yaml");
        assert_eq!(
            flatten(&v),
            [
                ("a".to_owned(), ParamValue::Integer(1)),
                ("b.c".to_owned(), ParamValue::Double(2.5)),
                ("b.d".to_owned(), ParamValue::DoubleArray(vec![1.0, 2.0])),
            ]
        );
    }
}
