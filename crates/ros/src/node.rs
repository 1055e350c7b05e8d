//! A running softmanip node as rclcpp/rclpy peers see it: `--ros-args`, the DDS context, declared
//! parameters (with descriptions, ranges and read-only flags) served through the six
//! rcl_interfaces parameter services, `/parameter_events` on declaration and change, `/rosout`
//! logging under the ROS logger name, topics resolved through remapping, counted bad input.
//!
//! ros2-client's own `Spinner` is deliberately not run: it creates a `/clock` reader of type
//! `builtin_interfaces/msg/Time` outside any node (a second type on `/clock` that a real
//! `rosgraph_msgs/msg/Clock` publisher does not match, and an endpoint without a node in the
//! graph), and its parameter services describe every parameter as "description missing" and
//! never announce declarations. [`RosNode`] serves parameters itself; discovery waits poll the
//! participant's discovered endpoints ([`RosNode::wait_for_publisher`]).

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, bail, Context as _, Result};
use futures::StreamExt;
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, ListParametersResult, SetParametersAtomicallyResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::ros2::QosProfile;
use ros2_client::rosout::RosoutRaw;
use ros2_client::{
    builtin_interfaces, log::LogLevel, qos::Durability, qos::History, Context, MessageTypeName,
    Name, Node, NodeName, NodeOptions, ParameterValue, Publisher, Server, ServiceMapping,
    ServiceTypeName, Subscription,
};
use serde::{de::DeserializeOwned, Serialize};
use softmanip_msgs::topics::Topic;
use softmanip_msgs::{message_type_name, RosMessage};

use crate::{qos, DdsEnvironment, NodeIdentity, Remappings, RosArgs};

mod declare;
mod services;

pub use declare::{any_value, Check, ParamDecl, ParamRange};
use declare::{coerce, use_sim_time};
use services::{ParameterServers, ParameterTable};

/// Counters of dropped input, by reason, reported in the node's final log line.
#[derive(Default)]
pub struct Counters {
    counts: Mutex<HashMap<String, u64>>,
    total: AtomicU64,
}

impl Counters {
    /// Counts one event and says whether it should be logged (the first ten, then every 100th),
    /// so a flood of bad input cannot flood `/rosout`.
    pub fn bump(&self, reason: &str) -> bool {
        self.total.fetch_add(1, Ordering::Relaxed);
        let mut counts = self.counts.lock().unwrap_or_else(|e| e.into_inner());
        let n = counts.entry(reason.to_owned()).or_default();
        *n += 1;
        *n <= 10 || n.is_multiple_of(100)
    }

    pub fn total(&self) -> u64 {
        self.total.load(Ordering::Relaxed)
    }

    pub fn summary(&self) -> String {
        let counts = self.counts.lock().unwrap_or_else(|e| e.into_inner());
        if counts.is_empty() {
            return "no input dropped".to_owned();
        }
        let mut parts: Vec<String> = counts.iter().map(|(k, v)| format!("{k}: {v}")).collect();
        parts.sort();
        format!("dropped input: {}", parts.join(", "))
    }
}

/// A running node: its ros2-client node, identity, remappings and parameter plumbing.
pub struct RosNode {
    pub node: Node,
    pub identity: NodeIdentity,
    remaps: Remappings,
    pub counters: Arc<Counters>,
    parameters: Arc<ParameterTable>,
    /// The logger name rclcpp gives the node: its namespace and name joined with dots.
    logger: String,
    /// Values accepted through the parameter services since the last [`RosNode::drain_from`].
    changes: mpsc::Receiver<(String, ParameterValue)>,
    /// Refusals of the parameter services, logged by [`RosNode::drain_from`].
    refusals: mpsc::Receiver<String>,
    // Dropped after the node, so RustDDS can say goodbye to its peers.
    context: Context,
}

/// What a node's command line held besides `--ros-args`.
pub struct Started {
    pub node: RosNode,
    pub own_args: Vec<String>,
}

/// rcl's logger name of a node: `/peer/intrinsic_reward` logs as `peer.intrinsic_reward`.
pub fn logger_name(identity: &NodeIdentity) -> String {
    identity
        .namespace()
        .split('/')
        .filter(|s| !s.is_empty())
        .chain([identity.name()])
        .collect::<Vec<_>>()
        .join(".")
}

/// `/parameter_events` as rclcpp publishes it (Reliable, KeepLast 1000), but TransientLocal so a
/// peer that joins after start-up still learns what the node declared.
fn parameter_events_qos() -> QosProfile {
    qos::rclcpp_default()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1000 })
}

impl RosNode {
    /// Parses `--ros-args`, opens DDS, declares `params` (with overrides from params files and
    /// `-p`) and announces them on `/parameter_events`, starts the parameter services on the
    /// current tokio runtime, and logs unknown overrides.
    pub fn start(
        args: &[String],
        default_namespace: &str,
        default_name: &str,
        params: Vec<ParamDecl>,
    ) -> Result<Started> {
        let (own_args, ros) = RosArgs::split(args)?;
        let identity = ros.node_identity(default_namespace, default_name)?;
        let overrides = ros.parameters_for(&identity)?;
        let decls: BTreeMap<String, ParamDecl> = params
            .into_iter()
            .chain([use_sim_time()])
            .map(|p| (p.name.to_owned(), p))
            .collect();
        let mut values: BTreeMap<String, ParameterValue> = decls
            .values()
            .map(|p| (p.name.to_owned(), p.default.clone()))
            .collect();
        let mut startup_warnings = Vec::new();
        for (name, value) in overrides {
            let Some(decl) = decls.get(&name) else {
                startup_warnings.push(format!("ignoring unknown parameter {name:?}"));
                continue;
            };
            let value = coerce(&decl.default, value);
            decl.accept(&value)
                .map_err(|why| anyhow!("parameter {name} {why}"))?;
            values.insert(name, value);
        }

        let context = DdsEnvironment::from_env()?.open_context()?;
        let node_name = NodeName::new(identity.namespace(), identity.name())
            .map_err(|e| anyhow!("node name {}: {e}", identity.fully_qualified()))?;
        let options = NodeOptions::new().enable_rosout(ros.rosout);
        let mut node = context
            .new_node(node_name, options)
            .map_err(|e| anyhow!("creating node {}: {e}", identity.fully_qualified()))?;
        let fqn = identity.fully_qualified();
        let events_topic = node
            .create_topic(
                &Name::new("/", "parameter_events").map_err(|e| anyhow!("{e}"))?,
                MessageTypeName::new("rcl_interfaces", "ParameterEvent"),
                &parameter_events_qos(),
            )
            .map_err(|e| anyhow!("topic /parameter_events: {e}"))?;
        let events = node
            .create_publisher(&events_topic, None)
            .map_err(|e| anyhow!("publisher on /parameter_events: {e}"))?;
        let (change_tx, changes) = mpsc::channel();
        let (refusal_tx, refusals) = mpsc::channel();
        let declared: Vec<raw::Parameter> = values
            .iter()
            .map(|(name, value)| raw::Parameter {
                name: name.clone(),
                value: value.clone().into(),
            })
            .collect();
        let parameters = Arc::new(ParameterTable {
            decls,
            values: Mutex::new(values),
            events,
            node_name: fqn.clone(),
            changes: Mutex::new(change_tx),
            refusals: Mutex::new(refusal_tx),
        });
        // One event for every declaration, as rclpy announces its declared parameters.
        parameters.publish(declared, Vec::new());
        let servers = ParameterServers::create(&mut node, &fqn)?;
        tokio::spawn(servers.serve(parameters.clone()));
        let started = RosNode {
            logger: logger_name(&identity),
            node,
            identity,
            remaps: ros.remappings(),
            counters: Arc::new(Counters::default()),
            parameters,
            changes,
            refusals,
            context,
        };
        for warning in startup_warnings {
            crate::ros_warn!(started, "{warning}");
            started.counters.bump("unknown parameter");
        }
        Ok(Started {
            node: started,
            own_args,
        })
    }

    pub fn name(&self) -> &str {
        self.identity.name()
    }

    /// The logger name on `/rosout` (`ns.node`).
    pub fn logger(&self) -> &str {
        &self.logger
    }

    /// The RustDDS participant, for discovery queries ros2-client does not wrap.
    pub fn participant(&self) -> ros2_client::dds::rustdds::DomainParticipant {
        self.context.domain_participant()
    }

    /// Logs on `/rosout` and, like rclcpp's console output, on stderr, naming `function` and the
    /// caller's file and line as rclcpp does. Call it through the logging macros
    /// ([`ros_info!`](crate::ros_info), [`ros_warn!`](crate::ros_warn),
    /// [`ros_error!`](crate::ros_error)), which pass the enclosing function's name.
    #[track_caller]
    pub fn log_from(&self, level: LogLevel, function: &str, message: &str) {
        let caller = std::panic::Location::caller();
        let label = match level {
            LogLevel::Fatal => "FATAL",
            LogLevel::Error => "ERROR",
            LogLevel::Warn => "WARN",
            LogLevel::Info => "INFO",
            LogLevel::Debug => "DEBUG",
        };
        let now = builtin_interfaces::Time::now();
        eprintln!(
            "[{label}] [{:.6}] [{}]: {message}",
            now.to_nanos() as f64 * 1e-9,
            self.logger
        );
        self.node.rosout_raw(
            now,
            level,
            &self.logger,
            message,
            caller.file(),
            function,
            caller.line(),
        );
    }

    /// Counts dropped input under `reason` and logs it (rate-limited), naming `function` (the
    /// caller's, as [`ros_drop_input!`](crate::ros_drop_input) passes it) and the caller's file
    /// and line.
    #[track_caller]
    pub fn drop_input_from(&self, function: &str, reason: &str, detail: &str) {
        if self.counters.bump(reason) {
            self.log_from(
                LogLevel::Warn,
                function,
                &format!("dropped {reason}: {detail}"),
            );
        }
    }

    /// Parameter values accepted through the services since the last call; refusals are logged
    /// and counted here, naming `function` (the caller's, as [`ros_drain!`](crate::ros_drain)
    /// passes it) and the caller's file and line.
    #[track_caller]
    pub fn drain_from(&self, function: &str) -> Vec<(String, ParameterValue)> {
        while let Ok(why) = self.refusals.try_recv() {
            self.drop_input_from(function, "parameter change", &why);
        }
        let mut out = Vec::new();
        while let Ok((name, value)) = self.changes.try_recv() {
            self.log_from(
                LogLevel::Info,
                function,
                &format!("parameter {name} set to {value:?}"),
            );
            out.push((name, value));
        }
        out
    }

    fn value(&self, name: &str) -> Result<ParameterValue> {
        self.parameters
            .get(name)
            .ok_or_else(|| anyhow!("parameter {name} is not declared"))
    }

    pub fn string(&self, name: &str) -> Result<String> {
        match self.value(name)? {
            ParameterValue::String(s) => Ok(s),
            other => bail!("parameter {name}: expected a string, got {other:?}"),
        }
    }

    pub fn strings(&self, name: &str) -> Result<Vec<String>> {
        match self.value(name)? {
            ParameterValue::StringArray(v) => Ok(v),
            ParameterValue::String(s) if s.is_empty() => Ok(Vec::new()),
            ParameterValue::String(s) => Ok(vec![s]),
            other => bail!("parameter {name}: expected a list of strings, got {other:?}"),
        }
    }

    pub fn int(&self, name: &str) -> Result<i64> {
        match self.value(name)? {
            ParameterValue::Integer(i) => Ok(i),
            other => bail!("parameter {name}: expected an integer, got {other:?}"),
        }
    }

    pub fn uint(&self, name: &str) -> Result<u64> {
        u64::try_from(self.int(name)?).map_err(|_| anyhow!("parameter {name} must be ≥ 0"))
    }

    pub fn double(&self, name: &str) -> Result<f64> {
        match self.value(name)? {
            ParameterValue::Double(x) => Ok(x),
            ParameterValue::Integer(i) => Ok(i as f64),
            other => bail!("parameter {name}: expected a number, got {other:?}"),
        }
    }

    pub fn boolean(&self, name: &str) -> Result<bool> {
        match self.value(name)? {
            ParameterValue::Boolean(b) => Ok(b),
            other => bail!("parameter {name}: expected true or false, got {other:?}"),
        }
    }

    /// The absolute topic name for `relative`, after namespace expansion and remapping.
    pub fn resolve(&self, relative: &str) -> Result<String> {
        Ok(self.remaps.resolve(&self.identity, relative)?)
    }

    /// `relative` inside namespace `ns` (one of several environments), then remapped. An empty
    /// `ns` means the node's own namespace.
    pub fn resolve_in(&self, ns: &str, relative: &str) -> Result<String> {
        if ns.is_empty() {
            return self.resolve(relative);
        }
        let ns = crate::normalize_namespace(ns)?;
        let full = if ns == "/" {
            format!("/{relative}")
        } else {
            format!("{ns}/{relative}")
        };
        Ok(self.remaps.resolve(&self.identity, &full)?)
    }

    pub fn publisher<M: RosMessage + Serialize>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Publisher<M>> {
        self.publisher_named(topic, message_type_name::<M>(), qos)
    }

    pub fn publisher_named<M: Serialize>(
        &mut self,
        topic: &str,
        type_name: MessageTypeName,
        qos: &QosProfile,
    ) -> Result<Publisher<M>> {
        let name = Name::parse(topic).map_err(|e| anyhow!("topic {topic}: {e}"))?;
        let topic_handle = self
            .node
            .create_topic(&name, type_name, qos)
            .map_err(|e| anyhow!("topic {topic}: {e}"))?;
        self.node
            .create_publisher(&topic_handle, None)
            .map_err(|e| anyhow!("publisher on {topic}: {e}"))
    }

    pub fn subscription<M: RosMessage + DeserializeOwned + 'static>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Subscription<M>> {
        let name = Name::parse(topic).map_err(|e| anyhow!("topic {topic}: {e}"))?;
        let topic_handle = self
            .node
            .create_topic(&name, message_type_name::<M>(), qos)
            .map_err(|e| anyhow!("topic {topic}: {e}"))?;
        self.node
            .create_subscription(&topic_handle, None)
            .map_err(|e| anyhow!("subscription on {topic}: {e}"))
    }

    /// A publisher on one of the suite's topics inside namespace `ns` (empty: the node's own),
    /// remapped; the topic fixes the message type.
    pub fn publisher_on<M: RosMessage + Serialize>(
        &mut self,
        ns: &str,
        topic: Topic<M>,
        qos: &QosProfile,
    ) -> Result<Publisher<M>> {
        let name = self.resolve_in(ns, topic.name())?;
        self.publisher(&name, qos)
    }

    /// A subscription to one of the suite's topics inside namespace `ns` (empty: the node's own),
    /// remapped; the topic fixes the message type.
    pub fn subscription_on<M: RosMessage + DeserializeOwned + 'static>(
        &mut self,
        ns: &str,
        topic: Topic<M>,
        qos: &QosProfile,
    ) -> Result<Subscription<M>> {
        let name = self.resolve_in(ns, topic.name())?;
        self.subscription(&name, qos)
    }

    /// Resolves once DDS discovery has found a writer on `topic` (an absolute ROS name) in
    /// another participant or this one.
    pub async fn wait_for_publisher(&self, topic: &str) {
        while self.node.publisher_count(topic) == 0 {
            tokio::time::sleep(DISCOVERY_POLL).await;
        }
    }

    /// How many readers DDS discovery has found on `topic` (an absolute ROS name).
    pub fn subscription_count(&self, topic: &str) -> usize {
        self.node.subscription_count(topic)
    }

    /// Resolves once DDS discovery has found a reader on `topic` (an absolute ROS name).
    pub async fn wait_for_subscription(&self, topic: &str) {
        while self.subscription_count(topic) == 0 {
            tokio::time::sleep(DISCOVERY_POLL).await;
        }
    }
}

/// How often discovery waits look at the participant's discovered endpoints.
const DISCOVERY_POLL: Duration = Duration::from_millis(20);

/// Waits for Ctrl-C or SIGTERM (what `softmanip launch` and process managers send).
pub async fn shutdown_signal() -> Result<()> {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("installing the SIGTERM handler")?;
    tokio::select! {
        r = tokio::signal::ctrl_c() => r.context("waiting for Ctrl-C")?,
        _ = term.recv() => {}
    }
    Ok(())
}

/// How every node of the suite starts and runs (`softmanip node NAME --ros-args ...`): a tokio
/// runtime, the node itself (`--ros-args`, declared parameters and their services, `/rosout`),
/// a refusal of any argument that is not a ROS one, then `serve` until it returns.
pub fn run_node<F, Fut>(args: &[String], name: &str, params: Vec<ParamDecl>, serve: F) -> Result<()>
where
    F: FnOnce(RosNode) -> Fut,
    Fut: std::future::Future<Output = Result<()>>,
{
    runtime()?.block_on(async {
        let started = RosNode::start(args, "/", name, params)?;
        if !started.own_args.is_empty() {
            bail!("{name}: unexpected arguments {:?}", started.own_args);
        }
        serve(started.node).await
    })
}

/// A tokio runtime for one node process. Two workers: the build and test machines have two cores.
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}

/// Reliable writers keep resending for a while; leave them time before the process exits so the
/// last samples reach late readers.
pub async fn linger() {
    tokio::time::sleep(Duration::from_millis(300)).await;
}

/// The nanoseconds since the Unix epoch, for bag log times.
pub fn now_ns() -> u64 {
    builtin_interfaces::Time::now().to_nanos().max(0) as u64
}

/// `MessageTypeName` of `rosgraph_msgs/Clock`.
pub fn clock_type() -> MessageTypeName {
    MessageTypeName::new("rosgraph_msgs", "Clock")
}

/// `rosgraph_msgs/Clock`, published on `/clock` for nodes with `use_sim_time`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Clock {
    pub clock: builtin_interfaces::Time,
}

impl ros2_client::Message for Clock {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logger_names_join_namespace_and_name_with_dots() {
        let name = |ns: &str, n: &str| logger_name(&NodeIdentity::new(ns, n).unwrap());
        assert_eq!(name("/", "recorder"), "recorder");
        assert_eq!(name("/peer", "intrinsic_reward"), "peer.intrinsic_reward");
        assert_eq!(name("/a/b", "sim"), "a.b.sim");
    }

    #[test]
    fn declarations_check_type_range_and_report_descriptors() {
        let lambda = ParamDecl::fixed("lambda_robot", ParameterValue::Double(0.1), "λr")
            .double_range(0.0, 1.0)
            .dynamic();
        assert!(lambda.accept(&ParameterValue::Double(0.5)).is_ok());
        assert!(lambda.accept(&ParameterValue::Double(1.5)).is_err());
        assert!(lambda.accept(&ParameterValue::Double(f64::NAN)).is_err());
        assert!(lambda.accept(&ParameterValue::Integer(1)).is_err());
        let d = lambda.descriptor();
        assert_eq!(d.description, "λr");
        assert!(!d.read_only);
        assert_eq!(d.floating_point_range.len(), 1);
        assert_eq!(d.floating_point_range[0].to_value, 1.0);

        let seed =
            ParamDecl::fixed("seed", ParameterValue::Integer(0), "run seed").int_range(0, i64::MAX);
        assert!(seed.accept(&ParameterValue::Integer(-1)).is_err());
        let d = seed.descriptor();
        assert!(d.read_only, "a fixed parameter is read-only");
        assert_eq!(d.integer_range[0].from_value, 0);
        assert_eq!(
            coerce(&ParameterValue::Double(0.0), ParameterValue::Integer(2)),
            ParameterValue::Double(2.0)
        );
    }
}
