//! The one-command demo over ROS 2: starts tiltcal_sim, tiltcal_tumble and
//! tiltcal_correct as processes on a free domain on 127.0.0.1, measures test
//! positions live, runs the plan, refits, lets the corrector hot-reload,
//! measures again, prints the paper's Tables 3 and 4 before and after, writes
//! the report, and stops every process it started.

use super::process::Proc;
use crate::core::attitude::{Attitude, STANDARD_GRAVITY};
use crate::core::calibration::Calibration;
use crate::core::fit::{FitError, FitOptions};
use crate::core::record::CalibrationRecord;
use crate::core::stations::TestRow;
use crate::eval::bounds::{self, FULL};
use crate::eval::evaluate::{Angle, Cell, Evaluation, Method};
use crate::io::calfile::{self, CalibrationFileError};
use crate::io::plan::Plan;
use crate::ros::args::{ArgsError, Rmw, RosEnv};
use crate::ros::client::{ClientError, RosClient, StandServices};
use crate::ros::msgs::*;
use crate::ros::sequence::{self, LiveSample, LiveTopics, SequenceError, SequenceOptions};
use crate::sim::SensorTruth;
use crate::sim::stand::StandLimits;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum DemoError {
    #[error("{}: {source}", path.display())]
    File {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Environment(#[from] ArgsError),
    #[error(
        "ROS_DOMAIN_ID={0} is in use by another DDS participant on this host (another demo?); unset it to pick a free one"
    )]
    DomainBusy(u16),
    #[error("every domain 60..99 has DDS participants on this host: stop another demo first")]
    NoFreeDomain,
    #[error("{}: cannot start: {source} (build it with `cargo build --bins`)", bin.display())]
    Spawn {
        bin: PathBuf,
        source: std::io::Error,
    },
    #[error("{name} exited ({status}) before it was ready:\n{log}")]
    Exited {
        name: &'static str,
        status: std::process::ExitStatus,
        log: String,
    },
    #[error("{name} not ready within 20 s; its log: {}", log.display())]
    NotReady { name: &'static str, log: PathBuf },
    #[error(transparent)]
    Client(#[from] ClientError),
    #[error(transparent)]
    Sequence(#[from] SequenceError),
    #[error("{count} stations failed: {list}")]
    StationsFailed { count: usize, list: String },
    #[error("refit refused: {0}")]
    RefitRefused(String),
    #[error(transparent)]
    Calibration(#[from] CalibrationFileError),
    #[error("the corrector did not switch to the new calibration within 10 s")]
    NoReload,
    #[error("a sample after the reload carried calibration {0}")]
    StaleSample(String),
    #[error("{}: {reason}", path.display())]
    Truth { path: PathBuf, reason: String },
    #[error("offline evaluation: {0}")]
    Offline(FitError),
    #[error("cannot start the runtime: {0}")]
    Runtime(std::io::Error),
    #[error("SIGTERM handler: {0}")]
    Signal(std::io::Error),
    #[error("{0}")]
    Stopped(&'static str),
}

pub struct DemoOptions {
    pub output_dir: PathBuf,
    pub plan: Plan,
    pub seed: u64,
    /// "real" or "ideal".
    pub turntable: String,
    /// Where the node binaries are.
    pub bin_dir: PathBuf,
    /// Every `stride`-th test position is measured.
    pub stride: usize,
    pub per_position: usize,
    /// Fail unless the live accuracy after the refit is within the bound.
    pub check: bool,
}

impl DemoOptions {
    fn ideal(&self) -> bool {
        self.turntable == "ideal"
    }
}

/// A domain with no DDS participant on 127.0.0.1: probed by binding the
/// discovery ports of its first participant indices.
pub fn free_domain(candidates: impl IntoIterator<Item = u16>) -> Option<u16> {
    candidates.into_iter().filter(|&d| d <= 232).find(|&d| {
        (0..4u32).all(|i| {
            let port = 7400 + 250 * u32::from(d) + 10 + 2 * i;
            std::net::UdpSocket::bind(("127.0.0.1", port as u16)).is_ok()
        })
    })
}

fn file_error(path: &Path) -> impl FnOnce(std::io::Error) -> DemoError + '_ {
    move |source| DemoError::File {
        path: path.to_path_buf(),
        source,
    }
}

/// Starts a node with `-p` for each of `params` and waits for its "ready" line.
fn spawn(
    bin_dir: &Path,
    name: &'static str,
    domain: u16,
    params: &[String],
    dir: &Path,
) -> Result<Proc, DemoError> {
    let log = dir.join(format!("{name}.log"));
    let file = std::fs::File::create(&log).map_err(file_error(&log))?;
    let bin = bin_dir.join(name);
    let mut cmd = Command::new(&bin);
    cmd.arg("--ros-args");
    for p in params {
        cmd.args(["-p", p]);
    }
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("RMW_IMPLEMENTATION")
        .stdout(Stdio::null())
        .stderr(file);
    let mut proc =
        Proc::spawn(&mut cmd, name).map_err(|source| DemoError::Spawn { bin, source })?;
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let mut text = String::new();
        let _ = std::fs::File::open(&log).and_then(|mut f| f.read_to_string(&mut text));
        if text.contains("ready:") {
            eprintln!(
                "tiltcal demo: {name} started (pid {}, log {})",
                proc.pid(),
                log.display()
            );
            return Ok(proc);
        }
        if let Ok(Some(status)) = proc.child_mut().try_wait() {
            return Err(DemoError::Exited {
                name,
                status,
                log: text,
            });
        }
        if Instant::now() > deadline {
            return Err(DemoError::NotReady { name, log });
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// What the demo measured.
pub struct DemoOutcome {
    pub evaluation: Evaluation,
    pub report: PathBuf,
    pub within_bound: bool,
}

/// The domain: the one given in ROS_DOMAIN_ID if it is free, else a free one.
fn pick_domain() -> Result<u16, DemoError> {
    let given = std::env::var("ROS_DOMAIN_ID")
        .ok()
        .filter(|d| !d.trim().is_empty());
    match given {
        Some(_) => {
            let d = RosEnv::from_env(|k| std::env::var(k).ok())?.domain_id;
            free_domain([d]).ok_or(DemoError::DomainBusy(d))
        }
        None => free_domain(60..100).ok_or(DemoError::NoFreeDomain),
    }
}

/// The three nodes, in the order they must stop (corrector, recorder, stand).
fn start_stack(
    options: &DemoOptions,
    domain: u16,
    cal_path: &Path,
) -> Result<[Proc; 3], DemoError> {
    let dir = &options.output_dir;
    let sim = spawn(
        &options.bin_dir,
        "tiltcal_sim",
        domain,
        &[
            format!("seed:={}", options.seed),
            format!("turntable:={}", options.turntable),
            "rate_hz:=400.0".into(),
            "reliable:=true".into(),
            "slew_rate_deg_s:=3000.0".into(),
            "settle_time_s:=0.02".into(),
            format!("truth_file:={}", dir.join("truth.yaml").display()),
        ],
        dir,
    )?;
    let common = |extra: String| {
        vec![
            format!("calibration_file:={}", cal_path.display()),
            "input_reliable:=true".into(),
            "input_depth:=4000".into(),
            extra,
        ]
    };
    let journal = format!("journal_dir:={}", dir.join("sessions").display());
    let tumble = spawn(
        &options.bin_dir,
        "tiltcal_tumble",
        domain,
        &common(journal),
        dir,
    )?;
    let output = "output_depth:=4000".to_string();
    let correct = spawn(
        &options.bin_dir,
        "tiltcal_correct",
        domain,
        &common(output),
        dir,
    )?;
    Ok([correct, tumble, sim])
}

pub fn run(options: &DemoOptions) -> Result<DemoOutcome, DemoError> {
    let dir = &options.output_dir;
    let _ = std::fs::remove_dir_all(dir.join("sessions"));
    std::fs::create_dir_all(dir).map_err(file_error(dir))?;
    let domain = pick_domain()?;
    eprintln!(
        "tiltcal demo: DDS domain {domain}, on 127.0.0.1 only; output in {}",
        dir.display()
    );
    let cal_path = dir.join("calibration.yaml");
    let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    let identity = calfile::to_yaml(&CalibrationRecord::identity(&now, 1e-5));
    std::fs::write(&cal_path, identity).map_err(file_error(&cal_path))?;
    let stack = start_stack(options, domain, &cal_path)?;
    let env = RosEnv {
        domain_id: domain,
        localhost_only: true,
        rmw: Rmw::FastRtps,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(DemoError::Runtime)?;
    let local = tokio::task::LocalSet::new();
    // Ctrl-C or SIGTERM ends the demo through the same path as an error, so
    // the nodes' guards stop them.
    let result = local.block_on(&runtime, async {
        let shutdown = crate::ros::node::shutdown_signal().map_err(DemoError::Signal)?;
        tokio::select! {
            r = drive(options, &env, &cal_path) => r,
            why = shutdown => Err(DemoError::Stopped(why)),
        }
    });
    drop(stack);
    eprintln!("tiltcal demo: every process it started is stopped");
    result
}

/// Waits until the corrector publishes attitudes under `id`.
async fn wait_for_reload(
    attitude: &ros2_client::Subscription<crate::ros::msgs::Attitude>,
    id: &str,
) -> Result<(), DemoError> {
    use futures::StreamExt;
    let mut stream = Box::pin(attitude.async_stream());
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        match tokio::time::timeout(Duration::from_secs(1), stream.next()).await {
            Ok(Some(Ok((a, _)))) if a.calibration_id == id => return Ok(()),
            _ if Instant::now() > deadline => return Err(DemoError::NoReload),
            _ => {}
        }
    }
}

/// Runs the plan through the stack and asks for the refit.
async fn calibrate(
    client: &RosClient,
    services: &StandServices,
    plan: &Plan,
    timeout: Duration,
) -> Result<(), DemoError> {
    let stations = plan.fit_stations();
    eprintln!(
        "tiltcal demo: 2/5 running the plan: {} stations (move, settle, record)",
        stations.len()
    );
    let seq = SequenceOptions {
        settle_time_s: 0.02,
        duration_s: 0.1,
        sample_count: plan.samples_per_station as u32,
        attempts: 3,
        move_timeout: timeout,
        limits: StandLimits::default(),
    };
    let named: Vec<(String, _)> = stations.iter().map(|s| ("plan".to_string(), *s)).collect();
    sequence::check_plan(&named, &seq.limits)?;
    let report = sequence::run(client, services, &stations, &[], &seq, true).await?;
    if !report.failed.is_empty() {
        return Err(DemoError::StationsFailed {
            count: report.failed.len(),
            list: report.failed.join("; "),
        });
    }
    eprintln!("tiltcal demo: 3/5 refitting");
    let asked = Instant::now();
    let request = TriggerRequest::default();
    let refit = services
        .refit
        .call(&client.node, request, Duration::from_secs(120))
        .await?;
    if !refit.success {
        return Err(DemoError::RefitRefused(refit.message));
    }
    eprintln!(
        "tiltcal demo: refit answered in {:.0} ms: {}",
        asked.elapsed().as_secs_f64() * 1e3,
        refit.message
    );
    Ok(())
}

async fn drive(
    options: &DemoOptions,
    env: &RosEnv,
    cal_path: &Path,
) -> Result<DemoOutcome, DemoError> {
    let mut client = RosClient::new(env, &format!("tiltcal_demo_{}", std::process::id()))?;
    let services = StandServices::new(&mut client, "/tiltcal_sim/move_to", "/tiltcal_tumble")?;
    let attitude = client.subscribe::<crate::ros::msgs::Attitude>(
        "/attitude",
        "tiltcal_msgs",
        "Attitude",
        true,
        4000,
    )?;
    let raw = client.subscribe::<Imu>("/imu/data_raw", "sensor_msgs", "Imu", true, 4000)?;
    let truth = client.subscribe::<StandReference>(
        "/tiltcal_sim/debug/truth",
        "tiltcal_msgs",
        "StandReference",
        true,
        10,
    )?;
    let topics = LiveTopics {
        attitude: &attitude,
        raw: &raw,
        truth: &truth,
    };
    let timeout = Duration::from_secs(20);
    let positions: Vec<_> = options
        .plan
        .test_stations()
        .into_iter()
        .step_by(options.stride.max(1))
        .collect();
    let n = options.per_position;
    eprintln!(
        "tiltcal demo: 1/5 measuring {} test positions live, before calibration",
        positions.len()
    );
    let before = sequence::measure(&client, &services, &topics, &positions, n, timeout).await?;
    calibrate(&client, &services, &options.plan, timeout).await?;
    let new = calfile::load(&cal_path.display().to_string())?;
    eprintln!(
        "tiltcal demo: 4/5 waiting for the running corrector to hot-reload {}",
        new.id()
    );
    wait_for_reload(&attitude, new.id()).await?;
    eprintln!("tiltcal demo: 5/5 measuring the test positions live, after calibration");
    let after = sequence::measure(&client, &services, &topics, &positions, n, timeout).await?;
    if let Some(s) = after.iter().find(|s| s.calibration_id != new.id()) {
        return Err(DemoError::StaleSample(s.calibration_id.clone()));
    }
    score(options, &new, &before, &after)
}

/// The simulator's own sensor (its truth file): the floor on the same samples.
fn read_truth(path: &Path) -> Result<SensorTruth, DemoError> {
    std::fs::read_to_string(path)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_yaml::from_str(&t).map_err(|e| e.to_string()))
        .map_err(|reason| DemoError::Truth {
            path: path.to_path_buf(),
            reason,
        })
}

/// The live samples as an evaluation (before and after), with the floor.
fn live_evaluation(
    sensor: &SensorTruth,
    before: &[LiveSample],
    after: &[LiveSample],
) -> Evaluation {
    let mut ev = Evaluation::default();
    for (samples, after) in [(before, false), (after, true)] {
        for s in samples {
            let incl = s.reference.inclination.to_degrees();
            ev.add(incl, Method::Live { after }, s.attitude, s.truth);
            if after {
                ev.add_standardized(incl, s.attitude, s.sigmas, s.truth);
                let e = nalgebra::Vector3::from(s.raw_mps2) / STANDARD_GRAVITY;
                let floor = Attitude::from_gravity(&sensor.invert(&e));
                ev.add(incl, Method::Floor, floor, s.truth);
            }
        }
    }
    ev
}

/// The offline evaluation of the same plan and seed: what the core reaches.
fn offline_evaluation(options: &DemoOptions) -> Result<Evaluation, DemoError> {
    use crate::sim::{ErrorModel, Turntable, experiment};
    let turntable = if options.ideal() {
        Turntable::Ideal
    } else {
        Turntable::REAL
    };
    let run = experiment::simulate_run(
        &options.plan,
        &ErrorModel::default(),
        turntable,
        options.seed,
    );
    let cal = crate::core::fit::fit(&experiment::fit_rows(&run.fit), &FitOptions::default())
        .map_err(DemoError::Offline)?;
    Ok(crate::eval::evaluate::evaluate(
        &cal,
        None,
        &experiment::test_rows(&run.test),
    ))
}

/// The bound: what the offline evaluation of the core reaches on the same
/// plan and seed (and at least the stated bound), plus two standard errors of
/// the live estimate of an RMS ratio from n samples (1/sqrt(2n)). Returns
/// whether every inclination is within it, and a line per inclination.
fn live_check(ev: &Evaluation, offline: &Evaluation, stated: f64) -> (bool, Vec<String>) {
    let mut within = true;
    let mut lines = Vec::new();
    for i in ev.inclinations_deg() {
        let (Some(live), Some(floor)) = (
            ev.get(i, Method::Live { after: true }),
            ev.get(i, Method::Floor),
        ) else {
            continue;
        };
        for angle in [Angle::Inclination, Angle::Toolface] {
            let pick = |c: &Cell| match angle {
                Angle::Inclination => c.inclination,
                Angle::Toolface => c.toolface,
            };
            let ratio = pick(live).rms() / pick(floor).rms();
            let offline_ratio = match (offline.get(i, FULL), offline.get(i, Method::Floor)) {
                (Some(o), Some(f)) => pick(o).rms() / pick(f).rms(),
                _ => stated,
            };
            let n = pick(live).n as f64;
            let bound = stated.max(offline_ratio) * (1.0 + 2.0 / (2.0 * n).sqrt());
            within &= ratio <= bound;
            lines.push(format!(
                "  I {i:7.3}° {}: live {ratio:.3}, offline {offline_ratio:.3}, bound {bound:.3}{}",
                if angle == Angle::Inclination {
                    "dI"
                } else {
                    "dT"
                },
                if ratio <= bound { "" } else { "  MISSED" }
            ));
        }
    }
    (within, lines)
}

fn score(
    options: &DemoOptions,
    new: &Calibration,
    before: &[LiveSample],
    after: &[LiveSample],
) -> Result<DemoOutcome, DemoError> {
    let sensor = read_truth(&options.output_dir.join("truth.yaml"))?;
    let ev = live_evaluation(&sensor, before, after);
    let offline = offline_evaluation(options)?;
    let (within, lines) = live_check(&ev, &offline, bounds::stated_bound(options.ideal()));
    eprintln!(
        "tiltcal demo: live accuracy after the refit against the offline evaluation (RMS over the floor):\n{}",
        lines.join("\n")
    );
    let rows: Vec<TestRow> = after
        .iter()
        .map(|s| {
            let accel_g = nalgebra::Vector3::from(s.raw_mps2) / STANDARD_GRAVITY;
            TestRow {
                accel_g,
                reference: s.reference,
                truth: s.truth,
                floor: Some(Attitude::from_gravity(&sensor.invert(&accel_g))),
            }
        })
        .collect();
    let mut full = crate::eval::evaluate::evaluate(new, None, &rows);
    full.merge(&ev);
    let report_path = options.output_dir.join("report.html");
    let source = "live samples from the simulated stand after the refit";
    let html = crate::eval::report::html(new, &full, &rows, source);
    crate::io::files::write_atomic(&report_path, |w| {
        std::io::Write::write_all(w, html.as_bytes())
    })
    .map_err(file_error(&report_path))?;
    if options.check && !within {
        eprintln!("tiltcal demo: live accuracy after the refit is outside the bound (see above)");
    }
    Ok(DemoOutcome {
        evaluation: ev,
        report: report_path,
        within_bound: within,
    })
}
