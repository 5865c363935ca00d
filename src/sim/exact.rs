//! The achievable reference: the simulator's own model form, with every
//! number unknown, fitted to the same fit data and the same references as
//! the pipeline, then inverted on the test set. What it reaches is what the
//! data supports; the pipeline's distance from it is the method's.
//!
//! Weighted least squares over station means: each residual is whitened by
//! the station's covariance (sensor noise of the mean plus the stand's
//! accuracy carried into gravity, `StandAccuracy::covariance`).
//! Levenberg-Marquardt with a finite-difference Jacobian on column-scaled
//! normal equations: the damping keeps directions the data barely
//! determines (non-orthogonality against cross-axis terms, a tumble's tilt
//! offset against misalignment) from wandering.

use crate::core::attitude::Attitude;
use crate::core::stations::{self, FitRow, StandAccuracy};
use crate::sim::{CorrelatedStand, ErrorModel, Family, SensorTruth};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use std::collections::BTreeMap;

/// Gauss-Newton iterations at most: the model is close to linear in its numbers.
pub const MAX_ITERATIONS: usize = 50;

/// A fitted exact-form model and how the fit went.
#[derive(Debug, Clone)]
pub struct ExactFit {
    /// The fitted model; `sensor.invert` is the reference's correction.
    pub sensor: SensorTruth,
    pub iterations: usize,
    /// RMS of the whitened residuals: about 1 when the model and weights fit.
    pub whitened_rms: f64,
}

struct Problem<'a> {
    family: Family,
    stations: &'a [stations::Station],
    /// Per station: the inverse Cholesky factor of its covariance.
    whiten: Vec<Matrix3<f64>>,
    /// Per station: index of its inclination's shared offset, if fitted.
    offset_index: Vec<Option<usize>>,
    offsets: usize,
    sensor_numbers: usize,
    /// The shared stand errors' spread (rad, 1σ): their prior, as the
    /// stand's specification states it; without it a free offset per
    /// inclination would trade against the sensor's misalignment.
    offset_sigma: f64,
    wobble_sigma: f64,
}

impl Problem<'_> {
    fn sensor(&self, p: &[f64]) -> SensorTruth {
        let mut s = SensorTruth::ideal(0.0);
        s.family = self.family;
        for (slot, v) in s.model_numbers_mut().into_iter().zip(p) {
            *slot = *v;
        }
        s
    }

    fn gravity(&self, p: &[f64], j: usize) -> Vector3<f64> {
        let r = self.stations[j].reference;
        let Some(k) = self.offset_index[j] else {
            return r.gravity();
        };
        let base = self.sensor_numbers;
        let (wc, ws) = (p[base + self.offsets], p[base + self.offsets + 1]);
        let (st, ct) = r.toolface.sin_cos();
        Attitude {
            inclination: r.inclination + p[base + k] + wc * ct + ws * st,
            toolface: r.toolface,
        }
        .gravity()
    }

    fn residuals(&self, p: &[f64]) -> DVector<f64> {
        let sensor = self.sensor(p);
        let shared = p.len() - self.sensor_numbers;
        let mut out = DVector::zeros(3 * self.stations.len() + shared);
        for (j, s) in self.stations.iter().enumerate() {
            let r = self.whiten[j] * (s.mean_g - sensor.output(&self.gravity(p, j)));
            out.fixed_rows_mut::<3>(3 * j).copy_from(&r);
        }
        for k in 0..shared {
            let sigma = if k < self.offsets {
                self.offset_sigma
            } else {
                self.wobble_sigma
            };
            out[3 * self.stations.len() + k] = p[self.sensor_numbers + k] / sigma;
        }
        out
    }
}

/// Which exact form a reference fits: a simulator family's, with the
/// shared errors of its stand unless that stand is independent (family
/// (c)'s sensor on an ordinary stand, `ErrorModel::independent_stand`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Form {
    pub family: Family,
    pub independent_stand: bool,
}

impl Form {
    /// The form of `model`'s runs.
    pub fn of(model: &ErrorModel) -> Self {
        Self {
            family: model.family,
            independent_stand: model.independent_stand,
        }
    }

    /// Whether the form has the stand's shared errors, on a stand of
    /// `accuracy`.
    pub fn shared_errors(&self, accuracy: StandAccuracy) -> bool {
        self.family.correlated_stand(accuracy) && !self.independent_stand
    }
}

/// Fits `family`'s exact form to `rows`; where the family's stand has
/// correlated errors, also each inclination's common tilt offset and the
/// tool-face axis wobble. `None` when there are too few stations for the
/// numbers.
pub fn fit(family: Family, rows: &[FitRow], stand: StandAccuracy) -> Option<ExactFit> {
    fit_with(family, rows, stand, family.correlated_stand(stand))
}

/// As `fit`, with the stand's shared errors in the form or not, whatever
/// the family (family (c)'s sensor on an independent stand has none).
pub fn fit_with(
    family: Family,
    rows: &[FitRow],
    stand: StandAccuracy,
    shared_stand_errors: bool,
) -> Option<ExactFit> {
    let stations = stations::group_stations(rows);
    let noise = stations::pooled_noise(&stations)?;
    let whiten = stations
        .iter()
        .map(|s| stations::whitening(&stand.covariance(&s.reference, s.count, noise)))
        .collect::<Option<Vec<_>>>()?;
    let mut keys: BTreeMap<i64, usize> = BTreeMap::new();
    let offset_index: Vec<Option<usize>> = stations
        .iter()
        .map(|s| {
            shared_stand_errors.then(|| {
                let next = keys.len();
                *keys
                    .entry(stations::angle_key(s.reference.inclination))
                    .or_insert(next)
            })
        })
        .collect();
    let mut start = SensorTruth::ideal(0.0);
    start.family = family;
    let sensor_numbers = start.model_numbers_mut().len();
    // The spread declared with the stand's accuracy, else the simulator's.
    let (offset_sigma, wobble_sigma) = if stand.shared_offset > 0.0 && stand.shared_wobble > 0.0 {
        (stand.shared_offset, stand.shared_wobble)
    } else {
        CorrelatedStand::spread()
    };
    let problem = Problem {
        family,
        stations: &stations,
        whiten,
        offset_index,
        offsets: keys.len(),
        sensor_numbers,
        offset_sigma,
        wobble_sigma,
    };
    let n = sensor_numbers
        + if shared_stand_errors {
            keys.len() + 2
        } else {
            0
        };
    if 3 * stations.len() <= n {
        return None;
    }
    let (p, cost, residuals, iterations) = minimise(&problem, n);
    Some(ExactFit {
        sensor: problem.sensor(&p),
        iterations,
        whitened_rms: (cost / residuals as f64).sqrt(),
    })
}

/// Levenberg-Marquardt from zero: the numbers, the cost, the number of
/// residuals and the iterations taken. Not `core::lm`: that one takes
/// scalar observations with analytic gradients, where this model has vector
/// residuals and a Jacobian by columns of finite differences.
fn minimise(problem: &Problem, n: usize) -> (Vec<f64>, f64, usize, usize) {
    let mut p = vec![0.0; n];
    let mut r = problem.residuals(&p);
    let mut cost = r.norm_squared();
    let mut iterations = 0;
    let mut lambda = 1e-6;
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        let h = 1e-7;
        let mut jac = DMatrix::zeros(r.len(), n);
        for c in 0..n {
            let mut q = p.clone();
            q[c] += h;
            jac.set_column(c, &((problem.residuals(&q) - &r) / -h));
        }
        let scale: Vec<f64> = (0..n).map(|c| jac.column(c).norm().max(1e-300)).collect();
        for (c, s) in scale.iter().enumerate() {
            jac.column_mut(c).unscale_mut(*s);
        }
        let normal = jac.transpose() * &jac;
        let right = jac.transpose() * &r;
        // Levenberg-Marquardt on the scaled problem: damping grows until a
        // step lowers the cost, and shrinks after each one that does.
        let accepted = loop {
            let damped = &normal + DMatrix::identity(n, n) * lambda;
            let step = damped.cholesky().map(|c| c.solve(&right));
            if let Some(step) = step {
                let q: Vec<f64> = (0..n).map(|c| p[c] + step[c] / scale[c]).collect();
                let rq = problem.residuals(&q);
                let cq = rq.norm_squared();
                if cq.is_finite() && cq <= cost {
                    lambda = (lambda / 10.0).max(1e-12);
                    break Some((q, rq, cq));
                }
            }
            lambda *= 10.0;
            if lambda > 1e8 {
                break None;
            }
        };
        let Some((q, rq, cq)) = accepted else { break };
        let gain = cost - cq;
        (p, r, cost) = (q, rq, cq);
        if gain <= cost * 1e-8 {
            break;
        }
    }
    (p, cost, r.len(), iterations)
}
