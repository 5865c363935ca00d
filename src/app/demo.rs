//! The one-command demo over ROS 2: starts tiltcal_sim, tiltcal_tumble and
//! tiltcal_correct as processes on a free domain on 127.0.0.1, measures test
//! positions live, runs the plan, refits, lets the corrector hot-reload,
//! measures again, prints the paper's Tables 3 and 4 before and after, writes
//! the report, and stops every process it started.

use crate::core::attitude::STANDARD_GRAVITY;
use crate::core::record::CalibrationRecord;
use crate::core::stations::TestRow;
use crate::eval::evaluate::{Angle, Evaluation, Method};
use crate::io::calfile;
use crate::io::plan::Plan;
use crate::ros::args::{Rmw, RosEnv};
use crate::ros::client::{RosClient, StandServices};
use crate::ros::msgs::*;
use crate::ros::sequence::{self, LiveSample, SequenceOptions};
use crate::sim::SensorTruth;
use crate::sim::stand::StandLimits;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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

/// A node process of the demo, stopped by its PID when dropped.
struct NodeProc {
    child: Child,
    name: &'static str,
    log: PathBuf,
}

impl Drop for NodeProc {
    fn drop(&mut self) {
        let pid = self.child.id().to_string();
        let _ = Command::new("kill").args(["-TERM", &pid]).status();
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        eprintln!(
            "tiltcal demo: {} did not stop on SIGTERM, killing it",
            self.name
        );
        let _ = self.child.kill();
        let _ = self.child.wait();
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

fn spawn(
    bin_dir: &Path,
    name: &'static str,
    domain: u16,
    args: &[String],
    dir: &Path,
) -> Result<NodeProc, String> {
    let log = dir.join(format!("{name}.log"));
    let file = std::fs::File::create(&log).map_err(|e| format!("{}: {e}", log.display()))?;
    let bin = bin_dir.join(name);
    let child = Command::new(&bin)
        .arg("--ros-args")
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("RMW_IMPLEMENTATION")
        .stdout(Stdio::null())
        .stderr(file)
        .spawn()
        .map_err(|e| {
            format!(
                "{}: cannot start: {e} (build it with `cargo build --bins`)",
                bin.display()
            )
        })?;
    let mut proc = NodeProc { child, name, log };
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let mut text = String::new();
        let _ = std::fs::File::open(&proc.log).and_then(|mut f| f.read_to_string(&mut text));
        if text.contains("ready:") {
            eprintln!(
                "tiltcal demo: {name} started (pid {}, log {})",
                proc.child.id(),
                proc.log.display()
            );
            return Ok(proc);
        }
        if let Ok(Some(status)) = proc.child.try_wait() {
            return Err(format!(
                "{name} exited ({status}) before it was ready:\n{text}"
            ));
        }
        if Instant::now() > deadline {
            return Err(format!(
                "{name} not ready within 20 s; its log: {}",
                proc.log.display()
            ));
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

pub fn run(options: &DemoOptions) -> Result<DemoOutcome, String> {
    let dir = &options.output_dir;
    let _ = std::fs::remove_dir_all(dir.join("sessions"));
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let given = std::env::var("ROS_DOMAIN_ID")
        .ok()
        .filter(|d| !d.trim().is_empty());
    let domain = match given.map(|_| RosEnv::from_env(|k| std::env::var(k).ok()).map(|e| e.domain_id)) {
        Some(Err(e)) => return Err(e.to_string()),
        Some(Ok(d)) => free_domain([d]).ok_or_else(|| {
            format!("ROS_DOMAIN_ID={d} is in use by another DDS participant on this host (another demo?); unset it to pick a free one")
        })?,
        None => free_domain(60..100).ok_or("every domain 60..99 has DDS participants on this host: stop another demo first")?,
    };
    eprintln!(
        "tiltcal demo: DDS domain {domain}, on 127.0.0.1 only; output in {}",
        dir.display()
    );
    let cal_path = dir.join("calibration.yaml");
    let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    std::fs::write(
        &cal_path,
        calfile::to_yaml(&CalibrationRecord::identity(&now, 1e-5)),
    )
    .map_err(|e| format!("{}: {e}", cal_path.display()))?;
    let sim = spawn(
        &options.bin_dir,
        "tiltcal_sim",
        domain,
        &[
            "-p".into(),
            format!("seed:={}", options.seed),
            "-p".into(),
            format!("turntable:={}", options.turntable),
            "-p".into(),
            "rate_hz:=400.0".into(),
            "-p".into(),
            "reliable:=true".into(),
            "-p".into(),
            "slew_rate_deg_s:=3000.0".into(),
            "-p".into(),
            "settle_time_s:=0.02".into(),
            "-p".into(),
            format!("truth_file:={}", dir.join("truth.yaml").display()),
        ],
        dir,
    )?;
    let common = |extra: Vec<String>| {
        let mut v = vec![
            "-p".to_string(),
            format!("calibration_file:={}", cal_path.display()),
            "-p".into(),
            "input_reliable:=true".into(),
            "-p".into(),
            "input_depth:=4000".into(),
        ];
        v.extend(extra);
        v
    };
    let tumble = spawn(
        &options.bin_dir,
        "tiltcal_tumble",
        domain,
        &common(vec![
            "-p".into(),
            format!("journal_dir:={}", dir.join("sessions").display()),
        ]),
        dir,
    )?;
    let correct = spawn(
        &options.bin_dir,
        "tiltcal_correct",
        domain,
        &common(vec!["-p".into(), "output_depth:=4000".into()]),
        dir,
    )?;
    let env = RosEnv {
        domain_id: domain,
        localhost_only: true,
        rmw: Rmw::FastRtps,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let local = tokio::task::LocalSet::new();
    // Ctrl-C or SIGTERM ends the demo through the same path as an error, so
    // the nodes' guards stop them.
    let result = local.block_on(&runtime, async {
        let shutdown = crate::ros::node::shutdown_signal()?;
        tokio::select! {
            r = drive(options, &env, &cal_path) => r,
            why = shutdown => Err(why.to_string()),
        }
    });
    drop((correct, tumble, sim));
    eprintln!("tiltcal demo: every process it started is stopped");
    result
}

async fn drive(
    options: &DemoOptions,
    env: &RosEnv,
    cal_path: &Path,
) -> Result<DemoOutcome, String> {
    let mut client = RosClient::new(env, &format!("tiltcal_demo_{}", std::process::id()))?;
    let services = StandServices::new(&mut client, "/tiltcal_sim/move_to", "/tiltcal_tumble")?;
    let attitude =
        client.subscribe::<Attitude>("/attitude", "tiltcal_msgs", "Attitude", true, 4000)?;
    let raw = client.subscribe::<Imu>("/imu/data_raw", "sensor_msgs", "Imu", true, 4000)?;
    let truth = client.subscribe::<StandReference>(
        "/tiltcal_sim/debug/truth",
        "tiltcal_msgs",
        "StandReference",
        true,
        10,
    )?;
    let timeout = Duration::from_secs(20);
    let positions: Vec<_> = options
        .plan
        .test_stations()
        .into_iter()
        .step_by(options.stride.max(1))
        .collect();

    eprintln!(
        "tiltcal demo: 1/5 measuring {} test positions live, before calibration",
        positions.len()
    );
    let before = sequence::measure(
        &client,
        &services,
        &attitude,
        &raw,
        &truth,
        &positions,
        options.per_position,
        timeout,
    )
    .await?;

    let stations = options.plan.fit_stations();
    eprintln!(
        "tiltcal demo: 2/5 running the plan: {} stations (move, settle, record)",
        stations.len()
    );
    let seq = SequenceOptions {
        settle_time_s: 0.02,
        duration_s: 0.1,
        sample_count: options.plan.samples_per_station as u32,
        attempts: 3,
        move_timeout: timeout,
        limits: StandLimits::default(),
    };
    let named: Vec<(String, _)> = stations.iter().map(|s| ("plan".to_string(), *s)).collect();
    sequence::check_plan(&named, &seq.limits)?;
    let report = sequence::run(&client, &services, &stations, &[], &seq, true).await?;
    if !report.failed.is_empty() {
        return Err(format!(
            "{} stations failed: {}",
            report.failed.len(),
            report.failed.join("; ")
        ));
    }

    eprintln!("tiltcal demo: 3/5 refitting");
    let asked = Instant::now();
    let refit = services
        .refit
        .call(
            &client.node,
            TriggerRequest::default(),
            Duration::from_secs(120),
        )
        .await?;
    if !refit.success {
        return Err(format!("refit refused: {}", refit.message));
    }
    eprintln!(
        "tiltcal demo: refit answered in {:.0} ms: {}",
        asked.elapsed().as_secs_f64() * 1e3,
        refit.message
    );
    let new = calfile::load(&cal_path.display().to_string()).map_err(|e| e.to_string())?;

    eprintln!(
        "tiltcal demo: 4/5 waiting for the running corrector to hot-reload {}",
        new.id()
    );
    let reloaded = {
        use futures::StreamExt;
        let mut stream = Box::pin(attitude.async_stream());
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match tokio::time::timeout(Duration::from_secs(1), stream.next()).await {
                Ok(Some(Ok((a, _)))) if a.calibration_id == new.id() => break true,
                _ if Instant::now() > deadline => break false,
                _ => {}
            }
        }
    };
    if !reloaded {
        return Err("the corrector did not switch to the new calibration within 10 s".into());
    }
    eprintln!("tiltcal demo: 5/5 measuring the test positions live, after calibration");
    let after = sequence::measure(
        &client,
        &services,
        &attitude,
        &raw,
        &truth,
        &positions,
        options.per_position,
        timeout,
    )
    .await?;
    if let Some(s) = after.iter().find(|s| s.calibration_id != new.id()) {
        return Err(format!(
            "a sample after the reload carried calibration {}",
            s.calibration_id
        ));
    }

    // The floor: the simulator's own sensor (its truth file), on the same samples.
    let truth_path = options.output_dir.join("truth.yaml");
    let sensor: SensorTruth = std::fs::read_to_string(&truth_path)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_yaml::from_str(&t).map_err(|e| e.to_string()))
        .map_err(|e| format!("{}: {e}", truth_path.display()))?;
    let mut ev = Evaluation::default();
    let add = |ev: &mut Evaluation, samples: &[LiveSample], after: bool| {
        for s in samples {
            let incl = s.reference.inclination.to_degrees();
            ev.add(incl, Method::Live { after }, s.attitude, s.truth);
            if after {
                let e = nalgebra::Vector3::from(s.raw_mps2) / STANDARD_GRAVITY;
                ev.add(
                    incl,
                    Method::Floor,
                    crate::core::attitude::Attitude::from_gravity(&sensor.invert(&e)),
                    s.truth,
                );
            }
        }
    };
    add(&mut ev, &before, false);
    add(&mut ev, &after, true);
    // The bound: what the offline evaluation of the core reaches on the same
    // plan and seed (and at least the stated 1.1 or 1.3), plus two standard
    // errors of the live estimate of an RMS ratio from n samples (1/sqrt(2n)).
    let stated = if options.turntable == "ideal" {
        1.1
    } else {
        1.3
    };
    let turntable = if options.turntable == "ideal" {
        crate::sim::Turntable::Ideal
    } else {
        crate::sim::Turntable::REAL
    };
    let offline = {
        let run = crate::sim::experiment::simulate_run(
            &options.plan,
            &crate::sim::ErrorModel::default(),
            turntable,
            options.seed,
        );
        let cal = crate::core::fit::fit(
            &crate::sim::experiment::fit_rows(&run.fit),
            &crate::core::fit::FitOptions::default(),
        )
        .map_err(|e| format!("offline evaluation: {e}"))?;
        crate::eval::evaluate::evaluate(&cal, None, &crate::sim::experiment::test_rows(&run.test))
    };
    let full = Method::Balance(crate::core::fit::DEFAULT_BALANCE_VARIANT);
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
            let pick = |c: &crate::eval::evaluate::Cell| match angle {
                Angle::Inclination => c.inclination,
                Angle::Toolface => c.toolface,
            };
            let ratio = pick(live).rms() / pick(floor).rms();
            let offline_ratio = match (offline.get(i, full), offline.get(i, Method::Floor)) {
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
    eprintln!(
        "tiltcal demo: live accuracy after the refit against the offline evaluation (RMS over the floor):\n{}",
        lines.join("\n")
    );
    let rows: Vec<TestRow> = after
        .iter()
        .map(|s| TestRow {
            accel_g: nalgebra::Vector3::from(s.raw_mps2) / STANDARD_GRAVITY,
            reference: s.reference,
            truth: s.truth,
            floor: Some(crate::core::attitude::Attitude::from_gravity(
                &sensor.invert(&(nalgebra::Vector3::from(s.raw_mps2) / STANDARD_GRAVITY)),
            )),
        })
        .collect();
    let mut full = crate::eval::evaluate::evaluate(&new, None, &rows);
    full.merge(&ev);
    let report_path = options.output_dir.join("report.html");
    let html = crate::eval::report::html(
        &new,
        &full,
        &rows,
        "live samples from the simulated stand after the refit",
    );
    crate::io::files::write_atomic(&report_path, |w| {
        std::io::Write::write_all(w, html.as_bytes())
    })
    .map_err(|e| format!("{}: {e}", report_path.display()))?;
    if options.check && !within {
        eprintln!("tiltcal demo: live accuracy after the refit is outside the bound (see above)");
    }
    Ok(DemoOutcome {
        evaluation: ev,
        report: report_path,
        within_bound: within,
    })
}
