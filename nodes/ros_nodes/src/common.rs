//! What every node does the same way: `--ros-args`, the DDS context, declared parameters with
//! checks, `/rosout` logging, topics resolved through remapping, counted bad input, shutdown.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, bail, Context as _, Result};
use serde::{de::DeserializeOwned, Serialize};
use softmanip_msgs::{message_type_name, RosMessage};
use softmanip_ros::ros2_client::ros2::QosProfile;
use softmanip_ros::ros2_client::rosout::RosoutRaw;
use softmanip_ros::ros2_client::{
    builtin_interfaces, log::LogLevel, Context, MessageTypeName, Name, Node, NodeName, NodeOptions,
    ParameterValue, Publisher, Subscription,
};
use softmanip_ros::{DdsEnvironment, NodeIdentity, Remappings, RosArgs};

/// Checks a value for one parameter; `Err` says why it is refused.
pub type Check = fn(&ParameterValue) -> Result<(), String>;

/// One declared parameter: its default, its check, and whether it may change while running.
pub struct ParamDecl {
    pub name: &'static str,
    pub default: ParameterValue,
    pub check: Check,
    pub dynamic: bool,
    pub description: &'static str,
}

impl ParamDecl {
    pub fn fixed(name: &'static str, default: ParameterValue, description: &'static str) -> Self {
        ParamDecl {
            name,
            default,
            check: any_value,
            dynamic: false,
            description,
        }
    }

    pub fn checked(mut self, check: Check) -> Self {
        self.check = check;
        self
    }

    pub fn dynamic(mut self) -> Self {
        self.dynamic = true;
        self
    }
}

pub fn any_value(_: &ParameterValue) -> Result<(), String> {
    Ok(())
}

pub fn non_negative_int(value: &ParameterValue) -> Result<(), String> {
    match value {
        ParameterValue::Integer(i) if *i >= 0 => Ok(()),
        other => Err(format!("must be an integer ≥ 0, got {other:?}")),
    }
}

pub fn positive_int(value: &ParameterValue) -> Result<(), String> {
    match value {
        ParameterValue::Integer(i) if *i > 0 => Ok(()),
        other => Err(format!("must be an integer > 0, got {other:?}")),
    }
}

pub fn non_negative_double(value: &ParameterValue) -> Result<(), String> {
    match value {
        ParameterValue::Double(x) if x.is_finite() && *x >= 0.0 => Ok(()),
        other => Err(format!("must be a finite number ≥ 0, got {other:?}")),
    }
}

/// λ weights of the decomposed bonus: the paper uses convex weights, so each lies in [0, 1].
pub fn unit_interval(value: &ParameterValue) -> Result<(), String> {
    match value {
        ParameterValue::Double(x) if (0.0..=1.0).contains(x) => Ok(()),
        other => Err(format!("must be a number in [0, 1], got {other:?}")),
    }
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
    /// Values accepted through the parameter services since the last [`RosNode::drain`].
    changes: mpsc::Receiver<(String, ParameterValue)>,
    /// Refusals of the parameter validator, logged by [`RosNode::drain`].
    refusals: mpsc::Receiver<String>,
    // Dropped after the node, so RustDDS can say goodbye to its peers.
    _context: Context,
}

/// What a node's command line held besides `--ros-args`.
pub struct Started {
    pub node: RosNode,
    pub own_args: Vec<String>,
}

impl RosNode {
    /// Parses `--ros-args`, opens DDS, declares `params` (with overrides from params files and
    /// `-p`), starts the spinner on the current tokio runtime, and logs unknown overrides.
    pub fn start(
        args: &[String],
        default_namespace: &str,
        default_name: &str,
        params: Vec<ParamDecl>,
    ) -> Result<Started> {
        let (own_args, ros) = RosArgs::split(args)?;
        let identity = ros.node_identity(default_namespace, default_name)?;
        let overrides = ros.parameters_for(&identity)?;
        let mut values: Vec<(String, ParameterValue)> = params
            .iter()
            .map(|p| (p.name.to_owned(), p.default.clone()))
            .collect();
        let mut startup_warnings = Vec::new();
        for (name, value) in overrides {
            if name == "use_sim_time" {
                continue;
            }
            let Some(decl) = params.iter().find(|p| p.name == name) else {
                startup_warnings.push(format!("ignoring unknown parameter {name:?}"));
                continue;
            };
            let value = coerce(&decl.default, value);
            if !same_kind(&decl.default, &value) {
                bail!(
                    "parameter {name}: expected a value like {:?}, got {value:?}",
                    decl.default
                );
            }
            (decl.check)(&value).map_err(|why| anyhow!("parameter {name} {why}"))?;
            if let Some(slot) = values.iter_mut().find(|(n, _)| *n == name) {
                slot.1 = value;
            }
        }

        let rules: Arc<HashMap<String, (ParameterValue, Check, bool)>> = Arc::new(
            params
                .iter()
                .map(|p| (p.name.to_owned(), (p.default.clone(), p.check, p.dynamic)))
                .collect(),
        );
        let (refusal_tx, refusals) = mpsc::channel();
        let refusal_tx = Mutex::new(refusal_tx);
        let validator_rules = rules.clone();
        // ros2-client validates the declarations too; those were checked above.
        let declared = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let declaring = declared.clone();
        let validator = move |name: &str, value: &ParameterValue| -> Result<(), String> {
            if !declaring.load(Ordering::Acquire) {
                return Ok(());
            }
            let verdict = match validator_rules.get(name) {
                _ if name == "use_sim_time" => Ok(()),
                None => Err(format!("unknown parameter {name:?}")),
                Some((declared, check, dynamic)) => {
                    let value = coerce(declared, value.clone());
                    if !same_kind(declared, &value) {
                        Err(format!(
                            "parameter {name}: expected a value like {declared:?}, got {value:?}"
                        ))
                    } else if !dynamic {
                        Err(format!(
                            "parameter {name} cannot change while the node runs"
                        ))
                    } else {
                        check(&value).map_err(|why| format!("parameter {name} {why}"))
                    }
                }
            };
            if let Err(why) = &verdict {
                if let Ok(tx) = refusal_tx.lock() {
                    let _ = tx.send(why.clone());
                }
            }
            verdict
        };
        let (change_tx, changes) = mpsc::channel();
        let change_tx = Mutex::new(change_tx);
        let set_action = move |name: &str, value: &ParameterValue| -> Result<(), String> {
            if let Ok(tx) = change_tx.lock() {
                let _ = tx.send((name.to_owned(), value.clone()));
            }
            Ok(())
        };
        let mut options = NodeOptions::new()
            .enable_rosout(ros.rosout)
            .start_parameter_services(true)
            .parameter_validator(Box::new(validator))
            .parameter_set_action(Box::new(set_action));
        for (name, value) in &values {
            options = options.declare_parameter(name, value.clone());
        }

        let context = DdsEnvironment::from_env()?.open_context()?;
        let node_name = NodeName::new(identity.namespace(), identity.name())
            .map_err(|e| anyhow!("node name {}: {e:?}", identity.fully_qualified()))?;
        let mut node = context
            .new_node(node_name, options)
            .map_err(|e| anyhow!("creating node {}: {e}", identity.fully_qualified()))?;
        declared.store(true, Ordering::Release);
        let spinner = node
            .spinner()
            .map_err(|e| anyhow!("starting the spinner: {e:?}"))?;
        tokio::spawn(spinner.spin());
        let started = RosNode {
            node,
            identity,
            remaps: ros.remappings(),
            counters: Arc::new(Counters::default()),
            changes,
            refusals,
            _context: context,
        };
        for warning in startup_warnings {
            started.warn(&warning);
            started.counters.bump("unknown parameter");
        }
        // The set action also fires for the declarations; those are not changes.
        while started.changes.try_recv().is_ok() {}
        Ok(Started {
            node: started,
            own_args,
        })
    }

    pub fn name(&self) -> &str {
        self.identity.name()
    }

    /// The RustDDS participant, for discovery queries ros2-client does not wrap.
    pub fn participant(&self) -> softmanip_ros::ros2_client::dds::rustdds::DomainParticipant {
        self._context.domain_participant()
    }

    /// Logs on `/rosout` and, like rclcpp's console output, on stderr.
    pub fn log(&self, level: LogLevel, message: &str) {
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
            self.identity.name()
        );
        self.node.rosout_raw(
            now,
            level,
            self.identity.name(),
            message,
            file!(),
            "",
            line!(),
        );
    }

    pub fn info(&self, message: &str) {
        self.log(LogLevel::Info, message);
    }

    pub fn warn(&self, message: &str) {
        self.log(LogLevel::Warn, message);
    }

    pub fn error(&self, message: &str) {
        self.log(LogLevel::Error, message);
    }

    /// Counts dropped input under `reason` and logs it (rate-limited).
    pub fn drop_input(&self, reason: &str, detail: &str) {
        if self.counters.bump(reason) {
            self.warn(&format!("dropped {reason}: {detail}"));
        }
    }

    /// Parameter values accepted through the services since the last call; refusals are logged
    /// and counted here.
    pub fn drain(&self) -> Vec<(String, ParameterValue)> {
        while let Ok(why) = self.refusals.try_recv() {
            self.drop_input("parameter change", &why);
        }
        let mut out = Vec::new();
        while let Ok((name, value)) = self.changes.try_recv() {
            self.info(&format!("parameter {name} set to {value:?}"));
            out.push((name, value));
        }
        out
    }

    fn value(&self, name: &str) -> Result<ParameterValue> {
        self.node
            .get_parameter(name)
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
        let ns = softmanip_ros::normalize_namespace(ns)?;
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
        let name = Name::parse(topic).map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        let topic_handle = self
            .node
            .create_topic(&name, type_name, qos)
            .map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        self.node
            .create_publisher(&topic_handle, None)
            .map_err(|e| anyhow!("publisher on {topic}: {e:?}"))
    }

    pub fn subscription<M: RosMessage + DeserializeOwned + 'static>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Subscription<M>> {
        let name = Name::parse(topic).map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        let topic_handle = self
            .node
            .create_topic(&name, message_type_name::<M>(), qos)
            .map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        self.node
            .create_subscription(&topic_handle, None)
            .map_err(|e| anyhow!("subscription on {topic}: {e:?}"))
    }
}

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

/// The longest wait a duration flag accepts: one day. Longer is a typo, and `Duration` panics on
/// seconds beyond about 1.8e19.
pub const MAX_FLAG_SECONDS: f64 = 86_400.0;

/// clap parser for flags in seconds (`--wait-s`, `--grace-s`): a finite number in
/// [0, [`MAX_FLAG_SECONDS`]].
pub fn parse_seconds(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if !value.is_finite() || !(0.0..=MAX_FLAG_SECONDS).contains(&value) {
        return Err(format!(
            "{text} s is out of range: give a number of seconds from 0 to {MAX_FLAG_SECONDS}"
        ));
    }
    Ok(value)
}

/// clap parser for a speed factor (`--rate`): finite and positive.
pub fn parse_rate(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if !value.is_finite() || value <= 0.0 {
        return Err(format!("{text} is not a positive finite speed factor"));
    }
    Ok(value)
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

/// Publishes a burst in slices of `per_ms` samples per millisecond: RustDDS loses unpaced
/// bursts even when Reliable (see docs/ros2-interop.md).
pub struct BurstPacer {
    per_ms: usize,
    sent: usize,
}

impl BurstPacer {
    pub fn new(per_ms: usize) -> Self {
        BurstPacer {
            per_ms: per_ms.max(1),
            sent: 0,
        }
    }

    pub async fn tick(&mut self) {
        self.sent += 1;
        if self.sent.is_multiple_of(self.per_ms) {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    }

    pub fn tick_blocking(&mut self) {
        self.sent += 1;
        if self.sent.is_multiple_of(self.per_ms) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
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

impl softmanip_ros::ros2_client::Message for Clock {}
