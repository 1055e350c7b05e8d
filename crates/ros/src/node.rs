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

/// Checks a value for one parameter; `Err` says why it is refused.
pub type Check = fn(&ParameterValue) -> Result<(), String>;

/// A numeric range, as DescribeParameters reports it (`ros2 param describe`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamRange {
    Integer { from: i64, to: i64 },
    Double { from: f64, to: f64 },
}

/// One declared parameter: default, check, range, description, and whether it may change while
/// the node runs (a fixed one is read-only, as rclcpp reports a `read_only` descriptor).
#[derive(Clone)]
pub struct ParamDecl {
    pub name: &'static str,
    pub default: ParameterValue,
    pub check: Check,
    pub range: Option<ParamRange>,
    pub constraints: &'static str,
    pub dynamic: bool,
    pub description: &'static str,
}

impl ParamDecl {
    pub fn fixed(name: &'static str, default: ParameterValue, description: &'static str) -> Self {
        ParamDecl {
            name,
            default,
            check: any_value,
            range: None,
            constraints: "",
            dynamic: false,
            description,
        }
    }

    /// A check that no range can express; say it in words with [`ParamDecl::constraints`].
    pub fn checked(mut self, check: Check) -> Self {
        self.check = check;
        self
    }

    /// What `ros2 param describe` shows as additional constraints.
    pub fn constraints(mut self, text: &'static str) -> Self {
        self.constraints = text;
        self
    }

    /// An integer ≥ `from`.
    pub fn at_least_int(self, from: i64) -> Self {
        self.int_range(from, i64::MAX)
    }

    /// A finite number ≥ `from`.
    pub fn at_least(self, from: f64) -> Self {
        self.double_range(from, f64::MAX)
    }

    /// An integer in `from..=to`.
    pub fn int_range(mut self, from: i64, to: i64) -> Self {
        self.range = Some(ParamRange::Integer { from, to });
        self
    }

    /// A finite number in `from..=to`.
    pub fn double_range(mut self, from: f64, to: f64) -> Self {
        self.range = Some(ParamRange::Double { from, to });
        self
    }

    pub fn dynamic(mut self) -> Self {
        self.dynamic = true;
        self
    }

    /// Type, range and custom check, in that order; `Err` says why a value is refused.
    fn accept(&self, value: &ParameterValue) -> Result<(), String> {
        if !same_kind(&self.default, value) {
            return Err(format!(
                "expected a value like {:?}, got {value:?}",
                self.default
            ));
        }
        match (self.range, value) {
            (Some(ParamRange::Integer { from, to }), ParameterValue::Integer(i))
                if !(from..=to).contains(i) =>
            {
                return Err(format!("must be an integer in [{from}, {to}], got {i}"));
            }
            (Some(ParamRange::Double { from, to }), ParameterValue::Double(x))
                if !(x.is_finite() && (from..=to).contains(x)) =>
            {
                return Err(format!("must be a number in [{from}, {to}], got {x}"));
            }
            _ => {}
        }
        (self.check)(value)
    }

    fn descriptor(&self) -> raw::ParameterDescriptor {
        let (integer_range, floating_point_range) = match self.range {
            Some(ParamRange::Integer { from, to }) => (
                vec![raw::IntegerRange {
                    from_value: from,
                    to_value: to,
                    step: 0,
                }],
                vec![],
            ),
            Some(ParamRange::Double { from, to }) => (
                vec![],
                vec![raw::FloatingPointRange {
                    from_value: from,
                    to_value: to,
                    step: 0.0,
                }],
            ),
            None => (vec![], vec![]),
        };
        raw::ParameterDescriptor {
            name: self.name.to_owned(),
            r#type: ParameterValue::to_parameter_type_raw(&self.default),
            description: self.description.to_owned(),
            additional_constraints: self.constraints.to_owned(),
            read_only: !self.dynamic,
            dynamic_typing: false,
            floating_point_range,
            integer_range,
        }
    }
}

pub fn any_value(_: &ParameterValue) -> Result<(), String> {
    Ok(())
}

fn same_kind(a: &ParameterValue, b: &ParameterValue) -> bool {
    std::mem::discriminant(a) == std::mem::discriminant(b)
}

/// rcl reads `-p x:=1` as an integer; a double parameter accepts it as a double.
fn coerce(declared: &ParameterValue, value: ParameterValue) -> ParameterValue {
    match (declared, value) {
        (ParameterValue::Double(_), ParameterValue::Integer(i)) => ParameterValue::Double(i as f64),
        (ParameterValue::DoubleArray(_), ParameterValue::IntegerArray(v)) => {
            ParameterValue::DoubleArray(v.into_iter().map(|i| i as f64).collect())
        }
        (_, value) => value,
    }
}

/// rclcpp and rclpy declare `use_sim_time` on every node; tools expect to find it.
fn use_sim_time() -> ParamDecl {
    ParamDecl::fixed(
        "use_sim_time",
        ParameterValue::Boolean(false),
        "accepted for compatibility; softmanip nodes pair messages by step index, not by /clock",
    )
    .dynamic()
}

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

/// The declared parameters, their current values, and what the services report back to the
/// node's main task.
struct ParameterTable {
    decls: BTreeMap<String, ParamDecl>,
    values: Mutex<BTreeMap<String, ParameterValue>>,
    events: Publisher<raw::ParameterEvent>,
    node_name: String,
    changes: Mutex<mpsc::Sender<(String, ParameterValue)>>,
    refusals: Mutex<mpsc::Sender<String>>,
}

impl ParameterTable {
    fn get(&self, name: &str) -> Option<ParameterValue> {
        self.values
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(name)
            .cloned()
    }

    fn check(&self, name: &str, value: ParameterValue) -> Result<ParameterValue, String> {
        let Some(decl) = self.decls.get(name) else {
            return Err(format!("parameter {name:?} is not declared"));
        };
        let value = coerce(&decl.default, value);
        if !decl.dynamic {
            return Err(format!(
                "parameter {name} is read-only: it cannot change while the node runs"
            ));
        }
        decl.accept(&value)
            .map_err(|why| format!("parameter {name} {why}"))?;
        Ok(value)
    }

    fn publish(&self, new: Vec<raw::Parameter>, changed: Vec<raw::Parameter>) {
        let event = raw::ParameterEvent {
            stamp: builtin_interfaces::Time::now(),
            node: self.node_name.clone(),
            new_parameters: new,
            changed_parameters: changed,
            deleted_parameters: Vec::new(),
        };
        // A lost event is not worth failing a parameter change for; the value is set.
        let _ = self.events.publish(event);
    }

    /// Validates every value first, then applies all of them and announces them in one event.
    fn set_all(&self, params: Vec<raw::Parameter>) -> Vec<Result<(), String>> {
        let checked: Vec<Result<(String, ParameterValue), String>> = params
            .into_iter()
            .map(|p| {
                let value = ParameterValue::from(p.value);
                self.check(&p.name, value).map(|v| (p.name, v))
            })
            .collect();
        let mut changed = Vec::new();
        let mut results = Vec::with_capacity(checked.len());
        for item in checked {
            match item {
                Ok((name, value)) => {
                    self.values
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .insert(name.clone(), value.clone());
                    changed.push(raw::Parameter {
                        name: name.clone(),
                        value: value.clone().into(),
                    });
                    if let Ok(tx) = self.changes.lock() {
                        let _ = tx.send((name, value));
                    }
                    results.push(Ok(()));
                }
                Err(why) => {
                    if let Ok(tx) = self.refusals.lock() {
                        let _ = tx.send(why.clone());
                    }
                    results.push(Err(why));
                }
            }
        }
        if !changed.is_empty() {
            self.publish(Vec::new(), changed);
        }
        results
    }

    /// rclcpp's ListParameters: names under the prefixes, at most `depth` levels deep (0 = all).
    fn list(&self, request: &ListParametersRequest) -> ListParametersResult {
        let within =
            |s: &str| request.depth == 0 || (s.matches('.').count() as u64) < request.depth;
        let mut result = ListParametersResult {
            names: Vec::new(),
            prefixes: Vec::new(),
        };
        for name in self.decls.keys() {
            let listed = if request.prefixes.is_empty() {
                within(name)
            } else {
                request.prefixes.iter().any(|prefix| {
                    name == prefix
                        || name
                            .strip_prefix(prefix.as_str())
                            .and_then(|rest| rest.strip_prefix('.'))
                            .is_some_and(|rest| within(&format!(".{rest}")))
                })
            };
            if listed {
                result.names.push(name.clone());
                if let Some((prefix, _)) = name.rsplit_once('.') {
                    if !result.prefixes.iter().any(|p| p == prefix) {
                        result.prefixes.push(prefix.to_owned());
                    }
                }
            }
        }
        result
    }
}

type ServerOf<Req, Resp> = Server<Req, Resp>;

/// The six rcl_interfaces parameter services of one node.
struct ParameterServers {
    get: ServerOf<GetParametersRequest, GetParametersResponse>,
    get_types: ServerOf<GetParameterTypesRequest, GetParameterTypesResponse>,
    set: ServerOf<SetParametersRequest, SetParametersResponse>,
    set_atomically: ServerOf<SetParametersRequest, SetParametersAtomicallyResponse>,
    list: ServerOf<ListParametersRequest, ListParametersResponse>,
    describe: ServerOf<DescribeParametersRequest, DescribeParametersResponse>,
}

impl ParameterServers {
    fn create(node: &mut Node, fqn: &str) -> Result<Self> {
        // rclcpp's services QoS: Reliable, Volatile, KeepLast(10).
        let qos = qos::rclcpp_default();
        // ros2-client's services put the request id in the RTPS inline QoS, the way rmw_fastrtps
        // (ROS 2's default middleware) does.
        let mapping = ServiceMapping::Enhanced;
        macro_rules! server {
            ($service:literal, $type:literal) => {
                node.create_server(
                    mapping,
                    &Name::new(fqn, $service).map_err(|e| anyhow!("service name: {e}"))?,
                    &ServiceTypeName::new("rcl_interfaces", $type),
                    qos.clone(),
                    qos.clone(),
                )
                .map_err(|e| anyhow!("creating the {} service: {e}", $service))?
            };
        }
        Ok(ParameterServers {
            get: server!("get_parameters", "GetParameters"),
            get_types: server!("get_parameter_types", "GetParameterTypes"),
            set: server!("set_parameters", "SetParameters"),
            set_atomically: server!("set_parameters_atomically", "SetParametersAtomically"),
            list: server!("list_parameters", "ListParameters"),
            describe: server!("describe_parameters", "DescribeParameters"),
        })
    }

    /// Answers requests until the node's tasks are dropped.
    async fn serve(self, table: Arc<ParameterTable>) {
        let mut get = self.get.receive_request_stream();
        let mut get_types = self.get_types.receive_request_stream();
        let mut set = self.set.receive_request_stream();
        let mut set_atomically = self.set_atomically.receive_request_stream();
        let mut list = self.list.receive_request_stream();
        let mut describe = self.describe.receive_request_stream();
        // A failed reply only loses that reply; the caller times out and may ask again.
        loop {
            futures::select! {
                request = get.select_next_some() => if let Ok((id, request)) = request {
                    let values = request.names.iter()
                        .map(|n| table.get(n).unwrap_or(ParameterValue::NotSet).into())
                        .collect();
                    let _ = self.get.async_send_response(id, GetParametersResponse { values }).await;
                },
                request = get_types.select_next_some() => if let Ok((id, request)) = request {
                    let values = request.names.iter()
                        .map(|n| ParameterValue::to_parameter_type_raw(&table.get(n).unwrap_or(ParameterValue::NotSet)))
                        .collect();
                    let _ = self.get_types.async_send_response(id, GetParameterTypesResponse { values }).await;
                },
                request = set.select_next_some() => if let Ok((id, request)) = request {
                    // Each parameter on its own, as rclcpp's set_parameters does.
                    let results = request.parameter.into_iter()
                        .map(|p| table.set_all(vec![p]).remove(0).into())
                        .collect();
                    let _ = self.set.async_send_response(id, SetParametersResponse { results }).await;
                },
                request = set_atomically.select_next_some() => if let Ok((id, request)) = request {
                    let result = atomically(&table, request.parameter).into();
                    let _ = self.set_atomically.async_send_response(id, SetParametersAtomicallyResponse { result }).await;
                },
                request = list.select_next_some() => if let Ok((id, request)) = request {
                    let result = table.list(&request);
                    let _ = self.list.async_send_response(id, ListParametersResponse { result }).await;
                },
                request = describe.select_next_some() => if let Ok((id, request)) = request {
                    let values = request.names.iter().map(|n| match table.decls.get(n) {
                        Some(decl) => decl.descriptor(),
                        None => raw::ParameterDescriptor {
                            name: n.clone(), r#type: 0, description: String::new(),
                            additional_constraints: String::new(), read_only: false,
                            dynamic_typing: false, floating_point_range: vec![], integer_range: vec![],
                        },
                    }).collect();
                    let _ = self.describe.async_send_response(id, DescribeParametersResponse { values }).await;
                },
            }
        }
    }
}

/// All or nothing: every value is checked before any is set.
fn atomically(table: &ParameterTable, params: Vec<raw::Parameter>) -> Result<(), String> {
    for p in &params {
        table.check(&p.name, ParameterValue::from(p.value.clone()))?;
    }
    match table.set_all(params).into_iter().find_map(Result::err) {
        Some(why) => Err(why),
        None => Ok(()),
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
