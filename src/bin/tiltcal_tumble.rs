//! `tiltcal_tumble`: records turntable stations into a journal that survives
//! a crash, and refits the calibration on a service call. A thin adapter:
//! recording is `tiltcal::core::recorder`, the journal `tiltcal::io::journal`, the refit
//! and its gates `tiltcal::core::refit`.

use futures::{FutureExt, StreamExt};
use ros2_client::{MessageTypeName, Node, RmwRequestId};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tiltcal::core::fit::FitOptions;
use tiltcal::core::recorder::RecordedStation;
use tiltcal::core::recorder::{self, RecorderSettings, Recording, StationRequest};
use tiltcal::core::refit::{self, RefitGates};
use tiltcal::core::stations::TestRow;
use tiltcal::eval::evaluate::evaluate;
use tiltcal::io::calfile;
use tiltcal::io::journal::{self, Journal};
use tiltcal::ros::args::{LogLevel, ParamValue};
use tiltcal::ros::dds::{self, ParamSpec, ParameterHost, ParameterServices};
use tiltcal::ros::msgs::*;
use tiltcal::ros::node::{
    Startup, as_f64, leave, now_stamp, run_or_exit, shutdown_signal, start_node,
};

const NODE: &str = "tiltcal_tumble";

const HELP: &str = "tiltcal_tumble: record turntable stations and refit the calibration on ROS 2.

Subscribes to imu/data_raw (sensor_msgs/Imu) and turntable/reference
(tiltcal_msgs/StandReference). Services: ~/record_station
(tiltcal_msgs/RecordStation), ~/refit and ~/clear (std_srvs/Trigger).
Publishes calibration/updated (std_msgs/String, transient local: the new id)
and /diagnostics.

Every accepted station is appended to the session journal and synced to disk
before the reply; a restarted node resumes the session. `tiltcal fit` reads a
journal as it reads a CSV.

Usage: tiltcal_tumble --ros-args [-p name:=value]... [--params-file FILE]
                      [-r from:=to]... [-r __ns:=/ns] [-r __node:=name]

Parameters (see params/tiltcal_tumble.yaml):
  journal_dir, calibration_file, history_dir, settle_time_s, duration_s,
  sample_count, static_spread_mps2, no_data_timeout_s, max_residual_g,
  improvement_margin, tool_serial, input_reliable, input_depth

Environment: ROS_DOMAIN_ID; RMW_IMPLEMENTATION picks the service wire format;
DDS stays on 127.0.0.1 unless ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET.
Exit codes: 0 clean stop, 1 a start-up error, 2 a bad command line.";

fn specs() -> Vec<ParamSpec> {
    let s = ParamSpec::new;
    let d = RecorderSettings::default();
    let g = RefitGates::default();
    vec![
        s(
            "journal_dir",
            ParamValue::String("tiltcal_sessions".into()),
            "Directory of the session journals.",
            true,
            None,
        ),
        s(
            "calibration_file",
            ParamValue::String("calibration.yaml".into()),
            "Where a refit writes the calibration.",
            false,
            None,
        ),
        s(
            "history_dir",
            ParamValue::String(String::new()),
            "Where replaced calibrations are kept; empty: history/ beside the calibration.",
            false,
            None,
        ),
        s(
            "settle_time_s",
            ParamValue::Double(d.settle_time_s),
            "Default settle time before collecting, s.",
            false,
            Some((0.0, 3600.0)),
        ),
        s(
            "duration_s",
            ParamValue::Double(d.duration_s),
            "Default data time per station, s.",
            false,
            Some((0.001, 3600.0)),
        ),
        s(
            "sample_count",
            ParamValue::Integer(d.sample_count as i64),
            "Default averaged samples per station.",
            false,
            Some((1.0, 10_000.0)),
        ),
        s(
            "static_spread_mps2",
            ParamValue::Double(d.static_spread_mps2),
            "Largest 1σ of raw samples for a static tool, m/s².",
            false,
            Some((1e-9, 100.0)),
        ),
        s(
            "no_data_timeout_s",
            ParamValue::Double(d.no_data_timeout_s),
            "Time without a sample that fails a station, s.",
            false,
            Some((0.01, 600.0)),
        ),
        s(
            "max_residual_g",
            ParamValue::Double(g.max_residual_g),
            "Largest tumble residual RMS a refit may leave in a band, g.",
            false,
            Some((1e-9, 1.0)),
        ),
        s(
            "improvement_margin",
            ParamValue::Double(g.margin),
            "How much worse than the active calibration a refit may be at the balance positions (fraction).",
            false,
            Some((-1.0, 10.0)),
        ),
        s(
            "tool_serial",
            ParamValue::String(String::new()),
            "Tool serial number written into the calibration.",
            false,
            None,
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
            ParamValue::Integer(50),
            "Input history depth.",
            true,
            Some((1.0, 100_000.0)),
        ),
    ]
}

fn main() {
    let specs = specs();
    let startup = Startup::from_process(NODE, HELP, &specs);
    let dir = PathBuf::from(startup.string("journal_dir"));
    let session = journal::sessions(&dir).last().copied().unwrap_or(1);
    let (journal, warnings) =
        Journal::open(&journal::session_path(&dir, session)).unwrap_or_else(|e| {
            eprintln!("{NODE}: error: {e}");
            std::process::exit(1)
        });
    run_or_exit(NODE, run(startup, specs, session, journal, warnings));
}

/// Settings the parameter services may change.
struct Settings {
    recorder: RecorderSettings,
    gates: RefitGates,
    calibration_file: String,
    history_dir: String,
    tool_serial: String,
}

struct Host<'a> {
    node: &'a Node,
    specs: &'a [ParamSpec],
    settings: &'a mut Settings,
}

impl ParameterHost for Host<'_> {
    fn specs(&self) -> &[ParamSpec] {
        self.specs
    }

    fn node(&self) -> &Node {
        self.node
    }

    fn apply(&mut self, name: &str, value: &ParamValue) -> Result<(), String> {
        let s = &mut self.settings;
        let x = as_f64(value);
        match (name, value) {
            ("settle_time_s", _) => s.recorder.settle_time_s = x,
            ("duration_s", _) => s.recorder.duration_s = x,
            ("sample_count", _) => s.recorder.sample_count = x as u32,
            ("static_spread_mps2", _) => s.recorder.static_spread_mps2 = x,
            ("no_data_timeout_s", _) => s.recorder.no_data_timeout_s = x,
            ("max_residual_g", _) => s.gates.max_residual_g = x,
            ("improvement_margin", _) => s.gates.margin = x,
            ("calibration_file", ParamValue::String(v)) => s.calibration_file = v.clone(),
            ("history_dir", ParamValue::String(v)) => s.history_dir = v.clone(),
            ("tool_serial", ParamValue::String(v)) => s.tool_serial = v.clone(),
            _ => return Err(format!("`{name}` cannot be changed")),
        }
        Ok(())
    }
}

/// What a refit job needs, cloned off the loop.
struct RefitJob {
    stations: Vec<RecordedStation>,
    gates: RefitGates,
    calibration_file: PathBuf,
    history_dir: PathBuf,
    options: FitOptions,
}

/// Runs off the sample loop: fit, gates, then the files. Nothing on disk
/// changes unless every gate passed.
fn run_refit(job: RefitJob) -> Result<(String, String), String> {
    // The active calibration is what the new one must not be worse than: a
    // file that is there but unreadable refuses the refit rather than skip the gate.
    let active = if job.calibration_file.exists() {
        Some(
            calfile::load(&job.calibration_file.display().to_string()).map_err(|e| {
                format!(
                    "refused: the active calibration cannot be read, so it cannot be compared: {e}"
                )
            })?,
        )
    } else {
        None
    };
    let result = refit::refit(&job.stations, active.as_ref(), &job.gates, &job.options)?;
    let cal = &result.calibration;
    let write_err =
        |p: &Path, e: std::io::Error| format!("refit not installed: {}: {e}", p.display());
    // The report first, beside the calibration: scored against the session's references.
    let report_path = job.calibration_file.with_extension("report.html");
    let rows: Vec<TestRow> = recorder::fit_rows(&job.stations)
        .iter()
        .map(|r| TestRow {
            accel_g: r.accel_g,
            reference: r.reference,
            truth: r.reference,
            floor: None,
        })
        .collect();
    let ev = evaluate(cal, None, &rows);
    let html = tiltcal::eval::report::html(
        cal,
        &ev,
        &rows,
        "the session's own stations (references as truth)",
    );
    if let Some(old) = &active {
        std::fs::create_dir_all(&job.history_dir).map_err(|e| write_err(&job.history_dir, e))?;
        let kept = job.history_dir.join(format!("{}.yaml", old.id()));
        let text = calfile::to_yaml(&old.record);
        tiltcal::io::files::write_atomic(&kept, |w| std::io::Write::write_all(w, text.as_bytes()))
            .map_err(|e| write_err(&kept, e))?;
    }
    let yaml = calfile::to_yaml(&cal.record);
    tiltcal::io::files::write_atomic(&job.calibration_file, |w| {
        std::io::Write::write_all(w, yaml.as_bytes())
    })
    .map_err(|e| write_err(&job.calibration_file, e))?;
    tiltcal::io::files::write_atomic(&report_path, |w| {
        std::io::Write::write_all(w, html.as_bytes())
    })
    .map_err(|e| write_err(&report_path, e))?;
    Ok((
        cal.id().to_string(),
        format!(
            "{}; written to {}, report {}",
            result.summary,
            job.calibration_file.display(),
            report_path.display()
        ),
    ))
}

async fn run(
    startup: Startup,
    specs: Vec<ParamSpec>,
    mut session: u32,
    mut journal: Journal,
    warnings: Vec<String>,
) -> Result<(), String> {
    let (ros, env) = (&startup.args, &startup.env);
    let (_context, mut node, logger) = start_node(&startup)?;
    for w in &warnings {
        logger.log(&node, LogLevel::Warn, &format!("journal: {w}"));
    }
    let mapping = dds::service_mapping(env);
    let e = |e: ros2_client::CreateError| e.to_string();
    let topic = |node: &mut Node,
                 n: &str,
                 pkg: &str,
                 ty: &str,
                 q: &ros2_client::QosProfile|
     -> Result<_, String> {
        node.create_topic(
            &dds::name(&ros.resolve(n))?,
            MessageTypeName::new(pkg, ty),
            q,
        )
        .map_err(e)
    };
    let input_qos = dds::qos(
        startup.flag("input_reliable"),
        startup.number("input_depth") as usize,
        false,
    );
    let imu_topic = topic(
        &mut node,
        "imu/data_raw",
        "sensor_msgs",
        "Imu",
        &dds::qos(true, 10, false),
    )?;
    let imu_sub = node
        .create_subscription::<Imu>(&imu_topic, Some(input_qos.clone()))
        .map_err(e)?;
    let ref_topic = topic(
        &mut node,
        "turntable/reference",
        "tiltcal_msgs",
        "StandReference",
        &dds::qos(true, 10, false),
    )?;
    let ref_sub = node
        .create_subscription::<StandReference>(&ref_topic, Some(input_qos))
        .map_err(e)?;
    let latched = dds::qos(true, 1, true);
    let updated_topic = topic(
        &mut node,
        "calibration/updated",
        "std_msgs",
        "String",
        &latched,
    )?;
    let updated_pub = node
        .create_publisher::<String>(&updated_topic, Some(latched))
        .map_err(e)?;
    let diag_topic = topic(
        &mut node,
        "/diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
        &dds::qos(true, 10, false),
    )?;
    let diag_pub = node
        .create_publisher::<DiagnosticArray>(&diag_topic, None)
        .map_err(e)?;
    let record = dds::server::<RecordStationRequest, RecordStationResponse>(
        &mut node,
        mapping,
        &ros.resolve("~/record_station"),
        "tiltcal_msgs",
        "RecordStation",
    )?;
    let refit_srv = dds::server::<TriggerRequest, TriggerResponse>(
        &mut node,
        mapping,
        &ros.resolve("~/refit"),
        "std_srvs",
        "Trigger",
    )?;
    let clear = dds::server::<TriggerRequest, TriggerResponse>(
        &mut node,
        mapping,
        &ros.resolve("~/clear"),
        "std_srvs",
        "Trigger",
    )?;
    let params = ParameterServices::new(&mut node, &ros.fully_qualified_node_name(), mapping)?;

    let mut settings = Settings {
        recorder: RecorderSettings {
            settle_time_s: startup.number("settle_time_s"),
            duration_s: startup.number("duration_s"),
            sample_count: startup.number("sample_count") as u32,
            static_spread_mps2: startup.number("static_spread_mps2"),
            no_data_timeout_s: startup.number("no_data_timeout_s"),
        },
        gates: RefitGates {
            max_residual_g: startup.number("max_residual_g"),
            margin: startup.number("improvement_margin"),
        },
        calibration_file: startup.string("calibration_file"),
        history_dir: startup.string("history_dir"),
        tool_serial: startup.string("tool_serial"),
    };
    let journal_dir = PathBuf::from(startup.string("journal_dir"));
    logger.log(
        &node,
        LogLevel::Info,
        &format!(
            "ready: session {session} ({}) with {} stations, recording {} under the {:?} mapping",
            journal.path().display(),
            journal.stations.len(),
            ros.resolve("imu/data_raw"),
            mapping
        ),
    );

    let started = Instant::now();
    let now = || started.elapsed().as_secs_f64();
    let mut recording: Option<(RmwRequestId, Recording, String)> = None;
    let mut refit_running = false;
    let mut last_refit = String::from("none");
    // What last went wrong (a journal write, a refused refit), for diagnostics.
    let mut problem: Option<String> = None;
    let mut last_reference: Option<StandReference> = None;
    let (refit_tx, mut refit_rx) =
        tokio::sync::mpsc::unbounded_channel::<(RmwRequestId, Result<(String, String), String>)>();

    let mut shutdown = Box::pin(shutdown_signal()?.fuse());
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    let mut diag_tick = tokio::time::interval(Duration::from_secs(1));
    let mut imu_stream = Box::pin(imu_sub.async_stream());
    let mut ref_stream = Box::pin(ref_sub.async_stream());
    let mut record_s = record.receive_request_stream();
    let mut refit_s = refit_srv.receive_request_stream();
    let mut clear_s = clear.receive_request_stream();
    let mut param_s = params.requests();

    let refused = |message: String| RecordStationResponse {
        success: false,
        message,
        ..Default::default()
    };

    loop {
        futures::select! {
            sample = imu_stream.select_next_some() => {
                if let (Ok((imu, _)), Some((_, rec, _))) = (sample, recording.as_mut()) {
                    let a = &imu.linear_acceleration;
                    rec.push(now(), [a.x, a.y, a.z]);
                }
            }
            reference = ref_stream.select_next_some() => {
                if let Ok((r, _)) = reference {
                    last_reference = Some(r);
                }
            }
            request = record_s.select_next_some() => {
                let Ok((id, req)) = request else { continue };
                // The same request delivered again (a client's resend, or a
                // reliable writer's history after our restart): answer it from
                // the journal, or let the recording under way answer it.
                let key = journal::key(&format!("{:?}/{}", id.writer_gid, id.sequence_number));
                if let Some(done) = journal.stations.iter().find(|s| s.request == key) {
                    dds::reply(&record, id, RecordStationResponse {
                        success: true,
                        message: format!("station {} already recorded for this request", done.id),
                        station_id: done.id,
                        mean: done.mean(),
                        spread: done.spread,
                        count: done.samples.len() as u32,
                    });
                    continue;
                }
                if recording.as_ref().is_some_and(|(_, _, k)| *k == key) {
                    continue;
                }
                if recording.is_some() {
                    dds::reply(&record, id, refused("refused: another station is being recorded".into()));
                    continue;
                }
                let request = StationRequest {
                    inclination: req.inclination,
                    toolface: req.toolface,
                    settle_time_s: req.settle_time,
                    sample_count: req.sample_count,
                    duration_s: req.duration,
                };
                match recorder::plan(&request, &settings.recorder) {
                    Ok(plan) => {
                        logger.log(&node, LogLevel::Info, &format!(
                            "recording station {} at I {:.3}° T {:.3}°: settle {} s, {} s of data into {} samples",
                            journal.next_id(), plan.inclination_deg, plan.toolface_deg, plan.settle_time_s, plan.duration_s, plan.sample_count));
                        if let Some(r) = &last_reference && !r.settled {
                            logger.log(&node, LogLevel::Warn, "the stand reports it has not settled");
                        }
                        recording = Some((id, Recording::start(plan, &settings.recorder, now()), key));
                    }
                    Err(reason) => dds::reply(&record, id, refused(format!("refused: {reason}"))),
                }
            }
            _ = tick.tick().fuse() => {
                let Some(result) = recording.as_ref().and_then(|(_, rec, _)| rec.poll(now())) else { continue };
                let (id, rec, key) = recording.take().unwrap();
                let response = match result {
                    Err(reason) => {
                        logger.log(&node, LogLevel::Warn, &format!("station not recorded: {reason}"));
                        refused(format!("not recorded: {reason}"))
                    }
                    Ok(recorded) => {
                        let station = RecordedStation {
                            id: journal.next_id(),
                            inclination_deg: rec.plan.inclination_deg,
                            toolface_deg: rec.plan.toolface_deg,
                            samples: recorded.averaged.clone(),
                            spread: recorded.spread,
                            request: key,
                        };
                        let mean = station.mean();
                        let station_id = station.id;
                        // Synced to disk before the reply: an acknowledged station survives a crash.
                        match journal.append(station) {
                            Ok(()) => RecordStationResponse {
                                success: true,
                                message: format!("station {station_id} recorded in session {session} ({} raw samples)", recorded.raw_count),
                                station_id,
                                mean,
                                spread: recorded.spread,
                                count: recorded.averaged.len() as u32,
                            },
                            Err(e) => {
                                problem = Some(format!("journal write failed: {e}"));
                                logger.log(&node, LogLevel::Error, &format!("journal write failed: {e}"));
                                refused(format!("not recorded: journal write failed: {e}"))
                            }
                        }
                    }
                };
                dds::reply(&record, id, response);
            }
            request = refit_s.select_next_some() => {
                let Ok((id, _)) = request else { continue };
                if refit_running {
                    dds::reply(&refit_srv, id, TriggerResponse { success: false, message: "refused: a refit is running".into() });
                    continue;
                }
                refit_running = true;
                let calibration_file = PathBuf::from(&settings.calibration_file);
                let history_dir = if settings.history_dir.is_empty() {
                    calibration_file.parent().unwrap_or(Path::new(".")).join("history")
                } else {
                    PathBuf::from(&settings.history_dir)
                };
                let job = RefitJob {
                    stations: journal.stations.clone(),
                    gates: settings.gates,
                    calibration_file,
                    history_dir,
                    options: FitOptions {
                        created: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
                        tool_serial: Some(settings.tool_serial.clone()).filter(|s| !s.is_empty()),
                    },
                };
                logger.log(&node, LogLevel::Info, &format!("refit of {} stations started", job.stations.len()));
                let tx = refit_tx.clone();
                // Off the loop: recording and the other services go on meanwhile.
                tokio::task::spawn_blocking(move || {
                    let _ = tx.send((id, run_refit(job)));
                });
            }
            done = refit_rx.recv().fuse() => {
                let Some((id, result)) = done else { continue };
                refit_running = false;
                let (success, message) = match result {
                    Ok((new_id, summary)) => {
                        if let Err(e) = updated_pub.publish(new_id.clone()) {
                            logger.log(&node, LogLevel::Error, &format!("cannot announce {new_id}: {e:?}"));
                        }
                        (true, summary)
                    }
                    Err(reason) => {
                        problem = Some(format!("last refit refused: {reason}"));
                        (false, reason)
                    }
                };
                if success {
                    problem = None;
                }
                logger.log(&node, if success { LogLevel::Info } else { LogLevel::Warn }, &format!("refit: {message}"));
                last_refit = message.clone();
                dds::reply(&refit_srv, id, TriggerResponse { success, message });
            }
            request = clear_s.select_next_some() => {
                let Ok((id, _)) = request else { continue };
                let response = if recording.is_some() {
                    TriggerResponse { success: false, message: "refused: a station is being recorded".into() }
                } else {
                    let next = journal::sessions(&journal_dir).last().copied().unwrap_or(session) + 1;
                    match Journal::open(&journal::session_path(&journal_dir, next)) {
                        Ok((j, _)) => {
                            let m = format!("session {session} closed with {} stations (kept at {}); session {next} started",
                                journal.stations.len(), journal.path().display());
                            journal = j;
                            session = next;
                            TriggerResponse { success: true, message: m }
                        }
                        Err(e) => TriggerResponse { success: false, message: format!("cannot start a new session: {e}") },
                    }
                };
                logger.log(&node, LogLevel::Info, &response.message);
                dds::reply(&clear, id, response);
            }
            r = param_s.select_next_some() => {
                let mut host = Host { node: &node, specs: &specs, settings: &mut settings };
                params.serve(&mut host, r);
            }
            _ = diag_tick.tick().fuse() => {
                let status = DiagnosticStatus {
                    level: if problem.is_some() { level::WARN } else { level::OK },
                    name: format!("{}: recording", logger.name),
                    message: if let Some(p) = &problem { p.clone() } else if recording.is_some() { "recording a station".into() } else if refit_running { "refitting".into() } else { "idle".into() },
                    hardware_id: settings.tool_serial.clone(),
                    values: vec![
                        KeyValue { key: "session".into(), value: session.to_string() },
                        KeyValue { key: "journal".into(), value: journal.path().display().to_string() },
                        KeyValue { key: "stations".into(), value: journal.stations.len().to_string() },
                        KeyValue { key: "last_refit".into(), value: last_refit.clone() },
                    ],
                };
                let _ = diag_pub.publish(DiagnosticArray { header: Header { stamp: now_stamp(), frame_id: String::new() }, status: vec![status] });
            }
            why = shutdown => {
                logger.log(&node, LogLevel::Info, &format!("{why}, leaving DDS"));
                break;
            }
        }
    }
    if let Some((id, _, _)) = recording.take() {
        dds::reply(
            &record,
            id,
            refused("not recorded: the node is stopping".into()),
        );
    }
    leave(&node).await;
    Ok(())
}
