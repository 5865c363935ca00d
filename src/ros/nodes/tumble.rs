//! `tiltcal_tumble`: records turntable stations into a journal that survives
//! a crash, and refits the calibration on a service call. [`Recorder`] is the
//! node without DDS (requests, deduplication, one station at a time, the
//! session, the refit's bookkeeping), so tests drive it directly; a
//! [`RefitJob`] runs off the loop; `run` wires them to topics and services.

use crate::core::fit::FitOptions;
use crate::core::recorder::{
    self, RecordedStation, RecorderSettings, Recording, StationRequest, fit_rows,
};
use crate::core::refit::{self, RefitError, RefitGates};
use crate::core::stations::TestRow;
use crate::eval::evaluate::evaluate;
use crate::io::calfile::{self, CalibrationFileError};
use crate::io::journal::{self, Journal, JournalError};
use crate::ros::args::LogLevel;
use crate::ros::dds;
use crate::ros::msgs::*;
use crate::ros::node::{BaseEvent, NodeBase, NodeError, NodeHelp, Startup, Status, run_or_exit};
use crate::ros::params::{Configurable, NodeParams, Param, ParamError, ParamTable, input_qos};
use futures::{FutureExt, StreamExt};
use ros2_client::RmwRequestId;
use std::path::{Path, PathBuf};
use std::time::Duration;
use thiserror::Error;

pub const HELP: NodeHelp = NodeHelp {
    name: "tiltcal_tumble",
    summary: "tiltcal_tumble: record turntable stations and refit the calibration on ROS 2.

Subscribes to imu/data_raw (sensor_msgs/Imu) and turntable/reference
(tiltcal_msgs/StandReference). Services: ~/record_station
(tiltcal_msgs/RecordStation), ~/refit and ~/clear (std_srvs/Trigger).
Publishes calibration/updated (std_msgs/String, transient local: the new id)
and /diagnostics.

Every accepted station is appended to the session journal and synced to disk
before the reply; a restarted node resumes the session. `tiltcal fit` reads a
journal as it reads a CSV.",
};

/// The node's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct TumbleSettings {
    pub journal_dir: String,
    pub calibration_file: String,
    pub history_dir: String,
    pub recorder: RecorderSettings,
    pub gates: RefitGates,
    pub tool_serial: String,
    pub input_reliable: bool,
    pub input_depth: usize,
}

impl Default for TumbleSettings {
    fn default() -> Self {
        Self {
            journal_dir: "tiltcal_sessions".into(),
            calibration_file: "calibration.yaml".into(),
            history_dir: String::new(),
            recorder: RecorderSettings::default(),
            gates: RefitGates::default(),
            tool_serial: String::new(),
            input_reliable: false,
            input_depth: 50,
        }
    }
}

impl NodeParams for TumbleSettings {
    fn table() -> Vec<Param<Self>> {
        type S = TumbleSettings;
        [
            Param::new("journal_dir", "Directory of the session journals.", |s: &mut S| {
                &mut s.journal_dir
            })
            .read_only(),
            Param::new(
                "calibration_file",
                "Where a refit writes the calibration.",
                |s: &mut S| &mut s.calibration_file,
            ),
            Param::new(
                "history_dir",
                "Where replaced calibrations are kept; empty: history/ beside the calibration.",
                |s: &mut S| &mut s.history_dir,
            ),
            Param::new(
                "settle_time_s",
                "Default settle time before collecting, s.",
                |s: &mut S| &mut s.recorder.settle_time_s,
            )
            .range(0.0, 3600.0),
            Param::new("duration_s", "Default data time per station, s.", |s: &mut S| {
                &mut s.recorder.duration_s
            })
            .range(0.001, 3600.0),
            Param::new(
                "sample_count",
                "Default averaged samples per station.",
                |s: &mut S| &mut s.recorder.sample_count,
            )
            .range(1.0, 10_000.0),
            Param::new(
                "static_spread_mps2",
                "Largest 1σ of raw samples for a static tool, m/s².",
                |s: &mut S| &mut s.recorder.static_spread_mps2,
            )
            .range(1e-9, 100.0),
            Param::new(
                "no_data_timeout_s",
                "Time without a sample that fails a station, s.",
                |s: &mut S| &mut s.recorder.no_data_timeout_s,
            )
            .range(0.01, 600.0),
            Param::new(
                "max_residual_g",
                "Largest tumble residual RMS a refit may leave in a band, g.",
                |s: &mut S| &mut s.gates.max_residual_g,
            )
            .range(1e-9, 1.0),
            Param::new(
                "improvement_margin",
                "How much worse than the active calibration a refit may be at the balance positions (fraction).",
                |s: &mut S| &mut s.gates.margin,
            )
            .range(-1.0, 10.0),
            Param::new(
                "tool_serial",
                "Tool serial number written into the calibration.",
                |s: &mut S| &mut s.tool_serial,
            ),
        ]
        .into_iter()
        .chain(input_qos(
            |s: &mut S| &mut s.input_reliable,
            |s: &mut S| &mut s.input_depth,
        ))
        .collect()
    }
}

/// Why a refit installed nothing.
#[derive(Debug, Error)]
pub enum RefitFailure {
    #[error("refused: the active calibration cannot be read, so it cannot be compared: {0}")]
    ActiveUnreadable(CalibrationFileError),
    #[error(transparent)]
    Gate(#[from] RefitError),
    #[error("refit not installed: {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// A refit that passed its gates and is on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct Installed {
    pub id: String,
    pub summary: String,
}

/// What a refit needs, cloned off the loop.
#[derive(Debug, Clone)]
pub struct RefitJob {
    pub stations: Vec<RecordedStation>,
    pub gates: RefitGates,
    pub calibration_file: PathBuf,
    pub history_dir: PathBuf,
    pub options: FitOptions,
}

fn write_file(path: &Path, text: &str) -> Result<(), RefitFailure> {
    crate::io::files::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes())).map_err(
        |source| RefitFailure::Write {
            path: path.to_path_buf(),
            source,
        },
    )
}

impl RefitJob {
    /// Fit, gates, then the files. Nothing on disk changes unless every gate passed.
    pub fn run(self) -> Result<Installed, RefitFailure> {
        // The active calibration is what the new one must not be worse than: a
        // file that is there but unreadable refuses the refit rather than skip the gate.
        let active = if self.calibration_file.exists() {
            Some(
                calfile::load(&self.calibration_file.display().to_string())
                    .map_err(RefitFailure::ActiveUnreadable)?,
            )
        } else {
            None
        };
        let result = refit::refit(&self.stations, active.as_ref(), &self.gates, &self.options)?;
        let cal = &result.calibration;
        // The report beside the calibration, scored against the session's references.
        let report_path = self.calibration_file.with_extension("report.html");
        let rows: Vec<TestRow> = fit_rows(&self.stations)
            .iter()
            .map(|r| TestRow {
                accel_g: r.accel_g,
                reference: r.reference,
                truth: r.reference,
                floor: None,
            })
            .collect();
        let html = crate::eval::report::html(
            cal,
            &evaluate(cal, None, &rows),
            &rows,
            "the session's own stations (references as truth)",
        );
        if let Some(old) = &active {
            std::fs::create_dir_all(&self.history_dir).map_err(|source| RefitFailure::Write {
                path: self.history_dir.clone(),
                source,
            })?;
            let kept = self.history_dir.join(format!("{}.yaml", old.id()));
            write_file(&kept, &calfile::to_yaml(&old.record))?;
        }
        write_file(&self.calibration_file, &calfile::to_yaml(&cal.record))?;
        write_file(&report_path, &html)?;
        Ok(Installed {
            id: cal.id().to_string(),
            summary: format!(
                "{}; written to {}, report {}",
                result.summary,
                self.calibration_file.display(),
                report_path.display()
            ),
        })
    }
}

fn refused(message: String) -> RecordStationResponse {
    RecordStationResponse {
        success: false,
        message,
        ..Default::default()
    }
}

fn trigger(success: bool, message: impl Into<String>) -> TriggerResponse {
    TriggerResponse {
        success,
        message: message.into(),
    }
}

/// The recorder node without DDS. `Id` identifies a request to reply to.
pub struct Recorder<Id> {
    table: ParamTable<TumbleSettings>,
    settings: TumbleSettings,
    journal_dir: PathBuf,
    session: u32,
    journal: Journal,
    /// The station being recorded: who asked, the state, the request's key.
    recording: Option<(Id, Recording, String)>,
    refit_running: bool,
    last_refit: String,
    /// What last went wrong (a journal write, a refused refit), for diagnostics.
    problem: Option<String>,
    stand_settled: Option<bool>,
    log: Vec<(LogLevel, String)>,
}

impl<Id> Recorder<Id> {
    /// Resumes the newest session in `journal_dir` (or starts the first).
    pub fn open(settings: TumbleSettings) -> Result<Self, JournalError> {
        let journal_dir = PathBuf::from(&settings.journal_dir);
        let session = journal::newest_session(&journal_dir);
        let (journal, warnings) = Journal::open(&journal::session_path(&journal_dir, session))?;
        Ok(Self {
            table: ParamTable::default(),
            settings,
            journal_dir,
            session,
            journal,
            recording: None,
            refit_running: false,
            last_refit: "none".into(),
            problem: None,
            stand_settled: None,
            log: warnings
                .into_iter()
                .map(|w| (LogLevel::Warn, format!("journal: {w}")))
                .collect(),
        })
    }

    pub fn drain_log(&mut self) -> Vec<(LogLevel, String)> {
        std::mem::take(&mut self.log)
    }

    pub fn session(&self) -> u32 {
        self.session
    }

    pub fn journal(&self) -> &Journal {
        &self.journal
    }

    /// A raw sample (m/s²) at `now`.
    pub fn sample(&mut self, now: f64, accel: [f64; 3]) {
        if let Some((_, rec, _)) = self.recording.as_mut() {
            rec.push(now, accel);
        }
    }

    /// The stand's latest reference.
    pub fn reference(&mut self, settled: bool) {
        self.stand_settled = Some(settled);
    }

    /// A `record_station` request; `key` identifies the request across
    /// resends and restarts. Returns an immediate reply, or none when the
    /// recording started (or this very request is being recorded).
    pub fn record(
        &mut self,
        id: Id,
        key: String,
        req: &RecordStationRequest,
        now: f64,
    ) -> Option<(Id, RecordStationResponse)> {
        // The same request delivered again (a client's resend, or a reliable
        // writer's history after our restart): answer it from the journal, or
        // let the recording under way answer it.
        if let Some(done) = self.journal.stations.iter().find(|s| s.request == key) {
            let response = RecordStationResponse {
                success: true,
                message: format!("station {} already recorded for this request", done.id),
                station_id: done.id,
                mean: done.mean(),
                spread: done.spread,
                count: done.samples.len() as u32,
            };
            return Some((id, response));
        }
        if self.recording.as_ref().is_some_and(|(_, _, k)| *k == key) {
            return None;
        }
        if self.recording.is_some() {
            let reply = refused("refused: another station is being recorded".into());
            return Some((id, reply));
        }
        let request = StationRequest {
            inclination: req.inclination,
            toolface: req.toolface,
            settle_time_s: req.settle_time,
            sample_count: req.sample_count,
            duration_s: req.duration,
        };
        match recorder::plan(&request, &self.settings.recorder) {
            Ok(plan) => {
                self.log.push((LogLevel::Info, format!(
                    "recording station {} at I {:.3}° T {:.3}°: settle {} s, {} s of data into {} samples",
                    self.journal.next_id(), plan.inclination_deg, plan.toolface_deg, plan.settle_time_s, plan.duration_s, plan.sample_count)));
                if self.stand_settled == Some(false) {
                    self.log.push((
                        LogLevel::Warn,
                        "the stand reports it has not settled".into(),
                    ));
                }
                let rec = Recording::start(plan, &self.settings.recorder, now);
                self.recording = Some((id, rec, key));
                None
            }
            Err(reason) => Some((id, refused(format!("refused: {reason}")))),
        }
    }

    /// The station under way, once it is done: journaled (and synced) before
    /// the reply that this returns.
    pub fn poll(&mut self, now: f64) -> Option<(Id, RecordStationResponse)> {
        let result = self.recording.as_ref()?.1.poll(now)?;
        let (id, rec, key) = self.recording.take()?;
        let recorded = match result {
            Err(reason) => {
                self.log
                    .push((LogLevel::Warn, format!("station not recorded: {reason}")));
                return Some((id, refused(format!("not recorded: {reason}"))));
            }
            Ok(recorded) => recorded,
        };
        let station = RecordedStation {
            id: self.journal.next_id(),
            inclination_deg: rec.plan.inclination_deg,
            toolface_deg: rec.plan.toolface_deg,
            samples: recorded.averaged.clone(),
            spread: recorded.spread,
            request: key,
        };
        let (mean, station_id) = (station.mean(), station.id);
        // Synced to disk before the reply: an acknowledged station survives a crash.
        let response = match self.journal.append(station) {
            Ok(()) => RecordStationResponse {
                success: true,
                message: format!(
                    "station {station_id} recorded in session {} ({} raw samples)",
                    self.session, recorded.raw_count
                ),
                station_id,
                mean,
                spread: recorded.spread,
                count: recorded.averaged.len() as u32,
            },
            Err(e) => {
                self.problem = Some(format!("journal write failed: {e}"));
                self.log
                    .push((LogLevel::Error, format!("journal write failed: {e}")));
                refused(format!("not recorded: journal write failed: {e}"))
            }
        };
        Some((id, response))
    }

    /// A refit request: the job to run off the loop, or the refusal.
    pub fn refit_job(&mut self, created: String) -> Result<RefitJob, TriggerResponse> {
        if self.refit_running {
            return Err(trigger(false, "refused: a refit is running"));
        }
        self.refit_running = true;
        let calibration_file = PathBuf::from(&self.settings.calibration_file);
        let history_dir = if self.settings.history_dir.is_empty() {
            calibration_file
                .parent()
                .unwrap_or(Path::new("."))
                .join("history")
        } else {
            PathBuf::from(&self.settings.history_dir)
        };
        let job = RefitJob {
            stations: self.journal.stations.clone(),
            gates: self.settings.gates,
            calibration_file,
            history_dir,
            options: FitOptions {
                created,
                tool_serial: Some(self.settings.tool_serial.clone()).filter(|s| !s.is_empty()),
            },
        };
        self.log.push((
            LogLevel::Info,
            format!("refit of {} stations started", job.stations.len()),
        ));
        Ok(job)
    }

    /// A refit has ended: the reply, and the id to announce if it installed.
    pub fn refit_done(
        &mut self,
        result: Result<Installed, RefitFailure>,
    ) -> (TriggerResponse, Option<String>) {
        self.refit_running = false;
        let (response, announce) = match result {
            Ok(done) => {
                self.problem = None;
                (trigger(true, done.summary), Some(done.id))
            }
            Err(reason) => {
                self.problem = Some(format!("last refit refused: {reason}"));
                (trigger(false, reason.to_string()), None)
            }
        };
        let level = if response.success {
            LogLevel::Info
        } else {
            LogLevel::Warn
        };
        self.log
            .push((level, format!("refit: {}", response.message)));
        self.last_refit = response.message.clone();
        (response, announce)
    }

    /// Closes the session and starts the next; old sessions are kept.
    pub fn clear(&mut self) -> TriggerResponse {
        let response = if self.recording.is_some() {
            trigger(false, "refused: a station is being recorded")
        } else {
            let next = journal::newest_session(&self.journal_dir).max(self.session) + 1;
            match Journal::open(&journal::session_path(&self.journal_dir, next)) {
                Ok((j, _)) => {
                    let m = format!(
                        "session {} closed with {} stations (kept at {}); session {next} started",
                        self.session,
                        self.journal.stations.len(),
                        self.journal.path().display()
                    );
                    self.journal = j;
                    self.session = next;
                    trigger(true, m)
                }
                Err(e) => trigger(false, format!("cannot start a new session: {e}")),
            }
        };
        self.log.push((LogLevel::Info, response.message.clone()));
        response
    }

    /// The node is stopping: the station under way is answered, not recorded.
    pub fn stop(&mut self) -> Option<(Id, RecordStationResponse)> {
        let (id, _, _) = self.recording.take()?;
        Some((id, refused("not recorded: the node is stopping".into())))
    }

    pub fn health(&self) -> Status {
        let message = if let Some(p) = &self.problem {
            p.clone()
        } else if self.recording.is_some() {
            "recording a station".into()
        } else if self.refit_running {
            "refitting".into()
        } else {
            "idle".into()
        };
        Status {
            level: if self.problem.is_some() {
                level::WARN
            } else {
                level::OK
            },
            what: "recording",
            message,
            hardware_id: self.settings.tool_serial.clone(),
            values: vec![
                ("session".into(), self.session.to_string()),
                ("journal".into(), self.journal.path().display().to_string()),
                ("stations".into(), self.journal.stations.len().to_string()),
                ("last_refit".into(), self.last_refit.clone()),
            ],
        }
    }
}

impl<Id> Configurable for Recorder<Id> {
    type Settings = TumbleSettings;

    fn table(&self) -> &ParamTable<TumbleSettings> {
        &self.table
    }

    fn settings(&self) -> &TumbleSettings {
        &self.settings
    }

    fn apply(&mut self, _changed: &[String], proposed: TumbleSettings) -> Result<(), ParamError> {
        self.settings = proposed;
        Ok(())
    }
}

/// The process: settings from the command line, the journal, the loop.
pub fn main() {
    let table = ParamTable::<TumbleSettings>::default();
    let startup = Startup::from_process(&HELP, &table);
    let recorder = Recorder::open(startup.settings.clone()).unwrap_or_else(|e| {
        eprintln!("{}: error: {e}", HELP.name);
        std::process::exit(1)
    });
    run_or_exit(HELP.name, run(startup, table, recorder));
}

/// A stable key for a request: its writer and sequence number.
fn request_key(id: &RmwRequestId) -> String {
    journal::key(&format!("{:?}/{}", id.writer_gid, id.sequence_number))
}

fn now_rfc3339() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}

/// The node's topics and services.
struct Wiring {
    imu: ros2_client::Subscription<Imu>,
    reference: ros2_client::Subscription<StandReference>,
    updated: ros2_client::Publisher<String>,
    record: ros2_client::Server<RecordStationRequest, RecordStationResponse>,
    refit: ros2_client::Server<TriggerRequest, TriggerResponse>,
    clear: ros2_client::Server<TriggerRequest, TriggerResponse>,
}

fn wire(base: &mut NodeBase, s: &TumbleSettings) -> Result<Wiring, NodeError> {
    let input = dds::qos(s.input_reliable, s.input_depth, false);
    Ok(Wiring {
        imu: base.subscription("imu/data_raw", IMU, input.clone())?,
        reference: base.subscription("turntable/reference", STAND_REFERENCE, input)?,
        updated: base.publisher("calibration/updated", STRING, dds::qos(true, 1, true))?,
        record: base.server("~/record_station", RECORD_STATION)?,
        refit: base.server("~/refit", TRIGGER)?,
        clear: base.server("~/clear", TRIGGER)?,
    })
}

/// The journal's warnings (a torn tail cut off) first, then the ready line.
fn announce_ready(base: &NodeBase, recorder: &mut Recorder<RmwRequestId>) {
    for (level, line) in recorder.drain_log() {
        base.log(level, &line);
    }
    base.log(LogLevel::Info, &ready_line(base, recorder));
}

fn ready_line(base: &NodeBase, recorder: &Recorder<RmwRequestId>) -> String {
    format!(
        "ready: session {} ({}) with {} stations, recording {} under the {:?} mapping",
        recorder.session(),
        recorder.journal().path().display(),
        recorder.journal().stations.len(),
        base.args.resolve("imu/data_raw"),
        base.mapping
    )
}

type RefitDone = (RmwRequestId, Result<Installed, RefitFailure>);

/// Off the loop: recording and the other services go on meanwhile.
fn spawn_refit(
    id: RmwRequestId,
    job: RefitJob,
    done: tokio::sync::mpsc::UnboundedSender<RefitDone>,
) {
    tokio::task::spawn_blocking(move || {
        let _ = done.send((id, job.run()));
    });
}

async fn run(
    startup: Startup<TumbleSettings>,
    table: ParamTable<TumbleSettings>,
    mut recorder: Recorder<RmwRequestId>,
) -> Result<(), NodeError> {
    let mut base = NodeBase::start(&startup, &table)?;
    let Wiring {
        imu: imu_sub,
        reference: ref_sub,
        updated: updated_pub,
        record,
        refit: refit_srv,
        clear,
    } = wire(&mut base, &startup.settings)?;
    announce_ready(&base, &mut recorder);
    let (refit_tx, mut refit_rx) = tokio::sync::mpsc::unbounded_channel();
    let mut events = base.events()?;
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    let mut imu_stream = Box::pin(imu_sub.async_stream());
    let mut ref_stream = Box::pin(ref_sub.async_stream());
    let mut record_s = record.receive_request_stream();
    let mut refit_s = refit_srv.receive_request_stream();
    let mut clear_s = clear.receive_request_stream();
    let why = loop {
        futures::select! {
            sample = imu_stream.select_next_some() => {
                if let Ok((imu, _)) = sample {
                    let a = &imu.linear_acceleration;
                    recorder.sample(base.now(), [a.x, a.y, a.z]);
                }
            }
            reference = ref_stream.select_next_some() => {
                if let Ok((r, _)) = reference {
                    recorder.reference(r.settled);
                }
            }
            request = record_s.select_next_some() => {
                let Ok((id, req)) = request else { continue };
                if let Some((id, reply)) = recorder.record(id, request_key(&id), &req, base.now()) {
                    dds::reply(&record, id, reply);
                }
            }
            _ = tick.tick().fuse() => {
                if let Some((id, reply)) = recorder.poll(base.now()) {
                    dds::reply(&record, id, reply);
                }
            }
            request = refit_s.select_next_some() => {
                let Ok((id, _)) = request else { continue };
                match recorder.refit_job(now_rfc3339()) {
                    Err(reply) => dds::reply(&refit_srv, id, reply),
                    Ok(job) => spawn_refit(id, job, refit_tx.clone()),
                }
            }
            done = refit_rx.recv().fuse() => {
                let Some((id, result)) = done else { continue };
                let (reply, announce) = recorder.refit_done(result);
                if let Some(new_id) = announce && let Err(e) = updated_pub.publish(new_id.clone()) {
                    base.log(LogLevel::Error, &format!("cannot announce {new_id}: {e:?}"));
                }
                dds::reply(&refit_srv, id, reply);
            }
            request = clear_s.select_next_some() => {
                let Ok((id, _)) = request else { continue };
                dds::reply(&clear, id, recorder.clear());
            }
            event = events.next().fuse() => match event {
                BaseEvent::Stop(why) => break why,
                BaseEvent::Param(id, call) => base.serve_params(&mut recorder, id, call),
                BaseEvent::Diagnostics => base.publish_status(recorder.health()),
            },
        }
        for (level, line) in recorder.drain_log() {
            base.log(level, &line);
        }
    };
    if let Some((id, reply)) = recorder.stop() {
        dds::reply(&record, id, reply);
    }
    drop(events);
    base.leave(why).await;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("tiltcal-recorder-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn settings(d: &Path) -> TumbleSettings {
        TumbleSettings {
            journal_dir: d.join("sessions").display().to_string(),
            calibration_file: d.join("cal.yaml").display().to_string(),
            recorder: RecorderSettings {
                settle_time_s: 0.1,
                duration_s: 0.8,
                ..RecorderSettings::default()
            },
            ..TumbleSettings::default()
        }
    }

    fn request() -> RecordStationRequest {
        RecordStationRequest {
            inclination: 0.5,
            toolface: 1.0,
            ..Default::default()
        }
    }

    /// Feeds 100 Hz samples from `from` to `to` and polls, as the node's loop does.
    fn feed(r: &mut Recorder<u32>, from: f64, to: f64) -> Option<(u32, RecordStationResponse)> {
        let mut t = from;
        while t < to {
            r.sample(t, [4.0, 1.0, -8.0]);
            if let Some(done) = r.poll(t) {
                return Some(done);
            }
            t += 0.01;
        }
        None
    }

    #[test]
    fn records_one_station_at_a_time_and_answers_a_repeat_from_the_journal() {
        let d = dir("record");
        let mut r = Recorder::<u32>::open(settings(&d)).unwrap();
        assert!(r.record(1, "a1".into(), &request(), 0.0).is_none());
        // Another request while recording is refused; the same one waits.
        let (id, busy) = r.record(2, "a2".into(), &request(), 0.05).unwrap();
        assert!(id == 2 && !busy.success && busy.message.contains("another station"));
        assert!(r.record(1, "a1".into(), &request(), 0.05).is_none());
        let (id, done) = feed(&mut r, 0.0, 2.0).unwrap();
        assert!(
            id == 1 && done.success && done.count == 8,
            "{}",
            done.message
        );
        // Journaled before the reply: a new recorder on the same directory has it,
        // and answers the same request from the journal without recording.
        let mut again = Recorder::<u32>::open(settings(&d)).unwrap();
        assert_eq!(again.journal().stations.len(), 1);
        let (_, repeat) = again.record(9, "a1".into(), &request(), 0.0).unwrap();
        assert!(repeat.success && repeat.message.contains("already recorded"));
        assert_eq!(repeat.station_id, done.station_id);
        // Clear starts the next session and keeps the old one.
        assert!(again.clear().success);
        assert_eq!(again.session(), 2);
        assert_eq!(journal::sessions(&d.join("sessions")), vec![1, 2]);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn bad_requests_and_silence_are_refused_with_the_reason() {
        let d = dir("refuse");
        let mut r = Recorder::<u32>::open(settings(&d)).unwrap();
        let bad = RecordStationRequest {
            inclination: 4.0,
            ..request()
        };
        let (_, e) = r.record(1, "a".into(), &bad, 0.0).unwrap();
        assert!(
            !e.success && e.message.contains("outside [0, 180°]"),
            "{}",
            e.message
        );
        assert!(r.record(2, "b".into(), &request(), 0.0).is_none());
        let (_, e) = (0..200).find_map(|k| r.poll(k as f64 * 0.02)).unwrap();
        assert!(
            !e.success && e.message.contains("no data arriving"),
            "{}",
            e.message
        );
        assert!(r.journal().stations.is_empty());
        // A refit of an empty session is refused by its gate, and a second
        // refit while one runs is refused.
        let job = r.refit_job("now".into()).unwrap();
        assert!(
            r.refit_job("now".into())
                .unwrap_err()
                .message
                .contains("running")
        );
        let (reply, announce) = r.refit_done(job.run());
        assert!(!reply.success && reply.message.contains("no stations") && announce.is_none());
        assert!(r.health().message.contains("last refit refused"));
        let _ = std::fs::remove_dir_all(&d);
    }
}
