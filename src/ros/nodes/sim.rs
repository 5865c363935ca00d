//! `tiltcal_sim`: the simulator as a virtual stand on ROS 2. Publishes the
//! simulated sensor on imu/data_raw, moves on ~/move_to, publishes the
//! stand's encoder reading on turntable/reference. Ground truth goes only to
//! `truth_file` and the debug topic ~/debug/truth, which a real stand lacks.
//! [`VirtualStand`] is the node without DDS; `run` wires it.

use crate::core::attitude::{Attitude, STANDARD_GRAVITY};
use crate::ros::args::LogLevel;
use crate::ros::dds;
use crate::ros::msgs::*;
use crate::ros::node::{
    BaseEvent, NodeBase, NodeError, NodeHelp, Startup, Status, now_stamp, run_or_exit,
};
use crate::ros::params::{Configurable, NodeParams, Param, ParamError, ParamTable};
use crate::sim::rng::Rng;
use crate::sim::stand::{Stand, StandLimits};
use crate::sim::{ErrorModel, SensorTruth, Turntable};
use futures::{FutureExt, StreamExt};
use std::time::Duration;

pub const HELP: NodeHelp = NodeHelp {
    name: "tiltcal_sim",
    summary: "tiltcal_sim: a virtual turntable and accelerometer triad on ROS 2.

Publishes imu/data_raw (sensor_msgs/Imu) at rate_hz with the simulated
sensor's errors and noise, turntable/reference (tiltcal_msgs/StandReference,
encoder-quantised, with a settled flag) at 50 Hz, and the true attitude on
the debug topic ~/debug/truth. ~/move_to (tiltcal_msgs/MoveTo) slews the
stand and answers once it has arrived and settled. /diagnostics at 1 Hz.",
};

/// The node's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    pub seed: u64,
    pub rate_hz: f64,
    pub turntable: String,
    pub slew_rate_deg_s: f64,
    pub settle_time_s: f64,
    pub min_inclination_deg: f64,
    pub max_inclination_deg: f64,
    pub start_inclination_deg: f64,
    pub start_toolface_deg: f64,
    pub noise_mg: f64,
    pub cross_coupling_ug_per_g2: f64,
    pub reliable: bool,
    pub frame_id: String,
    pub truth_file: String,
}

impl Default for SimSettings {
    fn default() -> Self {
        let m = ErrorModel::default();
        Self {
            seed: 1,
            rate_hz: 100.0,
            turntable: "real".into(),
            slew_rate_deg_s: 30.0,
            settle_time_s: 0.5,
            min_inclination_deg: 0.0,
            max_inclination_deg: 180.0,
            start_inclination_deg: 0.0,
            start_toolface_deg: 0.0,
            noise_mg: m.noise_mg,
            cross_coupling_ug_per_g2: m.cross_coupling_ug_per_g2,
            reliable: false,
            frame_id: "imu_link".into(),
            truth_file: String::new(),
        }
    }
}

impl NodeParams for SimSettings {
    fn table() -> Vec<Param<Self>> {
        let mut table = Self::run_params();
        table.extend(Self::stand_params());
        table.extend(Self::output_params());
        table
    }

    fn validate(&self) -> Result<(), ParamError> {
        self.turntable().map(|_| ())?;
        if self.min_inclination_deg > self.max_inclination_deg {
            return Err(ParamError::refused(
                "min_inclination_deg",
                format!(
                    "{} is above max_inclination_deg {}",
                    self.min_inclination_deg, self.max_inclination_deg
                ),
            ));
        }
        Ok(())
    }
}

type S = SimSettings;

impl SimSettings {
    fn run_params() -> Vec<Param<Self>> {
        vec![
            Param::new(
                "seed",
                "Seed of the simulated sensor and stand.",
                |s: &mut S| &mut s.seed,
            )
            .range(0.0, 9.0e15)
            .read_only(),
            Param::new("rate_hz", "IMU sample rate, Hz.", |s: &mut S| {
                &mut s.rate_hz
            })
            .range(1.0, 20_000.0)
            .read_only(),
            Param::new(
                "turntable",
                "`real` (0.018° encoder counts, 0.001° positioning) or `ideal`.",
                |s: &mut S| &mut s.turntable,
            )
            .read_only(),
        ]
    }

    fn stand_params() -> Vec<Param<Self>> {
        let deg = (0.0, 180.0);
        vec![
            Param::new("slew_rate_deg_s", "Stand slew rate, deg/s.", |s: &mut S| {
                &mut s.slew_rate_deg_s
            })
            .range(0.01, 10_000.0),
            Param::new(
                "settle_time_s",
                "Time after arrival before the stand reports settled, s.",
                |s: &mut S| &mut s.settle_time_s,
            )
            .range(0.0, 600.0),
            Param::new(
                "min_inclination_deg",
                "Lowest reachable inclination, deg.",
                |s: &mut S| &mut s.min_inclination_deg,
            )
            .range(deg.0, deg.1)
            .read_only(),
            Param::new(
                "max_inclination_deg",
                "Highest reachable inclination, deg.",
                |s: &mut S| &mut s.max_inclination_deg,
            )
            .range(deg.0, deg.1)
            .read_only(),
            Param::new(
                "start_inclination_deg",
                "Inclination at start, deg.",
                |s: &mut S| &mut s.start_inclination_deg,
            )
            .range(deg.0, deg.1)
            .read_only(),
            Param::new(
                "start_toolface_deg",
                "Tool face at start, deg.",
                |s: &mut S| &mut s.start_toolface_deg,
            )
            .range(-360.0, 720.0)
            .read_only(),
        ]
    }

    fn output_params() -> Vec<Param<Self>> {
        vec![
            Param::new("noise_mg", "Sensor noise 1σ per axis, mg.", |s: &mut S| {
                &mut s.noise_mg
            })
            .range(0.0, 100.0)
            .read_only(),
            Param::new(
                "cross_coupling_ug_per_g2",
                "Half-width of the cross-coupling coefficients, µg/g².",
                |s: &mut S| &mut s.cross_coupling_ug_per_g2,
            )
            .range(0.0, 10_000.0)
            .read_only(),
            Param::new(
                "reliable",
                "Reliable output QoS; false is best effort (sensor data).",
                |s: &mut S| &mut s.reliable,
            )
            .read_only(),
            Param::new("frame_id", "frame_id of the IMU samples.", |s: &mut S| {
                &mut s.frame_id
            }),
            Param::new(
                "truth_file",
                "Where to write the simulated sensor's ground truth (YAML); empty: nowhere.",
                |s: &mut S| &mut s.truth_file,
            )
            .read_only(),
        ]
    }

    pub fn turntable(&self) -> Result<Turntable, ParamError> {
        match self.turntable.as_str() {
            "real" => Ok(Turntable::REAL),
            "ideal" => Ok(Turntable::Ideal),
            other => Err(ParamError::Invalid(format!(
                "parameter `turntable` is `{other}`, expected `real` or `ideal`"
            ))),
        }
    }
}

/// The virtual stand and sensor without DDS. `Id` identifies a move request.
pub struct VirtualStand<Id> {
    table: ParamTable<SimSettings>,
    settings: SimSettings,
    pub sensor: SensorTruth,
    stand: Stand,
    rng: Rng,
    /// The move under way: who asked, and when the stand will have settled.
    pending: Option<(Id, f64)>,
}

fn reference(a: Attitude, settled: bool) -> StandReference {
    StandReference {
        header: Header {
            stamp: now_stamp(),
            frame_id: "turntable".into(),
        },
        inclination: a.inclination,
        toolface: a.toolface,
        settled,
    }
}

impl<Id> VirtualStand<Id> {
    pub fn new(settings: SimSettings) -> Result<Self, ParamError> {
        let mut rng = Rng::new(settings.seed);
        let model = ErrorModel {
            noise_mg: settings.noise_mg,
            cross_coupling_ug_per_g2: settings.cross_coupling_ug_per_g2,
            ..ErrorModel::default()
        };
        let sensor = SensorTruth::draw(&model, &mut rng);
        let limits = StandLimits {
            min_inclination_deg: settings.min_inclination_deg,
            max_inclination_deg: settings.max_inclination_deg,
        };
        let start = Attitude::from_degrees(
            settings.start_inclination_deg,
            settings.start_toolface_deg.rem_euclid(360.0),
        );
        let stand = Stand::new(
            settings.turntable()?,
            settings.slew_rate_deg_s,
            settings.settle_time_s,
            limits,
            start,
        );
        Ok(Self {
            table: ParamTable::default(),
            settings,
            sensor,
            stand,
            rng,
            pending: None,
        })
    }

    /// One IMU sample of the tool where it truly is at `now`.
    pub fn imu(&mut self, now: f64) -> Imu {
        let g = self.stand.true_attitude(now).gravity();
        let e = self.sensor.sample(&g, &mut self.rng) * STANDARD_GRAVITY;
        let var = (self.sensor.noise_g * STANDARD_GRAVITY).powi(2);
        let mut imu = Imu {
            header: Header {
                stamp: now_stamp(),
                frame_id: self.settings.frame_id.clone(),
            },
            linear_acceleration: Vector3 {
                x: e.x,
                y: e.y,
                z: e.z,
            },
            linear_acceleration_covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var],
            ..Default::default()
        };
        imu.orientation_covariance[0] = -1.0;
        imu
    }

    /// The encoder reading and the truth (for the debug topic) at `now`.
    pub fn references(&self, now: f64) -> (StandReference, StandReference) {
        let (reading, settled) = self.stand.reading(now);
        (
            reference(reading, settled),
            reference(self.stand.true_attitude(now), settled),
        )
    }

    /// A move request: started (answered on arrival), or refused now.
    pub fn move_to(
        &mut self,
        id: Id,
        req: &MoveToRequest,
        now: f64,
    ) -> Option<(Id, MoveToResponse)> {
        let refuse = |message: String| MoveToResponse {
            success: false,
            message,
            ..Default::default()
        };
        if self.pending.is_some() {
            return Some((id, refuse("refused: a move is in progress".into())));
        }
        let target = Attitude {
            inclination: req.inclination,
            toolface: req.toolface,
        };
        self.stand
            .set_rates(self.settings.slew_rate_deg_s, self.settings.settle_time_s);
        match self.stand.command(target, now, &mut self.rng) {
            Ok(arrive) => {
                self.pending = Some((id, arrive));
                None
            }
            Err(reason) => Some((id, refuse(format!("refused: {reason}")))),
        }
    }

    /// The answer to the move under way, once the stand has arrived and settled.
    pub fn arrived(&mut self, now: f64) -> Option<(Id, MoveToResponse)> {
        if self.pending.as_ref().is_none_or(|(_, at)| now < *at) {
            return None;
        }
        let (id, _) = self.pending.take()?;
        let (reading, _) = self.stand.reading(now);
        Some((
            id,
            MoveToResponse {
                success: true,
                message: format!(
                    "arrived at I {:.3}° T {:.3}°",
                    reading.inclination.to_degrees(),
                    reading.toolface.to_degrees()
                ),
                inclination: reading.inclination,
                toolface: reading.toolface,
            },
        ))
    }

    pub fn health(&self, now: f64) -> Status {
        let (reading, settled) = self.stand.reading(now);
        Status {
            level: level::OK,
            what: "virtual stand",
            message: if settled { "settled" } else { "moving" }.into(),
            hardware_id: format!("tiltcal_sim seed {}", self.settings.seed),
            values: vec![
                (
                    "inclination_deg".into(),
                    format!("{:.3}", reading.inclination.to_degrees()),
                ),
                (
                    "toolface_deg".into(),
                    format!("{:.3}", reading.toolface.to_degrees()),
                ),
                ("rate_hz".into(), format!("{}", self.settings.rate_hz)),
            ],
        }
    }

    /// The simulated sensor's ground truth, for `truth_file`.
    pub fn truth_yaml(&self) -> String {
        format!(
            "# Ground truth of tiltcal_sim (seed {}): for scoring only, never for fitting.\n{}",
            self.settings.seed,
            serde_yaml::to_string(&self.sensor).expect("the sensor serialises")
        )
    }
}

impl<Id> Configurable for VirtualStand<Id> {
    type Settings = SimSettings;

    fn table(&self) -> &ParamTable<SimSettings> {
        &self.table
    }

    fn settings(&self) -> &SimSettings {
        &self.settings
    }

    fn apply(&mut self, _changed: &[String], proposed: SimSettings) -> Result<(), ParamError> {
        // Slew rate and settle time take effect at the next move.
        self.settings = proposed;
        Ok(())
    }
}

/// The process: settings from the command line, the stand, the loop.
pub fn main() {
    let table = ParamTable::<SimSettings>::default();
    let startup = Startup::from_process(&HELP, &table);
    let stand = VirtualStand::new(startup.settings.clone()).unwrap_or_else(|e| {
        eprintln!("{}: error: {e}", HELP.name);
        std::process::exit(2)
    });
    let truth_file = &startup.settings.truth_file;
    if !truth_file.is_empty()
        && let Err(e) = crate::io::files::write_atomic(std::path::Path::new(truth_file), |w| {
            std::io::Write::write_all(w, stand.truth_yaml().as_bytes())
        })
    {
        eprintln!("{}: error: {truth_file}: {e}", HELP.name);
        std::process::exit(1);
    }
    run_or_exit(HELP.name, run(startup, table, stand));
}

/// The node's topics and services.
struct Wiring {
    imu: ros2_client::Publisher<Imu>,
    reference: ros2_client::Publisher<StandReference>,
    truth: ros2_client::Publisher<StandReference>,
    move_to: ros2_client::Server<MoveToRequest, MoveToResponse>,
}

fn wire(base: &mut NodeBase, s: &SimSettings) -> Result<Wiring, NodeError> {
    // Deep enough for a second of samples, so a reliable reader keeps up.
    let out_qos = dds::qos(s.reliable, (s.rate_hz as usize).clamp(5, 20_000), false);
    let default = dds::qos(true, 10, false);
    Ok(Wiring {
        imu: base.publisher("imu/data_raw", IMU, out_qos)?,
        reference: base.publisher("turntable/reference", STAND_REFERENCE, default.clone())?,
        truth: base.publisher("~/debug/truth", STAND_REFERENCE, default)?,
        move_to: base.server("~/move_to", MOVE_TO)?,
    })
}

async fn run(
    startup: Startup<SimSettings>,
    table: ParamTable<SimSettings>,
    mut stand: VirtualStand<ros2_client::RmwRequestId>,
) -> Result<(), NodeError> {
    let mut base = NodeBase::start(&startup, &table)?;
    let s = &startup.settings;
    let Wiring {
        imu: imu_pub,
        reference: ref_pub,
        truth: truth_pub,
        move_to: move_srv,
    } = wire(&mut base, s)?;
    base.log(
        LogLevel::Info,
        &format!(
            "ready: seed {}, {} Hz on {}, {} stand, move_to {}",
            s.seed,
            s.rate_hz,
            base.args.resolve("imu/data_raw"),
            s.turntable,
            base.args.resolve("~/move_to")
        ),
    );
    let mut imu_tick = tokio::time::interval(Duration::from_secs_f64(1.0 / s.rate_hz));
    imu_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut ref_tick = tokio::time::interval(Duration::from_millis(20));
    let mut events = base.events()?;
    let mut move_s = move_srv.receive_request_stream();
    let why = loop {
        futures::select! {
            _ = imu_tick.tick().fuse() => {
                let now = base.now();
                let _ = imu_pub.publish(stand.imu(now));
                if let Some((id, reply)) = stand.arrived(now) {
                    dds::reply(&move_srv, id, reply);
                }
            }
            _ = ref_tick.tick().fuse() => {
                let (reading, truth) = stand.references(base.now());
                let _ = ref_pub.publish(reading);
                let _ = truth_pub.publish(truth);
            }
            request = move_s.select_next_some() => {
                let Ok((id, req)) = request else { continue };
                if let Some((id, reply)) = stand.move_to(id, &req, base.now()) {
                    dds::reply(&move_srv, id, reply);
                }
            }
            event = events.next().fuse() => match event {
                BaseEvent::Stop(why) => break why,
                BaseEvent::Param(id, call) => base.serve_params(&mut stand, id, call),
                BaseEvent::Diagnostics => base.publish_status(stand.health(base.now())),
            },
        }
    };
    drop(events);
    base.leave(why).await;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_answer_on_arrival_and_a_second_move_waits_its_turn() {
        let settings = SimSettings {
            turntable: "ideal".into(),
            slew_rate_deg_s: 10.0,
            settle_time_s: 0.5,
            ..SimSettings::default()
        };
        let mut stand = VirtualStand::<u32>::new(settings).unwrap();
        let to = MoveToRequest {
            inclination: 10f64.to_radians(),
            toolface: 0.0,
        };
        assert!(stand.move_to(1, &to, 0.0).is_none());
        let (id, busy) = stand.move_to(2, &to, 0.1).unwrap();
        assert!(id == 2 && !busy.success);
        assert!(stand.arrived(1.4).is_none());
        let (id, done) = stand.arrived(1.6).unwrap();
        assert!(id == 1 && done.success && (done.inclination - to.inclination).abs() < 1e-12);
        // The sample is the sensor's output at the true attitude.
        let imu = stand.imu(2.0);
        let a = nalgebra::Vector3::new(
            imu.linear_acceleration.x,
            imu.linear_acceleration.y,
            imu.linear_acceleration.z,
        ) / STANDARD_GRAVITY;
        let g = Attitude::from_degrees(10.0, 0.0).gravity();
        assert!((stand.sensor.invert(&a) - g).norm() < 1e-3);
        let bad = MoveToRequest {
            inclination: 4.0,
            toolface: 0.0,
        };
        let (_, e) = stand.move_to(3, &bad, 3.0).unwrap();
        assert!(!e.success && e.message.contains("outside"), "{}", e.message);
    }

    #[test]
    fn a_bad_turntable_or_range_is_refused_at_start() {
        let table = ParamTable::<SimSettings>::default();
        let given = |k: &str, v| std::collections::BTreeMap::from([(k.to_string(), v)]);
        let e = table
            .settings(&given(
                "turntable",
                crate::ros::args::ParamValue::String("wobbly".into()),
            ))
            .unwrap_err();
        assert!(e.to_string().contains("expected `real` or `ideal`"), "{e}");
        let e = table
            .settings(&given(
                "min_inclination_deg",
                crate::ros::args::ParamValue::Double(181.0),
            ))
            .unwrap_err();
        assert!(e.to_string().contains("outside"), "{e}");
    }
}
