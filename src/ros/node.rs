//! The skeleton every tiltcal node runs on, written once: start-up from the
//! command line and environment into typed settings, the participant and
//! node, topics and servers under resolved names, logging to stderr and
//! /rosout, and the three arms each loop shares: shutdown, parameter
//! services and the 1 Hz diagnostics.

use super::args::{ArgsError, LogLevel, RosArgs, RosEnv};
use super::dds::{self, DdsError, ParameterServices};
use super::msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue, Time};
use super::params::{
    self, Configurable, NodeParams, ParamAnswer, ParamCall, ParamError, ParamTable,
};
use futures::{FutureExt, StreamExt};
use ros2_client::log::LogLevel as RosLevel;
use ros2_client::{
    Message, MessageTypeName, Node, Publisher, QosProfile, RmwRequestId, Server, ServiceMapping,
    Subscription, rosout,
};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why a node could not start or had to stop.
#[derive(Debug, Error)]
pub enum NodeError {
    #[error(transparent)]
    Args(#[from] ArgsError),
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    Dds(#[from] DdsError),
    #[error("SIGTERM handler: {0}")]
    Signal(std::io::Error),
    /// A start-up error of the node's own (a file, a key).
    #[error("{0}")]
    Start(String),
}

impl NodeError {
    /// ROS 2 tools' exit codes: 2 for a bad command line, 1 for the rest.
    pub fn exit_code(&self) -> i32 {
        match self {
            NodeError::Args(_) | NodeError::Param(_) => 2,
            _ => 1,
        }
    }
}

/// What `--help` says beyond the parameter table.
pub struct NodeHelp {
    pub name: &'static str,
    /// What the node does and which names it uses.
    pub summary: &'static str,
}

impl NodeHelp {
    pub fn text<S: NodeParams>(&self, table: &ParamTable<S>) -> String {
        let pad = " ".repeat(self.name.len() + 8);
        format!(
            "{}\n\nUsage: {} --ros-args [-p name:=value]... [--params-file FILE]\n{pad}[-r from:=to]... [-r __ns:=/ns] [-r __node:=name]\n{pad}[--log-level debug|info|warn|error|fatal]\n\n{}\
             (see params/{}.yaml, every key commented)\n\n\
             Environment: ROS_DOMAIN_ID; RMW_IMPLEMENTATION (rmw_fastrtps_cpp, the default,\n\
             or rmw_cyclonedds_cpp) picks the service wire format; DDS stays on 127.0.0.1\n\
             unless ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (or ROS_LOCALHOST_ONLY=0).\n\
             Exit codes: 0 clean stop, 1 a start-up error (file, key), 2 a bad command line.",
            self.summary,
            self.name,
            table.help(),
            self.name
        )
    }
}

/// The resolved start-up of a node: names, DDS environment, settings.
pub struct Startup<S> {
    pub args: RosArgs,
    pub env: RosEnv,
    pub settings: S,
}

impl<S: NodeParams> Startup<S> {
    /// From arguments (without the program name), an environment and a file
    /// reader: pure, so the command line is tested without a process.
    pub fn parse(
        node: &str,
        args: &[String],
        env: impl Fn(&str) -> Option<String>,
        read: impl Fn(&str) -> std::io::Result<String>,
        table: &ParamTable<S>,
    ) -> Result<Self, NodeError> {
        let args = RosArgs::parse(args, node, read)?;
        let env = RosEnv::from_env(env)?;
        let settings = table.settings(&args.params)?;
        Ok(Self {
            args,
            env,
            settings,
        })
    }

    /// The process's own; `--help` prints the help and exits 0, a bad
    /// command line prints the reason and exits 2, as ROS 2 tools do.
    pub fn from_process(help: &NodeHelp, table: &ParamTable<S>) -> Self {
        let args: Vec<String> = std::env::args().skip(1).collect();
        if args.iter().any(|a| a == "--help" || a == "-h") {
            println!("{}", help.text(table));
            std::process::exit(0);
        }
        // A params file is bounded like a plan, in size and in nesting.
        let read = |p: &str| {
            use crate::io::limits;
            let text = limits::read_bounded(std::path::Path::new(p), limits::MAX_PLAN_BYTES)
                .map_err(std::io::Error::other)?;
            limits::check_yaml(&text, limits::MAX_PLAN_BYTES).map_err(std::io::Error::other)?;
            Ok(text)
        };
        Self::parse(help.name, &args, |k| std::env::var(k).ok(), read, table).unwrap_or_else(|e| {
            eprintln!("{}: error: {e}", help.name);
            eprintln!("{}: see {} --help", help.name, help.name);
            std::process::exit(e.exit_code())
        })
    }
}

/// Runs a node's main future on a single-threaded runtime inside a
/// `LocalSet`, and exits the process: 0 once it has finished, the error's
/// code if it fails.
pub fn run_or_exit(node: &str, main: impl std::future::Future<Output = Result<(), NodeError>>) {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("tokio runtime");
    let local = tokio::task::LocalSet::new();
    // Through `std::process::exit` as `leave`'s deadline does, which Rust
    // serialises; a return from main would race it in libc's `exit`.
    match local.block_on(&runtime, main) {
        Ok(()) => {
            drop(local);
            drop(runtime);
            std::process::exit(0)
        }
        Err(e) => {
            eprintln!("{node}: error: {e}");
            std::process::exit(e.exit_code());
        }
    }
}

/// Resolves on Ctrl-C or SIGTERM, with which of the two it was.
pub fn shutdown_signal() -> std::io::Result<impl std::future::Future<Output = &'static str>> {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    Ok(async move {
        tokio::select! {
            _ = tokio::signal::ctrl_c() => "interrupted",
            _ = term.recv() => "terminated",
        }
    })
}

/// Wall-clock time as a message stamp.
pub fn now_stamp() -> Time {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    Time::from_nanos(d.as_nanos() as i64)
}

/// A running node: its participant, names, logger, parameter services and
/// diagnostics publisher. Keep it alive as long as the node.
pub struct NodeBase {
    _context: ros2_client::Context,
    pub node: Node,
    pub args: RosArgs,
    pub mapping: ServiceMapping,
    /// Fully qualified node name, for logs and diagnostics.
    pub name: String,
    min_level: LogLevel,
    params: ParameterServices,
    diagnostics: Publisher<DiagnosticArray>,
    started: Instant,
    /// Participants seen with a node of our full name.
    twins: std::cell::RefCell<std::collections::BTreeSet<String>>,
}

/// One of the arms every node's loop shares.
pub enum BaseEvent {
    /// Ctrl-C or SIGTERM, with which.
    Stop(&'static str),
    Param(RmwRequestId, ParamCall),
    /// Time to publish the node's status.
    Diagnostics,
}

/// The shared arms' sources, borrowed from the node.
pub struct BaseEvents<'a> {
    base: &'a NodeBase,
    shutdown: futures::future::Fuse<futures::future::LocalBoxFuture<'static, &'static str>>,
    params: futures::stream::Fuse<futures::stream::LocalBoxStream<'a, (RmwRequestId, ParamCall)>>,
    tick: tokio::time::Interval,
    /// Other participants' ROS 2 nodes, to notice one with our own name.
    peers: futures::stream::Fuse<futures::stream::LocalBoxStream<'static, ros2_client::NodeEvent>>,
}

impl BaseEvents<'_> {
    pub async fn next(&mut self) -> BaseEvent {
        loop {
            futures::select! {
                why = &mut self.shutdown => return BaseEvent::Stop(why),
                (id, call) = self.params.select_next_some() => return BaseEvent::Param(id, call),
                _ = self.tick.tick().fuse() => return BaseEvent::Diagnostics,
                event = self.peers.select_next_some() => {
                    if let ros2_client::NodeEvent::ParticipantEntities(info) = event {
                        self.base.note_peer(&info);
                    }
                }
            }
        }
    }
}

impl NodeBase {
    /// The participant and the node with every parameter declared and its
    /// spinner running (inside a tokio `LocalSet`), and our own parameter
    /// services (ros2-client's serve only the Fast DDS mapping).
    pub fn start<S: NodeParams>(
        startup: &Startup<S>,
        table: &ParamTable<S>,
    ) -> Result<Self, NodeError> {
        let context = dds::context(&startup.env)?;
        let mut options = ros2_client::NodeOptions::new()
            .enable_rosout(true)
            .start_parameter_services(false);
        for (name, value) in table.values(&startup.settings) {
            options = options.declare_parameter(name, params::to_ros(&value));
        }
        let mut node = dds::spinning_node(&context, dds::node_name(&startup.args)?, options)?;
        let name = startup.args.fully_qualified_node_name();
        let mapping = dds::service_mapping(&startup.env);
        let params = ParameterServices::new(&mut node, &name, mapping)?;
        Ok(Self {
            _context: context,
            diagnostics: Self::diagnostics_publisher(&mut node, &startup.args)?,
            node,
            args: startup.args.clone(),
            mapping,
            name,
            min_level: startup.args.log_level,
            params,
            started: Instant::now(),
            twins: Default::default(),
        })
    }

    fn diagnostics_publisher(
        node: &mut Node,
        args: &RosArgs,
    ) -> Result<Publisher<DiagnosticArray>, NodeError> {
        // Remaps apply to it as to every other name.
        let resolved = args.resolve("/diagnostics");
        let topic = node
            .create_topic(
                &dds::name(&resolved)?,
                MessageTypeName::new("diagnostic_msgs", "DiagnosticArray"),
                &dds::qos(true, 10, false),
            )
            .map_err(|source| DdsError::Create {
                what: "topic /diagnostics".into(),
                source,
            })?;
        Ok(node
            .create_publisher(&topic, None)
            .map_err(|source| DdsError::Create {
                what: "publisher /diagnostics".into(),
                source,
            })?)
    }

    /// Seconds since the node started: the clock the pure parts are given.
    pub fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn topic(
        &mut self,
        name: &str,
        pkg: &str,
        ty: &str,
        qos: &QosProfile,
    ) -> Result<(String, ros2_client::dds::rustdds::Topic), NodeError> {
        let resolved = self.args.resolve(name);
        let topic = self
            .node
            .create_topic(&dds::name(&resolved)?, MessageTypeName::new(pkg, ty), qos)
            .map_err(|source| DdsError::Create {
                what: format!("topic {resolved}"),
                source,
            })?;
        Ok((resolved, topic))
    }

    /// A subscription to `name` (resolved against namespace and remaps).
    pub fn subscription<M: Message + 'static>(
        &mut self,
        name: &str,
        (pkg, ty): (&str, &str),
        qos: QosProfile,
    ) -> Result<Subscription<M>, NodeError> {
        let (resolved, topic) = self.topic(name, pkg, ty, &qos)?;
        Ok(self
            .node
            .create_subscription(&topic, Some(qos))
            .map_err(|source| DdsError::Create {
                what: format!("subscription {resolved}"),
                source,
            })?)
    }

    /// A publisher on `name` (resolved against namespace and remaps).
    pub fn publisher<M: Message + 'static>(
        &mut self,
        name: &str,
        (pkg, ty): (&str, &str),
        qos: QosProfile,
    ) -> Result<Publisher<M>, NodeError> {
        let (resolved, topic) = self.topic(name, pkg, ty, &qos)?;
        Ok(self
            .node
            .create_publisher(&topic, Some(qos))
            .map_err(|source| DdsError::Create {
                what: format!("publisher {resolved}"),
                source,
            })?)
    }

    /// A server for `name` (`~/` names are private to the node).
    pub fn server<Req, Resp>(
        &mut self,
        name: &str,
        ty: (&str, &str),
    ) -> Result<Server<Req, Resp>, NodeError>
    where
        Req: Message + Clone + 'static,
        Resp: Message + 'static,
    {
        let resolved = self.args.resolve(name);
        Ok(dds::server(&mut self.node, self.mapping, &resolved, ty)?)
    }

    /// The shared arms: shutdown, parameter requests, the diagnostics tick.
    pub fn events(&self) -> Result<BaseEvents<'_>, NodeError> {
        let shutdown = shutdown_signal().map_err(NodeError::Signal)?;
        let peers = match self.node.status_receiver() {
            Some(r) => r.boxed_local(),
            None => futures::stream::empty().boxed_local(),
        };
        Ok(BaseEvents {
            base: self,
            shutdown: shutdown.boxed_local().fuse(),
            params: self.params.requests().fuse(),
            tick: tokio::time::interval(Duration::from_secs(1)),
            peers: peers.fuse(),
        })
    }

    /// Another participant announces its ROS 2 nodes: one with our full name
    /// answers the same topics and services, so it is logged (once per
    /// participant) and shown in diagnostics.
    fn note_peer(&self, info: &ros2_client::entities_info::ParticipantEntitiesInfo) {
        use rustdds::RTPSEntity;
        let own = ros2_client::Gid::from(self._context.domain_participant().guid());
        if info.gid() == own
            || !info
                .nodes()
                .iter()
                .any(|n| n.fully_qualified_name() == self.name)
        {
            return;
        }
        let other = format!("{:?}", info.gid());
        if self.twins.borrow_mut().insert(other.clone()) {
            self.log(
                LogLevel::Warn,
                &format!(
                    "another node named {} is on this domain (participant {other}): both answer the same topics and services",
                    self.name
                ),
            );
        }
    }

    /// Answers a parameter call from `host`, and keeps ros2-client's own
    /// store (and so /parameter_events) in step with what took effect.
    pub fn serve_params<C: Configurable>(&self, host: &mut C, id: RmwRequestId, call: ParamCall) {
        let asked: Vec<String> = match &call {
            ParamCall::Set(r) | ParamCall::SetAtomically(r) => {
                r.parameter.iter().map(|p| p.name.clone()).collect()
            }
            _ => vec![],
        };
        let answer = params::answer(host, call);
        let took: Vec<bool> = match &answer {
            ParamAnswer::Set(r) => r.results.iter().map(|r| r.successful).collect(),
            ParamAnswer::SetAtomically(r) => vec![r.result.successful; asked.len()],
            _ => vec![],
        };
        for (name, _) in asked.iter().zip(took).filter(|(_, ok)| *ok) {
            if let Some(p) = host.table().get(name) {
                let _ = self
                    .node
                    .set_parameter(name, params::to_ros(&p.value(host.settings())));
            }
        }
        self.params.send(id, answer);
    }

    /// Logs to stderr and /rosout, at or above `--log-level`.
    pub fn log(&self, level: LogLevel, msg: &str) {
        if level < self.min_level {
            return;
        }
        let (tag, ros_level) = match level {
            LogLevel::Debug => ("DEBUG", RosLevel::Debug),
            LogLevel::Info => ("INFO", RosLevel::Info),
            LogLevel::Warn => ("WARN", RosLevel::Warn),
            LogLevel::Error => ("ERROR", RosLevel::Error),
            LogLevel::Fatal => ("FATAL", RosLevel::Fatal),
        };
        eprintln!("[{tag}] [{}]: {msg}", self.name);
        rosout!(self.node, ros_level, "{}", msg);
    }

    /// Publishes one status on /diagnostics, named after the node.
    pub fn publish_status(&self, mut status: Status) {
        let twins = self.twins.borrow().len();
        if twins > 0 {
            status.level = status.level.max(super::msgs::level::WARN);
            status.message = format!(
                "{} other node(s) named {} on this domain; {}",
                twins, self.name, status.message
            );
            status
                .values
                .push(("duplicate_node_name".into(), twins.to_string()));
        }
        let status = DiagnosticStatus {
            level: status.level,
            name: format!("{}: {}", self.name, status.what),
            message: status.message,
            hardware_id: status.hardware_id,
            values: status
                .values
                .into_iter()
                .map(|(key, value)| KeyValue { key, value })
                .collect(),
        };
        let _ = self.diagnostics.publish(DiagnosticArray {
            header: Header {
                stamp: now_stamp(),
                frame_id: String::new(),
            },
            status: vec![status],
        });
    }

    /// Logs each of a pure part's drained lines.
    pub fn log_all(&self, lines: Vec<(LogLevel, String)>) {
        for (level, line) in lines {
            self.log(level, &line);
        }
    }

    /// Stops the spinner and gives the participant a moment to announce its
    /// departure, so peers do not wait out its lease. From then on the
    /// process ends within `EXIT_GRACE`, whatever dropping the participant
    /// waits on.
    pub async fn leave(self, why: &str) {
        self.log(LogLevel::Info, &format!("{why}, leaving DDS"));
        self.node.stop_spinner();
        tokio::time::sleep(Duration::from_millis(100)).await;
        std::thread::spawn(|| {
            std::thread::sleep(EXIT_GRACE);
            std::process::exit(0);
        });
    }
}

/// How long a node that has left DDS may take to drop its participant
/// before it exits anyway. Behind a reliable subscriber that stopped
/// reading, the drop can wait on writers whose send window is full: on two
/// busy cores a corrector once took over a second after SIGTERM. Nothing is
/// lost by not waiting: the recorder's journal is durable at every
/// acknowledgement, not at exit, and a journal lock left behind names a
/// process that is gone, which the next recorder takes over. Peers then
/// wait out the participant's lease.
pub const EXIT_GRACE: Duration = Duration::from_millis(400);

/// A node's health, as the pure parts report it.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// diagnostic_msgs level: 0 OK, 1 WARN, 2 ERROR, 3 STALE.
    pub level: u8,
    /// What the status is about ("attitude correction", "recording", ...).
    pub what: &'static str,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<(String, String)>,
}
