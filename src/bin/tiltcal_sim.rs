//! `tiltcal_sim`: the simulator as a virtual stand on ROS 2. Publishes the
//! simulated sensor on imu/data_raw, moves on ~/move_to, publishes the
//! stand's encoder reading on turntable/reference. Ground truth goes only to
//! `truth_file` and the debug topic ~/debug/truth, which a real stand lacks.

use futures::{FutureExt, StreamExt};
use ros2_client::{MessageTypeName, Node, RmwRequestId};
use std::time::{Duration, Instant};
use tiltcal::core::attitude::{Attitude, STANDARD_GRAVITY};
use tiltcal::ros::args::{LogLevel, ParamValue};
use tiltcal::ros::dds::{self, ParamSpec, ParameterHost, ParameterServices};
use tiltcal::ros::msgs::*;
use tiltcal::ros::node::{Startup, leave, now_stamp, run_or_exit, shutdown_signal, start_node};
use tiltcal::sim::rng::Rng;
use tiltcal::sim::stand::{Stand, StandLimits};
use tiltcal::sim::{ErrorModel, SensorTruth, Turntable};

const NODE: &str = "tiltcal_sim";

const HELP: &str = "tiltcal_sim: a virtual turntable and accelerometer triad on ROS 2.

Publishes imu/data_raw (sensor_msgs/Imu) at rate_hz with the simulated
sensor's errors and noise, turntable/reference (tiltcal_msgs/StandReference,
encoder-quantised, with a settled flag) at 50 Hz, and the true attitude on
the debug topic ~/debug/truth. ~/move_to (tiltcal_msgs/MoveTo) slews the
stand and answers once it has arrived and settled.

Usage: tiltcal_sim --ros-args [-p name:=value]... [--params-file FILE] [-r ...]

Parameters (see params/tiltcal_sim.yaml): seed, rate_hz, turntable,
slew_rate_deg_s, settle_time_s, min_inclination_deg, max_inclination_deg,
start_inclination_deg, start_toolface_deg, noise_mg,
cross_coupling_ug_per_g2, reliable, frame_id, truth_file.";

fn specs() -> Vec<ParamSpec> {
    let s = ParamSpec::new;
    let m = ErrorModel::default();
    vec![
        s(
            "seed",
            ParamValue::Integer(1),
            "Seed of the simulated sensor and stand.",
            true,
            Some((0.0, 9.0e15)),
        ),
        s(
            "rate_hz",
            ParamValue::Double(100.0),
            "IMU sample rate, Hz.",
            true,
            Some((1.0, 20_000.0)),
        ),
        s(
            "turntable",
            ParamValue::String("real".into()),
            "`real` (0.018° encoder counts, 0.001° positioning) or `ideal`.",
            true,
            None,
        ),
        s(
            "slew_rate_deg_s",
            ParamValue::Double(30.0),
            "Stand slew rate, deg/s.",
            false,
            Some((0.01, 10_000.0)),
        ),
        s(
            "settle_time_s",
            ParamValue::Double(0.5),
            "Time after arrival before the stand reports settled, s.",
            false,
            Some((0.0, 600.0)),
        ),
        s(
            "min_inclination_deg",
            ParamValue::Double(0.0),
            "Lowest reachable inclination, deg.",
            true,
            Some((0.0, 180.0)),
        ),
        s(
            "max_inclination_deg",
            ParamValue::Double(180.0),
            "Highest reachable inclination, deg.",
            true,
            Some((0.0, 180.0)),
        ),
        s(
            "start_inclination_deg",
            ParamValue::Double(0.0),
            "Inclination at start, deg.",
            true,
            Some((0.0, 180.0)),
        ),
        s(
            "start_toolface_deg",
            ParamValue::Double(0.0),
            "Tool face at start, deg.",
            true,
            Some((-360.0, 720.0)),
        ),
        s(
            "noise_mg",
            ParamValue::Double(m.noise_mg),
            "Sensor noise 1σ per axis, mg.",
            true,
            Some((0.0, 100.0)),
        ),
        s(
            "cross_coupling_ug_per_g2",
            ParamValue::Double(m.cross_coupling_ug_per_g2),
            "Half-width of the cross-coupling coefficients, µg/g².",
            true,
            Some((0.0, 10_000.0)),
        ),
        s(
            "reliable",
            ParamValue::Bool(false),
            "Reliable output QoS; false is best effort (sensor data).",
            true,
            None,
        ),
        s(
            "frame_id",
            ParamValue::String("imu_link".into()),
            "frame_id of the IMU samples.",
            false,
            None,
        ),
        s(
            "truth_file",
            ParamValue::String(String::new()),
            "Where to write the simulated sensor's ground truth (YAML); empty: nowhere.",
            true,
            None,
        ),
    ]
}

struct Host<'a> {
    node: &'a Node,
    specs: &'a [ParamSpec],
    stand_params: &'a mut (f64, f64),
    frame_id: &'a mut String,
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
            ("slew_rate_deg_s", v) => self.stand_params.0 = tiltcal::ros::node::as_f64(v),
            ("settle_time_s", v) => self.stand_params.1 = tiltcal::ros::node::as_f64(v),
            ("frame_id", ParamValue::String(s)) => *self.frame_id = s.clone(),
            _ => return Err(format!("`{name}` cannot be changed")),
        }
        Ok(())
    }
}

fn main() {
    let specs = specs();
    let startup = Startup::from_process(NODE, HELP, &specs);
    let turntable = match startup.string("turntable").as_str() {
        "real" => Turntable::REAL,
        "ideal" => Turntable::Ideal,
        other => {
            eprintln!(
                "{NODE}: error: parameter `turntable` is `{other}`, expected `real` or `ideal`"
            );
            std::process::exit(2);
        }
    };
    run_or_exit(NODE, run(startup, specs, turntable));
}

async fn run(startup: Startup, specs: Vec<ParamSpec>, turntable: Turntable) -> Result<(), String> {
    let (ros, env) = (&startup.args, &startup.env);
    let seed = startup.number("seed") as u64;
    let mut rng = Rng::new(seed);
    let model = ErrorModel {
        noise_mg: startup.number("noise_mg"),
        cross_coupling_ug_per_g2: startup.number("cross_coupling_ug_per_g2"),
        ..ErrorModel::default()
    };
    let sensor = SensorTruth::draw(&model, &mut rng);
    let truth_file = startup.string("truth_file");
    if !truth_file.is_empty() {
        let text = format!(
            "# Ground truth of tiltcal_sim (seed {seed}): for scoring only, never for fitting.\n{}",
            serde_yaml::to_string(&sensor).map_err(|e| e.to_string())?
        );
        tiltcal::io::files::write_atomic(std::path::Path::new(&truth_file), |w| {
            std::io::Write::write_all(w, text.as_bytes())
        })
        .map_err(|e| format!("{truth_file}: {e}"))?;
    }
    let limits = StandLimits {
        min_inclination_deg: startup.number("min_inclination_deg"),
        max_inclination_deg: startup.number("max_inclination_deg"),
    };
    let start = Attitude::from_degrees(
        startup.number("start_inclination_deg"),
        startup.number("start_toolface_deg").rem_euclid(360.0),
    );
    let mut stand_params = (
        startup.number("slew_rate_deg_s"),
        startup.number("settle_time_s"),
    );
    let mut stand = Stand::new(turntable, stand_params.0, stand_params.1, limits, start);
    let mut frame_id = startup.string("frame_id");

    let (_context, mut node, logger) = start_node(&startup)?;
    let mapping = dds::service_mapping(env);
    let e = |e: ros2_client::CreateError| e.to_string();
    let rate = startup.number("rate_hz");
    let out_qos = dds::qos(
        startup.flag("reliable"),
        (rate as usize).clamp(5, 20_000),
        false,
    );
    let topic = |node: &mut Node, n: &str, pkg: &str, ty: &str| -> Result<_, String> {
        node.create_topic(
            &dds::name(&ros.resolve(n))?,
            MessageTypeName::new(pkg, ty),
            &dds::qos(true, 10, false),
        )
        .map_err(e)
    };
    let imu_topic = topic(&mut node, "imu/data_raw", "sensor_msgs", "Imu")?;
    let imu_pub = node
        .create_publisher::<Imu>(&imu_topic, Some(out_qos))
        .map_err(e)?;
    let ref_topic = topic(
        &mut node,
        "turntable/reference",
        "tiltcal_msgs",
        "StandReference",
    )?;
    let ref_pub = node
        .create_publisher::<StandReference>(&ref_topic, None)
        .map_err(e)?;
    let truth_topic = topic(&mut node, "~/debug/truth", "tiltcal_msgs", "StandReference")?;
    let truth_pub = node
        .create_publisher::<StandReference>(&truth_topic, None)
        .map_err(e)?;
    let move_srv = dds::server::<MoveToRequest, MoveToResponse>(
        &mut node,
        mapping,
        &ros.resolve("~/move_to"),
        "tiltcal_msgs",
        "MoveTo",
    )?;
    let params = ParameterServices::new(&mut node, &ros.fully_qualified_node_name(), mapping)?;
    logger.log(
        &node,
        LogLevel::Info,
        &format!(
            "ready: seed {seed}, {} Hz on {}, {} stand, move_to {}",
            rate,
            ros.resolve("imu/data_raw"),
            startup.string("turntable"),
            ros.resolve("~/move_to")
        ),
    );

    let started = Instant::now();
    let now = || started.elapsed().as_secs_f64();
    let mut pending: Option<(RmwRequestId, f64)> = None;
    let mut imu_tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
    imu_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut ref_tick = tokio::time::interval(Duration::from_millis(20));
    let mut shutdown = Box::pin(shutdown_signal()?.fuse());
    let mut move_s = move_srv.receive_request_stream();
    let mut param_s = params.requests();
    let reference = |a: Attitude, settled: bool| StandReference {
        header: Header {
            stamp: now_stamp(),
            frame_id: "turntable".into(),
        },
        inclination: a.inclination,
        toolface: a.toolface,
        settled,
    };

    loop {
        futures::select! {
            _ = imu_tick.tick().fuse() => {
                let t = now();
                let g = stand.true_attitude(t).gravity();
                let clean = sensor.output(&g);
                let e = (clean + nalgebra::Vector3::from_fn(|_, _| sensor.noise_g * rng.normal())) * STANDARD_GRAVITY;
                let mut imu = Imu {
                    header: Header { stamp: now_stamp(), frame_id: frame_id.clone() },
                    linear_acceleration: Vector3 { x: e.x, y: e.y, z: e.z },
                    ..Default::default()
                };
                imu.orientation_covariance[0] = -1.0;
                let var = (sensor.noise_g * STANDARD_GRAVITY).powi(2);
                imu.linear_acceleration_covariance = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var];
                let _ = imu_pub.publish(imu);
                if let Some((id, arrive)) = pending && t >= arrive {
                    let (reading, _) = stand.reading(t);
                    dds::reply(&move_srv, id, MoveToResponse {
                        success: true,
                        message: format!("arrived at I {:.3}° T {:.3}°", reading.inclination.to_degrees(), reading.toolface.to_degrees()),
                        inclination: reading.inclination,
                        toolface: reading.toolface,
                    });
                    pending = None;
                }
            }
            _ = ref_tick.tick().fuse() => {
                let t = now();
                let (reading, settled) = stand.reading(t);
                let _ = ref_pub.publish(reference(reading, settled));
                let _ = truth_pub.publish(reference(stand.true_attitude(t), settled));
            }
            request = move_s.select_next_some() => {
                let Ok((id, req)) = request else { continue };
                let target = Attitude { inclination: req.inclination, toolface: req.toolface };
                let refuse = |message: String| MoveToResponse { success: false, message, ..Default::default() };
                if pending.is_some() {
                    dds::reply(&move_srv, id, refuse("refused: a move is in progress".into()));
                    continue;
                }
                stand.set_rates(stand_params.0, stand_params.1);
                match stand.command(target, now(), &mut rng) {
                    Ok(arrive) => pending = Some((id, arrive)),
                    Err(reason) => dds::reply(&move_srv, id, refuse(format!("refused: {reason}"))),
                }
            }
            r = param_s.select_next_some() => {
                let mut host = Host { node: &node, specs: &specs, stand_params: &mut stand_params, frame_id: &mut frame_id };
                params.serve(&mut host, r);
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
