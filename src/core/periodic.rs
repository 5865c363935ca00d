//! Tool-face harmonics across inclination: the 2T and 3T terms a linear
//! correction cannot take (cross-coupling `K a_x a_y` leaves 2T that grows
//! with sin² I; a rotating part or a case asymmetry leaves 2T and 3T of
//! constant size). Per sensor
//! axis, `Σ_c P_c(I) h_c(T)` with `h = [cos 2T, sin 2T, cos 3T, sin 3T]`
//! of the measured tool face and each `P_c` a short series in I: twelve
//! series of few terms, fitted to every tumble station of every band at
//! once, where the balance cells fit 36 numbers to one band's stations and
//! drown in the stand's error on a real stand.

use crate::core::series;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// The harmonics per axis: cos 2T, sin 2T, cos 3T, sin 3T.
pub const COMPONENTS: usize = 4;
/// Twelve series: axis-major, then component.
pub const SERIES: usize = 3 * COMPONENTS;
/// Most harmonics in inclination a series may have.
pub const MAX_HARMONICS: usize = 2;
pub const MAX_TERMS: usize = 1 + 2 * MAX_HARMONICS;

/// `h(T)` from the tool face's cosine and sine.
pub fn toolface_harmonics(cos_t: f64, sin_t: f64) -> [f64; COMPONENTS] {
    let (c2, s2) = (cos_t * cos_t - sin_t * sin_t, 2.0 * sin_t * cos_t);
    let (c3, s3) = (c2 * cos_t - s2 * sin_t, s2 * cos_t + c2 * sin_t);
    [c2, s2, c3, s3]
}

/// The tool face's cosine and sine from gravity's transverse part; `None`
/// exactly on the axis, where it has none.
pub fn toolface_of(g: &Vector3<f64>) -> Option<(f64, f64)> {
    let radial = g.x.hypot(g.y);
    (radial > 0.0).then(|| (g.x / radial, g.y / radial))
}

/// Harmonics in I of the 2T and of the 3T series; `None` leaves that
/// tool-face harmonic out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    pub two: Option<usize>,
    pub three: Option<usize>,
}

impl Counts {
    /// Every pair with something in it, the 2T alone first.
    pub fn candidates() -> Vec<Counts> {
        let each = || std::iter::once(None).chain((0..=MAX_HARMONICS).map(Some));
        each()
            .flat_map(|three| each().map(move |two| Counts { two, three }))
            .filter(|c| c.two.is_some() || c.three.is_some())
            .collect()
    }

    /// Terms of series `q` (axis-major, then cos 2T, sin 2T, cos 3T, sin 3T).
    pub fn terms(self, q: usize) -> usize {
        let count = if q % COMPONENTS < 2 {
            self.two
        } else {
            self.three
        };
        count.map_or(0, |h| 1 + 2 * h)
    }
}

/// The correction `P(I) h(T)`, coefficients padded to `MAX_TERMS` (unused
/// terms zero).
pub fn correction(
    coefficients: &[[f64; MAX_TERMS]; SERIES],
    cos_i: f64,
    sin_i: f64,
    cos_t: f64,
    sin_t: f64,
) -> Vector3<f64> {
    let mut basis = [0.0; MAX_TERMS];
    series::basis_into(cos_i, sin_i, MAX_HARMONICS, &mut basis);
    let h = toolface_harmonics(cos_t, sin_t);
    Vector3::from_fn(|axis, _| {
        (0..COMPONENTS)
            .map(|c| {
                let p = &coefficients[axis * COMPONENTS + c];
                h[c] * p.iter().zip(&basis).map(|(a, b)| a * b).sum::<f64>()
            })
            .sum()
    })
}

/// Normal equations of the twelve series at the most harmonics; fewer take
/// a sub-block. Sums add and subtract, so a tool-face block is held out by
/// one subtraction.
#[derive(Debug, Clone)]
pub struct PeriodicSums {
    normal: DMatrix<f64>,
    right: DVector<f64>,
}

impl Default for PeriodicSums {
    fn default() -> Self {
        let n = SERIES * MAX_TERMS;
        Self {
            normal: DMatrix::zeros(n, n),
            right: DVector::zeros(n),
        }
    }
}

impl PeriodicSums {
    /// A station at inclination `I` and tool face `T` (the sensor's),
    /// whose stage-before output misses its reference by `target`
    /// (reference minus output), weighted by `whiten`.
    pub fn add_station(
        &mut self,
        (cos_i, sin_i): (f64, f64),
        (cos_t, sin_t): (f64, f64),
        target: &Vector3<f64>,
        whiten: &Matrix3<f64>,
    ) {
        let mut basis = [0.0; MAX_TERMS];
        series::basis_into(cos_i, sin_i, MAX_HARMONICS, &mut basis);
        let h = toolface_harmonics(cos_t, sin_t);
        // The correction's derivative: axis a's row holds h_c φ_j in the
        // columns of (a, c, j).
        let n = SERIES * MAX_TERMS;
        let mut phi = nalgebra::OMatrix::<f64, nalgebra::U3, nalgebra::Dyn>::zeros(n);
        for axis in 0..3 {
            for c in 0..COMPONENTS {
                for j in 0..MAX_TERMS {
                    phi[(axis, (axis * COMPONENTS + c) * MAX_TERMS + j)] = h[c] * basis[j];
                }
            }
        }
        let a = whiten * &phi;
        let b = whiten * target;
        self.normal += a.transpose() * &a;
        self.right += a.transpose() * b;
    }

    pub fn add(&mut self, other: &Self) {
        self.normal += &other.normal;
        self.right += &other.right;
    }

    pub fn without(&self, other: &Self) -> Self {
        Self {
            normal: &self.normal - &other.normal,
            right: &self.right - &other.right,
        }
    }

    /// The twelve series of `counts`, padded; `None` where singular.
    pub fn solve(&self, counts: Counts) -> Option<[[f64; MAX_TERMS]; SERIES]> {
        let index: Vec<usize> = (0..SERIES)
            .flat_map(|q| (0..counts.terms(q)).map(move |j| q * MAX_TERMS + j))
            .collect();
        if index.is_empty() {
            return None;
        }
        let x = series::solve_subsystem(&self.normal, &self.right, &index)?;
        let mut out = [[0.0; MAX_TERMS]; SERIES];
        for (k, &n) in index.iter().enumerate() {
            out[n / MAX_TERMS][n % MAX_TERMS] = x[k];
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_tool_face_harmonics_that_vary_with_inclination() {
        // 2T on x growing with sin² I (cross-coupling), 3T on z constant.
        let truth = |i: f64, t: f64| {
            Vector3::new(
                8e-6 * i.sin().powi(2) * (2.0 * t).sin(),
                0.0,
                5e-6 * (3.0 * t).cos(),
            )
        };
        let mut sums = PeriodicSums::default();
        for deg in [2.0f64, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0] {
            for k in 0..24 {
                let (i, t) = (deg.to_radians(), (15.0 * k as f64).to_radians());
                sums.add_station(
                    i.sin_cos().swap(),
                    t.sin_cos().swap(),
                    &truth(i, t),
                    &(Matrix3::identity() / 1e-6),
                );
            }
        }
        let counts = Counts {
            two: Some(2),
            three: Some(0),
        };
        let p = sums.solve(counts).expect("determined");
        for (deg, tdeg) in [(7.0f64, 33.0f64), (50.0, 200.0)] {
            let (i, t) = (deg.to_radians(), tdeg.to_radians());
            let got = correction(&p, i.cos(), i.sin(), t.cos(), t.sin());
            assert!((got - truth(i, t)).norm() < 1e-9, "{deg} {tdeg}: {got:?}");
        }
    }

    trait Swap {
        fn swap(self) -> (f64, f64);
    }
    impl Swap for (f64, f64) {
        fn swap(self) -> (f64, f64) {
            (self.1, self.0)
        }
    }
}
