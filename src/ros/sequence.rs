//! The stand sequence: for each station, move the stand, record, and at the
//! end refit; and the live measurement of test positions from the attitude
//! topic. Drives any stand that offers `move_to`.

use super::client::{ClientError, RosClient, StandServices};
use super::msgs::*;
use crate::core::attitude::{Attitude, angle_difference};
use crate::core::recorder::RecordedStation;
use crate::sim::stand::{StandError, StandLimits};
use futures::StreamExt;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why a sequence or a measurement stopped.
#[derive(Debug, Error)]
pub enum SequenceError {
    #[error("the plan has no stations")]
    EmptyPlan,
    #[error(
        "station {index} (sweep `{sweep}`, I {inclination_deg:.3}° T {toolface_deg:.3}°): {source}"
    )]
    Unreachable {
        index: usize,
        sweep: String,
        inclination_deg: f64,
        toolface_deg: f64,
        source: StandError,
    },
    #[error(
        "the stand stopped answering: {0}; everything recorded so far is in the recorder's journal"
    )]
    StandSilent(ClientError),
    #[error(transparent)]
    Client(#[from] ClientError),
    #[error("test position {index}: {reason}")]
    Position { index: usize, reason: String },
    #[error("the recorder: {0}")]
    Recorder(String),
}

/// How a sequence records.
#[derive(Debug, Clone)]
pub struct SequenceOptions {
    pub settle_time_s: f64,
    pub duration_s: f64,
    pub sample_count: u32,
    /// Attempts per station before it is reported as failed.
    pub attempts: u32,
    pub move_timeout: Duration,
    pub limits: StandLimits,
}

/// Stations already in the recorder's journal are skipped (within this, degrees).
const SAME_STATION_DEG: f64 = 0.01;

/// Refuses a plan before anything moves: every station must be reachable.
pub fn check_plan(
    stations: &[(String, Attitude)],
    limits: &StandLimits,
) -> Result<(), SequenceError> {
    if stations.is_empty() {
        return Err(SequenceError::EmptyPlan);
    }
    for (index, (sweep, a)) in stations.iter().enumerate() {
        let (inclination_deg, toolface_deg) = (a.inclination.to_degrees(), a.toolface.to_degrees());
        limits
            .check(inclination_deg, toolface_deg)
            .map_err(|source| SequenceError::Unreachable {
                index,
                sweep: sweep.clone(),
                inclination_deg,
                toolface_deg,
                source,
            })?;
    }
    Ok(())
}

fn same_station(a: &Attitude, inclination_deg: f64, toolface_deg: f64) -> bool {
    (inclination_deg - a.inclination.to_degrees()).abs() < SAME_STATION_DEG
        && angle_difference(toolface_deg.to_radians(), a.toolface)
            .to_degrees()
            .abs()
            < SAME_STATION_DEG
}

/// The stations still to record: not in the journal, and each position once
/// (plans repeat some, e.g. a horizontal tool in two rotation sets).
pub fn to_record<'a>(
    stations: &'a [Attitude],
    journal: &[RecordedStation],
) -> (Vec<&'a Attitude>, usize, usize) {
    let mut todo: Vec<&Attitude> = Vec::new();
    let (mut in_journal, mut repeated) = (0, 0);
    for a in stations {
        if journal
            .iter()
            .any(|s| same_station(a, s.inclination_deg, s.toolface_deg))
        {
            in_journal += 1;
        } else if todo
            .iter()
            .any(|t| same_station(a, t.inclination.to_degrees(), t.toolface.to_degrees()))
        {
            repeated += 1;
        } else {
            todo.push(a);
        }
    }
    (todo, in_journal, repeated)
}

/// What a finished sequence did.
#[derive(Debug, Clone, Default)]
pub struct SequenceReport {
    pub recorded: usize,
    pub skipped: usize,
    pub failed: Vec<String>,
}

fn progress_line(done: usize, total: usize, started: Instant, last_spread: Option<f64>) -> String {
    let width = 30;
    let filled = (done * width).checked_div(total).unwrap_or(width);
    let elapsed = started.elapsed().as_secs_f64();
    let left = if done == 0 {
        f64::NAN
    } else {
        elapsed / done as f64 * (total - done) as f64
    };
    format!(
        "\r[{}{}] {done}/{total} stations, {} left, last spread {}   ",
        "=".repeat(filled),
        " ".repeat(width - filled),
        if left.is_finite() {
            format!("{:.0} s", left)
        } else {
            "?".into()
        },
        last_spread
            .map(|s| format!("{s:.2e} m/s²"))
            .unwrap_or_else(|| "-".into())
    )
}

/// Why the last attempt at a station failed.
#[derive(Debug, Error)]
pub enum AttemptError {
    #[error("no attempt made")]
    None,
    #[error("move refused: {0}")]
    MoveRefused(String),
    #[error("attempt {attempt}: {message}")]
    Refused { attempt: u32, message: String },
    #[error("attempt {attempt}: {source}")]
    Call { attempt: u32, source: ClientError },
}

/// One station: move, record at the stand's reading, retry. `Err` only when
/// the stand stops answering; a station that fails is `Ok(Err(why))`, and
/// one recorded is `Ok(Ok(largest spread))`.
async fn record_station(
    client: &RosClient,
    services: &StandServices,
    target: &Attitude,
    options: &SequenceOptions,
) -> Result<Result<f64, AttemptError>, SequenceError> {
    let mut outcome = Err(AttemptError::None);
    for attempt in 1..=options.attempts {
        let moved = services
            .move_to
            .call(
                &client.node,
                MoveToRequest {
                    inclination: target.inclination,
                    toolface: target.toolface,
                },
                options.move_timeout,
            )
            .await
            .map_err(SequenceError::StandSilent)?;
        if !moved.success {
            outcome = Err(AttemptError::MoveRefused(moved.message));
            continue;
        }
        // The station's reference is what the stand's encoders read.
        let request = RecordStationRequest {
            inclination: moved.inclination,
            toolface: moved.toolface,
            settle_time: options.settle_time_s,
            sample_count: options.sample_count,
            duration: options.duration_s,
        };
        // 0 means the recorder's default, which we do not know: allow for long ones.
        let or = |v: f64, long: f64| if v > 0.0 { v } else { long };
        let timeout = Duration::from_secs_f64(
            or(options.settle_time_s, 60.0) + or(options.duration_s, 600.0) + 10.0,
        );
        match services.record.call(&client.node, request, timeout).await {
            Ok(r) if r.success => return Ok(Ok(r.spread.iter().cloned().fold(0.0, f64::max))),
            Ok(r) => {
                outcome = Err(AttemptError::Refused {
                    attempt,
                    message: r.message,
                })
            }
            Err(source) => outcome = Err(AttemptError::Call { attempt, source }),
        }
    }
    Ok(outcome)
}

/// On a terminal, one line redrawn; in a log, a line every 50 stations.
fn show(done: usize, total: usize, started: Instant, last_spread: Option<f64>) {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        eprint!("{}", progress_line(done, total, started, last_spread));
    } else if done.is_multiple_of(50) || done == total {
        eprintln!(
            "{}",
            progress_line(done, total, started, last_spread)
                .trim_start_matches('\r')
                .trim_end()
        );
    }
}

/// The plan's stand accuracy for the recorder's refits: set as its
/// parameter `stand_accuracy_deg` where that is not set, since a parameter
/// given to the recorder wins over the plan. Says what it did.
pub async fn carry_stand_accuracy(
    client: &RosClient,
    services: &StandServices,
    plan_deg: &[f64],
    timeout: Duration,
) -> Result<String, SequenceError> {
    use ros2_client::ParameterValue;
    use ros2_client::rcl_interfaces::{GetParametersRequest, SetParametersRequest};
    const NAME: &str = "stand_accuracy_deg";
    let read = || async {
        let request = GetParametersRequest {
            names: vec![NAME.into()],
        };
        let got = services
            .get_parameters
            .call(&client.node, request, timeout)
            .await?;
        match got.values.first().map(|v| ParameterValue::from(v.clone())) {
            Some(ParameterValue::DoubleArray(v)) => Ok(v),
            other => Err(SequenceError::Recorder(format!(
                "its parameter {NAME} is {other:?}, not a double array: is it a tiltcal_tumble?"
            ))),
        }
    };
    // Compared as accuracies: [I, T, 0, 0] is [I, T].
    use crate::core::stations::StandAccuracy;
    let plan = StandAccuracy::checked_degrees(plan_deg).ok();
    let same = |v: &[f64]| match (StandAccuracy::checked_degrees(v), plan) {
        (Ok(given), Some(plan)) => {
            let (a, b) = (given.declared_degrees(), plan.declared_degrees());
            a.len() == b.len()
                && a.iter()
                    .zip(&b)
                    .all(|(x, y)| (x - y).abs() <= 1e-12 * y.abs().max(1e-9))
        }
        _ => false,
    };
    // Where the recorder's wins without the plan's shared errors, say so.
    let lost = |v: &[f64]| {
        let given = StandAccuracy::checked_degrees(v).ok();
        if plan.is_some_and(|p| p.has_shared_errors())
            && !given.is_some_and(|g| g.has_shared_errors())
        {
            "; the plan's shared stand errors are not used"
        } else {
            ""
        }
    };
    let current = read().await?;
    if !current.is_empty() {
        return Ok(if same(&current) {
            format!("the recorder's {NAME} {current:?} is the plan's")
        } else {
            format!(
                "the recorder's {NAME} {current:?} (given at its start or set before) wins over the plan's {plan_deg:?}{}",
                lost(&current)
            )
        });
    }
    let request = SetParametersRequest {
        parameter: vec![ros2_client::parameters::raw::Parameter {
            name: NAME.into(),
            value: ParameterValue::DoubleArray(plan_deg.to_vec()).into(),
        }],
    };
    let set = services
        .set_parameters
        .call(&client.node, request, timeout)
        .await?;
    if let Some(r) = set.results.first().filter(|r| !r.successful) {
        return Err(SequenceError::Recorder(format!(
            "setting its {NAME} to the plan's {plan_deg:?} was refused: {}",
            r.reason
        )));
    }
    // Read back: another sequence may have set it in between.
    let now = read().await?;
    Ok(if same(&now) {
        format!("the recorder's {NAME} set to the plan's {plan_deg:?}")
    } else {
        format!(
            "the recorder's {NAME} is {now:?}, set by someone else in between: it wins over the plan's {plan_deg:?}{}",
            lost(&now)
        )
    })
}

/// Moves, records and retries; stops at a stand that no longer answers.
pub async fn run(
    client: &RosClient,
    services: &StandServices,
    stations: &[Attitude],
    journal: &[RecordedStation],
    options: &SequenceOptions,
    show_progress: bool,
) -> Result<SequenceReport, SequenceError> {
    let mut report = SequenceReport::default();
    let started = Instant::now();
    let mut last_spread = None;
    let (todo, in_journal, repeated) = to_record(stations, journal);
    report.skipped = in_journal + repeated;
    if in_journal > 0 {
        eprintln!("tiltcal sequence: {in_journal} stations already in the journal, skipped");
    }
    if repeated > 0 {
        eprintln!(
            "tiltcal sequence: {repeated} stations repeat an earlier one of the plan, recorded once"
        );
    }
    for (k, target) in todo.iter().enumerate() {
        match record_station(client, services, target, options).await? {
            Ok(spread) => {
                last_spread = Some(spread);
                report.recorded += 1;
            }
            Err(e) => {
                let m = format!(
                    "station I {:.3}° T {:.3}° failed after {} attempts: {e}",
                    target.inclination.to_degrees(),
                    target.toolface.to_degrees(),
                    options.attempts
                );
                eprintln!("\ntiltcal sequence: {m}");
                report.failed.push(m);
            }
        }
        if show_progress {
            show(k + 1, todo.len(), started, last_spread);
        }
    }
    if show_progress {
        eprintln!();
    }
    Ok(report)
}

/// One live sample at a test position: the attitude published and the truth.
#[derive(Debug, Clone)]
pub struct LiveSample {
    pub reference: Attitude,
    pub truth: Attitude,
    pub attitude: Attitude,
    /// The sigmas published with it (rad): inclination, tool face.
    pub sigmas: (f64, f64),
    pub calibration_id: String,
    pub raw_mps2: [f64; 3],
}

type Stream<'a, M> = std::pin::Pin<
    Box<dyn futures::Stream<Item = ros2_client::ReadResult<(M, ros2_client::MessageInfo)>> + 'a>,
>;

/// Drops whatever a stream has queued.
async fn drain<M>(stream: &mut Stream<'_, M>) {
    while let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(1), stream.next()).await {}
}

/// The truth of a position: settled, and where the encoders say (the
/// positioning error is far below 0.05°).
async fn settled_truth(
    truths: &mut Stream<'_, StandReference>,
    reference: Attitude,
    index: usize,
) -> Result<Attitude, SequenceError> {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        match tokio::time::timeout(Duration::from_secs(2), truths.next()).await {
            Ok(Some(Ok((t, _))))
                if t.settled
                    && (t.inclination - reference.inclination).abs().to_degrees() < 0.05
                    && (t.inclination.sin() * angle_difference(t.toolface, reference.toolface))
                        .abs()
                        .to_degrees()
                        < 0.05 =>
            {
                return Ok(Attitude {
                    inclination: t.inclination,
                    toolface: t.toolface,
                });
            }
            _ if Instant::now() > deadline => {
                return Err(SequenceError::Position {
                    index,
                    reason: "no settled truth from the simulator".into(),
                });
            }
            _ => {}
        }
    }
}

/// The live sources of a measurement.
pub struct LiveTopics<'a> {
    pub attitude: &'a ros2_client::Subscription<super::msgs::Attitude>,
    pub raw: &'a ros2_client::Subscription<Imu>,
    pub truth: &'a ros2_client::Subscription<StandReference>,
}

/// Moves through test positions and collects `per_position` attitudes at
/// each, paired with the stand's true attitude from the simulator's debug
/// topic (a real stand has none: this is for the simulator only).
pub async fn measure(
    client: &RosClient,
    services: &StandServices,
    topics: &LiveTopics<'_>,
    positions: &[Attitude],
    per_position: usize,
    move_timeout: Duration,
) -> Result<Vec<LiveSample>, SequenceError> {
    let mut att: Stream<'_, super::msgs::Attitude> = Box::pin(topics.attitude.async_stream());
    let mut raws: Stream<'_, Imu> = Box::pin(topics.raw.async_stream());
    let mut truths: Stream<'_, StandReference> = Box::pin(topics.truth.async_stream());
    let mut out = Vec::new();
    for (index, p) in positions.iter().enumerate() {
        let request = MoveToRequest {
            inclination: p.inclination,
            toolface: p.toolface,
        };
        let moved = services
            .move_to
            .call(&client.node, request, move_timeout)
            .await?;
        if !moved.success {
            let reason = moved.message;
            return Err(SequenceError::Position { index, reason });
        }
        let reference = Attitude {
            inclination: moved.inclination,
            toolface: moved.toolface,
        };
        // Drop what arrived during the move, then wait for a settled truth.
        drain(&mut att).await;
        drain(&mut raws).await;
        drain(&mut truths).await;
        let truth = settled_truth(&mut truths, reference, index).await?;
        let pairs = collect(&mut att, &mut raws, per_position).await;
        if pairs.len() < per_position {
            let reason = format!("{} of {per_position} attitudes arrived", pairs.len());
            return Err(SequenceError::Position { index, reason });
        }
        out.extend(
            pairs
                .into_iter()
                .map(|(attitude, sigmas, raw_mps2, calibration_id)| LiveSample {
                    reference,
                    truth,
                    attitude,
                    sigmas,
                    calibration_id,
                    raw_mps2,
                }),
        );
    }
    Ok(out)
}

/// Attitudes and raw samples, paired by stamp, until `wanted` pairs or 10 s:
/// each attitude, its raw sample (m/s²) and its calibration id.
async fn collect(
    att: &mut Stream<'_, super::msgs::Attitude>,
    raws: &mut Stream<'_, Imu>,
    wanted: usize,
) -> Vec<(Attitude, (f64, f64), [f64; 3], String)> {
    let mut by_stamp: std::collections::HashMap<(i32, u32), [f64; 3]> = Default::default();
    let mut ids = Vec::new();
    let until = Instant::now() + Duration::from_secs(10);
    while ids.len() < wanted && Instant::now() < until {
        tokio::select! {
            Some(Ok((r, _))) = raws.next() => {
                let a = r.linear_acceleration;
                by_stamp.insert((r.header.stamp.sec, r.header.stamp.nanosec), [a.x, a.y, a.z]);
            }
            Some(Ok((a, _))) = att.next() => {
                // Skip samples stamped before the truth was read.
                if let Some(raw) = by_stamp.remove(&(a.header.stamp.sec, a.header.stamp.nanosec)) {
                    let got = Attitude { inclination: a.inclination, toolface: a.toolface };
                    let sigmas = (a.inclination_sigma, a.toolface_sigma);
                    ids.push((got, sigmas, raw, a.calibration_id.clone()));
                }
            }
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
        }
    }
    ids
}
