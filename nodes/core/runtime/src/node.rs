//! The node: one DDS participant, one ROS 2 node on it, typed publishers and subscriptions,
//! waiting, parameters, time and shutdown.

use std::collections::HashMap;
use std::marker::PhantomData;
use std::net::{IpAddr, Ipv4Addr};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use radar_msgs::RosMessage;
use radar_msgs::builtin_interfaces::Time;
use radar_msgs::rosgraph_msgs::Clock;
use radar_msgs::topics::{self, Qos, Topic};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Registry, Token, Waker};
use ros2_client::dds::rustdds::{self, DomainParticipantBuilder};
use ros2_client::{Context, MessageTypeName, Name, NodeName, ReadError};
use serde::de::DeserializeOwned;

use crate::args::RosArgs;
use crate::env::{DdsEnv, DiscoveryRange};
use crate::error::RuntimeError;
use crate::logging::{self, LogConfig};
use crate::names::{self, NodeIdentity};
use crate::params::{NodeParams, ParamValue};
use crate::shutdown;
use radar_security::env::{Resolution, SecurityEnv};

const WAKER: Token = Token(usize::MAX);
/// Malformed samples logged one by one per subscription; after that, every 1000th.
const MALFORMED_LOGGED: u64 = 10;

static NODE_IDS: AtomicU64 = AtomicU64::new(1);

/// How a node is built: its built-in name and namespace (both remappable with
/// `__node:=`/`__ns:=`), where argv and the environment come from, and what the process-wide
/// parts (signal handlers, logger) do.
#[derive(Debug, Clone)]
pub struct NodeOptions {
    name: String,
    namespace: String,
    argv: Option<Vec<String>>,
    env: Option<Vec<(String, String)>>,
    handle_signals: bool,
    parameter_services: bool,
}

impl NodeOptions {
    /// A node called `name` in the root namespace `/`, reading `std::env::args()` and the
    /// process environment, handling SIGINT/SIGTERM/SIGHUP.
    pub fn new(name: &str) -> Self {
        Self {
            name: name.to_owned(),
            namespace: "/".to_owned(),
            argv: None,
            env: None,
            handle_signals: true,
            parameter_services: true,
        }
    }

    /// A node called `name` on the loopback interface of DDS domain `domain`
    /// (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`), with no command-line arguments, that
    /// leaves the process's signals alone and serves no parameters: tests and tools that run
    /// nodes inside a process that is not a node.
    pub fn loopback(name: &str, domain: &str) -> Self {
        Self::new(name)
            .args([name])
            .env([
                ("ROS_DOMAIN_ID", domain),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
            ])
            .handle_signals(false)
            .parameter_services(false)
    }

    /// The built-in namespace (default `/`; RADAR's nodes use `/radar`).
    #[must_use]
    pub fn namespace(mut self, namespace: &str) -> Self {
        self.namespace = namespace.to_owned();
        self
    }

    /// Uses `argv` (program name first) instead of `std::env::args()`.
    #[must_use]
    pub fn args<I, S>(mut self, argv: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        self.argv = Some(argv.into_iter().map(Into::into).collect());
        self
    }

    /// Reads `ROS_*` variables from `vars` instead of the process environment (a variable
    /// missing from `vars` is unset).
    #[must_use]
    pub fn env<I, K, V>(mut self, vars: I) -> Self
    where
        I: IntoIterator<Item = (K, V)>,
        K: Into<String>,
        V: Into<String>,
    {
        self.env = Some(
            vars.into_iter()
                .map(|(k, v)| (k.into(), v.into()))
                .collect(),
        );
        self
    }

    /// Whether to install the process-wide signal handlers (default true; tests that build
    /// several nodes in one process may turn it off).
    #[must_use]
    pub fn handle_signals(mut self, on: bool) -> Self {
        self.handle_signals = on;
        self
    }

    /// Whether the node serves ROS 2's parameter services and `/parameter_events` (default
    /// on; command-line tools that only listen may turn them off).
    #[must_use]
    pub fn parameter_services(mut self, on: bool) -> Self {
        self.parameter_services = on;
        self
    }

    /// Parses the arguments and environment, resolves the parameters, installs the logger and
    /// signal handlers and creates the DDS participant and the node.
    pub fn build(self) -> Result<Node, RuntimeError> {
        Node::build(self)
    }
}

/// The result of [`Node::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// Something arrived on one of the node's subscriptions (take from them until `None`).
    Ready,
    /// The timeout passed.
    Timeout,
    /// Shutdown was requested (signal, [`shutdown::request`] or [`Node::stop`]).
    Shutdown,
}

#[derive(Debug)]
struct Waiter {
    poll: Mutex<Poll>,
    stopped: AtomicBool,
}

impl Waiter {
    fn stopped(&self) -> bool {
        self.stopped.load(Ordering::SeqCst) || shutdown::requested()
    }

    /// Blocks until an event, the timeout or shutdown.
    fn wait(&self, timeout: Duration) -> Result<WaitOutcome, RuntimeError> {
        if self.stopped() {
            return Ok(WaitOutcome::Shutdown);
        }
        let mut events = Events::with_capacity(64);
        let result = match self.poll.lock() {
            Ok(mut poll) => poll.poll(&mut events, Some(timeout)),
            Err(poisoned) => poisoned.into_inner().poll(&mut events, Some(timeout)),
        };
        match result {
            Ok(()) => {}
            // A signal interrupted the wait: look at the flag.
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(RuntimeError::Dds(format!("waiting for samples: {e}"))),
        }
        if self.stopped() {
            Ok(WaitOutcome::Shutdown)
        } else if events.iter().any(|e| e.token() != WAKER) {
            Ok(WaitOutcome::Ready)
        } else {
            Ok(WaitOutcome::Timeout)
        }
    }
}

/// A ROS 2 node on its own DDS participant.
///
/// Create it with [`NodeOptions::build`] (or let [`crate::run`] do it). Dropping it removes
/// the node from `ros_discovery_info` and closes the participant.
pub struct Node {
    // Field order is drop order: the status thread and readers before the ROS node, the node
    // before its context.
    graph: crate::graph::Graph,
    clock: Option<SimClock>,
    /// The parameter services' thread (stopped before the ROS node goes).
    _param_services: Option<crate::param_server::Services>,
    param_store: Arc<crate::param_server::Store>,
    ros: ros2_client::Node,
    context: Context,
    id: u64,
    identity: NodeIdentity,
    original_name: String,
    /// The built-in namespace (before `__ns`): its topics are relative to the node's.
    original_namespace: String,
    args: RosArgs,
    params: NodeParams,
    env: DdsEnv,
    /// The DDS Security enclave, when the participant is secured.
    enclave: Option<String>,
    use_sim_time: bool,
    waiter: Arc<Waiter>,
    registry: Registry,
    waker: Arc<Waker>,
    next_token: usize,
    topics: HashMap<String, (&'static str, rustdds::Topic)>,
    malformed: Arc<AtomicU64>,
    qos_overrides: Vec<crate::qos::QosOverride>,
}

impl std::fmt::Debug for Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Node")
            .field("name", &self.identity.fully_qualified_name())
            .field("domain_id", &self.env.domain_id)
            .field("discovery", &self.env.range)
            .field("enclave", &self.enclave)
            .field("use_sim_time", &self.use_sim_time)
            .finish_non_exhaustive()
    }
}

struct SimClock {
    subscription: Subscription<Clock>,
    latest: Mutex<Time>,
}

fn participant(
    env: &DdsEnv,
    security: &Resolution,
) -> Result<rustdds::DomainParticipant, RuntimeError> {
    let loopback = [IpAddr::V4(Ipv4Addr::LOCALHOST)];
    let mut builder = DomainParticipantBuilder::new(env.domain_id);
    if let Resolution::Secure { dir, .. } = security {
        // rmw_dds_common's file names in the enclave directory; keys are not encrypted (as
        // `ros2 security` writes them).
        builder = builder.builtin_security(
            rustdds::DomainParticipantSecurityConfigFiles::with_ros_default_names(
                dir,
                String::new(),
            ),
        );
    }
    let builder = match env.range {
        DiscoveryRange::Subnet => builder,
        DiscoveryRange::Localhost => builder.with_only_networks(loopback),
        DiscoveryRange::Off => builder
            .with_only_networks(loopback)
            .same_host_loopback(false),
    };
    builder.build().map_err(|e| {
        let secure = match security {
            Resolution::Secure { enclave, dir } => {
                format!(", enclave {enclave} in {}", dir.display())
            }
            _ => String::new(),
        };
        RuntimeError::Dds(format!(
            "cannot create the participant (domain {}, discovery {}{secure}): {e}",
            env.domain_id, env.range
        ))
    })
}

fn message_type_name<M: RosMessage>() -> MessageTypeName {
    let (package, name) = M::TYPE_NAME
        .split_once("/msg/")
        .expect("internal bug: radar-msgs type names are `pkg/msg/Type`");
    MessageTypeName::new(package, name)
}

impl Node {
    fn build(options: NodeOptions) -> Result<Self, RuntimeError> {
        // A default logger first, so that errors below are reported like everything else.
        logging::init(LogConfig::new(&options.name, &[]));
        let argv = options.argv.unwrap_or_else(|| std::env::args().collect());
        let args = RosArgs::parse(&argv)?;
        let identity = names::remap_node_identity(&args.remaps, &options.name, &options.namespace)?;
        let mut log_config = LogConfig::new(&identity.logger_name(), &args.log_levels);
        log_config.console = args.stdout_logs.unwrap_or(true);
        log_config.rosout = args.rosout_logs.unwrap_or(true);
        let rosout = log_config.rosout;
        logging::init(log_config);

        let env = match &options.env {
            Some(vars) => {
                DdsEnv::from_lookup(|k| vars.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone()))?
            }
            None => DdsEnv::from_process()?,
        };
        let static_peers = match &options.env {
            Some(vars) => vars
                .iter()
                .find(|(n, _)| n == "ROS_STATIC_PEERS")
                .map(|(_, v)| v.clone()),
            None => std::env::var("ROS_STATIC_PEERS").ok(),
        };
        if static_peers.is_some_and(|v| !v.is_empty()) {
            log::warn!("ROS_STATIC_PEERS is set but not supported; it is ignored");
        }
        let security = match &options.env {
            Some(vars) => SecurityEnv::from_lookup(|k| {
                vars.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone())
            })?,
            None => SecurityEnv::from_process()?,
        };
        let security = security.resolve(args.enclave.as_deref())?;
        let enclave = match &security {
            Resolution::Off => None,
            Resolution::Secure { enclave, dir } => {
                log::debug!("DDS Security: enclave {enclave} ({})", dir.display());
                Some(enclave.clone())
            }
            Resolution::Unsecured { reason } => {
                log::warn!(
                    "ROS_SECURITY_STRATEGY=Permissive: running WITHOUT DDS Security: {reason}"
                );
                None
            }
        };
        let fqn = identity.fully_qualified_name();
        let params = NodeParams::resolve(&args.params, &fqn)?;
        let use_sim_time = params.use_sim_time()?;
        let qos_overrides = crate::qos::overrides(&params)?;
        if options.handle_signals {
            shutdown::install_signal_handlers().map_err(RuntimeError::Other)?;
            shutdown::watch_parent_pipe();
        }

        let participant = participant(&env, &security)?;
        let graph = crate::graph::Graph::start(&participant)
            .map_err(|e| RuntimeError::Dds(format!("cannot watch DDS status events: {e}")))?;
        let context = Context::from_domain_participant(participant)
            .map_err(|e| RuntimeError::Dds(format!("cannot create the ROS context: {e}")))?;
        let node_name = NodeName::new(identity.namespace(), identity.name())
            .map_err(|e| RuntimeError::Dds(format!("node name {fqn}: {e}")))?;
        let ros = context
            .new_node(
                node_name,
                ros2_client::NodeOptions::new()
                    .enable_rosout(rosout)
                    .start_parameter_services(false),
            )
            .map_err(|e| RuntimeError::Dds(format!("cannot create node {fqn}: {e}")))?;

        let poll =
            Poll::new().map_err(|e| RuntimeError::Dds(format!("cannot create a poll: {e}")))?;
        let registry = poll
            .registry()
            .try_clone()
            .map_err(|e| RuntimeError::Dds(format!("cannot clone the poll registry: {e}")))?;
        let waker = Arc::new(
            Waker::new(&registry, WAKER)
                .map_err(|e| RuntimeError::Dds(format!("cannot create a waker: {e}")))?,
        );
        shutdown::register_waker(&waker);
        let id = NODE_IDS.fetch_add(1, Ordering::SeqCst);
        if rosout {
            logging::attach_rosout(id, ros.logging_handle());
        }
        let param_store = Arc::new(crate::param_server::Store::new(&fqn, waker.clone()));
        let mut declared = vec![(
            "use_sim_time".to_owned(),
            crate::params::ParamValue::Bool(use_sim_time),
        )];
        declared.extend(
            params
                .values()
                .iter()
                .filter(|(k, _)| k.starts_with("qos_overrides."))
                .map(|(k, p)| (k.clone(), p.value.clone())),
        );
        param_store.declare(declared);
        let mut ros = ros;
        let param_services = if options.parameter_services {
            Some(
                crate::param_server::Services::start(&mut ros, &context, param_store.clone())
                    .map_err(RuntimeError::Dds)?,
            )
        } else {
            None
        };
        let mut node = Self {
            graph,
            clock: None,
            _param_services: param_services,
            param_store,
            ros,
            context,
            id,
            identity,
            original_name: options.name,
            original_namespace: options.namespace,
            args,
            params,
            env,
            enclave,
            use_sim_time,
            waiter: Arc::new(Waiter {
                poll: Mutex::new(poll),
                stopped: AtomicBool::new(false),
            }),
            registry,
            waker,
            next_token: 0,
            topics: HashMap::new(),
            malformed: Arc::new(AtomicU64::new(0)),
            qos_overrides,
        };
        if use_sim_time {
            let subscription =
                node.subscription_inner(topics::CLOCK.name(), topics::CLOCK_READER_QOS, false)?;
            node.clock = Some(SimClock {
                subscription,
                latest: Mutex::new(Time::default()),
            });
        }
        log::debug!(
            "node {fqn} up: domain {}, discovery {}, use_sim_time {use_sim_time}",
            node.env.domain_id,
            node.env.range
        );
        Ok(node)
    }

    /// The DDS Security enclave the node's participant is secured with (`/radar/sim`), or
    /// `None` when it runs without security.
    pub fn enclave(&self) -> Option<&str> {
        self.enclave.as_deref()
    }

    /// The node name after remapping, e.g. `echo`.
    pub fn name(&self) -> &str {
        self.identity.name()
    }

    /// The namespace after remapping, e.g. `/radar`.
    pub fn namespace(&self) -> &str {
        self.identity.namespace()
    }

    /// The fully qualified name, e.g. `/radar/echo`.
    pub fn fully_qualified_name(&self) -> String {
        self.identity.fully_qualified_name()
    }

    /// The name and namespace.
    pub fn identity(&self) -> &NodeIdentity {
        &self.identity
    }

    /// The DDS domain (`ROS_DOMAIN_ID`).
    pub fn domain_id(&self) -> u16 {
        self.env.domain_id
    }

    /// The discovery range (`ROS_AUTOMATIC_DISCOVERY_RANGE`).
    pub fn discovery_range(&self) -> DiscoveryRange {
        self.env.range
    }

    /// argv\[0\] and the program's own arguments (everything outside `--ros-args` sections),
    /// ready for `clap::Parser::try_parse_from`.
    pub fn program_args(&self) -> &[String] {
        &self.args.program
    }

    /// The whole parsed command line.
    pub fn ros_args(&self) -> &RosArgs {
        &self.args
    }

    /// The node's resolved parameters (`-p`, `--params-file`).
    pub fn parameters(&self) -> &NodeParams {
        &self.params
    }

    /// The parameters read into `T` and validated ([`NodeParams::parse`]). Every key of `T`
    /// is then declared with its effective value (defaults included), read-only, so
    /// `ros2 param list/get/describe` show the node's whole configuration.
    pub fn params<T>(&self) -> Result<T, RuntimeError>
    where
        T: DeserializeOwned + serde::Serialize + radar_params::Validate,
    {
        let parsed: T = self.params.parse()?;
        match serde_yaml::to_value(&parsed) {
            Ok(v) => self.param_store.declare(crate::param_server::flatten(&v)),
            Err(e) => log::warn!("cannot declare the node's parameters: {e}"),
        }
        Ok(parsed)
    }

    /// Lets `ros2 param set` change `keys` while the node runs, each declared with the given
    /// value and type. `check(name, value)` runs on every request: `Err(reason)` refuses it
    /// and the reason is the client's answer. Accepted values are queued for
    /// [`Node::take_parameter_updates`] and wake [`Node::wait`].
    pub fn allow_parameter_updates<F>(&self, keys: &[(&str, ParamValue)], check: F)
    where
        F: Fn(&str, &ParamValue) -> Result<(), String> + Send + Sync + 'static,
    {
        self.param_store.allow(keys, Box::new(check));
    }

    /// The run-time parameter updates accepted since the last call, in order.
    pub fn take_parameter_updates(&self) -> Vec<(String, ParamValue)> {
        self.param_store.take_updates()
    }

    /// True when `use_sim_time` is set: [`Node::now`] follows `/clock`.
    pub fn use_sim_time(&self) -> bool {
        self.use_sim_time
    }

    /// The ROS time: the latest `/clock` (zero before the first) with `use_sim_time`, the
    /// system clock otherwise.
    pub fn now(&self) -> Time {
        match &self.clock {
            Some(clock) => {
                let mut latest = match clock.latest.lock() {
                    Ok(l) => l,
                    Err(p) => p.into_inner(),
                };
                while let Some(c) = clock.subscription.take() {
                    *latest = c.clock;
                }
                latest.clone()
            }
            None => Time::now(),
        }
    }

    /// The fully qualified DDS-side name of `topic` for this node: a topic of the node's
    /// built-in namespace taken relative to its namespace ([`names::graph_relative`]: a graph
    /// node moved with `__ns:=/car1` publishes `/radar/state` as `/car1/state`), expanded
    /// (`~`, `{node}`, relative names) and remapped by `-r` rules.
    pub fn resolve_topic_name(&self, topic: &str) -> Result<String, RuntimeError> {
        Ok(names::resolve_topic_name(
            &self.args.remaps,
            &self.identity,
            &self.original_name,
            names::graph_relative(&self.original_namespace, topic),
        )?)
    }

    /// `qos` after the node's `qos_overrides` for `endpoint` on `resolved` (logged when one
    /// applies).
    fn overridden(&self, resolved: &str, endpoint: crate::qos::Endpoint, qos: Qos) -> Qos {
        let q = crate::qos::apply(&self.qos_overrides, resolved, endpoint, qos);
        if q != qos {
            log::info!("{resolved}: {endpoint:?} QoS {qos:?} overridden to {q:?} (qos_overrides)");
        }
        q
    }

    fn dds_topic<M: RosMessage>(
        &mut self,
        resolved: &str,
        qos: Qos,
    ) -> Result<rustdds::Topic, RuntimeError> {
        if let Some((type_name, topic)) = self.topics.get(resolved) {
            if *type_name != M::TYPE_NAME {
                return Err(RuntimeError::Dds(format!(
                    "topic {resolved} is already used with type {type_name}, not {}",
                    M::TYPE_NAME
                )));
            }
            return Ok(topic.clone());
        }
        let name = Name::parse(resolved)
            .map_err(|e| RuntimeError::Dds(format!("topic name {resolved}: {e}")))?;
        let topic = self
            .ros
            .create_topic(
                &name,
                message_type_name::<M>(),
                &crate::qos::to_profile(qos),
            )
            .map_err(|e| RuntimeError::Dds(format!("cannot create topic {resolved}: {e}")))?;
        self.topics
            .insert(resolved.to_owned(), (M::TYPE_NAME, topic.clone()));
        Ok(topic)
    }

    /// A publisher on a RADAR topic, with the topic's QoS.
    pub fn publisher<M: RosMessage>(
        &mut self,
        topic: Topic<M>,
    ) -> Result<Publisher<M>, RuntimeError> {
        self.publisher_on(topic.name(), topic.qos())
    }

    /// A publisher on any topic name (expanded and remapped) with an explicit QoS.
    pub fn publisher_on<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: Qos,
    ) -> Result<Publisher<M>, RuntimeError> {
        let resolved = self.resolve_topic_name(topic)?;
        let qos = self.overridden(&resolved, crate::qos::Endpoint::Publisher, qos);
        let dds_topic = self.dds_topic::<M>(&resolved, qos)?;
        let inner = self
            .ros
            .create_publisher::<CdrBody>(&dds_topic, Some(crate::qos::to_profile(qos)))
            .map_err(|e| {
                RuntimeError::Dds(format!("cannot create a publisher on {resolved}: {e}"))
            })?;
        log::debug!("publishing {} on {resolved}", M::TYPE_NAME);
        self.graph.shared.name(inner.guid(), &resolved);
        Ok(Publisher {
            inner,
            graph: Arc::clone(&self.graph.shared),
            topic: resolved,
            published: AtomicU64::new(0),
            message: PhantomData,
        })
    }

    /// A subscription to a RADAR topic, with the topic's QoS; it wakes [`Node::wait`].
    pub fn subscription<M: RosMessage + 'static>(
        &mut self,
        topic: Topic<M>,
    ) -> Result<Subscription<M>, RuntimeError> {
        self.subscription_on(topic.name(), topic.qos())
    }

    /// A subscription to any topic name (expanded and remapped) with an explicit QoS.
    pub fn subscription_on<M: RosMessage + 'static>(
        &mut self,
        topic: &str,
        qos: Qos,
    ) -> Result<Subscription<M>, RuntimeError> {
        self.subscription_inner(topic, qos, true)
    }

    fn subscription_inner<M: RosMessage + 'static>(
        &mut self,
        topic: &str,
        qos: Qos,
        wakes: bool,
    ) -> Result<Subscription<M>, RuntimeError> {
        let resolved = self.resolve_topic_name(topic)?;
        let qos = self.overridden(&resolved, crate::qos::Endpoint::Subscription, qos);
        let dds_topic = self.dds_topic::<M>(&resolved, qos)?;
        let mut inner = self
            .ros
            .create_subscription::<M>(&dds_topic, Some(crate::qos::to_profile(qos)))
            .map_err(|e| {
                RuntimeError::Dds(format!("cannot create a subscription to {resolved}: {e}"))
            })?;
        if wakes {
            let token = Token(self.next_token);
            self.next_token += 1;
            self.registry
                .register(&mut inner, token, Interest::READABLE)
                .map_err(|e| RuntimeError::Dds(format!("cannot watch {resolved}: {e}")))?;
        }
        log::debug!("subscribed to {resolved} ({})", M::TYPE_NAME);
        self.graph.shared.name(inner.guid(), &resolved);
        Ok(Subscription {
            inner,
            graph: Arc::clone(&self.graph.shared),
            topic: resolved,
            waiter: Arc::clone(&self.waiter),
            received: AtomicU64::new(0),
            malformed: AtomicU64::new(0),
            node_malformed: Arc::clone(&self.malformed),
        })
    }

    /// Blocks until a sample arrives on one of the node's subscriptions, `timeout` passes or
    /// shutdown is requested. Then take from the subscriptions until they return `None`.
    pub fn wait(&self, timeout: Duration) -> Result<WaitOutcome, RuntimeError> {
        self.waiter.wait(timeout)
    }

    /// False once shutdown was requested (signal, [`shutdown::request`], [`Node::stop`]).
    pub fn ok(&self) -> bool {
        !self.waiter.stopped()
    }

    /// Asks this node's loop to stop: [`Node::ok`] turns false and waits return
    /// [`WaitOutcome::Shutdown`].
    pub fn stop(&self) {
        self.waiter.stopped.store(true, Ordering::SeqCst);
        let _ = self.waker.wake();
    }

    /// Malformed samples skipped so far, over all subscriptions.
    pub fn malformed_count(&self) -> u64 {
        self.malformed.load(Ordering::SeqCst)
    }

    /// The ros2-client context (escape hatch; the participant's GUID, discovered topics).
    pub fn context(&self) -> &Context {
        &self.context
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        logging::detach_rosout(self.id);
    }
}

/// A CDR payload after its 4-byte encapsulation header. Serialized as a tuple of bytes, which
/// ros2-client's CDR serializer writes verbatim (no length, no padding) after the `CDR_LE`
/// header it adds itself: the sample on the wire is exactly `to_cdr()`.
struct CdrBody(Vec<u8>);

impl serde::Serialize for CdrBody {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple as _;
        let mut tuple = serializer.serialize_tuple(self.0.len())?;
        for byte in &self.0 {
            tuple.serialize_element(byte)?;
        }
        tuple.end()
    }
}

/// The CDR little-endian encapsulation header `00 01` (options `00 00`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Publishes `M` on one topic. Samples are exactly `M::to_cdr()`.
pub struct Publisher<M> {
    inner: ros2_client::Publisher<CdrBody>,
    graph: Arc<crate::graph::Shared>,
    topic: String,
    published: AtomicU64,
    message: PhantomData<fn(M)>,
}

impl<M> std::fmt::Debug for Publisher<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("topic", &self.topic)
            .field("published", &self.published.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

impl<M: RosMessage> Publisher<M> {
    /// Publishes one message.
    pub fn publish(&self, message: &M) -> Result<(), RuntimeError> {
        self.publish_raw(&message.to_cdr())
    }

    /// Publishes a raw CDR sample: the 4-byte header (`00 01` little endian, the only
    /// encoding this writer sends; the options bytes are sent as `00 00`) and the payload,
    /// which is not checked. For tests and tools.
    pub fn publish_raw(&self, cdr: &[u8]) -> Result<(), RuntimeError> {
        if cdr.len() < 4 || cdr[..2] != CDR_LE_HEADER[..2] {
            return Err(RuntimeError::Publish {
                topic: self.topic.clone(),
                reason: "a raw sample must start with the CDR_LE header 00 01 00 00".into(),
            });
        }
        self.inner
            .publish(CdrBody(cdr[4..].to_vec()))
            .map_err(|e| RuntimeError::Publish {
                topic: self.topic.clone(),
                reason: e.to_string(),
            })?;
        self.published.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    /// The resolved topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Samples published so far.
    pub fn published_count(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }

    /// Remote subscriptions (in other participants) matched with this publisher now.
    pub fn subscription_count(&self) -> usize {
        self.graph.subscriptions_of(self.inner.guid())
    }

    /// Waits until at least `n` remote subscriptions are matched (true), or `timeout` passes or
    /// shutdown is requested (false). With volatile QoS, samples published before a
    /// subscription matched never reach it.
    pub fn wait_for_subscriptions(&self, n: usize, timeout: Duration) -> bool {
        let guid = self.inner.guid();
        self.graph
            .wait_until(n, timeout, |s| s.subscriptions_of(guid))
    }
}

/// A received sample and what DDS says about it.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<M> {
    /// The message.
    pub message: M,
    /// When the publisher wrote it (ns since the epoch), if it said.
    pub source_timestamp_ns: Option<i64>,
    /// When it arrived here (ns since the epoch), if known.
    pub received_timestamp_ns: Option<i64>,
    /// The writer's sequence number.
    pub sequence_number: i64,
    /// The writer's GUID (16 bytes, as rmw's `gid`): which publisher sent it.
    pub publisher_gid: [u8; 16],
}

/// Receives `M` from one topic. Malformed samples are logged (with the topic), counted and
/// skipped.
pub struct Subscription<M> {
    inner: ros2_client::Subscription<M>,
    graph: Arc<crate::graph::Shared>,
    topic: String,
    waiter: Arc<Waiter>,
    received: AtomicU64,
    malformed: AtomicU64,
    node_malformed: Arc<AtomicU64>,
}

impl<M> std::fmt::Debug for Subscription<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscription")
            .field("topic", &self.topic)
            .field("received", &self.received.load(Ordering::Relaxed))
            .field("malformed", &self.malformed.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

impl<M: RosMessage + 'static> Subscription<M> {
    /// The next sample, if one is waiting; never blocks.
    pub fn take(&self) -> Option<M> {
        self.take_received().map(|r| r.message)
    }

    /// The next sample with its metadata, if one is waiting; never blocks.
    pub fn take_received(&self) -> Option<Received<M>> {
        // Each failed decode advances the reader, so this loop ends; the bound only guards
        // against a reader error that does not.
        for _ in 0..1024 {
            match self.inner.take() {
                Ok(Some((message, info))) => {
                    self.received.fetch_add(1, Ordering::Relaxed);
                    return Some(Received {
                        message,
                        source_timestamp_ns: info.source_timestamp().map(|t| t.to_nanos()),
                        received_timestamp_ns: info.received_timestamp().map(|t| t.to_nanos()),
                        sequence_number: info.sequence_number(),
                        publisher_gid: info.publisher_gid().to_bytes16(),
                    });
                }
                Ok(None) => return None,
                Err(ReadError::Deserialization { reason }) => {
                    let n = self.malformed.fetch_add(1, Ordering::Relaxed) + 1;
                    self.node_malformed.fetch_add(1, Ordering::Relaxed);
                    if n <= MALFORMED_LOGGED || n.is_multiple_of(1000) {
                        log::warn!(
                            "{}: skipped malformed sample #{n} (not a valid {}): {reason}",
                            self.topic,
                            M::TYPE_NAME
                        );
                    }
                }
                Err(e) => {
                    log::warn!("{}: read error: {e}", self.topic);
                    return None;
                }
            }
        }
        None
    }

    /// The next sample, waiting up to `timeout`; `None` on timeout or shutdown.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<M> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(m) = self.take() {
                return Some(m);
            }
            let now = Instant::now();
            if now >= deadline || self.waiter.stopped() {
                return None;
            }
            match self.waiter.wait(deadline - now) {
                Ok(WaitOutcome::Shutdown) => return None,
                Ok(_) => {}
                Err(e) => {
                    log::error!("{}: {e}", self.topic);
                    return None;
                }
            }
        }
    }

    /// The resolved topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Samples received so far.
    pub fn received_count(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }

    /// Malformed samples skipped so far.
    pub fn malformed_count(&self) -> u64 {
        self.malformed.load(Ordering::Relaxed)
    }

    /// Remote publishers (in other participants) matched with this subscription now.
    pub fn publisher_count(&self) -> usize {
        self.graph.publishers_of(self.inner.guid())
    }

    /// Waits until at least `n` remote publishers are matched (true), or `timeout` passes or
    /// shutdown is requested (false).
    pub fn wait_for_publishers(&self, n: usize, timeout: Duration) -> bool {
        let guid = self.inner.guid();
        self.graph.wait_until(n, timeout, |s| s.publishers_of(guid))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use byteorder::LittleEndian;
    use proptest::prelude::*;
    use radar_msgs::{
        Command, EpisodeSummary, Observation, Perturbation, PlantState, SafetyStatus, TrainingStats,
    };

    #[test]
    fn cdr_body_is_written_verbatim() {
        for body in [vec![], vec![1u8], vec![1, 2, 3, 4, 5, 6, 7]] {
            let out = cdr_encoding::to_vec::<_, LittleEndian>(&CdrBody(body.clone())).unwrap();
            assert_eq!(out, body);
        }
    }

    #[test]
    fn dds_type_names() {
        fn check<M: RosMessage>() {
            assert_eq!(message_type_name::<M>().dds_msg_type(), M::DDS_TYPE_NAME);
        }
        check::<Observation>();
        check::<Command>();
        check::<Perturbation>();
        check::<PlantState>();
        check::<SafetyStatus>();
        check::<EpisodeSummary>();
        check::<TrainingStats>();
        check::<Clock>();
    }

    /// The receive path decodes with RustDDS's serde CDR codec: it must read `to_cdr()` back
    /// exactly, and its own encoding of our types is byte-identical too.
    fn wire_compatible<M: RosMessage>(message: &M) -> Result<(), TestCaseError> {
        let cdr = message.to_cdr();
        prop_assert_eq!(&cdr[..4], &CDR_LE_HEADER[..]);
        let serde_bytes = cdr_encoding::to_vec::<M, LittleEndian>(message).unwrap();
        prop_assert_eq!(&serde_bytes[..], &cdr[4..]);
        let (back, used) = cdr_encoding::from_bytes::<M, LittleEndian>(&cdr[4..]).unwrap();
        prop_assert_eq!(used, cdr.len() - 4);
        prop_assert_eq!(back.to_cdr(), cdr);
        Ok(())
    }

    proptest! {
        #[test]
        fn serde_codec_matches_to_cdr(
            obs in any::<Observation>(),
            cmd in any::<Command>(),
            pert in any::<Perturbation>(),
            state in any::<PlantState>(),
            status in any::<SafetyStatus>(),
            summary in any::<EpisodeSummary>(),
            stats in any::<TrainingStats>(),
            clock in any::<Clock>(),
        ) {
            wire_compatible(&obs)?;
            wire_compatible(&cmd)?;
            wire_compatible(&pert)?;
            wire_compatible(&state)?;
            wire_compatible(&status)?;
            wire_compatible(&summary)?;
            wire_compatible(&stats)?;
            wire_compatible(&clock)?;
        }

        #[test]
        fn serde_codec_never_panics_on_garbage(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
            let _ = cdr_encoding::from_bytes::<Observation, LittleEndian>(&bytes);
            let _ = cdr_encoding::from_bytes::<Perturbation, LittleEndian>(&bytes);
            let _ = cdr_encoding::from_bytes::<SafetyStatus, byteorder::BigEndian>(&bytes);
        }

        #[test]
        fn serde_codec_never_panics_on_damaged_samples(
            obs in any::<Observation>(),
            cut in any::<proptest::sample::Index>(),
            flip in any::<proptest::sample::Index>(),
            byte in any::<u8>(),
        ) {
            let mut cdr = obs.to_cdr().split_off(4);
            if !cdr.is_empty() {
                let i = flip.index(cdr.len());
                cdr[i] = byte;
                cdr.truncate(cut.index(cdr.len() + 1));
            }
            let _ = cdr_encoding::from_bytes::<Observation, LittleEndian>(&cdr);
        }
    }
}
