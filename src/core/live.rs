//! The live corrector: one sample in, one corrected attitude out, with the
//! counters its health report is made of. Pure: the caller passes the time.

use crate::core::calibration::{Calibration, Corrected, Stage, Status};
use nalgebra::Vector3;
use std::sync::Arc;

/// Settings a node may change while running.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveSettings {
    /// Below this inclination (rad) tool face is flagged unreliable.
    pub near_vertical: f64,
    /// Largest relative deviation of |g| from local gravity before status 2.
    pub gravity_tolerance: f64,
    /// Local gravity, m/s², that |g| is checked against.
    pub gravity_mps2: f64,
}

impl Default for LiveSettings {
    fn default() -> Self {
        Self {
            near_vertical: 0.5f64.to_radians(),
            gravity_tolerance: 0.05,
            gravity_mps2: crate::core::attitude::STANDARD_GRAVITY,
        }
    }
}

/// Why a sample was not corrected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InvalidSample {
    NonFinite,
    Zero,
    /// The sample is finite but its correction is not (beyond what f64
    /// arithmetic of the calibration can carry, e.g. 1e200 m/s²).
    NonFiniteResult,
    /// The message could not be decoded (a truncated payload).
    Undecodable,
}

impl InvalidSample {
    pub fn reason(self) -> &'static str {
        match self {
            InvalidSample::NonFinite => "non-finite acceleration",
            InvalidSample::Zero => "zero acceleration",
            InvalidSample::NonFiniteResult => "the correction is not finite",
            InvalidSample::Undecodable => "the message could not be decoded",
        }
    }
}

/// One corrected sample, ready for a message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveOutput {
    pub corrected: Corrected,
    pub status: Status,
    pub inclination_sigma: f64,
    pub toolface_sigma: f64,
    /// Corrected acceleration, m/s².
    pub accel_mps2: [f64; 3],
    /// Its magnitude, m/s².
    pub gravity_mps2: f64,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiveStats {
    pub received: u64,
    pub corrected: u64,
    pub invalid: u64,
    pub near_vertical: u64,
    pub out_of_range: u64,
    pub last_sample_at: Option<f64>,
    window_start: Option<f64>,
    window_count: u64,
    /// Since the last health report: what decides its level.
    window_invalid: u64,
    window_out_of_range: u64,
    pub rate_hz: f64,
}

/// Severity of a health report (as diagnostic_msgs levels).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum HealthLevel {
    Ok = 0,
    Warn = 1,
    Error = 2,
    Stale = 3,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Health {
    pub level: HealthLevel,
    pub message: String,
    pub values: Vec<(String, String)>,
}

pub struct LiveCorrector {
    calibration: Arc<Calibration>,
    pub settings: LiveSettings,
    pub stats: LiveStats,
    loaded_at: f64,
}

/// No sample for this long (s) makes the input stale.
pub const STALE_AFTER_S: f64 = 2.0;

impl LiveCorrector {
    pub fn new(calibration: Arc<Calibration>, settings: LiveSettings, now: f64) -> Self {
        Self {
            calibration,
            settings,
            stats: LiveStats::default(),
            loaded_at: now,
        }
    }

    pub fn calibration(&self) -> &Arc<Calibration> {
        &self.calibration
    }

    /// Swaps the calibration; the next sample uses the new one.
    pub fn replace(&mut self, calibration: Arc<Calibration>, now: f64) {
        self.calibration = calibration;
        self.loaded_at = now;
    }

    fn arrived(&mut self, now: f64) {
        self.stats.received += 1;
        self.stats.last_sample_at = Some(now);
        self.stats.window_count += 1;
        self.stats.window_start.get_or_insert(now);
    }

    /// Counts a sample that was not corrected, and says why.
    pub fn refuse(&mut self, why: InvalidSample) -> InvalidSample {
        self.stats.invalid += 1;
        self.stats.window_invalid += 1;
        why
    }

    /// A message that arrived but could not be decoded into a sample.
    pub fn undecodable(&mut self, now: f64) -> InvalidSample {
        self.arrived(now);
        self.refuse(InvalidSample::Undecodable)
    }

    /// Corrects a sample in the calibration's input unit (m/s² unless it
    /// declares another).
    pub fn correct(&mut self, accel: [f64; 3], now: f64) -> Result<LiveOutput, InvalidSample> {
        self.arrived(now);
        let e = Vector3::from(accel);
        if !e.iter().all(|v| v.is_finite()) {
            return Err(self.refuse(InvalidSample::NonFinite));
        }
        if e.norm_squared() == 0.0 {
            return Err(self.refuse(InvalidSample::Zero));
        }
        let corrected = self
            .calibration
            .correct(&self.calibration.to_g(&e), Stage::Balance);
        let (inclination_sigma, toolface_sigma) = self
            .calibration
            .sigmas(&corrected, self.calibration.noise_g());
        let mps2_per_g = self.calibration.mps2_per_g();
        let g = corrected.gravity_g * mps2_per_g;
        let gravity_mps2 = corrected.gravity_g.norm() * mps2_per_g;
        // Nothing non-finite goes out as a result.
        let outputs = [
            corrected.attitude.inclination,
            corrected.attitude.toolface,
            g.x,
            g.y,
            g.z,
            gravity_mps2,
            inclination_sigma,
            toolface_sigma,
        ];
        if !outputs.iter().all(|v| v.is_finite()) {
            return Err(self.refuse(InvalidSample::NonFiniteResult));
        }
        // |Ĝ| = 1 is the calibration's gravity; the site's may differ.
        let expected_g = self.settings.gravity_mps2 / mps2_per_g;
        let status = corrected.status_at(
            self.settings.near_vertical,
            self.settings.gravity_tolerance,
            expected_g,
        );
        match status {
            Status::NearVertical => self.stats.near_vertical += 1,
            Status::GravityOutOfRange => {
                self.stats.out_of_range += 1;
                self.stats.window_out_of_range += 1;
            }
            Status::Ok => {}
        }
        self.stats.corrected += 1;
        Ok(LiveOutput {
            corrected,
            status,
            inclination_sigma,
            toolface_sigma,
            accel_mps2: [g.x, g.y, g.z],
            gravity_mps2,
        })
    }

    /// The health report; also closes the window since the last one, whose
    /// counts decide the level (the totals are reported beside them).
    /// `calibration_age_s`: time since the calibration was fitted, if known.
    pub fn health(&mut self, now: f64, calibration_age_s: Option<f64>) -> Health {
        let s = &mut self.stats;
        if let Some(start) = s.window_start {
            let span = now - start;
            if span > 0.0 {
                s.rate_hz = s.window_count as f64 / span;
            }
        }
        let (count, invalid, out_of_range) =
            (s.window_count, s.window_invalid, s.window_out_of_range);
        s.window_start = Some(now);
        s.window_count = 0;
        s.window_invalid = 0;
        s.window_out_of_range = 0;
        let since = s.last_sample_at.map(|t| now - t);
        let share = |n: u64| {
            if s.corrected == 0 {
                0.0
            } else {
                n as f64 / s.corrected as f64
            }
        };
        let valid = count - invalid;
        let (level, message) = match since {
            None => (HealthLevel::Stale, "no input yet".to_string()),
            Some(t) if t > STALE_AFTER_S => (HealthLevel::Stale, format!("no input for {t:.1} s")),
            Some(_) if invalid > 0 && valid == 0 => {
                (HealthLevel::Error, "every recent sample invalid".into())
            }
            Some(_) if invalid > 0 || (valid > 0 && out_of_range * 100 > valid) => (
                HealthLevel::Warn,
                format!(
                    "{invalid} invalid and {out_of_range} out-of-tolerance samples of {count} since the last report"
                ),
            ),
            Some(_) => (HealthLevel::Ok, "correcting".into()),
        };
        s.rate_hz = if since.is_some_and(|t| t > STALE_AFTER_S) {
            0.0
        } else {
            s.rate_hz
        };
        let values = vec![
            ("input_rate_hz".into(), format!("{:.1}", s.rate_hz)),
            ("samples_corrected".into(), s.corrected.to_string()),
            ("invalid_samples".into(), s.invalid.to_string()),
            (
                "time_since_last_sample_s".into(),
                since
                    .map(|t| format!("{t:.3}"))
                    .unwrap_or_else(|| "never".into()),
            ),
            ("calibration_id".into(), self.calibration.id().to_string()),
            (
                "calibration_age_s".into(),
                calibration_age_s
                    .map(|a| format!("{a:.0}"))
                    .unwrap_or_else(|| "unknown".into()),
            ),
            (
                "calibration_loaded_s_ago".into(),
                format!("{:.1}", now - self.loaded_at),
            ),
            (
                "near_vertical_share".into(),
                format!("{:.4}", share(s.near_vertical)),
            ),
            (
                "out_of_gravity_tolerance_share".into(),
                format!("{:.4}", share(s.out_of_range)),
            ),
        ];
        Health {
            level,
            message,
            values,
        }
    }
}
