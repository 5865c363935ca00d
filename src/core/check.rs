//! The G-total test of MWD survey QC: at every static interval of a
//! recording, the calibrated |g| must equal the local gravity within a
//! tolerance. A tool whose calibration has drifted fails it, without a stand.

use crate::core::attitude::Attitude;
use crate::core::calibration::{Calibration, Stage};
use crate::core::intervals::StaticInterval;

/// One interval's result.
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalCheck {
    pub start_s: f64,
    pub end_s: f64,
    pub samples: usize,
    /// Corrected attitude of the interval's mean.
    pub attitude: Attitude,
    /// 1σ of inclination and tool face of that mean (rad), from the spread
    /// of the interval's own samples.
    pub inclination_sigma: f64,
    pub toolface_sigma: f64,
    /// |corrected mean|, m/s².
    pub gravity_mps2: f64,
    /// (|g| - local g) / local g.
    pub relative_error: f64,
    pub passed: bool,
    /// The stage the calibration reached.
    pub stage: Stage,
}

/// The check of every interval against `gravity_mps2` within `tolerance`
/// (relative to g).
pub fn g_total(
    calibration: &Calibration,
    intervals: &[StaticInterval],
    gravity_mps2: f64,
    tolerance: f64,
) -> Vec<IntervalCheck> {
    intervals
        .iter()
        .map(|interval| {
            let mean_g = calibration.to_g(&interval.mean);
            let corrected = calibration.correct(&mean_g, Stage::Balance);
            // The spread of one sample in g (to_g is linear: the zero cancels).
            let spread_g = (calibration.to_g(&interval.spread)
                - calibration.to_g(&nalgebra::Vector3::zeros()))
            .abs()
            .mean();
            let sigma_of_mean = spread_g / (interval.samples() as f64).sqrt();
            let (inclination_sigma, toolface_sigma) = calibration.sigmas(&corrected, sigma_of_mean);
            let measured = corrected.gravity_g.norm() * calibration.mps2_per_g();
            let relative_error = (measured - gravity_mps2) / gravity_mps2;
            IntervalCheck {
                start_s: interval.start_s,
                end_s: interval.end_s,
                samples: interval.samples(),
                attitude: corrected.attitude,
                inclination_sigma,
                toolface_sigma,
                gravity_mps2: measured,
                relative_error,
                passed: relative_error.abs() <= tolerance,
                stage: corrected.stage,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::record::CalibrationRecord;
    use nalgebra::Vector3;

    fn at_rest(mean: Vector3<f64>) -> StaticInterval {
        StaticInterval::of_mean(mean, Vector3::repeat(0.01))
    }

    #[test]
    fn an_interval_passes_only_within_the_tolerance() {
        let cal = Calibration::from_record(CalibrationRecord::identity("now", 1e-5)).unwrap();
        let g = 9.80665;
        let intervals = [
            at_rest(Vector3::new(0.0, 0.0, -g)),
            at_rest(Vector3::new(0.0, g * 1.003, 0.0)),
        ];
        let checks = g_total(&cal, &intervals, g, 0.002);
        assert!(checks[0].passed && checks[0].relative_error.abs() < 1e-15);
        assert!(!checks[1].passed, "{:?}", checks[1]);
        assert!((checks[1].relative_error - 0.003).abs() < 1e-12);
        // σ of the mean: 0.01 m/s² per sample over 100 samples, as an angle.
        assert!((checks[1].inclination_sigma - 0.001 / (g * 1.003)).abs() < 1e-9);
    }
}
