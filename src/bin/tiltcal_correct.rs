//! `tiltcal_correct`: corrects every raw IMU sample live and publishes the
//! attitude. A thin adapter: the math is `tiltcal::core::live`, the command line
//! `tiltcal::ros::args`, the DDS set-up `tiltcal::ros::dds`.

use futures::{FutureExt, StreamExt};
use ros2_client::{MessageTypeName, Node};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tiltcal::core::calibration::Calibration;
use tiltcal::core::live::{LiveCorrector, LiveSettings};
use tiltcal::io::calfile;
use tiltcal::ros::args::{LogLevel, ParamValue};
use tiltcal::ros::dds::{self, ParamSpec, ParameterHost, ParameterServices};
use tiltcal::ros::msgs::*;
use tiltcal::ros::node::{
    Logger, Startup, as_f64, leave, now_stamp, run_or_exit, shutdown_signal, start_node,
};

const NODE: &str = "tiltcal_correct";

const HELP: &str = "tiltcal_correct: live tilt attitude correction on ROS 2.

Subscribes to imu/data_raw (sensor_msgs/Imu), corrects each sample with the
calibration file, publishes attitude (tiltcal_msgs/Attitude) and
imu/data_corrected (sensor_msgs/Imu); ~/reload (std_srvs/Trigger) and
calibration/updated (std_msgs/String, transient local) reload the file;
/diagnostics at 1 Hz.

Usage: tiltcal_correct --ros-args [-p name:=value]... [--params-file FILE]
                       [-r from:=to]... [-r __ns:=/ns] [-r __node:=name]
                       [--log-level debug|info|warn|error|fatal]

Parameters (see params/tiltcal_correct.yaml):
  calibration_file   string  path of the calibration YAML (required)
  frame_id           string  frame_id of the outputs; empty keeps the input's
  gravity_tolerance  double  relative |g| deviation before status 2 (0.05)
  near_vertical_deg  double  inclination below which tool face is flagged (0.5)
  input_reliable     bool    reliable input QoS (false: best effort, sensor data)
  input_depth        integer input history depth (5)
  output_reliable    bool    reliable output QoS (true)
  output_depth       integer output history depth (10)

Environment: ROS_DOMAIN_ID; RMW_IMPLEMENTATION (rmw_fastrtps_cpp, the default,
or rmw_cyclonedds_cpp) picks the service wire format; DDS stays on 127.0.0.1
unless ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (or ROS_LOCALHOST_ONLY=0).
Exit codes: 0 clean stop, 1 a start-up error (file, key), 2 a bad command line.";

fn specs() -> Vec<ParamSpec> {
    let s = ParamSpec::new;
    vec![
        s(
            "calibration_file",
            ParamValue::String(String::new()),
            "Path of the calibration YAML.",
            false,
            None,
        ),
        s(
            "frame_id",
            ParamValue::String(String::new()),
            "frame_id of the outputs; empty keeps the input's.",
            false,
            None,
        ),
        s(
            "gravity_tolerance",
            ParamValue::Double(0.05),
            "Relative deviation of |g| from 1 g before status 2.",
            false,
            Some((1e-4, 1.0)),
        ),
        s(
            "near_vertical_deg",
            ParamValue::Double(0.5),
            "Inclination (deg) below which tool face is flagged unreliable.",
            false,
            Some((0.0, 20.0)),
        ),
        s(
            "input_reliable",
            ParamValue::Bool(false),
            "Reliable input QoS; false is best effort (sensor data).",
            true,
            None,
        ),
        s(
            "input_depth",
            ParamValue::Integer(5),
            "Input history depth.",
            true,
            Some((1.0, 100_000.0)),
        ),
        s(
            "output_reliable",
            ParamValue::Bool(true),
            "Reliable output QoS.",
            true,
            None,
        ),
        s(
            "output_depth",
            ParamValue::Integer(10),
            "Output history depth.",
            true,
            Some((1.0, 100_000.0)),
        ),
    ]
}

fn main() {
    let specs = specs();
    let startup = Startup::from_process(NODE, HELP, &specs);
    let path = startup.string("calibration_file");
    if path.is_empty() {
        eprintln!(
            "{NODE}: error: parameter `calibration_file` is required (-p calibration_file:=CAL.yaml)"
        );
        std::process::exit(1);
    }
    let calibration = calfile::load(&path).unwrap_or_else(|e| {
        eprintln!("{NODE}: error: {e}");
        std::process::exit(1)
    });
    run_or_exit(NODE, run(startup, specs, calibration));
}

fn seconds_since_rfc3339(created: &str) -> Option<f64> {
    let t = humantime::parse_rfc3339(created).ok()?;
    std::time::SystemTime::now()
        .duration_since(t)
        .ok()
        .map(|d| d.as_secs_f64())
}

/// What the parameter services act on.
struct Host<'a> {
    /// Seconds since start, for the diagnostics.
    now: f64,
    node: &'a Node,
    specs: &'a [ParamSpec],
    live: &'a mut LiveCorrector,
    frame_id: &'a mut String,
    logger: &'a Logger,
}

impl ParameterHost for Host<'_> {
    fn specs(&self) -> &[ParamSpec] {
        self.specs
    }

    fn node(&self) -> &Node {
        self.node
    }

    fn apply(&mut self, name: &str, value: &ParamValue) -> Result<(), String> {
        match (name, value) {
            ("gravity_tolerance", v) => self.live.settings.gravity_tolerance = as_f64(v),
            ("near_vertical_deg", v) => self.live.settings.near_vertical = as_f64(v).to_radians(),
            ("frame_id", ParamValue::String(s)) => *self.frame_id = s.clone(),
            ("calibration_file", ParamValue::String(path)) => {
                let cal = calfile::load(path).map_err(|e| e.to_string())?;
                self.logger.log(
                    self.node,
                    LogLevel::Info,
                    &format!("calibration {} from {path}", cal.id()),
                );
                self.live.replace(Arc::new(cal), self.now);
            }
            _ => return Err(format!("`{name}` cannot be changed")),
        }
        Ok(())
    }
}

/// Invalid samples are logged at most once a second, with the count since.
#[derive(Default)]
struct InvalidLog {
    last: Option<Instant>,
    since: u64,
}

/// Where a corrected sample goes.
struct Outputs<'a> {
    attitude: &'a ros2_client::Publisher<Attitude>,
    corrected: &'a ros2_client::Publisher<Imu>,
    frame_id: &'a str,
    logger: &'a Logger,
    node: &'a Node,
    invalid: &'a mut InvalidLog,
}

impl Outputs<'_> {
    /// Corrects one sample and publishes `attitude` and `imu/data_corrected`.
    fn sample(&mut self, live: &mut LiveCorrector, imu: Imu, now: f64) {
        let a = &imu.linear_acceleration;
        match live.correct([a.x, a.y, a.z], now) {
            Ok(out) => {
                let mut header = imu.header.clone();
                if !self.frame_id.is_empty() {
                    header.frame_id = self.frame_id.to_string();
                }
                let c = &out.corrected;
                let attitude = Attitude {
                    header: header.clone(),
                    inclination: c.attitude.inclination,
                    toolface: c.attitude.toolface,
                    gravity: c.gravity_mps2(),
                    inclination_sigma: out.inclination_sigma,
                    toolface_sigma: out.toolface_sigma,
                    band: c.band,
                    quadrant: c.quadrant,
                    stage: c.stage as u8,
                    status: out.status as u8,
                    calibration_id: live.calibration().id().to_string(),
                };
                if let Err(e) = self.attitude.publish(attitude) {
                    self.logger.log(
                        self.node,
                        LogLevel::Warn,
                        &format!("cannot publish attitude: {e:?}"),
                    );
                }
                let mut corrected = imu;
                corrected.header = header;
                corrected.linear_acceleration = Vector3 {
                    x: out.accel_mps2[0],
                    y: out.accel_mps2[1],
                    z: out.accel_mps2[2],
                };
                corrected.orientation_covariance[0] = -1.0;
                let _ = self.corrected.publish(corrected);
            }
            Err(reason) => {
                let log = &mut *self.invalid;
                log.since += 1;
                if log
                    .last
                    .is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
                {
                    self.logger.log(
                        self.node,
                        LogLevel::Warn,
                        &format!(
                            "dropped {} invalid sample(s): {} (stamp {}.{:09})",
                            log.since,
                            reason.reason(),
                            imu.header.stamp.sec,
                            imu.header.stamp.nanosec
                        ),
                    );
                    log.last = Some(Instant::now());
                    log.since = 0;
                }
            }
        }
    }
}

enum LoadOrigin {
    Service(ros2_client::RmwRequestId),
    Announcement(String),
}

async fn run(
    startup: Startup,
    specs: Vec<ParamSpec>,
    calibration: Calibration,
) -> Result<(), String> {
    let (ros, env) = (&startup.args, &startup.env);
    let (_context, mut node, logger) = start_node(&startup)?;

    let mapping = dds::service_mapping(env);
    let e = |e: ros2_client::CreateError| e.to_string();
    let topic = |node: &mut Node, n: &str, pkg: &str, ty: &str| -> Result<_, String> {
        node.create_topic(
            &dds::name(&ros.resolve(n))?,
            MessageTypeName::new(pkg, ty),
            &dds::qos(true, 10, false),
        )
        .map_err(e)
    };
    let imu_topic = topic(&mut node, "imu/data_raw", "sensor_msgs", "Imu")?;
    let imu_sub = node
        .create_subscription::<Imu>(
            &imu_topic,
            Some(dds::qos(
                startup.flag("input_reliable"),
                startup.number("input_depth") as usize,
                false,
            )),
        )
        .map_err(e)?;
    let out_qos = dds::qos(
        startup.flag("output_reliable"),
        startup.number("output_depth") as usize,
        false,
    );
    let attitude_topic = topic(&mut node, "attitude", "tiltcal_msgs", "Attitude")?;
    let attitude_pub = node
        .create_publisher::<Attitude>(&attitude_topic, Some(out_qos.clone()))
        .map_err(e)?;
    let corrected_topic = topic(&mut node, "imu/data_corrected", "sensor_msgs", "Imu")?;
    let corrected_pub = node
        .create_publisher::<Imu>(&corrected_topic, Some(out_qos))
        .map_err(e)?;
    let diag_topic = topic(
        &mut node,
        "/diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
    )?;
    let diag_pub = node
        .create_publisher::<DiagnosticArray>(&diag_topic, None)
        .map_err(e)?;
    let updated_topic = node
        .create_topic(
            &dds::name(&ros.resolve("calibration/updated"))?,
            MessageTypeName::new("std_msgs", "String"),
            &dds::qos(true, 1, true),
        )
        .map_err(e)?;
    let updated_sub = node
        .create_subscription::<String>(&updated_topic, Some(dds::qos(true, 1, true)))
        .map_err(e)?;
    let reload = dds::server::<TriggerRequest, TriggerResponse>(
        &mut node,
        mapping,
        &ros.resolve("~/reload"),
        "std_srvs",
        "Trigger",
    )?;
    let params = ParameterServices::new(&mut node, &ros.fully_qualified_node_name(), mapping)?;

    let started = Instant::now();
    let now = || started.elapsed().as_secs_f64();
    let path = startup.string("calibration_file");
    let mut frame_id = startup.string("frame_id");
    let mut live = LiveCorrector::new(
        Arc::new(calibration),
        LiveSettings {
            near_vertical: startup.number("near_vertical_deg").to_radians(),
            gravity_tolerance: startup.number("gravity_tolerance"),
        },
        now(),
    );
    logger.log(
        &node,
        LogLevel::Info,
        &format!(
            "ready: {} -> {}, calibration {} from {path}, services under the {:?} mapping",
            ros.resolve("imu/data_raw"),
            ros.resolve("attitude"),
            live.calibration().id(),
            mapping
        ),
    );

    let (load_tx, mut load_rx) =
        tokio::sync::mpsc::unbounded_channel::<(LoadOrigin, Result<Calibration, String>)>();
    // Read and validate off the sample loop, so no sample waits for the disk;
    // one worker, so loads finish in the order they were asked for.
    let (work_tx, work_rx) = std::sync::mpsc::channel::<(LoadOrigin, String)>();
    std::thread::spawn(move || {
        for (origin, path) in work_rx {
            let result = calfile::load(&path).map_err(|e| e.to_string());
            if load_tx.send((origin, result)).is_err() {
                break;
            }
        }
    });
    let load = |origin: LoadOrigin, path: String| {
        let _ = work_tx.send((origin, path));
    };
    let current_path = |node: &Node| match node.get_parameter("calibration_file") {
        Some(ros2_client::ParameterValue::String(p)) => p,
        _ => path.clone(),
    };

    let mut shutdown = Box::pin(shutdown_signal()?.fuse());
    let mut diag_tick = tokio::time::interval(Duration::from_secs(1));
    let mut imu_stream = Box::pin(imu_sub.async_stream());
    let mut updated_stream = Box::pin(updated_sub.async_stream());
    let mut reload_stream = reload.receive_request_stream();
    let mut param_s = params.requests();
    let mut invalid = InvalidLog::default();

    loop {
        futures::select! {
            sample = imu_stream.select_next_some() => {
                let Ok((imu, _info)) = sample else { continue };
                let mut out = Outputs { attitude: &attitude_pub, corrected: &corrected_pub, frame_id: &frame_id, logger: &logger, node: &node, invalid: &mut invalid };
                out.sample(&mut live, imu, now());
                // Whatever else has queued up is corrected now, without a round
                // through the select: under load that is most of the input.
                while let Ok(Some((imu, _))) = imu_sub.take() {
                    out.sample(&mut live, imu, now());
                }
            }
            request = reload_stream.select_next_some() => {
                if let Ok((id, _)) = request {
                    load(LoadOrigin::Service(id), current_path(&node));
                }
            }
            announcement = updated_stream.select_next_some() => {
                if let Ok((id, _)) = announcement {
                    logger.log(&node, LogLevel::Info, &format!("calibration/updated announces {id}"));
                    load(LoadOrigin::Announcement(id), current_path(&node));
                }
            }
            loaded = load_rx.recv().fuse() => {
                let Some((origin, result)) = loaded else { continue };
                let (success, message) = match result {
                    Ok(cal) => {
                        let old = live.calibration().id().to_string();
                        let new = cal.id().to_string();
                        if let LoadOrigin::Announcement(announced) = &origin && *announced != new {
                            logger.log(&node, LogLevel::Warn, &format!(
                                "announced calibration {announced}, but the file holds {new}"));
                        }
                        live.replace(Arc::new(cal), now());
                        let m = format!("calibration {new} active (was {old})");
                        logger.log(&node, LogLevel::Info, &m);
                        (true, m)
                    }
                    Err(e) => {
                        let m = format!("reload refused, calibration {} stays active: {e}", live.calibration().id());
                        logger.log(&node, LogLevel::Error, &m);
                        (false, m)
                    }
                };
                if let LoadOrigin::Service(id) = origin {
                    dds::reply(&reload, id, TriggerResponse { success, message });
                }
            }
            r = param_s.select_next_some() => {
                let mut host = Host { now: now(), node: &node, specs: &specs, live: &mut live, frame_id: &mut frame_id, logger: &logger };
                params.serve(&mut host, r);
            }
            _ = diag_tick.tick().fuse() => {
                let health = live.health(now(), seconds_since_rfc3339(&live.calibration().record.created));
                let status = DiagnosticStatus {
                    level: health.level as u8,
                    name: format!("{}: attitude correction", logger.name),
                    message: health.message,
                    hardware_id: live.calibration().record.tool_serial.clone().unwrap_or_default(),
                    values: health.values.into_iter().map(|(key, value)| KeyValue { key, value }).collect(),
                };
                let _ = diag_pub.publish(DiagnosticArray { header: Header { stamp: now_stamp(), frame_id: String::new() }, status: vec![status] });
            }
            why = shutdown => {
                logger.log(&node, LogLevel::Info, &format!("{why}, leaving DDS"));
                break;
            }
        }
    }
    leave(&node).await;
    Ok(())
}
