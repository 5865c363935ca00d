//! The stand sequence: for each station, move the stand, record, and at the
//! end refit; and the live measurement of test positions from the attitude
//! topic. Drives any stand that offers `move_to`.

use super::client::{RosClient, StandServices};
use super::msgs::*;
use crate::core::attitude::{Attitude, angle_difference};
use crate::core::recorder::RecordedStation;
use crate::sim::stand::StandLimits;
use futures::StreamExt;
use std::time::{Duration, Instant};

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
pub fn check_plan(stations: &[(String, Attitude)], limits: &StandLimits) -> Result<(), String> {
    if stations.is_empty() {
        return Err("the plan has no stations".into());
    }
    for (k, (sweep, a)) in stations.iter().enumerate() {
        limits
            .check(a.inclination.to_degrees(), a.toolface.to_degrees())
            .map_err(|e| {
                format!(
                    "station {k} (sweep `{sweep}`, I {:.3}° T {:.3}°): {e}",
                    a.inclination.to_degrees(),
                    a.toolface.to_degrees()
                )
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

/// Moves, records and retries; stops at a stand that no longer answers.
pub async fn run(
    client: &RosClient,
    services: &StandServices,
    stations: &[Attitude],
    journal: &[RecordedStation],
    options: &SequenceOptions,
    show_progress: bool,
) -> Result<SequenceReport, String> {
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
        let mut outcome = Err(String::new());
        for attempt in 1..=options.attempts {
            let moved = services
                .move_to
                .call(&client.node, MoveToRequest { inclination: target.inclination, toolface: target.toolface }, options.move_timeout)
                .await
                .map_err(|e| format!("the stand stopped answering: {e}; everything recorded so far is in the recorder's journal"))?;
            if !moved.success {
                outcome = Err(format!("move refused: {}", moved.message));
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
            let settle = if options.settle_time_s > 0.0 {
                options.settle_time_s
            } else {
                60.0
            };
            let data = if options.duration_s > 0.0 {
                options.duration_s
            } else {
                600.0
            };
            let timeout = Duration::from_secs_f64(settle + data + 10.0);
            match services.record.call(&client.node, request, timeout).await {
                Ok(r) if r.success => {
                    last_spread = Some(r.spread.iter().cloned().fold(0.0, f64::max));
                    outcome = Ok(());
                    break;
                }
                Ok(r) => outcome = Err(format!("attempt {attempt}: {}", r.message)),
                Err(e) => outcome = Err(format!("attempt {attempt}: {e}")),
            }
        }
        match outcome {
            Ok(()) => report.recorded += 1,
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
            // On a terminal, one line redrawn; in a log, a line every 50 stations.
            use std::io::IsTerminal;
            if std::io::stderr().is_terminal() {
                eprint!("{}", progress_line(k + 1, todo.len(), started, last_spread));
            } else if (k + 1) % 50 == 0 || k + 1 == todo.len() {
                eprintln!(
                    "{}",
                    progress_line(k + 1, todo.len(), started, last_spread)
                        .trim_start_matches('\r')
                        .trim_end()
                );
            }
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
    pub calibration_id: String,
    pub raw_mps2: [f64; 3],
}

/// Moves through test positions and collects `per_position` attitudes at
/// each, paired with the stand's true attitude from the simulator's debug
/// topic (a real stand has none: this is for the simulator only).
#[allow(clippy::too_many_arguments)]
pub async fn measure(
    client: &RosClient,
    services: &StandServices,
    attitude: &ros2_client::Subscription<super::msgs::Attitude>,
    raw: &ros2_client::Subscription<Imu>,
    truth: &ros2_client::Subscription<StandReference>,
    positions: &[crate::core::attitude::Attitude],
    per_position: usize,
    move_timeout: Duration,
) -> Result<Vec<LiveSample>, String> {
    let mut att = Box::pin(attitude.async_stream());
    let mut raws = Box::pin(raw.async_stream());
    let mut truths = Box::pin(truth.async_stream());
    let mut out = Vec::new();
    for (k, p) in positions.iter().enumerate() {
        let moved = services
            .move_to
            .call(
                &client.node,
                MoveToRequest {
                    inclination: p.inclination,
                    toolface: p.toolface,
                },
                move_timeout,
            )
            .await?;
        if !moved.success {
            return Err(format!("test position {k}: {}", moved.message));
        }
        let reference = Attitude {
            inclination: moved.inclination,
            toolface: moved.toolface,
        };
        // Drop what arrived during the move, then wait for a settled truth.
        while let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(1), att.next()).await {}
        while let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(1), raws.next()).await {}
        while let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(1), truths.next()).await
        {
        }
        // The truth of this position: settled, and where the encoders say (the
        // positioning error is far below 0.05°).
        let deadline = Instant::now() + Duration::from_secs(5);
        let truth = loop {
            match tokio::time::timeout(Duration::from_secs(2), truths.next()).await {
                Ok(Some(Ok((t, _))))
                    if t.settled
                        && (t.inclination - reference.inclination).abs().to_degrees() < 0.05
                        && (t.inclination.sin()
                            * angle_difference(t.toolface, reference.toolface))
                        .abs()
                        .to_degrees()
                            < 0.05 =>
                {
                    break Attitude {
                        inclination: t.inclination,
                        toolface: t.toolface,
                    };
                }
                _ if Instant::now() > deadline => {
                    return Err(format!(
                        "test position {k}: no settled truth from the simulator"
                    ));
                }
                _ => {}
            }
        };
        // Attitudes and raw samples, paired by stamp.
        let mut by_stamp: std::collections::HashMap<(i32, u32), [f64; 3]> = Default::default();
        let mut got = 0;
        let until = Instant::now() + Duration::from_secs(10);
        while got < per_position && Instant::now() < until {
            tokio::select! {
                Some(Ok((r, _))) = raws.next() => {
                    let a = r.linear_acceleration;
                    by_stamp.insert((r.header.stamp.sec, r.header.stamp.nanosec), [a.x, a.y, a.z]);
                }
                Some(Ok((a, _))) = att.next() => {
                    // Skip samples stamped before the truth was read.
                    if let Some(raw) = by_stamp.remove(&(a.header.stamp.sec, a.header.stamp.nanosec)) {
                        out.push(LiveSample {
                            reference,
                            truth,
                            attitude: Attitude { inclination: a.inclination, toolface: a.toolface },
                            calibration_id: a.calibration_id.clone(),
                            raw_mps2: raw,
                        });
                        got += 1;
                    }
                }
            }
        }
        if got < per_position {
            return Err(format!(
                "test position {k}: {got} of {per_position} attitudes arrived"
            ));
        }
    }
    Ok(out)
}
