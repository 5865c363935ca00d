//! The field commands on recordings (a continuous stream, `time_s,ax,ay,az`):
//! the stand-free fit and the G-total check.

use super::AppError;
use super::bags::BagTopics;
use super::offline::{distinct_output, now, write_atomic};
use crate::core::attitude::STANDARD_GRAVITY;
use crate::core::calibration::Calibration;
use crate::core::check::{self, IntervalCheck};
use crate::core::intervals::{self, Detection, DetectorSettings};
use crate::core::record::input_hash;
use crate::core::reference_free::{self, FreeRecordOptions, rms_and_max};
use crate::io::csvio::{self, Recording};
use crate::io::{calfile, signing};
use std::io::Write;
use std::path::{Path, PathBuf};

fn display(p: &Path) -> String {
    p.display().to_string()
}

pub fn read_recording(path: &Path, topics: &BagTopics) -> Result<Recording, AppError> {
    if crate::io::bag::is_bag(path) {
        return super::bags::read_recording(path, topics);
    }
    let file = std::fs::File::open(path).map_err(AppError::read(path))?;
    Ok(csvio::read_recording(&display(path), file)?)
}

/// The static intervals, with a line saying how they were found.
fn detect(
    path: &Path,
    recording: &Recording,
    settings: &DetectorSettings,
) -> Result<Detection, AppError> {
    let found =
        intervals::detect(&recording.times, &recording.samples, settings).map_err(|source| {
            match source {
                intervals::DetectError::Setting { .. } => AppError::Argument(source.to_string()),
                _ => AppError::Recording {
                    path: path.to_path_buf(),
                    reason: source.to_string(),
                },
            }
        })?;
    eprintln!(
        "tiltcal: {} static intervals in {} samples (window {:.3} s = {} samples, threshold {} x floor {:.4e} = {:.4e}, at least {} s)",
        found.intervals.len(),
        recording.samples.len(),
        settings.window_s,
        found.window_samples,
        settings.threshold,
        found.floor,
        found.limit,
        settings.min_duration_s
    );
    if found.intervals.is_empty() {
        return Err(AppError::Recording {
            path: path.to_path_buf(),
            reason: "no static interval found: hold the tool still for a few seconds at a time, or raise --threshold".into(),
        });
    }
    Ok(found)
}

/// Local gravity on Earth, as the calibration's limits take it.
fn check_gravity(gravity_mps2: f64) -> Result<(), AppError> {
    let (lo, hi) = crate::core::calibration::limits::GRAVITY_MPS2;
    if !(lo..=hi).contains(&gravity_mps2) {
        return Err(AppError::Argument(format!(
            "--gravity-mps2 {gravity_mps2} is outside [{lo}, {hi}] m/s²"
        )));
    }
    Ok(())
}

/// What `tiltcal fit --reference-free` is given.
pub struct FreeFitArgs<'a> {
    pub input: &'a Path,
    pub output: &'a Path,
    pub tool_serial: Option<String>,
    pub sign: Option<&'a Path>,
    /// The recording's unit; none: m/s² for a bag (Imu is SI), counts otherwise.
    pub unit: Option<String>,
    pub gravity_mps2: f64,
    pub detector: DetectorSettings,
    pub topics: BagTopics,
}

/// `tiltcal fit --reference-free`: EF on the static intervals of a recording.
pub fn fit_reference_free(args: &FreeFitArgs) -> Result<Calibration, AppError> {
    distinct_output(args.output, &[args.input])?;
    check_gravity(args.gravity_mps2)?;
    let unit = args.unit.clone().unwrap_or_else(|| {
        if crate::io::bag::is_bag(args.input) {
            "m/s^2"
        } else {
            "counts"
        }
        .to_string()
    });
    let max_unit = crate::core::calibration::limits::MAX_UNIT_CHARS;
    if unit.trim().is_empty() || unit.chars().count() > max_unit {
        return Err(AppError::Argument(format!(
            "--input-unit must name the unit in 1 to {max_unit} characters"
        )));
    }
    let key = args.sign.map(signing::load_signing_key).transpose()?;
    let recording = read_recording(args.input, &args.topics)?;
    let found = detect(args.input, &recording, &args.detector)?;
    let fit = reference_free::fit(&found.intervals).map_err(|e| AppError::Recording {
        path: args.input.to_path_buf(),
        reason: e.to_string(),
    })?;
    let options = FreeRecordOptions {
        created: now(),
        tool_serial: args.tool_serial.clone(),
        unit: unit.clone(),
        gravity_mps2: args.gravity_mps2,
        input_hash: input_hash(
            recording
                .times
                .iter()
                .zip(&recording.samples)
                .flat_map(|(t, a)| [*t, a.x, a.y, a.z]),
        ),
    };
    let record = reference_free::record(&fit, &found, recording.samples.len(), &options);
    let cal = Calibration::from_record(record).map_err(|e| AppError::Recording {
        path: args.input.to_path_buf(),
        reason: format!("the fitted calibration is not plausible: {e}"),
    })?;
    let record = match &key {
        Some(k) => signing::sign(cal.record.clone(), k),
        None => cal.record.clone(),
    };
    let yaml = calfile::to_yaml(&record);
    write_atomic(args.output, |w| w.write_all(yaml.as_bytes()))?;
    let (rms, max) = rms_and_max(&fit.residuals);
    let (held_rms, held_max) = rms_and_max(&fit.held_out);
    if held_max > CHECK_TOLERANCE {
        eprintln!(
            "tiltcal: warning: an interval held out of the fit is {held_max:.2e} off: this calibration would fail `check` at its default tolerance of {CHECK_TOLERANCE}"
        );
    }
    eprintln!(
        "  {} orientations; relative |g| error rms {rms:.3e}, max {max:.3e}; each interval held out: rms {held_rms:.3e}, max {held_max:.3e}",
        fit.orientations
    );
    eprintln!(
        "  1 g = {:.6} {} (local gravity {} m/s²), zero [{:.4}, {:.4}, {:.4}] {}",
        1.0 / fit.g_per_unit,
        unit,
        args.gravity_mps2,
        fit.zero.x,
        fit.zero.y,
        fit.zero.z,
        unit
    );
    eprintln!(
        "tiltcal: warning: {}",
        crate::core::reference_free::LIMITATIONS
    );
    eprintln!(
        "tiltcal: calibration {} written to {}",
        cal.id(),
        display(args.output)
    );
    Ok(cal)
}

/// What `tiltcal check` is given.
pub struct CheckArgs<'a> {
    pub calibration: &'a Path,
    pub input: &'a Path,
    pub trusted: &'a [PathBuf],
    pub gravity_mps2: Option<f64>,
    pub tolerance: f64,
    pub detector: DetectorSettings,
    pub report: Option<&'a Path>,
    pub topics: BagTopics,
}

fn check_line(k: usize, c: &IntervalCheck) -> String {
    format!(
        "{:>4} {:>10.3} {:>10.3} {:>7} {:>10.4} ±{:<8.4} {:>10.4} ±{:<8.4} {:>10.5} {:>+10.2e} {}",
        k + 1,
        c.start_s,
        c.end_s,
        c.samples,
        c.attitude.inclination.to_degrees(),
        c.inclination_sigma.to_degrees(),
        c.attitude.toolface.to_degrees(),
        c.toolface_sigma.to_degrees(),
        c.gravity_mps2,
        c.relative_error,
        if c.passed { "pass" } else { "FAIL" }
    )
}

/// Half of g off is no drift: the recording is in another unit than the
/// calibration takes (m/s² against counts), and a failed check would mislead.
fn refuse_another_unit(
    args: &CheckArgs,
    cal: &Calibration,
    checks: &[IntervalCheck],
    gravity_mps2: f64,
) -> Result<(), AppError> {
    let mut by_error: Vec<&IntervalCheck> = checks.iter().collect();
    by_error.sort_by(|a, b| a.relative_error.abs().total_cmp(&b.relative_error.abs()));
    match by_error.get(by_error.len() / 2) {
        Some(median) if median.relative_error.abs() > 0.5 => Err(AppError::Recording {
            path: args.input.to_path_buf(),
            reason: format!(
                "|g| is {:.6e} m/s² at the median interval against {} m/s²: the calibration takes samples in {}; is the recording in that unit?",
                median.gravity_mps2,
                gravity_mps2,
                cal.input_unit()
            ),
        }),
        _ => Ok(()),
    }
}

/// `tiltcal check`: the G-total test on every static interval of a
/// recording. Ok(true) when every interval passes.
pub fn check(args: &CheckArgs) -> Result<bool, AppError> {
    if let Some(report) = args.report {
        distinct_output(report, &[args.calibration, args.input])?;
    }
    if let Some(g) = args.gravity_mps2 {
        check_gravity(g)?;
    }
    if !(args.tolerance.is_finite() && args.tolerance > 0.0 && args.tolerance <= 0.5) {
        return Err(AppError::Argument(format!(
            "--tolerance must be in (0, 0.5], relative to g; is {}",
            args.tolerance
        )));
    }
    let keys = args
        .trusted
        .iter()
        .map(|p| signing::load_public_key(p))
        .collect::<Result<Vec<_>, _>>()?;
    let cal = calfile::load_verified(&display(args.calibration), &keys)?;
    if cal.is_reference_free() {
        eprintln!(
            "tiltcal: warning: {}",
            crate::core::reference_free::LIMITATIONS
        );
    }
    let recording = read_recording(args.input, &args.topics)?;
    let found = detect(args.input, &recording, &args.detector)?;
    let gravity_mps2 = args.gravity_mps2.unwrap_or(cal.mps2_per_g());
    let checks = check::g_total(&cal, &found.intervals, gravity_mps2, args.tolerance);
    refuse_another_unit(args, &cal, &checks, gravity_mps2)?;
    println!(
        "G-total check of {} against {} m/s² within {} (relative), calibration {} (input in {})",
        display(args.input),
        gravity_mps2,
        args.tolerance,
        cal.id(),
        cal.input_unit()
    );
    println!(
        "{:>4} {:>10} {:>10} {:>7} {:>20} {:>20} {:>10} {:>10} result",
        "#",
        "start_s",
        "end_s",
        "samples",
        "inclination_deg ±1σ",
        "toolface_deg ±1σ",
        "|g| m/s²",
        "error"
    );
    for (k, c) in checks.iter().enumerate() {
        println!("{}", check_line(k, c));
    }
    let failed = checks.iter().filter(|c| !c.passed).count();
    println!(
        "{}: {} of {} intervals within {}",
        if failed == 0 { "PASS" } else { "FAIL" },
        checks.len() - failed,
        checks.len(),
        args.tolerance
    );
    if let Some(report) = args.report {
        let html = crate::eval::report::check_html(
            &display(args.input),
            cal.input_unit(),
            &recording.times,
            &recording.samples,
            &checks,
            gravity_mps2,
            args.tolerance,
        );
        write_atomic(report, |w| w.write_all(html.as_bytes()))?;
        eprintln!("tiltcal: report written to {}", display(report));
    }
    Ok(failed == 0)
}

/// `check`'s default tolerance, relative to g.
pub const CHECK_TOLERANCE: f64 = 0.002;

/// Standard gravity, the default of `--gravity-mps2`.
pub const DEFAULT_GRAVITY_MPS2: f64 = STANDARD_GRAVITY;
