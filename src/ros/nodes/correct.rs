//! `tiltcal_correct`: corrects every raw IMU sample live and publishes the
//! attitude. [`Corrector`] is the node without DDS (samples, reloads,
//! parameters, health), so tests drive it directly; `run` wires it to
//! topics and services, in the manner of imu_tools' `imu_filter_ros.cpp`.

use crate::core::calibration::Calibration;
use crate::core::live::{InvalidSample, LiveCorrector, LiveSettings};
use crate::io::calfile;
use crate::ros::args::LogLevel;
use crate::ros::dds;
use crate::ros::msgs::*;
use crate::ros::node::{BaseEvent, NodeBase, NodeError, NodeHelp, Startup, Status, run_or_exit};
use crate::ros::params::{
    self, Configurable, NodeParams, Param, ParamCall, ParamError, ParamTable, input_qos,
};
use futures::{FutureExt, StreamExt};
use ros2_client::RmwRequestId;
use std::sync::Arc;

pub const HELP: NodeHelp = NodeHelp {
    name: "tiltcal_correct",
    summary: "tiltcal_correct: live tilt attitude correction on ROS 2.

Subscribes to imu/data_raw (sensor_msgs/Imu), corrects each sample with the
calibration file, publishes attitude (tiltcal_msgs/Attitude) and
imu/data_corrected (sensor_msgs/Imu); ~/reload (std_srvs/Trigger) and
calibration/updated (std_msgs/String, transient local) reload the file;
/diagnostics at 1 Hz.",
};

/// The node's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrectSettings {
    pub calibration_file: String,
    pub frame_id: String,
    pub gravity_tolerance: f64,
    pub gravity_mps2: f64,
    pub near_vertical_deg: f64,
    pub input_reliable: bool,
    pub input_depth: usize,
    pub output_reliable: bool,
    pub output_depth: usize,
    /// Public key files (PEM); when given, a calibration must be signed by one.
    pub trusted_keys: Vec<String>,
}

impl Default for CorrectSettings {
    fn default() -> Self {
        let live = LiveSettings::default();
        Self {
            calibration_file: String::new(),
            frame_id: String::new(),
            gravity_tolerance: live.gravity_tolerance,
            gravity_mps2: live.gravity_mps2,
            near_vertical_deg: live.near_vertical.to_degrees(),
            input_reliable: false,
            input_depth: 5,
            output_reliable: true,
            output_depth: 10,
            trusted_keys: Vec::new(),
        }
    }
}

impl NodeParams for CorrectSettings {
    fn table() -> Vec<Param<Self>> {
        type S = CorrectSettings;
        [
            Param::new(
                "calibration_file",
                "Path of the calibration YAML (required).",
                |s: &mut S| &mut s.calibration_file,
            ),
            Param::new(
                "frame_id",
                "frame_id of the outputs; empty keeps the input's.",
                |s: &mut S| &mut s.frame_id,
            ),
            Param::new(
                "gravity_tolerance",
                "Relative deviation of |g| from gravity_mps2 before status 2.",
                |s: &mut S| &mut s.gravity_tolerance,
            )
            .range(1e-4, 1.0),
            Param::new(
                "gravity_mps2",
                "Local gravity (m/s²) that |g| is checked against.",
                |s: &mut S| &mut s.gravity_mps2,
            )
            .range(9.7, 9.9),
            Param::new(
                "near_vertical_deg",
                "Inclination (deg) below which tool face is flagged unreliable.",
                |s: &mut S| &mut s.near_vertical_deg,
            )
            .range(0.0, 20.0),
        ]
        .into_iter()
        .chain(input_qos(
            |s: &mut S| &mut s.input_reliable,
            |s: &mut S| &mut s.input_depth,
        ))
        .chain([
            Param::new("output_reliable", "Reliable output QoS.", |s: &mut S| {
                &mut s.output_reliable
            })
            .read_only(),
            Param::new("output_depth", "Output history depth.", |s: &mut S| {
                &mut s.output_depth
            })
            .range(1.0, 100_000.0)
            .read_only(),
            Param::new(
                "trusted_keys",
                "Public key files (PEM); when set, only calibrations signed by one of them load.",
                |s: &mut S| &mut s.trusted_keys,
            )
            .read_only(),
        ])
        .collect()
    }
}

impl CorrectSettings {
    pub fn live(&self) -> LiveSettings {
        LiveSettings {
            near_vertical: self.near_vertical_deg.to_radians(),
            gravity_tolerance: self.gravity_tolerance,
            gravity_mps2: self.gravity_mps2,
        }
    }
}

/// Who asked for a calibration load, so that its result goes back to them.
pub enum LoadOrigin<Id> {
    Service(Id),
    Announcement(String),
    /// A parameter call that sets `calibration_file`: answered once the file
    /// has been read off the loop.
    Parameters(Id, ParamCall),
}

/// What a finished load asks of the node.
pub enum LoadReply<Id> {
    None,
    Trigger(Id, TriggerResponse),
    /// Serve this parameter call now: its file is staged.
    Parameters(Id, ParamCall),
}

/// Calibration loads, one at a time, in the order asked; a request for a
/// file whose load is queued and not yet started joins that load (one read
/// serves them all). A load under way is not joined: the file may have
/// changed since it was opened.
pub struct LoadQueue<O> {
    in_flight: Option<(String, Vec<O>)>,
    queued: std::collections::VecDeque<(String, Vec<O>)>,
}

impl<O> Default for LoadQueue<O> {
    fn default() -> Self {
        Self {
            in_flight: None,
            queued: Default::default(),
        }
    }
}

impl<O> LoadQueue<O> {
    /// Asks for `path`; returns the path to start reading now, if any.
    pub fn ask(&mut self, path: String, origin: O) -> Option<String> {
        if self.in_flight.is_none() {
            self.in_flight = Some((path.clone(), vec![origin]));
            return Some(path);
        }
        match self.queued.iter_mut().find(|(p, _)| *p == path) {
            Some((_, origins)) => origins.push(origin),
            None => self.queued.push_back((path, vec![origin])),
        }
        None
    }

    /// The load under way has finished: who asked for it, and the next path
    /// to start reading, if any.
    pub fn finished(&mut self) -> (Vec<O>, Option<String>) {
        let done = self.in_flight.take().map(|(_, o)| o).unwrap_or_default();
        self.in_flight = self.queued.pop_front();
        let next = self.in_flight.as_ref().map(|(p, _)| p.clone());
        (done, next)
    }

    pub fn len(&self) -> usize {
        self.queued.len() + usize::from(self.in_flight.is_some())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What one sample gave.
#[derive(Debug, Clone, PartialEq)]
pub enum SampleOutcome {
    Published(Box<(Attitude, Imu)>),
    /// Not corrected; the text is set when it is time to log (at most once a
    /// second, with the count since the last log).
    Invalid(Option<String>),
}

/// The corrector node without DDS: pure but for the file loads that a
/// parameter change asks for.
pub struct Corrector {
    table: ParamTable<CorrectSettings>,
    settings: CorrectSettings,
    pub live: LiveCorrector,
    /// The node's clock, set by the caller before each event.
    now: f64,
    invalid_log: EverySecond,
    /// Log lines for the node to write, drained after each event.
    log: Vec<(LogLevel, String)>,
    /// A calibration read off the loop for the parameter call being served.
    staged: Option<Result<Calibration, String>>,
    /// Keys one of which must have signed every calibration (none: any).
    trusted: Vec<ed25519_dalek::VerifyingKey>,
    /// Outputs the transport refused.
    unpublished_log: EverySecond,
}

/// Events counted and logged at most once a second, with the count since
/// the last log.
#[derive(Default)]
struct EverySecond {
    since: u64,
    logged_at: Option<f64>,
}

impl EverySecond {
    /// One more event at `now`: the count to log, when it is time to log.
    fn count(&mut self, now: f64) -> Option<u64> {
        self.since += 1;
        if self.logged_at.is_some_and(|t| now - t < 1.0) {
            return None;
        }
        self.logged_at = Some(now);
        Some(std::mem::take(&mut self.since))
    }
}

fn seconds_since_rfc3339(created: &str) -> Option<f64> {
    let t = humantime::parse_rfc3339(created).ok()?;
    std::time::SystemTime::now()
        .duration_since(t)
        .ok()
        .map(|d| d.as_secs_f64())
}

impl Corrector {
    pub fn new(settings: CorrectSettings, calibration: Calibration, now: f64) -> Self {
        Self {
            live: LiveCorrector::new(Arc::new(calibration), settings.live(), now),
            table: ParamTable::default(),
            settings,
            now,
            invalid_log: EverySecond::default(),
            log: Vec::new(),
            staged: None,
            trusted: Vec::new(),
            unpublished_log: EverySecond::default(),
        }
    }

    /// An output the transport refused, typically because a reliable
    /// subscriber stopped reading and the send window is full: counted, and
    /// the text returned at most once a second, with the count since.
    pub fn unpublished(&mut self, topic: &str, error: &str) -> Option<String> {
        let count = self.unpublished_log.count(self.now)?;
        Some(format!(
            "{count} output sample(s) not published, the last on {topic}: {error} (a reliable subscriber that does not read fills the send window)"
        ))
    }

    /// Drops a staged file that its call did not use (it failed its checks).
    pub fn unstage(&mut self) {
        self.staged = None;
    }

    /// Requires every calibration loaded from now on to be signed by one of `keys`.
    pub fn trust(&mut self, keys: Vec<ed25519_dalek::VerifyingKey>) {
        self.trusted = keys;
    }

    pub fn trusted(&self) -> &[ed25519_dalek::VerifyingKey] {
        &self.trusted
    }

    pub fn set_time(&mut self, now: f64) {
        self.now = now;
    }

    pub fn drain_log(&mut self) -> Vec<(LogLevel, String)> {
        std::mem::take(&mut self.log)
    }

    /// An invalid sample: counted, and logged at most once a second.
    fn invalid(&mut self, reason: InvalidSample, stamp: Option<&Time>) -> SampleOutcome {
        let Some(count) = self.invalid_log.count(self.now) else {
            return SampleOutcome::Invalid(None);
        };
        let when = stamp
            .map(|s| format!(" (stamp {}.{:09})", s.sec, s.nanosec))
            .unwrap_or_default();
        let text = format!(
            "dropped {count} invalid sample(s): {}{when}",
            reason.reason()
        );
        SampleOutcome::Invalid(Some(text))
    }

    /// A message on the input topic that could not be decoded.
    pub fn undecodable(&mut self) -> SampleOutcome {
        let reason = self.live.undecodable(self.now);
        self.invalid(reason, None)
    }

    /// Corrects one sample into the two output messages.
    pub fn sample(&mut self, imu: Imu) -> SampleOutcome {
        let a = &imu.linear_acceleration;
        let out = match self.live.correct([a.x, a.y, a.z], self.now) {
            Ok(out) => out,
            Err(reason) => return self.invalid(reason, Some(&imu.header.stamp)),
        };
        let id = self.live.calibration().id();
        let messages = corrected_messages(imu, &out, id, &self.settings.frame_id);
        SampleOutcome::Published(Box::new(messages))
    }

    /// The file a reload reads: the current `calibration_file`.
    pub fn calibration_file(&self) -> &str {
        &self.settings.calibration_file
    }

    /// The file a parameter call would load, when it sets `calibration_file`
    /// and is otherwise valid: it is then read off the loop and the call
    /// answered after (`loaded`). None: serve the call now.
    pub fn wants_load(&self, call: &ParamCall) -> Option<String> {
        let (ParamCall::Set(r) | ParamCall::SetAtomically(r)) = call else {
            return None;
        };
        let file = r.parameter.iter().find(|p| p.name == "calibration_file")?;
        let checked = match call {
            ParamCall::SetAtomically(_) => params::propose(self, &r.parameter),
            _ => params::propose(self, std::slice::from_ref(file)),
        };
        checked.ok().map(|(_, s)| s.calibration_file)
    }

    /// A load has finished for `origin`: a service or an announcement swaps
    /// on success (between two samples) and keeps the old on failure; a
    /// parameter call gets the file staged, to be served now.
    pub fn loaded<Id>(
        &mut self,
        origin: LoadOrigin<Id>,
        result: &Result<Calibration, String>,
    ) -> LoadReply<Id> {
        if let LoadOrigin::Parameters(id, call) = origin {
            self.staged = Some(result.clone());
            return LoadReply::Parameters(id, call);
        }
        let (success, message) = match result {
            Ok(cal) => {
                let old = self.live.calibration().id().to_string();
                let new = cal.id().to_string();
                if let LoadOrigin::Announcement(announced) = &origin
                    && *announced != new
                {
                    self.log.push((
                        LogLevel::Warn,
                        format!("announced calibration {announced}, but the file holds {new}"),
                    ));
                }
                self.live.replace(Arc::new(cal.clone()), self.now);
                let m = format!("calibration {new} active (was {old})");
                self.log.push((LogLevel::Info, m.clone()));
                self.log.extend(reference_free_warning(cal));
                (true, m)
            }
            Err(e) => {
                let m = format!(
                    "reload refused, calibration {} stays active: {e}",
                    self.live.calibration().id()
                );
                self.log.push((LogLevel::Error, m.clone()));
                (false, m)
            }
        };
        match origin {
            LoadOrigin::Service(id) => LoadReply::Trigger(id, TriggerResponse { success, message }),
            _ => LoadReply::None,
        }
    }

    pub fn health(&mut self) -> Status {
        let cal = self.live.calibration().clone();
        let health = self
            .live
            .health(self.now, seconds_since_rfc3339(&cal.record.created));
        Status {
            level: health.level as u8,
            what: "attitude correction",
            message: health.message,
            hardware_id: cal.record.tool_serial.clone().unwrap_or_default(),
            values: health.values,
        }
    }
}

impl Configurable for Corrector {
    type Settings = CorrectSettings;

    fn table(&self) -> &ParamTable<CorrectSettings> {
        &self.table
    }

    fn settings(&self) -> &CorrectSettings {
        &self.settings
    }

    fn apply(&mut self, changed: &[String], proposed: CorrectSettings) -> Result<(), ParamError> {
        // A new file is loaded and validated before anything changes: the
        // node reads it off the loop and stages it (`wants_load`, `loaded`);
        // called without, the load happens here.
        let calibration = if changed.iter().any(|c| c == "calibration_file") {
            let path = &proposed.calibration_file;
            let loaded = match self.staged.take() {
                Some(staged) => staged,
                None => calfile::load_verified(path, &self.trusted).map_err(|e| e.to_string()),
            };
            let cal = loaded.map_err(ParamError::Invalid)?;
            self.log.push((
                LogLevel::Info,
                format!("calibration {} from {path}", cal.id()),
            ));
            Some(cal)
        } else {
            None
        };
        if let Some(cal) = calibration {
            self.live.replace(Arc::new(cal), self.now);
        }
        self.live.settings = proposed.live();
        self.settings = proposed;
        Ok(())
    }
}

/// The process: settings from the command line, the calibration, the loop.
pub fn main() {
    let table = ParamTable::<CorrectSettings>::default();
    let startup = Startup::from_process(&HELP, &table);
    let path = &startup.settings.calibration_file;
    if path.is_empty() {
        eprintln!(
            "{}: error: parameter `calibration_file` is required (-p calibration_file:=CAL.yaml)",
            HELP.name
        );
        std::process::exit(1);
    }
    let fail = |e: &dyn std::fmt::Display| -> ! {
        eprintln!("{}: error: {e}", HELP.name);
        std::process::exit(1)
    };
    let keys = crate::io::signing::load_public_keys(&startup.settings.trusted_keys)
        .unwrap_or_else(|e| fail(&e));
    let calibration = calfile::load_verified(path, &keys).unwrap_or_else(|e| fail(&e));
    run_or_exit(HELP.name, run(startup, table, calibration, keys));
}

type Loaded = Result<Calibration, String>;

/// A stand-free calibration corrects only as far as EF: said on every load.
fn reference_free_warning(cal: &Calibration) -> Option<(LogLevel, String)> {
    cal.is_reference_free().then(|| {
        (
            LogLevel::Warn,
            format!(
                "calibration {} is {}; samples are taken in {}",
                cal.id(),
                crate::core::reference_free::LIMITATIONS,
                cal.input_unit()
            ),
        )
    })
}

/// Reads and validates calibrations (and their signatures, with trusted
/// keys) off the sample loop, so no sample waits for the disk. The node
/// hands it one path at a time (`LoadQueue`).
fn load_worker(
    trusted: Vec<ed25519_dalek::VerifyingKey>,
) -> (
    std::sync::mpsc::Sender<String>,
    tokio::sync::mpsc::UnboundedReceiver<Loaded>,
) {
    let (done_tx, done_rx) = tokio::sync::mpsc::unbounded_channel::<Loaded>();
    let (work_tx, work_rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for path in work_rx {
            let result = calfile::load_verified(&path, &trusted).map_err(|e| e.to_string());
            if done_tx.send(result).is_err() {
                break;
            }
        }
    });
    (work_tx, done_rx)
}

/// The node's topics and services.
struct Wiring {
    imu: ros2_client::Subscription<Imu>,
    attitude: ros2_client::Publisher<Attitude>,
    corrected: ros2_client::Publisher<Imu>,
    updated: ros2_client::Subscription<String>,
    reload: ros2_client::Server<TriggerRequest, TriggerResponse>,
}

fn wire(base: &mut NodeBase, s: &CorrectSettings) -> Result<Wiring, NodeError> {
    let input = dds::qos(s.input_reliable, s.input_depth, false);
    let output = dds::qos(s.output_reliable, s.output_depth, false);
    Ok(Wiring {
        imu: base.subscription("imu/data_raw", IMU, input)?,
        attitude: base.publisher("attitude", ATTITUDE, output.clone())?,
        corrected: base.publisher("imu/data_corrected", IMU, output)?,
        updated: base.subscription("calibration/updated", STRING, dds::qos(true, 1, true))?,
        reload: base.server("~/reload", TRIGGER)?,
    })
}

fn publish(w: &Wiring, base: &NodeBase, corrector: &mut Corrector, out: SampleOutcome) {
    match out {
        SampleOutcome::Published(messages) => {
            let (attitude, corrected) = *messages;
            if let Err(e) = w.attitude.publish(attitude)
                && let Some(text) = corrector.unpublished("attitude", &e.to_string())
            {
                base.log(LogLevel::Warn, &text);
            }
            // A write with no matched reader still wakes the DDS event loop
            // and fills the writer's cache, for nothing: on a 2-core stand
            // that doubled the node's latency tail. The count is a lock and
            // a map lookup, kept current by the node's spinner.
            if w.corrected.get_subscription_count(&base.node) > 0 {
                let _ = w.corrected.publish(corrected);
            }
        }
        SampleOutcome::Invalid(Some(text)) => base.log(LogLevel::Warn, &text),
        SampleOutcome::Invalid(None) => {}
    }
}

fn ready_line(base: &NodeBase, corrector: &Corrector) -> String {
    format!(
        "ready: {} -> {}, calibration {} from {}, services under the {:?} mapping",
        base.args.resolve("imu/data_raw"),
        base.args.resolve("attitude"),
        corrector.live.calibration().id(),
        corrector.calibration_file(),
        base.mapping
    )
}

type ImuRead = ros2_client::ReadResult<(Imu, ros2_client::MessageInfo)>;

/// A sample, and what has queued up behind it as far as the streak has room
/// (FAIR_AFTER samples, BATCH_BUDGET_S seconds), corrected and published
/// without a round through the loop: under load that is most of the input.
/// The queue is read from the stream, not with `take()`: each
/// `take()` first drains the reader's notification socket, system calls per
/// sample that the stream does not need.
fn serve_samples(
    w: &Wiring,
    base: &NodeBase,
    corrector: &mut Corrector,
    first: ImuRead,
    queued: &mut (impl futures::Stream<Item = ImuRead> + Unpin),
    streak: &mut SampleStreak,
) {
    let limit = streak.room();
    let mut next = Some(first);
    let mut served = 0;
    let started = base.now();
    let mut now = started;
    while let Some(sample) = next {
        corrector.set_time(now);
        let out = match sample {
            Ok((imu, _info)) => corrector.sample(imu),
            Err(_) => corrector.undecodable(),
        };
        publish(w, base, corrector, out);
        served += 1;
        // A publish can block (up to 100 ms on a full send window), so the
        // batch ends on time as well as on count.
        now = base.now();
        let in_budget = now - started < BATCH_BUDGET_S;
        // Polled without the loop's waker; the loop polls the stream again
        // with its own before it sleeps, so no wake-up is lost.
        next = (served < limit && in_budget)
            .then(|| queued.next().now_or_never().flatten())
            .flatten();
    }
    streak.served(served, now - started >= BATCH_BUDGET_S);
}

/// A finished load answered to everyone who asked for it; returns the next
/// file to read, if one is queued.
fn serve_loaded(
    w: &Wiring,
    base: &NodeBase,
    corrector: &mut Corrector,
    loads: &mut LoadQueue<LoadOrigin<RmwRequestId>>,
    result: &Loaded,
) -> Option<String> {
    corrector.set_time(base.now());
    let (origins, next) = loads.finished();
    for origin in origins {
        match corrector.loaded(origin, result) {
            LoadReply::Trigger(id, response) => dds::reply(&w.reload, id, response),
            LoadReply::Parameters(id, call) => {
                base.serve_params(corrector, id, call);
                corrector.unstage();
            }
            LoadReply::None => {}
        }
    }
    next
}

/// What woke the node's loop.
enum Wake<S, R, A, L> {
    Sample(S),
    Reload(R),
    Announcement(A),
    Loaded(L),
    Event(BaseEvent),
}

/// Samples served before one fair round of the loop's sources.
const FAIR_AFTER: u32 = 64;

/// Seconds of serving samples before one fair round, however few were served.
const BATCH_BUDGET_S: f64 = 0.02;

/// Samples served since the last fair round, within one wake-up or across
/// several.
#[derive(Default)]
struct SampleStreak(u32);

impl SampleStreak {
    /// Whether this round must be fair; a fair round starts a new streak,
    /// after a yield: a queue that never empties never lets the loop wait,
    /// and tokio reads signals and timers (SIGTERM, the diagnostics tick)
    /// and runs the spinner only while the task waits.
    async fn fair_round(&mut self) -> bool {
        let fair = self.0 >= FAIR_AFTER;
        if fair {
            self.0 = 0;
            tokio::task::yield_now().await;
        }
        fair
    }

    /// How many samples this wake-up may serve.
    fn room(&self) -> u32 {
        FAIR_AFTER.saturating_sub(self.0).max(1)
    }

    /// `count` more served; out of time, the next round is fair.
    fn served(&mut self, count: u32, out_of_time: bool) {
        self.0 = if out_of_time {
            FAIR_AFTER
        } else {
            self.0 + count
        };
    }
}

/// The node on DDS, wired, with its corrector, and said ready.
fn start(
    startup: &Startup<CorrectSettings>,
    table: &ParamTable<CorrectSettings>,
    calibration: Calibration,
    trusted: Vec<ed25519_dalek::VerifyingKey>,
) -> Result<(NodeBase, Wiring, Corrector), NodeError> {
    let mut base = NodeBase::start(startup, table)?;
    let w = wire(&mut base, &startup.settings)?;
    let mut corrector = Corrector::new(startup.settings.clone(), calibration, base.now());
    corrector.trust(trusted);
    base.log(LogLevel::Info, &ready_line(&base, &corrector));
    if let Some((level, line)) = reference_free_warning(corrector.live.calibration()) {
        base.log(level, &line);
    }
    Ok((base, w, corrector))
}

async fn run(
    startup: Startup<CorrectSettings>,
    table: ParamTable<CorrectSettings>,
    calibration: Calibration,
    trusted: Vec<ed25519_dalek::VerifyingKey>,
) -> Result<(), NodeError> {
    let (base, w, mut corrector) = start(&startup, &table, calibration, trusted.clone())?;
    let (load_tx, mut load_rx) = load_worker(trusted);
    let mut loads = LoadQueue::<LoadOrigin<RmwRequestId>>::default();
    let ask = |loads: &mut LoadQueue<_>, path: String, origin| {
        if let Some(start) = loads.ask(path, origin) {
            let _ = load_tx.send(start);
        }
    };
    let mut events = base.events()?;
    let mut imu_stream = Box::pin(w.imu.async_stream());
    let mut updated_stream = Box::pin(w.updated.async_stream());
    let mut reload_stream = w.reload.receive_request_stream();
    // Biased towards samples: a wake-up by a sample is served before any
    // other source is polled, which keeps those polls off the latency path;
    // one fair round, after a yield to tokio's drivers, every FAIR_AFTER
    // samples, so that a stream that never pauses cannot starve a stop, the
    // diagnostics tick or a service call.
    macro_rules! next_wake {
        ($select:ident) => {
            futures::$select! {
                s = imu_stream.select_next_some() => Wake::Sample(s),
                r = reload_stream.select_next_some() => Wake::Reload(r),
                a = updated_stream.select_next_some() => Wake::Announcement(a),
                l = load_rx.recv().fuse() => Wake::Loaded(l),
                e = events.next().fuse() => Wake::Event(e),
            }
        };
    }
    let mut streak = SampleStreak::default();
    let why = loop {
        let wake = if streak.fair_round().await {
            next_wake!(select)
        } else {
            next_wake!(select_biased)
        };
        match wake {
            Wake::Sample(s) => {
                serve_samples(&w, &base, &mut corrector, s, &mut imu_stream, &mut streak)
            }
            Wake::Reload(Ok((id, _))) => {
                let origin = LoadOrigin::Service(id);
                ask(&mut loads, corrector.calibration_file().to_string(), origin);
            }
            Wake::Announcement(Ok((id, _))) => {
                base.log(
                    LogLevel::Info,
                    &format!("calibration/updated announces {id}"),
                );
                let origin = LoadOrigin::Announcement(id);
                ask(&mut loads, corrector.calibration_file().to_string(), origin);
            }
            Wake::Reload(Err(_)) | Wake::Announcement(Err(_)) => {}
            Wake::Loaded(loaded) => {
                let Some(result) = loaded else { continue };
                let next = serve_loaded(&w, &base, &mut corrector, &mut loads, &result);
                if let Some(path) = next {
                    let _ = load_tx.send(path);
                }
            }
            Wake::Event(event) => match (corrector.set_time(base.now()), event).1 {
                BaseEvent::Stop(why) => break why,
                BaseEvent::Param(id, call) => match corrector.wants_load(&call) {
                    Some(path) => ask(&mut loads, path, LoadOrigin::Parameters(id, call)),
                    None => base.serve_params(&mut corrector, id, call),
                },
                BaseEvent::Diagnostics => base.publish_status(corrector.health()),
            },
        }
        base.log_all(corrector.drain_log());
    };
    drop(events);
    base.leave(why).await;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::record::CalibrationRecord;

    fn identity(noise: f64) -> Calibration {
        Calibration::from_record(CalibrationRecord::identity("2026-01-01T00:00:00Z", noise))
            .unwrap()
    }

    fn imu(a: [f64; 3]) -> Imu {
        let mut m = Imu::default();
        m.header.frame_id = "imu_link".into();
        m.linear_acceleration = Vector3 {
            x: a[0],
            y: a[1],
            z: a[2],
        };
        m
    }

    #[test]
    fn refused_outputs_are_counted_and_logged_once_a_second() {
        let mut c = Corrector::new(CorrectSettings::default(), identity(1e-5), 0.0);
        let first = c.unpublished("attitude", "full").unwrap();
        assert!(
            first.starts_with("1 output sample(s) not published"),
            "{first}"
        );
        c.set_time(0.5);
        assert_eq!(c.unpublished("attitude", "full"), None);
        assert_eq!(c.unpublished("attitude", "full"), None);
        c.set_time(1.2);
        let later = c.unpublished("attitude", "full").unwrap();
        assert!(later.starts_with("3 output sample(s)"), "{later}");
    }

    #[test]
    fn samples_become_both_messages_and_invalid_ones_are_logged_once_a_second() {
        let mut c = Corrector::new(CorrectSettings::default(), identity(1e-5), 0.0);
        let SampleOutcome::Published(m) = c.sample(imu([0.0, 0.0, -9.80665])) else {
            panic!()
        };
        let (att, corrected) = *m;
        assert_eq!(att.header.frame_id, "imu_link");
        assert!(att.inclination.abs() < 1e-12 && att.status == 1);
        assert_eq!(corrected.orientation_covariance[0], -1.0);
        assert!(
            matches!(c.sample(imu([f64::NAN, 0.0, 0.0])), SampleOutcome::Invalid(Some(t)) if t.contains("dropped 1"))
        );
        c.set_time(0.5);
        assert_eq!(c.sample(imu([0.0; 3])), SampleOutcome::Invalid(None));
        c.set_time(1.2);
        assert!(
            matches!(c.sample(imu([0.0; 3])), SampleOutcome::Invalid(Some(t)) if t.contains("dropped 2"))
        );
        // Huge but finite samples, whose correction overflows, are not published
        // (they came out as NaN with status 0); neither is an undecodable message.
        c.set_time(2.5);
        for huge in [[1e200, 0.0, -9.8], [1e308; 3], [f64::MAX, 0.0, 0.0]] {
            assert!(
                matches!(c.sample(imu(huge)), SampleOutcome::Invalid(_)),
                "{huge:?}"
            );
        }
        assert!(matches!(c.undecodable(), SampleOutcome::Invalid(_)));
        assert_eq!(c.live.stats.invalid, 7);
    }

    #[test]
    fn loads_swap_on_success_and_keep_the_old_on_failure() {
        let mut c = Corrector::new(CorrectSettings::default(), identity(1e-5), 0.0);
        let old = c.live.calibration().id().to_string();
        let bad =
            calfile::from_yaml("bad.yaml", "format_version: 2\nid: x\n").map_err(|e| e.to_string());
        let LoadReply::Trigger(id, reply) = c.loaded(LoadOrigin::Service(7u32), &bad) else {
            panic!()
        };
        assert_eq!(id, 7);
        assert!(!reply.success && reply.message.contains("bad.yaml"));
        assert_eq!(c.live.calibration().id(), old);
        let new = identity(2e-5);
        let new_id = new.id().to_string();
        assert!(matches!(
            c.loaded(LoadOrigin::<u32>::Announcement("other".into()), &Ok(new)),
            LoadReply::None
        ));
        assert_eq!(c.live.calibration().id(), new_id);
        let log = c.drain_log();
        assert!(
            log.iter()
                .any(|(l, t)| *l == LogLevel::Warn && t.contains("announced calibration other"))
        );
    }

    #[test]
    fn a_parameter_change_takes_effect_only_when_the_file_loads() {
        use crate::ros::params::{ParamAnswer, ParamCall, answer};
        use ros2_client::ParameterValue;
        use ros2_client::parameters::raw;
        let mut c = Corrector::new(CorrectSettings::default(), identity(1e-5), 0.0);
        let set = |params: Vec<(&str, ParameterValue)>| {
            ParamCall::SetAtomically(ros2_client::rcl_interfaces::SetParametersRequest {
                parameter: params
                    .into_iter()
                    .map(|(n, v)| raw::Parameter {
                        name: n.into(),
                        value: v.into(),
                    })
                    .collect(),
            })
        };
        let ParamAnswer::SetAtomically(r) = answer(
            &mut c,
            set(vec![
                ("gravity_tolerance", ParameterValue::Double(0.0123)),
                (
                    "calibration_file",
                    ParameterValue::String("/nonexistent.yaml".into()),
                ),
            ]),
        ) else {
            panic!()
        };
        assert!(!r.result.successful && r.result.reason.contains("/nonexistent.yaml"));
        assert_eq!(c.live.settings.gravity_tolerance, 0.05);
        let ParamAnswer::SetAtomically(r) = answer(
            &mut c,
            set(vec![("near_vertical_deg", ParameterValue::Double(2.0))]),
        ) else {
            panic!()
        };
        assert!(r.result.successful);
        assert!((c.live.settings.near_vertical - 2f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn loads_run_one_at_a_time_and_queued_duplicates_share_one_read() {
        let mut q = LoadQueue::<u32>::default();
        assert_eq!(q.ask("a.yaml".into(), 1), Some("a.yaml".into()));
        // The same file while its load is under way: a read of its own after.
        assert_eq!(q.ask("a.yaml".into(), 2), None);
        assert_eq!(q.ask("b.yaml".into(), 3), None);
        // Queued and not started: joins.
        assert_eq!(q.ask("a.yaml".into(), 4), None);
        assert_eq!(q.len(), 3);
        assert_eq!(q.finished(), (vec![1], Some("a.yaml".into())));
        assert_eq!(q.finished(), (vec![2, 4], Some("b.yaml".into())));
        assert_eq!(q.finished(), (vec![3], None));
        assert!(q.is_empty());
    }

    #[test]
    fn a_calibration_file_set_as_a_parameter_is_read_off_the_loop_then_applied() {
        use crate::ros::params::{ParamAnswer, answer};
        use ros2_client::ParameterValue;
        use ros2_client::parameters::raw;
        let mut c = Corrector::new(CorrectSettings::default(), identity(1e-5), 0.0);
        let call = |path: &str| {
            ParamCall::SetAtomically(ros2_client::rcl_interfaces::SetParametersRequest {
                parameter: vec![
                    raw::Parameter {
                        name: "near_vertical_deg".into(),
                        value: ParameterValue::Double(3.0).into(),
                    },
                    raw::Parameter {
                        name: "calibration_file".into(),
                        value: ParameterValue::String(path.into()).into(),
                    },
                ],
            })
        };
        // The node asks first: the file is to be read off the loop.
        assert_eq!(c.wants_load(&call("new.yaml")).as_deref(), Some("new.yaml"));
        // An invalid call is answered at once (here: a value out of range).
        let bad = ParamCall::Set(ros2_client::rcl_interfaces::SetParametersRequest {
            parameter: vec![raw::Parameter {
                name: "calibration_file".into(),
                value: ParameterValue::Double(1.0).into(),
            }],
        });
        assert_eq!(c.wants_load(&bad), None);
        // The read failed: the call is answered with the reason, nothing changes.
        let failed: Result<Calibration, String> = Err("new.yaml: cannot read".into());
        let LoadReply::Parameters(_, staged) =
            c.loaded(LoadOrigin::Parameters(1u32, call("new.yaml")), &failed)
        else {
            panic!()
        };
        let ParamAnswer::SetAtomically(r) = answer(&mut c, staged) else {
            panic!()
        };
        assert!(!r.result.successful && r.result.reason.contains("cannot read"));
        assert!((c.live.settings.near_vertical - 0.5f64.to_radians()).abs() < 1e-15);
        // The read succeeded: both parameters and the calibration take effect.
        let new = identity(3e-5);
        let new_id = new.id().to_string();
        let LoadReply::Parameters(_, staged) =
            c.loaded(LoadOrigin::Parameters(2u32, call("new.yaml")), &Ok(new))
        else {
            panic!()
        };
        let ParamAnswer::SetAtomically(r) = answer(&mut c, staged) else {
            panic!()
        };
        assert!(r.result.successful, "{}", r.result.reason);
        assert_eq!(c.live.calibration().id(), new_id);
        assert_eq!(c.calibration_file(), "new.yaml");
        assert!((c.live.settings.near_vertical - 3f64.to_radians()).abs() < 1e-15);
    }
}
