//! Tumble optimisation at one test inclination (paper sec. 2.1, eqs. 4-8).
//!
//! At inclination `I_c` the tool turns through tool face θ. Each axis of the
//! EF+PF output `Ĝ` is modelled as in eq. 4,
//!
//! ```text
//! f_x(θ) = βx + sin I_c · Kx cos(θ + δx)
//! f_y(θ) = βy + sin I_c · Ky sin(θ + δy)
//! f_z(θ) = βz - cos I_c + sin I_c · (Kzc cos θ + Kzs sin θ)
//! ```
//!
//! **What one tilt plane cannot separate.** The paper writes
//! `sin(I_c + φ)[b + K cos(θ + δ)]`: at a single `I_c` the factor
//! `sin(I_c + φ)` multiplies both b and K, so φ, K and b are not separable.
//! We use the reduced set: φ is folded into K and b (`K ← K sin(I_c+φ)/sin I_c`,
//! `β = b sin(I_c+φ)`), which are the quantities one tumble does determine.
//! Likewise a z-axis scale and a z-axis bias both only shift the constant of
//! `f_z`; we keep the bias `βz`, which stays finite at every inclination
//! (a scale would need `1/cos I_c`). The inclination dependence that φ
//! describes comes back in the fit across inclinations (`series`). The
//! z-axis uses Cartesian terms because its sinusoid has near-zero amplitude,
//! where a phase is undefined.
//!
//! The fitted forward model `Ĝ = A G + d` is inverted into the correction
//! `G = Ĝ + L Ĝxy + m` (the update of S and b, eq. 8), with `L` 3×2 and `m`
//! 3: linear in Ĝ, so it stays defined at vertical.

use crate::core::attitude::Attitude;
use crate::core::lm::{self, Model, Observation, SolverReport};
use nalgebra::{DVector, Matrix2, Matrix3, Matrix3x2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// x axis: `β + s K cos(θ + δ)`; params (β, K, δ).
pub struct CosineAxis {
    pub sin_inclination: f64,
}

/// y axis: `β + s K sin(θ + δ)`; params (β, K, δ).
pub struct SineAxis {
    pub sin_inclination: f64,
}

/// z axis: `β - c + s (Kc cos θ + Ks sin θ)`; params (β, Kc, Ks).
pub struct AxialAxis {
    pub sin_inclination: f64,
    pub cos_inclination: f64,
}

impl Model<f64> for CosineAxis {
    fn value_and_gradient(&self, p: &DVector<f64>, theta: &f64) -> (f64, DVector<f64>) {
        let s = self.sin_inclination;
        let (sn, cs) = (theta + p[2]).sin_cos();
        (
            p[0] + s * p[1] * cs,
            DVector::from_vec(vec![1.0, s * cs, -s * p[1] * sn]),
        )
    }
}

impl Model<f64> for SineAxis {
    fn value_and_gradient(&self, p: &DVector<f64>, theta: &f64) -> (f64, DVector<f64>) {
        let s = self.sin_inclination;
        let (sn, cs) = (theta + p[2]).sin_cos();
        (
            p[0] + s * p[1] * sn,
            DVector::from_vec(vec![1.0, s * sn, s * p[1] * cs]),
        )
    }
}

impl Model<f64> for AxialAxis {
    fn value_and_gradient(&self, p: &DVector<f64>, theta: &f64) -> (f64, DVector<f64>) {
        let s = self.sin_inclination;
        let (sn, cs) = theta.sin_cos();
        (
            p[0] - self.cos_inclination + s * (p[1] * cs + p[2] * sn),
            DVector::from_vec(vec![1.0, s * cs, s * sn]),
        )
    }
}

/// Fitted eq. 4 parameters of one axis, and how the fit went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisFit {
    /// (β, K, δ) for x and y; (β, Kc, Ks) for z. β in g, δ in rad.
    pub params: [f64; 3],
    pub report: SolverReport,
}

/// The tumble result of one inclination.
#[derive(Debug, Clone, PartialEq)]
pub struct TumbleFit {
    pub axes: [AxisFit; 3],
    pub correction: Correction,
}

/// `G = Ĝ + L Ĝxy + m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction {
    pub l: Matrix3x2<f64>,
    pub m: Vector3<f64>,
}

impl Correction {
    pub const NONE: Correction = Correction {
        l: Matrix3x2::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        m: Vector3::new(0.0, 0.0, 0.0),
    };

    pub fn apply(&self, g: &Vector3<f64>) -> Vector3<f64> {
        g + self.l * Vector2::new(g.x, g.y) + self.m
    }

    /// The 9 numbers in a fixed order: L row-major, then m.
    pub fn to_array(&self) -> [f64; 9] {
        let l = &self.l;
        [
            l[(0, 0)],
            l[(0, 1)],
            l[(1, 0)],
            l[(1, 1)],
            l[(2, 0)],
            l[(2, 1)],
            self.m.x,
            self.m.y,
            self.m.z,
        ]
    }

    pub fn from_array(a: &[f64; 9]) -> Self {
        Self {
            l: Matrix3x2::new(a[0], a[1], a[2], a[3], a[4], a[5]),
            m: Vector3::new(a[6], a[7], a[8]),
        }
    }
}

/// Eq. 8: from the forward per-axis parameters to the inverse correction.
pub fn correction_from_axes(axes: &[[f64; 3]; 3]) -> Option<Correction> {
    let [x, y, z] = axes;
    let p = Matrix2::new(
        x[1] * x[2].cos(),
        -x[1] * x[2].sin(),
        y[1] * y[2].sin(),
        y[1] * y[2].cos(),
    );
    let r = nalgebra::RowVector2::new(z[1], z[2]);
    let d_xy = Vector2::new(x[0], y[0]);
    let p_inv = p.try_inverse()?;
    let l_xy = p_inv - Matrix2::identity();
    let l_z = -r * p_inv;
    let m_xy = -p_inv * d_xy;
    let m_z = -z[0] + (r * p_inv * d_xy)[0];
    Some(Correction {
        l: Matrix3x2::new(
            l_xy[(0, 0)],
            l_xy[(0, 1)],
            l_xy[(1, 0)],
            l_xy[(1, 1)],
            l_z[0],
            l_z[1],
        ),
        m: Vector3::new(m_xy.x, m_xy.y, m_z),
    })
}

/// How far (1σ, per station and tangential direction, rad) EF+PF's own
/// direction is trusted: its errors are a few 1e-4 at worst. The tumble
/// takes each station's direction from the references where they are
/// better than this (0.001° is 1.7e-5) and from EF+PF where they are
/// declared worse: references that cannot tell a tilt cannot move one.
pub const GEOMETRY_SIGMA: f64 = 1e-3;

/// The correction `G = Ĝ + L Ĝxy + m` by generalised least squares: each
/// station's residual `Ĝ + L Ĝxy + m - G_ref` is weighted by its whole
/// covariance through `whiten` (`Wᵀ W = C⁻¹`), and the correction's
/// tangential part at each station by `GEOMETRY_SIGMA` (a pseudo-observation
/// that EF+PF's direction is right). |G| has no such prior: it needs no
/// reference. Linear in the nine numbers, so one solve. Near vertical the
/// stand's inclination error lies in the radial direction while the
/// tool-face direction and |G| are known to the sensor noise; the weights
/// let the fit take each from where it is known.
pub fn weighted_correction(
    corrected: &[Vector3<f64>],
    references: &[Vector3<f64>],
    whiten: &[Matrix3<f64>],
) -> Option<Correction> {
    let mut normal = StationNormal::zeros();
    let mut right = nalgebra::SVector::<f64, 9>::zeros();
    for ((g, r), w) in corrected.iter().zip(references).zip(whiten) {
        let (n, v) = station_normal(g, r, w);
        normal += n;
        right += v;
    }
    let x = normal.cholesky()?.solve(&right);
    x.iter()
        .all(|v| v.is_finite())
        .then(|| Correction::from_array(&std::array::from_fn(|k| x[k])))
}

/// `L Ĝxy + m`'s derivative in the nine numbers (`Correction::to_array`
/// order) at `g`: row `a` holds `(g_x, g_y)` in L's row `a` and 1 in `m_a`.
pub fn correction_design(g: &Vector3<f64>) -> nalgebra::SMatrix<f64, 3, 9> {
    let mut phi = nalgebra::SMatrix::<f64, 3, 9>::zeros();
    for row in 0..3 {
        phi[(row, 2 * row)] = g.x;
        phi[(row, 2 * row + 1)] = g.y;
        phi[(row, 6 + row)] = 1.0;
    }
    phi
}

/// One station's share of the normal equations of the nine numbers.
pub type StationNormal = nalgebra::SMatrix<f64, 9, 9>;

/// One station's share of [`weighted_correction`]'s normal equations (the
/// matrix and the right-hand side): its whitened residual `W (Ĝ + L Ĝxy +
/// m - G_ref)` and the geometry pseudo-observation of its tangential part.
pub fn station_normal(
    corrected: &Vector3<f64>,
    reference: &Vector3<f64>,
    whiten: &Matrix3<f64>,
) -> (StationNormal, nalgebra::SVector<f64, 9>) {
    let phi = correction_design(corrected);
    let a = whiten * phi;
    let b = whiten * (reference - corrected);
    let (e_i, e_t) = Attitude::from_gravity(reference).tangents();
    let tangential = (e_i * e_i.transpose() + e_t * e_t.transpose()) / GEOMETRY_SIGMA.powi(2);
    (
        a.transpose() * a + phi.transpose() * tangential * phi,
        a.transpose() * b,
    )
}

/// Fits one tumble: `corrected` are EF+PF station means, `toolfaces` their
/// reference tool faces, `sigmas` the 1σ of each mean.
pub fn fit_tumble(
    inclination: f64,
    corrected: &[Vector3<f64>],
    toolfaces: &[f64],
    sigmas: &[f64],
) -> Option<TumbleFit> {
    let (s, c) = inclination.sin_cos();
    let obs = |axis: usize| -> Vec<Observation<f64>> {
        corrected
            .iter()
            .zip(toolfaces)
            .zip(sigmas)
            .map(|((g, &theta), &sigma)| Observation {
                measured: g[axis],
                sigma,
                input: theta,
            })
            .collect()
    };
    let start = |v: [f64; 3]| DVector::from_vec(v.to_vec());
    let fit = |(p, report): (DVector<f64>, SolverReport)| AxisFit {
        params: [p[0], p[1], p[2]],
        report,
    };
    let x = fit(lm::minimise(
        &CosineAxis { sin_inclination: s },
        start([0.0, 1.0, 0.0]),
        &obs(0),
        100,
    ));
    let y = fit(lm::minimise(
        &SineAxis { sin_inclination: s },
        start([0.0, 1.0, 0.0]),
        &obs(1),
        100,
    ));
    let z = fit(lm::minimise(
        &AxialAxis {
            sin_inclination: s,
            cos_inclination: c,
        },
        start([0.0, 0.0, 0.0]),
        &obs(2),
        100,
    ));
    let correction = correction_from_axes(&[x.params, y.params, z.params])?;
    Some(TumbleFit {
        axes: [x, y, z],
        correction,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::attitude::Attitude;

    fn check_gradient(model: &impl Model<f64>, p: [f64; 3]) {
        let p = DVector::from_vec(p.to_vec());
        for theta in [0.1, 1.3, 2.9, 4.4, 6.0] {
            let (_, grad) = model.value_and_gradient(&p, &theta);
            for k in 0..3 {
                let h = 1e-6;
                let (mut up, mut down) = (p.clone(), p.clone());
                up[k] += h;
                down[k] -= h;
                let fd = (model.value_and_gradient(&up, &theta).0
                    - model.value_and_gradient(&down, &theta).0)
                    / (2.0 * h);
                assert!(
                    (fd - grad[k]).abs() < 1e-8,
                    "param {k}: fd {fd} analytic {}",
                    grad[k]
                );
            }
        }
    }

    #[test]
    fn analytic_jacobians_match_finite_differences() {
        let s = 0.3f64.sin();
        check_gradient(&CosineAxis { sin_inclination: s }, [1e-3, 1.01, 0.02]);
        check_gradient(&SineAxis { sin_inclination: s }, [-2e-3, 0.99, -0.03]);
        check_gradient(
            &AxialAxis {
                sin_inclination: s,
                cos_inclination: 0.3f64.cos(),
            },
            [1e-4, 0.01, -0.02],
        );
    }

    #[test]
    fn recovers_a_known_linear_distortion() {
        // Ĝ = A G + d with a small known A, d: the correction must undo it.
        let a = nalgebra::Matrix3::new(1.002, -0.003, 0.0, 0.004, 0.997, 0.0, 0.002, -0.001, 1.0);
        let d = Vector3::new(3e-4, -2e-4, 1e-4);
        let inclination = 3.006f64.to_radians();
        let toolfaces: Vec<f64> = (0..72).map(|k| (k as f64 * 5.0).to_radians()).collect();
        let corrected: Vec<Vector3<f64>> = toolfaces
            .iter()
            .map(|&t| {
                a * Attitude {
                    inclination,
                    toolface: t,
                }
                .gravity()
                    + d
            })
            .collect();
        let fit = fit_tumble(inclination, &corrected, &toolfaces, &vec![1e-5; 72]).unwrap();
        for (g, &t) in corrected.iter().zip(&toolfaces) {
            let truth = Attitude {
                inclination,
                toolface: t,
            }
            .gravity();
            assert!((fit.correction.apply(g) - truth).norm() < 1e-12);
        }
        for axis in &fit.axes {
            assert!(axis.report.residual_rms < 1e-12, "{:?}", axis.report);
        }
    }
}
