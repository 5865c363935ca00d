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
use crate::core::stations::{StandAccuracy, TestRow};
use crate::eval::evaluate::evaluate;
use crate::io::bag::{
    Buffered, IMU_TOPIC, IMU_TYPE, REFERENCE_TOPIC, STAND_REFERENCE_TYPE, SessionBag,
};
use crate::io::calfile::{self, CalibrationFileError};
use crate::io::journal::{self, Journal, JournalError, JournalLock};
use crate::io::requests::{Logged, Outcome, RequestLog, Service};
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
    pub refit_timeout_s: f64,
    /// A private key file (PKCS#8 PEM): what a refit installs is signed with it.
    pub signing_key_file: String,
    /// Public key files (PEM): the active calibration must be signed by one.
    pub trusted_keys: Vec<String>,
    pub input_reliable: bool,
    pub input_depth: usize,
    /// Also record each station's raw Imu and reference messages into a bag
    /// beside the session journal.
    pub record_bag: bool,
    /// The stand's positioning accuracy a refit weights the stations by,
    /// 1σ degrees [inclination, tool face], optionally with the shared
    /// errors [offset, wobble] (`StandAccuracy`).
    pub stand_accuracy_deg: Vec<f64>,
    /// Whether a refit fits the tool-face harmonics (`FitOptions`).
    pub toolface_harmonics: bool,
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
            refit_timeout_s: 60.0,
            signing_key_file: String::new(),
            trusted_keys: Vec::new(),
            input_reliable: false,
            input_depth: 50,
            record_bag: false,
            stand_accuracy_deg: Vec::new(),
            toolface_harmonics: true,
        }
    }
}

impl NodeParams for TumbleSettings {
    fn table() -> Vec<Param<Self>> {
        type S = TumbleSettings;
        [
            Param::new(
                "journal_dir",
                "Directory of the session journals.",
                |s: &mut S| &mut s.journal_dir,
            )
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
            Param::new(
                "duration_s",
                "Default data time per station, s.",
                |s: &mut S| &mut s.recorder.duration_s,
            )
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
                "record_bag",
                "Also record each station's raw messages into a bag beside the journal.",
                |s: &mut S| &mut s.record_bag,
            )
            .read_only(),
        ]
        .into_iter()
        .chain(refit_params())
        .chain(input_qos(
            |s: &mut S| &mut s.input_reliable,
            |s: &mut S| &mut s.input_depth,
        ))
        .collect()
    }

    fn validate(&self) -> Result<(), ParamError> {
        if self.stand_accuracy_deg.is_empty() {
            return Ok(());
        }
        StandAccuracy::checked_degrees(&self.stand_accuracy_deg)
            .map(|_| ())
            .map_err(|reason| ParamError::refused("stand_accuracy_deg", reason))
    }
}

impl TumbleSettings {
    /// The stand accuracy a refit uses (checked when it was set): the
    /// default where the parameter is empty (not set).
    pub fn stand_accuracy(&self) -> StandAccuracy {
        StandAccuracy::checked_degrees(&self.stand_accuracy_deg)
            .unwrap_or(StandAccuracy::from_degrees(StandAccuracy::DEFAULT_DEG))
    }
}

/// The parameters of refits: gates, time limit, signing.
fn refit_params() -> Vec<Param<TumbleSettings>> {
    type S = TumbleSettings;
    vec![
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
                "stand_accuracy_deg",
                "The stand's positioning accuracy, 1σ degrees [inclination, tool face], each 0 to 1: a refit weights every station by its noise plus this. Two more values [.., offset, wobble] declare errors stations share (a tilt offset per commanded inclination, each component of a tool-face axis wobble), which a refit then fits and takes out of the references, the live inclination sigmas carrying what is left of them. Empty: not set (tiltcal sequence sets it from a plan's stand_accuracy_deg; else 0.001).",
                |s: &mut S| &mut s.stand_accuracy_deg,
            ),
            Param::new(
                "toolface_harmonics",
                "Whether a refit fits the tool-face harmonics across inclination (2T, 3T); false for a stand whose tool-face axis wobbles and stand_accuracy_deg does not declare it, since near vertical the wobble looks like a sensor's 2T (as tiltcal fit --no-toolface-harmonics).",
                |s: &mut S| &mut s.toolface_harmonics,
            ),
            Param::new(
                "tool_serial",
                "Tool serial number written into the calibration.",
                |s: &mut S| &mut s.tool_serial,
            ),
            Param::new(
                "refit_timeout_s",
                "Time a refit may take before it is cancelled and refused, s.",
                |s: &mut S| &mut s.refit_timeout_s,
            )
            .range(0.1, 3600.0),
            Param::new(
                "signing_key_file",
                "Private key (PKCS#8 PEM) that signs what a refit installs; empty: unsigned.",
                |s: &mut S| &mut s.signing_key_file,
            ),
            Param::new(
                "trusted_keys",
                "Public key files (PEM); when set, the active calibration must be signed by one of them.",
                |s: &mut S| &mut s.trusted_keys,
            )
            .read_only(),
    ]
}

/// Who may still change the files: the refit job, or (after a timeout) no
/// one. The job takes `Installing` before its first write; a timeout takes
/// `Cancelled` only while the job is still `Fitting`, so the reply to a
/// timed-out refit is true: nothing was installed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefitPhase {
    Fitting,
    Installing,
    Cancelled,
}

/// The phase of one refit, shared between its thread and the node's loop.
#[derive(Debug)]
pub struct RefitControl(std::sync::Mutex<RefitPhase>);

impl Default for RefitControl {
    fn default() -> Self {
        Self(std::sync::Mutex::new(RefitPhase::Fitting))
    }
}

impl RefitControl {
    fn phase(&self) -> std::sync::MutexGuard<'_, RefitPhase> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The job's claim on the files; false if the refit was cancelled.
    pub fn start_installing(&self) -> bool {
        let mut p = self.phase();
        if *p == RefitPhase::Fitting {
            *p = RefitPhase::Installing;
        }
        *p == RefitPhase::Installing
    }

    /// The timeout's claim; false if the job already writes (then its own
    /// result is the answer).
    pub fn cancel(&self) -> bool {
        let mut p = self.phase();
        if *p == RefitPhase::Fitting {
            *p = RefitPhase::Cancelled;
        }
        *p == RefitPhase::Cancelled
    }
}

/// Why a refit installed nothing.
#[derive(Debug, Error)]
pub enum RefitFailure {
    #[error("refused: the active calibration cannot be read, so it cannot be compared: {0}")]
    ActiveUnreadable(CalibrationFileError),
    #[error(transparent)]
    Gate(#[from] RefitError),
    #[error("refit not installed: {0}")]
    Signing(#[from] crate::io::signing::SigningError),
    #[error("refit not installed: {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "refused: the refit did not finish within refit_timeout_s ({seconds} s); nothing was installed"
    )]
    TimedOut { seconds: f64 },
}

/// A refit that passed its gates and is on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct Installed {
    pub id: String,
    pub summary: String,
    /// The new calibration, written and synced beside its final name; the
    /// node logs the outcome and then renames it into place (`commit`).
    pub staged: PathBuf,
    pub target: PathBuf,
}

/// Where a refit stages the calibration it installs.
pub fn staged_path(calibration_file: &Path) -> PathBuf {
    let mut name = calibration_file.as_os_str().to_owned();
    name.push(".next");
    PathBuf::from(name)
}

/// Renames a staged calibration into place and syncs the directory.
fn commit(staged: &Path, target: &Path) -> std::io::Result<()> {
    std::fs::rename(staged, target)?;
    let dir = target
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::File::open(dir)?.sync_all()
}

/// What a refit needs, cloned off the loop.
#[derive(Debug, Clone)]
pub struct RefitJob {
    pub stations: Vec<RecordedStation>,
    pub gates: RefitGates,
    pub calibration_file: PathBuf,
    pub history_dir: PathBuf,
    pub options: FitOptions,
    /// Which refit of this node it is, to match its result.
    pub serial: u64,
    /// Signs what is installed (empty: unsigned).
    pub signing_key_file: String,
    /// The active calibration must be signed by one of these (none: any).
    pub trusted: Vec<ed25519_dalek::VerifyingKey>,
    pub control: std::sync::Arc<RefitControl>,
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
    /// Fit, gates, then the files, in this order: the report, the replaced
    /// calibration into the history, the new calibration (atomically); the
    /// node announces it after. Nothing on disk changes unless every gate
    /// passed, and the calibration changes only once everything before it is
    /// written, so a failed refit leaves the calibration as it was.
    pub fn run(self) -> Result<Installed, RefitFailure> {
        // The active calibration is what the new one must not be worse than: a
        // file that is there but unreadable refuses the refit rather than skip the gate.
        let active = if self.calibration_file.exists() {
            let path = self.calibration_file.display().to_string();
            Some(
                calfile::load_verified(&path, &self.trusted)
                    .map_err(RefitFailure::ActiveUnreadable)?,
            )
        } else {
            None
        };
        let key = Some(&self.signing_key_file)
            .filter(|p| !p.is_empty())
            .map(|p| crate::io::signing::load_signing_key(Path::new(p)))
            .transpose()?;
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
        if !self.control.start_installing() {
            return Err(RefitFailure::TimedOut { seconds: f64::NAN });
        }
        write_file(&report_path, &html)?;
        if let Some(old) = &active {
            std::fs::create_dir_all(&self.history_dir).map_err(|source| RefitFailure::Write {
                path: self.history_dir.clone(),
                source,
            })?;
            let kept = self.history_dir.join(format!("{}.yaml", old.id()));
            write_file(&kept, &calfile::to_yaml(&old.record))?;
        }
        let record = match &key {
            Some(k) => crate::io::signing::sign(cal.record.clone(), k),
            None => cal.record.clone(),
        };
        let staged = staged_path(&self.calibration_file);
        write_file(&staged, &calfile::to_yaml(&record))?;
        Ok(Installed {
            id: cal.id().to_string(),
            summary: format!(
                "{}; written to {}, report {}",
                result.summary,
                self.calibration_file.display(),
                report_path.display()
            ),
            staged,
            target: self.calibration_file.clone(),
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

/// A refit running off the loop.
struct RefitUnderWay<Id> {
    id: Id,
    key: String,
    started: f64,
    serial: u64,
    control: std::sync::Arc<RefitControl>,
}

fn station_reply(o: &Outcome) -> RecordStationResponse {
    RecordStationResponse {
        success: o.success,
        message: o.message.clone(),
        station_id: o.station,
        mean: o.mean,
        spread: o.spread,
        count: o.count,
    }
}

fn station_outcome(r: &RecordStationResponse) -> Outcome {
    Outcome {
        success: r.success,
        message: r.message.clone(),
        station: r.station_id,
        count: r.count,
        mean: r.mean,
        spread: r.spread,
    }
}

const INTERRUPTED: &str = "refused: this request was under way when the recorder stopped; it is not run again (send a new request)";

/// The recorder node without DDS. `Id` identifies a request to reply to.
pub struct Recorder<Id> {
    table: ParamTable<TumbleSettings>,
    settings: TumbleSettings,
    journal_dir: PathBuf,
    /// One recorder per journal directory.
    _lock: JournalLock,
    /// Every request and its outcome, so that none runs twice.
    requests: RequestLog,
    /// Keys one of which must have signed the active calibration (none: any).
    trusted: Vec<ed25519_dalek::VerifyingKey>,
    session: u32,
    journal: Journal,
    /// The station being recorded: who asked, the state, the request's key.
    recording: Option<(Id, Recording, String)>,
    /// The refit under way: who asked, when, its serial and its control.
    refit: Option<RefitUnderWay<Id>>,
    refits: u64,
    last_refit: String,
    /// What last went wrong (a journal write, a refused refit), for diagnostics.
    problem: Option<String>,
    stand_settled: Option<bool>,
    log: Vec<(LogLevel, String)>,
    /// With `record_bag`: the session's bag (opened at its first station),
    /// the stand's last reference, and the station's messages so far.
    bag: Option<SessionBag>,
    last_reference: Option<Buffered>,
    bag_buffer: Vec<Buffered>,
}

/// The session's bag beside its journal: `session-NNNN_bag`.
pub fn session_bag_path(journal_dir: &Path, session: u32) -> PathBuf {
    journal_dir.join(format!("session-{session:04}_bag"))
}

fn log_time_ns(now: f64) -> u64 {
    (now.max(0.0) * 1e9).round() as u64
}

impl<Id> Recorder<Id> {
    /// Resumes the newest session in `journal_dir` (or starts the first).
    pub fn open(settings: TumbleSettings) -> Result<Self, JournalError> {
        let journal_dir = PathBuf::from(&settings.journal_dir);
        let lock = JournalLock::acquire(&journal_dir)?;
        let (requests, mut warnings) = RequestLog::open(&journal_dir)?;
        // A logged clear whose session file a crash kept from being made
        // still counts: the log is what the replies said.
        let session = requests
            .sessions_started()
            .chain([journal::newest_session(&journal_dir)])
            .max()
            .unwrap_or(1);
        let (journal, more) = Journal::open(&journal::session_path(&journal_dir, session))?;
        warnings.extend(more);
        let recover = staged_path(Path::new(&settings.calibration_file)).exists();
        let mut recorder = Self {
            table: ParamTable::default(),
            settings,
            journal_dir,
            _lock: lock,
            requests,
            trusted: Vec::new(),
            session,
            journal,
            recording: None,
            refit: None,
            refits: 0,
            last_refit: "none".into(),
            problem: None,
            stand_settled: None,
            bag: None,
            last_reference: None,
            bag_buffer: Vec::new(),
            log: warnings
                .into_iter()
                .map(|w| (LogLevel::Warn, format!("journal: {w}")))
                .collect(),
        };
        if recover {
            recorder.recover_staged();
        }
        Ok(recorder)
    }

    pub fn drain_log(&mut self) -> Vec<(LogLevel, String)> {
        std::mem::take(&mut self.log)
    }

    /// Requires the active calibration to be signed by one of `keys`.
    pub fn trust(&mut self, keys: Vec<ed25519_dalek::VerifyingKey>) {
        self.trusted = keys;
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

    /// A raw Imu message at `now`: a sample, and with `record_bag` kept for
    /// the station's bag while a station is recorded.
    pub fn imu(&mut self, now: f64, imu: &Imu) {
        let a = &imu.linear_acceleration;
        self.sample(now, [a.x, a.y, a.z]);
        if self.settings.record_bag && self.recording.is_some() {
            self.bag_buffer
                .push(Buffered::new(IMU_TOPIC, IMU_TYPE, log_time_ns(now), imu));
        }
    }

    /// The stand's reference message at `now` (see `imu`).
    pub fn stand(&mut self, now: f64, reference: &StandReference) {
        self.reference(reference.settled);
        if self.settings.record_bag {
            let kept = Buffered::new(
                REFERENCE_TOPIC,
                STAND_REFERENCE_TYPE,
                log_time_ns(now),
                reference,
            );
            if self.recording.is_some() {
                self.bag_buffer.push(kept.clone());
            }
            self.last_reference = Some(kept);
        }
    }

    /// Writes the station's messages into the session's bag (synced).
    fn write_station_bag(&mut self, station_id: u32) -> Result<(), String> {
        let messages = std::mem::take(&mut self.bag_buffer);
        if self.bag.is_none() {
            let dir = session_bag_path(&self.journal_dir, self.session);
            self.bag = Some(SessionBag::open(&dir).map_err(|e| e.to_string())?);
        }
        let bag = self.bag.as_mut().expect("opened above");
        bag.append(&format!("station-{station_id:04}"), &messages)
            .map_err(|e| e.to_string())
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
        // writer's history after our restart): answered from the request log,
        // from the journal (a station recorded before the log existed), or by
        // the recording under way.
        if let Some(Logged::Done(_, o)) = self.requests.get(&key) {
            return Some((id, station_reply(o)));
        }
        // Journaled but its outcome not logged (a crash between the two
        // syncs): the station is the outcome; logged now.
        if let Some(done) = self.journal.stations.iter().find(|s| s.request == key) {
            let response = RecordStationResponse {
                success: true,
                message: format!("station {} already recorded for this request", done.id),
                station_id: done.id,
                mean: done.mean(),
                spread: done.spread,
                count: done.samples.len() as u32,
            };
            return Some((id, self.answered(&key, Service::RecordStation, response)));
        }
        if let Some(Logged::Interrupted(_)) = self.requests.get(&key)
            && self.recording.as_ref().is_none_or(|r| r.2 != key)
        {
            return Some((id, refused(INTERRUPTED.into())));
        }
        if self.recording.as_ref().is_some_and(|(_, _, k)| *k == key) {
            return None;
        }
        if self.recording.is_some() {
            let reply = refused("refused: another station is being recorded".into());
            return Some((id, self.answered(&key, Service::RecordStation, reply)));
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
                if let Err(e) = self.requests.started(&key, Service::RecordStation) {
                    let reply = refused(format!("refused: the request log cannot be written: {e}"));
                    return Some((id, reply));
                }
                let rec = Recording::start(plan, &self.settings.recorder, now);
                self.recording = Some((id, rec, key));
                // The station's bag starts with the stand's last reference.
                self.bag_buffer = self.last_reference.iter().cloned().collect();
                None
            }
            Err(reason) => {
                let reply = refused(format!("refused: {reason}"));
                Some((id, self.answered(&key, Service::RecordStation, reply)))
            }
        }
    }

    /// Logs a station request's outcome (synced) before its reply.
    fn answered(
        &mut self,
        key: &str,
        service: Service,
        reply: RecordStationResponse,
    ) -> RecordStationResponse {
        if let Err(e) = self.requests.done(key, service, station_outcome(&reply)) {
            self.problem = Some(format!("request log write failed: {e}"));
            self.log
                .push((LogLevel::Error, format!("request log write failed: {e}")));
        }
        reply
    }

    /// Logs a trigger request's outcome (synced) before its reply.
    fn answered_trigger(
        &mut self,
        key: &str,
        service: Service,
        reply: TriggerResponse,
        session: u32,
    ) -> TriggerResponse {
        let outcome = Outcome {
            success: reply.success,
            message: reply.message.clone(),
            station: session,
            ..Outcome::default()
        };
        if let Err(e) = self.requests.done(key, service, outcome) {
            self.problem = Some(format!("request log write failed: {e}"));
            self.log
                .push((LogLevel::Error, format!("request log write failed: {e}")));
        }
        reply
    }

    /// A trigger request already logged: its reply, or the refusal of one
    /// that was interrupted.
    fn logged_trigger(&self, key: &str) -> Option<TriggerResponse> {
        match self.requests.get(key)? {
            Logged::Done(_, o) => Some(trigger(o.success, o.message.clone())),
            Logged::Interrupted(_) => Some(trigger(false, INTERRUPTED)),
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
                let reply = refused(format!("not recorded: {reason}"));
                return Some((id, self.answered(&key, Service::RecordStation, reply)));
            }
            Ok(recorded) => recorded,
        };
        let station = RecordedStation {
            id: self.journal.next_id(),
            inclination_deg: rec.plan.inclination_deg,
            toolface_deg: rec.plan.toolface_deg,
            samples: recorded.averaged.clone(),
            spread: recorded.spread,
            request: key.clone(),
        };
        let (mean, station_id) = (station.mean(), station.id);
        // Synced to disk before the reply: an acknowledged station survives a crash.
        let response = match self.journal.append(station) {
            Ok(()) => RecordStationResponse {
                success: true,
                message: {
                    let note = self.station_bag_note(station_id);
                    format!(
                        "station {station_id} recorded in session {} ({} raw samples){note}",
                        self.session, recorded.raw_count
                    )
                },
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
        Some((id, self.answered(&key, Service::RecordStation, response)))
    }

    /// With `record_bag`, the station's bag is written (synced) before the
    /// reply; a failure is said in the reply and in diagnostics (the journal,
    /// which `fit` reads, holds the station either way).
    fn station_bag_note(&mut self, station_id: u32) -> String {
        if !self.settings.record_bag {
            return String::new();
        }
        match self.write_station_bag(station_id) {
            Ok(()) => format!(
                ", its messages in {}",
                session_bag_path(&self.journal_dir, self.session).display()
            ),
            Err(e) => {
                let m = format!("the station's bag was not written: {e}");
                self.log.push((LogLevel::Error, m.clone()));
                self.problem = Some(m.clone());
                format!("; {m}")
            }
        }
    }

    /// A refit request: the job to run off the loop, or the refusal.
    pub fn refit_job(
        &mut self,
        id: Id,
        key: String,
        created: String,
        now: f64,
    ) -> Result<RefitJob, (Id, TriggerResponse)> {
        if let Some(reply) = self.logged_trigger(&key) {
            return Err((id, reply));
        }
        if self.refit.as_ref().is_some_and(|r| r.key == key) {
            // The same request again while it runs: its own reply will come.
            return Err((id, trigger(false, "refused: this refit is running")));
        }
        if self.refit.is_some() {
            let reply = trigger(false, "refused: a refit is running");
            return Err((id, self.answered_trigger(&key, Service::Refit, reply, 0)));
        }
        if let Err(e) = self.requests.started(&key, Service::Refit) {
            let reply = trigger(
                false,
                format!("refused: the request log cannot be written: {e}"),
            );
            return Err((id, reply));
        }
        self.refits += 1;
        let control = std::sync::Arc::new(RefitControl::default());
        self.refit = Some(RefitUnderWay {
            id,
            key,
            started: now,
            serial: self.refits,
            control: control.clone(),
        });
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
                stand_accuracy: self.settings.stand_accuracy(),
                toolface_harmonics: self.settings.toolface_harmonics,
                ..FitOptions::default()
            },
            serial: self.refits,
            control,
            signing_key_file: self.settings.signing_key_file.clone(),
            trusted: self.trusted.clone(),
        };
        self.log.push((
            LogLevel::Info,
            format!("refit of {} stations started", job.stations.len()),
        ));
        Ok(job)
    }

    /// A refit job has ended: the reply, and the id to announce if it
    /// installed. None for a job that timed out before (already answered).
    pub fn refit_done(
        &mut self,
        serial: u64,
        result: Result<Installed, RefitFailure>,
    ) -> Option<(Id, TriggerResponse, Option<String>)> {
        if self.refit.as_ref().is_none_or(|r| r.serial != serial) {
            self.log.push((
                LogLevel::Warn,
                format!(
                    "a refit that had timed out ended late: {}",
                    match &result {
                        Ok(_) => "installed (no: cancelled before writing)".to_string(),
                        Err(e) => e.to_string(),
                    }
                ),
            ));
            return None;
        }
        let RefitUnderWay { id, key, .. } = self.refit.take()?;
        let files = result
            .as_ref()
            .ok()
            .map(|i| (i.staged.clone(), i.target.clone()));
        let (response, announce) = self.refit_outcome(result);
        // The outcome is logged before the staged file is renamed into place
        // (the commit point); a restart completes a logged rename a crash cut.
        let response = self.answered_trigger(&key, Service::Refit, response, 0);
        let Some((staged, target)) = files else {
            return Some((id, response, announce));
        };
        match commit(&staged, &target) {
            Ok(()) => Some((id, response, announce)),
            Err(e) => {
                let _ = std::fs::remove_file(&staged);
                let failed = trigger(
                    false,
                    format!("refit not installed: {}: {e}", target.display()),
                );
                self.problem = Some(failed.message.clone());
                let failed = self.answered_trigger(&key, Service::Refit, failed, 0);
                Some((id, failed, None))
            }
        }
    }

    /// A staged calibration left by a crash: renamed into place if the log
    /// says its refit succeeded, removed if not.
    fn recover_staged(&mut self) {
        let target = PathBuf::from(&self.settings.calibration_file);
        let staged = staged_path(&target);
        let Ok(cal) = calfile::load(&staged.display().to_string()) else {
            let _ = std::fs::remove_file(&staged);
            return;
        };
        let mark = format!("calibration {}:", cal.id());
        if self.requests.refit_succeeded(&mark) && commit(&staged, &target).is_ok() {
            self.log.push((
                LogLevel::Warn,
                format!(
                    "completed the install of {} that a stop cut short",
                    cal.id()
                ),
            ));
        } else {
            let _ = std::fs::remove_file(&staged);
        }
    }

    /// A refit still fitting after `refit_timeout_s`: cancelled, so that it
    /// can no longer write, and answered.
    pub fn refit_overdue(&mut self, now: f64) -> Option<(Id, TriggerResponse)> {
        let r = self.refit.as_ref()?;
        let limit = self.settings.refit_timeout_s;
        if now - r.started < limit || !r.control.cancel() {
            return None;
        }
        let RefitUnderWay { id, key, .. } = self.refit.take()?;
        let (response, _) = self.refit_outcome(Err(RefitFailure::TimedOut { seconds: limit }));
        let response = self.answered_trigger(&key, Service::Refit, response, 0);
        Some((id, response))
    }

    fn refit_outcome(
        &mut self,
        result: Result<Installed, RefitFailure>,
    ) -> (TriggerResponse, Option<String>) {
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
    ///
    /// The log's outcome is the commit point: it is written (naming the new
    /// session) before the session file is made, and a restart makes the file
    /// of a logged clear that a crash kept from being made.
    pub fn clear(&mut self, key: &str) -> TriggerResponse {
        if let Some(reply) = self.logged_trigger(key) {
            return reply;
        }
        if self.recording.is_some() {
            let reply = trigger(false, "refused: a station is being recorded");
            return self.answered_trigger(key, Service::Clear, reply, 0);
        }
        let next = journal::newest_session(&self.journal_dir).max(self.session) + 1;
        let path = journal::session_path(&self.journal_dir, next);
        let m = format!(
            "session {} closed with {} stations (kept at {}); session {next} started",
            self.session,
            self.journal.stations.len(),
            self.journal.path().display()
        );
        let logged = self.requests.started(key, Service::Clear).and_then(|_| {
            self.requests.done(
                key,
                Service::Clear,
                Outcome {
                    success: true,
                    message: m.clone(),
                    station: next,
                    ..Outcome::default()
                },
            )
        });
        let response = match logged.and_then(|_| Journal::open(&path)) {
            Ok((j, _)) => {
                self.journal = j;
                self.session = next;
                self.bag = None;
                trigger(true, m)
            }
            Err(e) => {
                self.problem = Some(format!("cannot start a new session: {e}"));
                trigger(false, format!("cannot start a new session: {e}"))
            }
        };
        self.log.push((LogLevel::Info, response.message.clone()));
        response
    }

    /// The node is stopping: the station under way is answered, not recorded.
    pub fn stop(&mut self) -> Option<(Id, RecordStationResponse)> {
        let (id, _, key) = self.recording.take()?;
        let reply = refused("not recorded: the node is stopping".into());
        Some((id, self.answered(&key, Service::RecordStation, reply)))
    }

    pub fn health(&self) -> Status {
        let message = if let Some(p) = &self.problem {
            p.clone()
        } else if self.recording.is_some() {
            "recording a station".into()
        } else if self.refit.is_some() {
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
    let fail = |e: &dyn std::fmt::Display| -> ! {
        eprintln!("{}: error: {e}", HELP.name);
        std::process::exit(1)
    };
    let keys = crate::io::signing::load_public_keys(&startup.settings.trusted_keys)
        .unwrap_or_else(|e| fail(&e));
    let mut recorder = Recorder::open(startup.settings.clone()).unwrap_or_else(|e| fail(&e));
    recorder.trust(keys);
    run_or_exit(HELP.name, run(startup, table, recorder));
}

/// A stable key for a request: its writer's GID bytes and its sequence
/// number, hashed (not a Debug text, which a library may change).
fn request_key(id: &RmwRequestId) -> String {
    let gid: String = id
        .writer_gid
        .as_bytes()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    journal::key(&format!("{gid}:{}", id.sequence_number))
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
    base.log_all(recorder.drain_log());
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

type RefitDone = (u64, Result<Installed, RefitFailure>);

/// An ended refit: its new id announced (when it installed), then the reply.
fn announce_refit(
    base: &NodeBase,
    updated: &ros2_client::Publisher<String>,
    server: &ros2_client::Server<TriggerRequest, TriggerResponse>,
    (id, reply, announce): (RmwRequestId, TriggerResponse, Option<String>),
) {
    if let Some(new_id) = announce
        && let Err(e) = updated.publish(new_id.clone())
    {
        base.log(LogLevel::Error, &format!("cannot announce {new_id}: {e:?}"));
    }
    dds::reply(server, id, reply);
}

/// Off the loop: recording and the other services go on meanwhile. A thread
/// of its own, not tokio's blocking pool, so that stopping the node never
/// waits for it (the runtime waits for its blocking tasks when it drops).
fn spawn_refit(job: RefitJob, done: tokio::sync::mpsc::UnboundedSender<RefitDone>) {
    let serial = job.serial;
    std::thread::spawn(move || {
        let _ = done.send((serial, job.run()));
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
                    recorder.imu(base.now(), &imu);
                }
            }
            reference = ref_stream.select_next_some() => {
                if let Ok((r, _)) = reference {
                    recorder.stand(base.now(), &r);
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
                if let Some((id, reply)) = recorder.refit_overdue(base.now()) {
                    dds::reply(&refit_srv, id, reply);
                }
            }
            request = refit_s.select_next_some() => {
                let Ok((id, _)) = request else { continue };
                match recorder.refit_job(id, request_key(&id), now_rfc3339(), base.now()) {
                    Err((id, reply)) => dds::reply(&refit_srv, id, reply),
                    Ok(job) => spawn_refit(job, refit_tx.clone()),
                }
            }
            done = refit_rx.recv().fuse() => {
                let Some((serial, result)) = done else { continue };
                if let Some(done) = recorder.refit_done(serial, result) {
                    announce_refit(&base, &updated_pub, &refit_srv, done);
                }
            }
            request = clear_s.select_next_some() => {
                let Ok((id, _)) = request else { continue };
                dds::reply(&clear, id, recorder.clear(&request_key(&id)));
            }
            event = events.next().fuse() => match event {
                BaseEvent::Stop(why) => break why,
                BaseEvent::Param(id, call) => base.serve_params(&mut recorder, id, call),
                BaseEvent::Diagnostics => base.publish_status(recorder.health()),
            },
        }
        base.log_all(recorder.drain_log());
    };
    if let Some((id, reply)) = recorder.stop() {
        dds::reply(&record, id, reply);
    }
    base.log_all(recorder.drain_log());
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

    /// The recorder's stand accuracy reaches its refits, and a bad one is
    /// refused at start and when set, naming the parameter.
    #[test]
    fn the_stand_accuracy_parameter_is_checked_and_used() {
        use crate::ros::args::ParamValue;
        let table = ParamTable::<TumbleSettings>::default();
        let given = |v: ParamValue| {
            table.settings(&std::collections::BTreeMap::from([(
                "stand_accuracy_deg".to_string(),
                v,
            )]))
        };
        let s = given(ParamValue::IntegerArray(vec![0, 0])).unwrap();
        assert_eq!(s.stand_accuracy(), StandAccuracy::EXACT);
        // `[]` (read as a string array) is "not set".
        let s = given(ParamValue::StringArray(vec![])).unwrap();
        assert_eq!(s.stand_accuracy().degrees(), StandAccuracy::DEFAULT_DEG);
        let s = given(ParamValue::DoubleArray(vec![0.002, 0.001])).unwrap();
        assert!((s.stand_accuracy().degrees()[0] - 0.002).abs() < 1e-15);
        let s = given(ParamValue::DoubleArray(vec![0.002, 0.001, 0.0003, 0.0004])).unwrap();
        assert_eq!(
            s.stand_accuracy().declared_degrees(),
            vec![0.002, 0.001, 0.0003, 0.0004]
        );
        for bad in [
            vec![-0.001, 0.0],
            vec![f64::NAN, 0.0],
            vec![1.5, 0.0],
            vec![0.001],
            vec![0.001, 0.001, 0.0003],
            vec![0.001, 0.001, 0.0003, f64::INFINITY],
        ] {
            let e = given(ParamValue::DoubleArray(bad.clone())).unwrap_err();
            assert!(e.to_string().contains("stand_accuracy_deg"), "{bad:?}: {e}");
        }
        assert_eq!(
            TumbleSettings::default().stand_accuracy().degrees(),
            StandAccuracy::DEFAULT_DEG
        );
    }

    /// `toolface_harmonics` is on unless set off, and a refit's options
    /// carry it.
    #[test]
    fn the_toolface_harmonics_parameter_reaches_the_refit() {
        use crate::ros::args::ParamValue;
        let table = ParamTable::<TumbleSettings>::default();
        assert!(TumbleSettings::default().toolface_harmonics);
        let off = table
            .settings(&std::collections::BTreeMap::from([(
                "toolface_harmonics".to_string(),
                ParamValue::Bool(false),
            )]))
            .unwrap();
        assert!(!off.toolface_harmonics);
        let e = table
            .settings(&std::collections::BTreeMap::from([(
                "toolface_harmonics".to_string(),
                ParamValue::Double(0.0),
            )]))
            .unwrap_err();
        assert!(e.to_string().contains("toolface_harmonics"), "{e}");
    }

    /// With `record_bag`, each station's raw messages are a complete file of
    /// the session's bag before the reply; a recorder killed after it (here:
    /// dropped, its metadata removed) leaves a bag that reopens whole.
    #[test]
    fn record_bag_writes_each_station_into_the_session_bag_before_the_reply() {
        let d = dir("record_bag");
        let s = TumbleSettings {
            record_bag: true,
            ..settings(&d)
        };
        let mut r = Recorder::<u32>::open(s.clone()).unwrap();
        let reference = StandReference {
            inclination: 0.5,
            toolface: 1.0,
            settled: true,
            ..Default::default()
        };
        r.stand(0.0, &reference);
        let imu = Imu {
            linear_acceleration: Vector3 {
                x: 4.0,
                y: 1.0,
                z: -8.0,
            },
            ..Default::default()
        };
        let mut done = None;
        for station in 0..2 {
            let t0 = 10.0 * station as f64;
            assert!(
                r.record(station, format!("k{station}"), &request(), t0)
                    .is_none()
            );
            let mut t = t0;
            while done.is_none() && t < t0 + 2.0 {
                r.imu(t, &imu);
                done = r.poll(t);
                t += 0.01;
            }
            let (_, reply) = done.take().unwrap();
            assert!(
                reply.success && reply.message.contains("_bag"),
                "{}",
                reply.message
            );
        }
        let bag = session_bag_path(&d.join("sessions"), 1);
        let count = |topic: &str| {
            let counts = crate::io::bag::read(&bag, |_| Ok(())).unwrap();
            counts.get(topic).copied().unwrap_or(0)
        };
        assert_eq!(count(REFERENCE_TOPIC), 2, "one reference per station");
        let imu_messages = count(IMU_TOPIC);
        assert!(imu_messages >= 2 * 90, "{imu_messages}");
        // The files are what counts: metadata lost in a crash is rebuilt.
        drop(r);
        std::fs::remove_file(bag.join("metadata.yaml")).unwrap();
        SessionBag::open(&bag).unwrap();
        assert_eq!(count(IMU_TOPIC), imu_messages);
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
        // One recorder per journal directory, with the holder named.
        let e = Recorder::<u32>::open(settings(&d))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains(&format!("process {}", std::process::id())),
            "{e}"
        );
        // Journaled before the reply: a new recorder on the same directory has it,
        // and answers the same request from the journal without recording.
        drop(r);
        let mut again = Recorder::<u32>::open(settings(&d)).unwrap();
        assert_eq!(again.journal().stations.len(), 1);
        let (_, repeat) = again.record(9, "a1".into(), &request(), 0.0).unwrap();
        assert!(
            repeat.success && repeat.message == done.message,
            "the journaled reply"
        );
        assert_eq!(repeat.station_id, done.station_id);
        // Clear starts the next session and keeps the old one.
        assert!(again.clear("c1").success);
        assert_eq!(again.session(), 2);
        assert_eq!(journal::sessions(&d.join("sessions")), vec![1, 2]);
        // A lock left by a process that is gone (a kill -9) is taken over.
        drop(again);
        std::fs::write(d.join("sessions/.lock"), "4194304999\n").unwrap();
        assert!(Recorder::<u32>::open(settings(&d)).is_ok());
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
        let job = r.refit_job(1, "f1".into(), "now".into(), 0.0).unwrap();
        let (id, busy) = r.refit_job(2, "f2".into(), "now".into(), 0.0).unwrap_err();
        assert!(id == 2 && busy.message.contains("running"));
        let (serial, result) = (job.serial, job.run());
        let (id, reply, announce) = r.refit_done(serial, result).unwrap();
        assert!(id == 1 && !reply.success && reply.message.contains("no stations"));
        assert!(announce.is_none());
        assert!(r.health().message.contains("last refit refused"));
        let _ = std::fs::remove_dir_all(&d);
    }

    /// A paper-plan session in `d`'s journal, and an active calibration.
    fn session(d: &Path) -> Recorder<u32> {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
        let plan = crate::io::plan::Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap())
            .unwrap();
        let run = crate::sim::experiment::simulate_run(
            &plan,
            &crate::sim::ErrorModel::default(),
            crate::sim::Turntable::Ideal,
            4,
        );
        let stations = crate::sim::experiment::journal_stations(&run.fit);
        let s = settings(d);
        std::fs::create_dir_all(&s.journal_dir).unwrap();
        let mut j = Journal::open(&journal::session_path(Path::new(&s.journal_dir), 1))
            .unwrap()
            .0;
        for st in stations {
            j.append(st).unwrap();
        }
        let identity =
            crate::core::record::CalibrationRecord::identity("2026-01-01T00:00:00Z", 1e-5);
        std::fs::write(&s.calibration_file, calfile::to_yaml(&identity)).unwrap();
        Recorder::open(s).unwrap()
    }

    #[test]
    fn a_refit_that_cannot_write_its_report_installs_nothing() {
        let d = dir("report_first");
        let mut r = session(&d);
        let cal = d.join("cal.yaml");
        let before = std::fs::read_to_string(&cal).unwrap();
        // The report's path is taken by a directory.
        std::fs::create_dir_all(cal.with_extension("report.html")).unwrap();
        let job = r.refit_job(1, "f3".into(), "now".into(), 0.0).unwrap();
        let (serial, result) = (job.serial, job.run());
        let (_, reply, announce) = r.refit_done(serial, result).unwrap();
        assert!(
            !reply.success && reply.message.contains("not installed"),
            "{}",
            reply.message
        );
        assert!(announce.is_none());
        assert_eq!(
            std::fs::read_to_string(&cal).unwrap(),
            before,
            "the calibration is as it was"
        );
        // With the path free, the same refit installs and says so.
        std::fs::remove_dir_all(cal.with_extension("report.html")).unwrap();
        let job = r.refit_job(2, "f4".into(), "now".into(), 1.0).unwrap();
        let (serial, result) = (job.serial, job.run());
        let (_, reply, announce) = r.refit_done(serial, result).unwrap();
        assert!(reply.success, "{}", reply.message);
        let installed = calfile::load(cal.to_str().unwrap()).unwrap();
        assert_eq!(announce.as_deref(), Some(installed.id()));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn an_overdue_refit_is_answered_and_can_no_longer_write() {
        let d = dir("overdue");
        let mut r = session(&d);
        let cal = d.join("cal.yaml");
        let before = std::fs::read_to_string(&cal).unwrap();
        let job = r.refit_job(1, "f5".into(), "now".into(), 0.0).unwrap();
        assert!(r.refit_overdue(59.0).is_none());
        let (id, reply) = r.refit_overdue(61.0).unwrap();
        assert!(id == 1 && !reply.success && reply.message.contains("refit_timeout_s"));
        // A new refit is accepted at once; the old job, ending late, writes nothing.
        let next = r.refit_job(2, "f6".into(), "now".into(), 62.0).unwrap();
        let (serial, late) = (job.serial, job.run());
        assert!(matches!(late, Err(RefitFailure::TimedOut { .. })));
        assert!(r.refit_done(serial, late).is_none());
        assert_eq!(std::fs::read_to_string(&cal).unwrap(), before);
        let (serial, result) = (next.serial, next.run());
        let (id, reply, _) = r.refit_done(serial, result).unwrap();
        assert!(id == 2 && reply.success, "{}", reply.message);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn no_request_runs_twice_across_restarts() {
        let d = dir("replay");
        let mut r = Recorder::<u32>::open(settings(&d)).unwrap();
        // A failure is answered again as it was, and records nothing.
        assert!(r.record(1, "f0".into(), &request(), 0.0).is_none());
        let (_, failed) = (0..200).find_map(|k| r.poll(k as f64 * 0.02)).unwrap();
        assert!(!failed.success && failed.message.contains("no data arriving"));
        // A request under way when the recorder stops (a kill -9: dropped
        // without `stop`) is refused after the restart, not recorded.
        assert!(r.record(2, "f1".into(), &request(), 10.0).is_none());
        let clear = r.clear("c0");
        assert!(!clear.success, "not while recording: {}", clear.message);
        drop(r);
        let mut r = Recorder::<u32>::open(settings(&d)).unwrap();
        let (_, again) = r.record(3, "f0".into(), &request(), 0.0).unwrap();
        assert_eq!(again, failed);
        let (_, interrupted) = r.record(4, "f1".into(), &request(), 0.0).unwrap();
        assert!(!interrupted.success && interrupted.message.contains("not run again"));
        assert!(r.journal().stations.is_empty());
        // A clear replayed after a restart starts no second session; its
        // refusal (while recording) stays a refusal.
        let first = r.clear("c1");
        assert!(first.success);
        drop(r);
        let mut r = Recorder::<u32>::open(settings(&d)).unwrap();
        assert_eq!(r.clear("c1"), first);
        assert_eq!(r.clear("c0"), clear);
        assert_eq!(journal::sessions(&d.join("sessions")), vec![1, 2]);
        assert_eq!(r.session(), 2);
        // A refit answered is answered again, not run.
        let job = r.refit_job(5, "r0".into(), "now".into(), 0.0).unwrap();
        let (serial, result) = (job.serial, job.run());
        let (_, reply, _) = r.refit_done(serial, result).unwrap();
        drop(r);
        let mut r = Recorder::<u32>::open(settings(&d)).unwrap();
        let (_, replayed) = r.refit_job(6, "r0".into(), "now".into(), 0.0).unwrap_err();
        assert_eq!(replayed, reply);
        // A logged clear whose session file a crash kept from being made
        // (the log is the commit point): the restart makes it.
        std::fs::remove_file(journal::session_path(&d.join("sessions"), 2)).unwrap();
        drop(r);
        let r = Recorder::<u32>::open(settings(&d)).unwrap();
        assert_eq!(r.session(), 2);
        assert!(journal::session_path(&d.join("sessions"), 2).exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_refit_signs_what_it_installs_and_trusts_only_a_signed_active_calibration() {
        use crate::io::signing;
        let d = dir("signing");
        let keys = d.join("keys");
        let (private, public) = signing::keygen(&keys).unwrap();
        let trusted = vec![signing::load_public_key(&public).unwrap()];
        let mut r = session(&d);
        // The active calibration (unsigned) is not trusted: refused.
        r.trust(trusted.clone());
        let job = r.refit_job(1, "s1".into(), "now".into(), 0.0).unwrap();
        let (serial, result) = (job.serial, job.run());
        let (_, reply, _) = r.refit_done(serial, result).unwrap();
        assert!(
            !reply.success && reply.message.contains("not signed"),
            "{}",
            reply.message
        );
        // Trusting any, with a signing key: the installed calibration is signed.
        r.trust(vec![]);
        r.settings.signing_key_file = private.display().to_string();
        let job = r.refit_job(2, "s2".into(), "now".into(), 1.0).unwrap();
        let (serial, result) = (job.serial, job.run());
        let (_, reply, _) = r.refit_done(serial, result).unwrap();
        assert!(reply.success, "{}", reply.message);
        let cal = d.join("cal.yaml");
        calfile::load_verified(cal.to_str().unwrap(), &trusted).unwrap();
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_refit_cut_between_its_log_and_its_rename_is_completed_on_restart() {
        let d = dir("staged");
        let cal = d.join("cal.yaml");
        let staged = staged_path(&cal);
        // Staged but never logged (a crash before the outcome): removed, the
        // calibration stays as it was.
        let mut r = session(&d);
        let before = std::fs::read_to_string(&cal).unwrap();
        let job = r.refit_job(1, "k1".into(), "now".into(), 0.0).unwrap();
        let installed = job.run().unwrap();
        assert!(staged.exists());
        drop(r);
        let r = Recorder::<u32>::open(settings(&d)).unwrap();
        assert!(!staged.exists());
        assert_eq!(std::fs::read_to_string(&cal).unwrap(), before);
        drop(r);
        // Logged as installed, the rename cut by a crash: completed.
        let mut r = Recorder::<u32>::open(settings(&d)).unwrap();
        let job = r.refit_job(2, "k2".into(), "now".into(), 1.0).unwrap();
        let installed2 = job.run().unwrap();
        let reply = trigger(true, installed2.summary.clone());
        r.answered_trigger("k2", Service::Refit, reply, 0);
        drop(r);
        let r = Recorder::<u32>::open(settings(&d)).unwrap();
        assert!(!staged.exists());
        let now = calfile::load(cal.to_str().unwrap()).unwrap();
        assert_eq!(now.id(), installed2.id);
        assert_ne!(installed.id, "");
        drop(r);
        let _ = std::fs::remove_dir_all(&d);
    }
}
