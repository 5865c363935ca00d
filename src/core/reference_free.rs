//! Stand-free calibration: the ellipsoid fit (EF) alone, on the static
//! intervals of a recording of a tool turned by hand, as imu_tk does it.
//!
//! Whatever the unit, the mean of every static interval lies on an ellipsoid
//! whose centre is the bias and whose shape is scale and non-orthogonality:
//! 9 parameters. The algebraic fit of `efpf::ellipsoid_fit` starts a
//! Levenberg-Marquardt refinement of the geometric residual |Ĝ| - 1 over
//! the intervals. What such a recording cannot give is said in the result:
//! the rotation to the tool's axes (no reference says where the tool points)
//! and the attitude-dependent stages.

use crate::core::efpf::{EfPfError, EllipsoidReport, eigen, ellipsoid_fit};
use crate::core::intervals::{Detection, StaticInterval};
use crate::core::lm::{self, Model, Observation, SolverReport};
use crate::core::record::{CalibrationRecord, GlobalRecord, InputRecord, Statistics};
use nalgebra::{DVector, Matrix3, Vector3};

/// EF has 9 parameters; with 12 orientations the fit is overdetermined even
/// with one held out, so that the held-out scores mean something.
pub const MIN_ORIENTATIONS: usize = 12;

/// Iterations of the refinement; from the algebraic start it converges in
/// a handful.
const MAX_ITERATIONS: usize = 50;
const HELD_OUT_ITERATIONS: usize = 5;

/// The design's condition number (after normalising) beyond which the
/// orientations do not span the sphere well enough: tilts on one side only.
pub const MAX_CONDITION: f64 = 1e4;

/// Interval means closer in direction than this count as one orientation.
pub const ORIENTATION_SEPARATION_DEG: f64 = 10.0;

/// What the file must say about a stand-free calibration.
pub const LIMITATIONS: &str = "reference-free (EF only): bias, scale and non-orthogonality are \
calibrated; misalignment to the tool axes and the attitude-dependent stages (tumble, balance) are \
not, so it is applied as the efpf stage";

/// The fitted calibration in the recording's unit: `Ĝ = matrix · (x - zero) · g_per_unit`,
/// with |Ĝ| = 1 at the recording's local gravity.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeFit {
    /// The ellipsoid's centre, in the recording's unit.
    pub zero: Vector3<f64>,
    /// g per unit of the recording (the ellipsoid's mean scale).
    pub g_per_unit: f64,
    /// The symmetric shape with determinant 1: the scale differences between
    /// axes and their non-orthogonality.
    pub matrix: Matrix3<f64>,
    /// (|Ĝ| - 1) of every interval mean, in the intervals' order.
    pub residuals: Vec<f64>,
    /// (|Ĝ| - 1) of every interval mean by a fit without that interval.
    pub held_out: Vec<f64>,
    pub orientations: usize,
    /// Condition number of the algebraic fit's design matrix.
    pub condition: f64,
    pub solver: SolverReport,
}

/// What a stand-free calibration's file says besides the numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeRecordOptions {
    pub created: String,
    pub tool_serial: Option<String>,
    /// The recording's unit, e.g. `counts`.
    pub unit: String,
    /// The local gravity the recording was made at, m/s².
    pub gravity_mps2: f64,
    pub input_hash: String,
}

impl FreeFit {
    pub fn apply(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.matrix * (x - self.zero) * self.g_per_unit
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FreeFitError {
    #[error(
        "the recording has {found} distinct static orientations (at least {ORIENTATION_SEPARATION_DEG}° apart); an ellipsoid fit needs at least {needed}: place the tool in more orientations"
    )]
    TooFewOrientations { found: usize, needed: usize },
    #[error("{0}")]
    Ellipsoid(String),
    #[error("the refinement did not reach a finite ellipsoid")]
    NotFinite,
}

/// Geometric residual of the normalised points: `f = |S (p - o)|`.
struct Sphere;

fn unpack(p: &DVector<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    (
        Matrix3::new(p[0], p[3], p[4], p[3], p[1], p[5], p[4], p[5], p[2]),
        Vector3::new(p[6], p[7], p[8]),
    )
}

impl Model<Vector3<f64>> for Sphere {
    fn value_and_gradient(&self, p: &DVector<f64>, point: &Vector3<f64>) -> (f64, DVector<f64>) {
        let (s, o) = unpack(p);
        let d = point - o;
        let v = s * d;
        let f = v.norm().max(1e-300);
        let mut g = DVector::zeros(9);
        for i in 0..3 {
            g[i] = v[i] * d[i] / f;
        }
        for (k, (i, j)) in [(0, 1), (0, 2), (1, 2)].into_iter().enumerate() {
            g[3 + k] = (v[i] * d[j] + v[j] * d[i]) / f;
        }
        let grad_o = -(s * v) / f;
        g.fixed_rows_mut::<3>(6).copy_from(&grad_o);
        (f, g)
    }
}

fn pack(s: &Matrix3<f64>, o: &Vector3<f64>) -> DVector<f64> {
    DVector::from_vec(vec![
        s[(0, 0)],
        s[(1, 1)],
        s[(2, 2)],
        s[(0, 1)],
        s[(0, 2)],
        s[(1, 2)],
        o.x,
        o.y,
        o.z,
    ])
}

fn refine(
    start: &DVector<f64>,
    points: &[Vector3<f64>],
    iterations: usize,
) -> (DVector<f64>, SolverReport) {
    let data: Vec<Observation<Vector3<f64>>> = points
        .iter()
        .map(|p| Observation {
            measured: 1.0,
            sigma: 1.0,
            input: *p,
        })
        .collect();
    lm::minimise(&Sphere, start.clone(), &data, iterations)
}

fn residual(p: &DVector<f64>, point: &Vector3<f64>) -> f64 {
    Sphere.value_and_gradient(p, point).0 - 1.0
}

/// Distinct orientations among the intervals, greedily, needing no centre
/// (raw counts are far from zero): two means are one orientation when they
/// are closer than the chord of `ORIENTATION_SEPARATION_DEG` on a sphere
/// of half their largest distance, or than 20 times a sample's spread.
pub fn count_orientations(intervals: &[StaticInterval]) -> usize {
    let means: Vec<Vector3<f64>> = intervals.iter().map(|i| i.mean).collect();
    let radius = means
        .iter()
        .flat_map(|a| means.iter().map(move |b| (a - b).norm()))
        .fold(0.0f64, f64::max)
        / 2.0;
    let mut spreads: Vec<f64> = intervals.iter().map(|i| i.spread.norm()).collect();
    spreads.sort_by(f64::total_cmp);
    let noise = spreads.get(spreads.len() / 2).copied().unwrap_or(0.0);
    let chord = 2.0 * radius * (ORIENTATION_SEPARATION_DEG.to_radians() / 2.0).sin();
    let apart = chord.max(20.0 * noise);
    let mut seen: Vec<Vector3<f64>> = Vec::new();
    for m in &means {
        if seen.iter().all(|s| (s - m).norm() > apart) {
            seen.push(*m);
        }
    }
    seen.len()
}

/// Fits EF to the interval means (any linear unit).
pub fn fit(intervals: &[StaticInterval]) -> Result<FreeFit, FreeFitError> {
    let means: Vec<Vector3<f64>> = intervals.iter().map(|i| i.mean).collect();
    let too_few = |found| FreeFitError::TooFewOrientations {
        found,
        needed: MIN_ORIENTATIONS,
    };
    let orientations = count_orientations(intervals);
    if orientations < MIN_ORIENTATIONS {
        return Err(too_few(orientations));
    }
    let narrow = |condition: f64| {
        FreeFitError::Ellipsoid(format!(
            "the orientations do not span the sphere (condition {condition:.3e}, at most {MAX_CONDITION:e}): turn the tool through all directions, upside down too"
        ))
    };
    // Normalise so that the algebraic fit is well conditioned in raw counts.
    let centre = means.iter().sum::<Vector3<f64>>() / means.len() as f64;
    let radius = means.iter().map(|m| (m - centre).norm()).sum::<f64>() / means.len() as f64;
    if !(radius.is_finite() && radius > 0.0) {
        return Err(too_few(1));
    }
    let points: Vec<Vector3<f64>> = means.iter().map(|m| (m - centre) / radius).collect();
    let (shape, offset, ef) = ellipsoid_fit(&points).map_err(|e| match e {
        EfPfError::Ellipsoid(reason) | EfPfError::Plane(reason) => FreeFitError::Ellipsoid(
            format!("the orientations do not determine an ellipsoid ({reason}): turn the tool through all directions, upside down too"),
        ),
    })?;
    if ef.condition > MAX_CONDITION {
        return Err(narrow(ef.condition));
    }
    let start = pack(&shape, &offset);
    let (params, solver) = refine(&start, &points, MAX_ITERATIONS);
    let (s, o) = unpack(&params);
    let positive = eigen(s).is_some_and(|e| e.eigenvalues.iter().all(|&l| l > 0.0));
    if !params.iter().all(|v| v.is_finite()) || !positive {
        return Err(FreeFitError::NotFinite);
    }
    let residuals = points.iter().map(|p| residual(&params, p)).collect();
    let held_out = (0..points.len())
        .map(|k| {
            let rest: Vec<Vector3<f64>> = points
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != k)
                .map(|(_, p)| *p)
                .collect();
            // From the full solution, one interval less moves it a little:
            // a few steps converge, and the whole stays fast for hundreds.
            residual(&refine(&params, &rest, HELD_OUT_ITERATIONS).0, &points[k])
        })
        .collect();
    let det = s.determinant();
    let mean_scale = det.cbrt();
    Ok(FreeFit {
        zero: centre + radius * o,
        g_per_unit: mean_scale / radius,
        matrix: s / mean_scale,
        residuals,
        held_out,
        orientations,
        condition: ef.condition,
        solver,
    })
}

/// The calibration file's content: EF as the global stage, nothing after it.
pub fn record(
    fit: &FreeFit,
    detection: &Detection,
    samples: usize,
    options: &FreeRecordOptions,
) -> CalibrationRecord {
    let mut spreads: Vec<f64> = detection
        .intervals
        .iter()
        .map(|i| i.spread.mean() * fit.g_per_unit)
        .collect();
    spreads.sort_by(f64::total_cmp);
    let noise = spreads.get(spreads.len() / 2).copied().unwrap_or(0.0);
    let (rms, max) = rms_and_max(&fit.residuals);
    let (held_rms, held_max) = rms_and_max(&fit.held_out);
    let notes = vec![
        LIMITATIONS.to_string(),
        format!(
            "{} static intervals in {} orientations (window {} samples, limit {:.4e} = threshold x floor {:.4e} in {}^2)",
            detection.intervals.len(),
            fit.orientations,
            detection.window_samples,
            detection.limit,
            detection.floor,
            options.unit
        ),
        format!(
            "relative |g| error over the interval means: rms {rms:.3e}, max {max:.3e}; each interval held out of its own fit: rms {held_rms:.3e}, max {held_max:.3e}"
        ),
    ];
    let identity = CalibrationRecord::identity(&options.created, noise.max(1e-12));
    CalibrationRecord {
        input_hash: options.input_hash.clone(),
        tool_serial: options.tool_serial.clone(),
        global: GlobalRecord {
            matrix: std::array::from_fn(|r| std::array::from_fn(|c| fit.matrix[(r, c)])),
            offset_g: [0.0; 3],
        },
        statistics: Statistics {
            rows: samples,
            stations: detection.intervals.len(),
            ellipsoid: EllipsoidReport {
                stations: detection.intervals.len(),
                radius_rms_g: rms,
                condition: fit.condition,
            },
            planes: vec![],
            notes,
        },
        input: Some(InputRecord {
            unit: options.unit.clone(),
            zero: fit.zero.into(),
            g_per_unit: fit.g_per_unit,
            gravity_mps2: options.gravity_mps2,
            reference_free: true,
        }),
        ..identity
    }
    .with_id()
}

/// RMS and largest magnitude of a list of residuals.
pub fn rms_and_max(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let rms = (values.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    (rms, values.iter().fold(0.0f64, |m, v| m.max(v.abs())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn interval(mean: Vector3<f64>) -> StaticInterval {
        StaticInterval::of_mean(mean, Vector3::zeros())
    }

    /// A sensor in counts (zero, scale, non-orthogonality) turned to 24
    /// directions is fitted back to its truth.
    #[test]
    fn recovers_a_sensor_in_counts() {
        let zero = Vector3::new(32768.0, 32700.0, 32900.0);
        let truth = Matrix3::new(
            1.01, 0.002, -0.001, 0.002, 0.995, 0.003, -0.001, 0.003, 0.99,
        );
        let counts_per_g = 3000.0;
        let intervals: Vec<_> = (0..24)
            .map(|k| {
                let (theta, phi) = (0.3 + 2.6 * (k as f64 / 23.0), k as f64 * 2.4);
                let g = Vector3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                );
                interval(zero + truth.try_inverse().unwrap() * g * counts_per_g)
            })
            .collect();
        let fit = fit(&intervals).unwrap();
        let (rms, _) = rms_and_max(&fit.residuals);
        assert!(rms < 1e-12, "{rms}");
        assert!((fit.zero - zero).norm() < 1e-6, "{}", fit.zero);
        for i in &intervals {
            assert!((fit.apply(&i.mean).norm() - 1.0).abs() < 1e-12);
        }
        assert_eq!(fit.orientations, 24);
    }

    #[test]
    fn too_few_orientations_are_named_with_how_many_are_needed() {
        // Twelve rests, in two orientations; a sample's spread is 1e-3.
        let intervals: Vec<_> = (0..12)
            .map(|k| {
                let z = if k % 2 == 0 { 1.0 } else { -1.0 };
                StaticInterval {
                    spread: Vector3::repeat(1e-3),
                    ..interval(Vector3::new(0.0, k as f64 * 1e-4, z))
                }
            })
            .collect();
        let e = fit(&intervals).unwrap_err();
        assert_eq!(
            e,
            FreeFitError::TooFewOrientations {
                found: 2,
                needed: MIN_ORIENTATIONS
            }
        );
        assert!(e.to_string().contains("needs at least 12"), "{e}");
    }
}
