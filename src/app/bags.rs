//! The commands on rosbag2 bags: fit rows and recordings read from a bag,
//! `correct` from bag to bag, and the simulator's bags.

use super::AppError;
use crate::core::attitude::{Attitude, STANDARD_GRAVITY};
use crate::core::calibration::Calibration;
use crate::core::live::{LiveCorrector, LiveSettings};
use crate::core::stations::{FitRow, check_fit_values};
use crate::io::bag::{self, BagError, BagWriter, IMU_TYPE, STAND_REFERENCE_TYPE};
use crate::io::csvio::Recording;
use crate::io::messages::{Header, Imu, StandReference, Time, Vector3, corrected_messages};
use std::path::Path;
use std::sync::Arc;

/// The topics a bag is read from.
#[derive(Debug, Clone)]
pub struct BagTopics {
    pub imu: String,
    pub reference: String,
}

impl Default for BagTopics {
    fn default() -> Self {
        Self {
            imu: bag::IMU_TOPIC.into(),
            reference: bag::REFERENCE_TOPIC.into(),
        }
    }
}

fn message_error(path: &Path, topic: &str, index: u64, reason: String) -> AppError {
    AppError::Bag(BagError::Message {
        path: path.display().to_string(),
        topic: topic.into(),
        index,
        reason,
    })
}

/// Fit rows from a stand bag: one row per Imu message inside a settled
/// window of the reference topic, in log-time order, with the window's
/// reference in degrees. Rows are not averaged.
pub fn read_fit_rows(path: &Path, topics: &BagTopics) -> Result<Vec<FitRow>, AppError> {
    let mut references: Vec<(u64, StandReference)> = Vec::new();
    let mut samples: Vec<(u64, u64, [f64; 3])> = Vec::new();
    let counts = bag::read(path, |m| {
        if m.topic == topics.imu {
            let imu: Imu = m.decode(path, &IMU_TYPE)?;
            let a = imu.linear_acceleration;
            samples.push((m.log_time, m.index, [a.x, a.y, a.z]));
        } else if m.topic == topics.reference {
            references.push((m.log_time, m.decode(path, &STAND_REFERENCE_TYPE)?));
        }
        Ok(())
    })?;
    for topic in [&topics.imu, &topics.reference] {
        if !counts.contains_key(topic.as_str()) {
            return Err(bag::no_topic(path, topic, &counts).into());
        }
    }
    references.sort_by_key(|r| r.0);
    samples.sort_by_key(|s| (s.0, s.1));
    let mut rows = Vec::new();
    let mut next = 0;
    let mut current: Option<&StandReference> = None;
    for (time, index, accel) in &samples {
        while next < references.len() && references[next].0 <= *time {
            current = Some(&references[next].1);
            next += 1;
        }
        let Some(reference) = current.filter(|r| r.settled) else {
            continue;
        };
        let (inclination_deg, toolface_deg) = (
            reference.inclination.to_degrees(),
            reference.toolface.to_degrees(),
        );
        let accel_g = nalgebra::Vector3::from(*accel) / STANDARD_GRAVITY;
        check_fit_values(accel_g.into(), inclination_deg, toolface_deg).map_err(|e| {
            message_error(
                path,
                &topics.imu,
                *index,
                format!(
                    "{} = {} is beyond the plausible range {}",
                    e.column, e.value, e.range
                ),
            )
        })?;
        rows.push(FitRow {
            accel_g,
            reference: crate::io::csvio::reference(inclination_deg, toolface_deg),
        });
    }
    if rows.is_empty() {
        return Err(AppError::Recording {
            path: path.to_path_buf(),
            reason: format!(
                "no {} message inside a settled window of {}",
                topics.imu, topics.reference
            ),
        });
    }
    Ok(rows)
}

/// A recording from a bag's Imu topic: log times in seconds, the
/// accelerations as the messages carry them; `lines` are message indices.
pub fn read_recording(path: &Path, topics: &BagTopics) -> Result<Recording, AppError> {
    let mut samples: Vec<(u64, u64, nalgebra::Vector3<f64>)> = Vec::new();
    let counts = bag::read(path, |m| {
        if m.topic == topics.imu {
            let imu: Imu = m.decode(path, &IMU_TYPE)?;
            let a = imu.linear_acceleration;
            samples.push((m.log_time, m.index, nalgebra::Vector3::new(a.x, a.y, a.z)));
        }
        Ok(())
    })?;
    if !counts.contains_key(topics.imu.as_str()) {
        return Err(bag::no_topic(path, &topics.imu, &counts).into());
    }
    samples.sort_by_key(|s| (s.0, s.1));
    let mut recording = Recording {
        times: Vec::with_capacity(samples.len()),
        samples: Vec::with_capacity(samples.len()),
        lines: Vec::with_capacity(samples.len()),
    };
    for (time, index, a) in samples {
        if !a.iter().all(|v| v.is_finite()) {
            return Err(message_error(
                path,
                &topics.imu,
                index,
                "a non-finite acceleration".into(),
            ));
        }
        if let Some(&before) = recording.times.last().filter(|&&t| t >= time as f64 * 1e-9) {
            let reason = format!(
                "log time {} s does not increase (the message before is at {before} s)",
                time as f64 * 1e-9
            );
            return Err(message_error(path, &topics.imu, index, reason));
        }
        recording.times.push(time as f64 * 1e-9);
        recording.samples.push(a);
        recording.lines.push(index);
    }
    Ok(recording)
}

/// `tiltcal correct --input BAG --output BAG2`: every Imu message becomes
/// `attitude` and `imu/data_corrected` with its stamps, as tiltcal_correct
/// would publish them (the full pipeline). `keep_input` copies the input's
/// channels too. A sample that cannot be corrected stops it, naming the
/// message; nothing is left behind.
pub fn correct(
    cal: Calibration,
    input: &Path,
    output: &Path,
    topics: &BagTopics,
    keep_input: bool,
) -> Result<u64, AppError> {
    // Outputs inside the input were refused before (offline::distinct_output).
    if output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap") || e.eq_ignore_ascii_case("csv"))
    {
        return Err(AppError::Argument(format!(
            "--output {}: a bag is written as a new rosbag2 directory, not named .mcap or .csv",
            output.display()
        )));
    }
    let id = cal.id().to_string();
    let mut live = LiveCorrector::new(Arc::new(cal), LiveSettings::default(), 0.0);
    let mut writer = BagWriter::create(output)?;
    let (mut corrected, mut far) = (0u64, 0u64);
    let counts = bag::read(input, |m| {
        if keep_input && [bag::ATTITUDE_TOPIC, bag::CORRECTED_TOPIC].contains(&m.topic) {
            return Err(BagError::Topic {
                path: input.display().to_string(),
                topic: m.topic.into(),
                reason: "the output writes this topic too: --keep-input would mix the two (correct without --keep-input)".into(),
            });
        }
        if keep_input {
            let schema = m.schema.unwrap_or(("", "", &[]));
            writer.write_raw(
                m.topic,
                schema,
                m.message_encoding,
                (m.log_time, m.publish_time),
                m.data,
            )?;
        }
        if m.topic != topics.imu {
            return Ok(());
        }
        let imu: Imu = m.decode(input, &IMU_TYPE)?;
        let a = &imu.linear_acceleration;
        let out = live
            .correct([a.x, a.y, a.z], m.log_time as f64 * 1e-9)
            .map_err(|why| BagError::Message {
                path: input.display().to_string(),
                topic: m.topic.into(),
                index: m.index,
                reason: format!("not corrected: {}", why.reason()),
            })?;
        far += u64::from((out.corrected.gravity_g.norm() - 1.0).abs() > 0.5);
        let (attitude, imu_out) = corrected_messages(imu, &out, &id, "");
        let times = (m.log_time, m.publish_time);
        writer.write(bag::ATTITUDE_TOPIC, &bag::ATTITUDE_TYPE, times, &attitude)?;
        writer.write(bag::CORRECTED_TOPIC, &IMU_TYPE, times, &imu_out)?;
        corrected += 1;
        Ok(())
    })?;
    if corrected == 0 {
        return Err(bag::no_topic(input, &topics.imu, &counts).into());
    }
    if far * 2 > corrected {
        return Err(super::other_unit(input, live.calibration(), far, corrected));
    }
    writer.finish()?;
    Ok(corrected)
}

fn imu_message(stamp_ns: u64, accel_mps2: [f64; 3]) -> Imu {
    Imu {
        header: Header {
            stamp: Time::from_nanos(stamp_ns as i64),
            frame_id: "imu".into(),
        },
        linear_acceleration: Vector3 {
            x: accel_mps2[0],
            y: accel_mps2[1],
            z: accel_mps2[2],
        },
        ..Default::default()
    }
}

/// When the simulated bags start (2026-01-01T00:00:00Z), ns.
pub const SIMULATED_START_NS: u64 = 1_767_225_600_000_000_000;
/// Sample period of the simulated bags: 100 Hz.
pub const SIMULATED_PERIOD_NS: u64 = 10_000_000;
/// Time a simulated stand takes to move and settle, ns.
pub const SIMULATED_MOVE_NS: u64 = 200_000_000;

/// A stand bag of `rows` (m/s² and the reference as the CSV has it): at
/// each new reference an unsettled then a settled `turntable/reference`,
/// then the station's samples at 100 Hz on `imu/data_raw`. Fitting it gives
/// the rows of the CSV, in order.
pub fn write_stand_bag(path: &Path, rows: &[([f64; 3], Attitude)]) -> Result<(), AppError> {
    let mut w = BagWriter::create(path)?;
    let mut t = SIMULATED_START_NS;
    let mut last: Option<Attitude> = None;
    for (accel, reference) in rows {
        if last != Some(*reference) {
            for settled in [false, true] {
                let message = StandReference {
                    header: Header {
                        stamp: Time::from_nanos(t as i64),
                        frame_id: "stand".into(),
                    },
                    inclination: reference.inclination,
                    toolface: reference.toolface,
                    settled,
                };
                w.write(
                    bag::REFERENCE_TOPIC,
                    &STAND_REFERENCE_TYPE,
                    (t, t),
                    &message,
                )?;
                t += SIMULATED_MOVE_NS;
            }
            last = Some(*reference);
        }
        w.write(bag::IMU_TOPIC, &IMU_TYPE, (t, t), &imu_message(t, *accel))?;
        t += SIMULATED_PERIOD_NS;
    }
    w.finish()?;
    Ok(())
}

/// An Imu-only bag of samples (m/s²) at 100 Hz.
pub fn write_imu_bag(path: &Path, samples: impl Iterator<Item = [f64; 3]>) -> Result<(), AppError> {
    let mut w = BagWriter::create(path)?;
    let mut t = SIMULATED_START_NS;
    for accel in samples {
        w.write(bag::IMU_TOPIC, &IMU_TYPE, (t, t), &imu_message(t, accel))?;
        t += SIMULATED_PERIOD_NS;
    }
    w.finish()?;
    Ok(())
}

/// A continuous Imu stream for throughput benchmarks: the simulated sensor
/// held at each of `positions` in turn for one second, sampled at
/// `rate_hz` for `seconds`. Prints progress every tenth.
pub fn write_stream_bag(
    path: &Path,
    sensor: &crate::sim::SensorTruth,
    positions: &[Attitude],
    rate_hz: f64,
    seconds: f64,
    rng: &mut crate::sim::rng::Rng,
) -> Result<u64, AppError> {
    let total = (rate_hz * seconds).round() as u64;
    let period_ns = (1e9 / rate_hz).round() as u64;
    let per_position = rate_hz.round().max(1.0) as u64;
    let mut w = BagWriter::create(path)?;
    for k in 0..total {
        let t = SIMULATED_START_NS + k * period_ns;
        let at = positions[((k / per_position) as usize) % positions.len()];
        let a = sensor.sample(&at.gravity(), rng) * STANDARD_GRAVITY;
        w.write(
            bag::IMU_TOPIC,
            &IMU_TYPE,
            (t, t),
            &imu_message(t, [a.x, a.y, a.z]),
        )?;
        if total >= 10 && (k + 1) % (total / 10) == 0 {
            eprintln!("tiltcal: stream bag {}%", (k + 1) * 100 / total);
        }
    }
    w.finish()?;
    Ok(total)
}
