//! What every tiltcal node does the same way: start-up from the command line
//! and environment, logging to stderr and /rosout, stamps.

use super::args::{LogLevel, ParamValue, RosArgs, RosEnv};
use super::dds::ParamSpec;
use super::msgs::Time;
use ros2_client::log::LogLevel as RosLevel;
use ros2_client::{Node, rosout};

/// The resolved start-up of a node: names, DDS environment and the value of
/// every declared parameter.
pub struct Startup {
    pub args: RosArgs,
    pub env: RosEnv,
    pub values: Vec<(&'static str, ParamValue)>,
}

impl Startup {
    /// Parses the process's arguments and environment; on a bad command line
    /// prints the reason and exits with status 2, as ROS 2 tools do.
    pub fn from_process(node: &str, help: &str, specs: &[ParamSpec]) -> Startup {
        let args: Vec<String> = std::env::args().skip(1).collect();
        if args.iter().any(|a| a == "--help" || a == "-h") {
            println!("{help}");
            std::process::exit(0);
        }
        let usage = |e: String| -> ! {
            eprintln!("{node}: error: {e}");
            eprintln!("{node}: see {node} --help");
            std::process::exit(2)
        };
        let ros = RosArgs::parse(&args, node, |p| {
            std::fs::read_to_string(p).map_err(|e| e.to_string())
        })
        .unwrap_or_else(|e| usage(e.to_string()));
        let env =
            RosEnv::from_env(|k| std::env::var(k).ok()).unwrap_or_else(|e| usage(e.to_string()));
        if let Some(unknown) = ros
            .params
            .keys()
            .find(|k| !specs.iter().any(|s| s.name == k.as_str()))
        {
            usage(format!("unknown parameter `{unknown}`"));
        }
        let mut values = Vec::new();
        for spec in specs {
            let v = match ros.params.get(spec.name) {
                Some(v) => spec.check(v).unwrap_or_else(|e| usage(e)),
                None => spec.default.clone(),
            };
            values.push((spec.name, v));
        }
        Startup {
            args: ros,
            env,
            values,
        }
    }

    pub fn get(&self, name: &str) -> &ParamValue {
        &self
            .values
            .iter()
            .find(|v| v.0 == name)
            .expect("declared parameter")
            .1
    }

    pub fn string(&self, name: &str) -> String {
        match self.get(name) {
            ParamValue::String(s) => s.clone(),
            other => panic!("{name} is a {}", other.type_name()),
        }
    }

    pub fn number(&self, name: &str) -> f64 {
        as_f64(self.get(name))
    }

    pub fn flag(&self, name: &str) -> bool {
        matches!(self.get(name), ParamValue::Bool(true))
    }

    /// Node options with every parameter declared and our own parameter
    /// services (ros2-client's serve only the Fast DDS mapping).
    pub fn node_options(&self) -> ros2_client::NodeOptions {
        let mut options = ros2_client::NodeOptions::new()
            .enable_rosout(true)
            .start_parameter_services(false);
        for (name, value) in &self.values {
            options = options.declare_parameter(name, super::dds::to_ros(value));
        }
        options
    }
}

/// The node's participant, the node with its spinner running (inside a
/// tokio `LocalSet`), and its logger. Keep the context alive as long as the node.
pub fn start_node(startup: &Startup) -> Result<(ros2_client::Context, Node, Logger), String> {
    let context = super::dds::context(&startup.env)?;
    let mut node = context
        .new_node(
            super::dds::node_name(&startup.args)?,
            startup.node_options(),
        )
        .map_err(|e| format!("node: {e}"))?;
    let spinner = node.spinner().map_err(|e| format!("spinner: {e}"))?;
    tokio::task::spawn_local(spinner.spin());
    Ok((context, node, Logger::new(&startup.args)))
}

/// Runs a node's main future on a single-threaded runtime and exits the
/// process with status 1 and the message if it fails.
pub fn run_or_exit(node: &str, main: impl std::future::Future<Output = Result<(), String>>) {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("tokio runtime");
    let local = tokio::task::LocalSet::new();
    if let Err(e) = local.block_on(&runtime, main) {
        eprintln!("{node}: error: {e}");
        std::process::exit(1);
    }
}

/// Resolves on Ctrl-C or SIGTERM, with which of the two it was.
pub fn shutdown_signal() -> Result<impl std::future::Future<Output = &'static str>, String> {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .map_err(|e| format!("SIGTERM handler: {e}"))?;
    Ok(async move {
        tokio::select! {
            _ = tokio::signal::ctrl_c() => "interrupted",
            _ = term.recv() => "terminated",
        }
    })
}

/// Stops the node's spinner and gives the participant a moment to announce
/// its departure, so peers do not wait out its lease.
pub async fn leave(node: &Node) {
    node.stop_spinner();
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
}

pub fn as_f64(v: &ParamValue) -> f64 {
    match v {
        ParamValue::Double(d) => *d,
        ParamValue::Integer(i) => *i as f64,
        _ => f64::NAN,
    }
}

/// Wall-clock time as a message stamp.
pub fn now_stamp() -> Time {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    Time::from_nanos(d.as_nanos() as i64)
}

/// Logs to stderr and /rosout, at or above `--log-level`.
pub struct Logger {
    pub min: LogLevel,
    pub name: String,
}

impl Logger {
    pub fn new(args: &RosArgs) -> Self {
        Self {
            min: args.log_level,
            name: args.fully_qualified_node_name(),
        }
    }

    pub fn log(&self, node: &Node, level: LogLevel, msg: &str) {
        if level < self.min {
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
        rosout!(*node, ros_level, "{}", msg);
    }
}
