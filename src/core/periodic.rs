//! Tool-face harmonics across inclination: the 2T and 3T terms a linear
//! correction cannot take (cross-coupling `K a_x a_y` leaves 2T that grows
//! with sin² I; a rotating part or a case asymmetry leaves 2T and 3T of
//! constant size). Per sensor
//! axis, `Σ_c P_c(I) h_c(T)` with `h = [cos 2T, sin 2T, cos 3T, sin 3T]`
//! of the measured tool face and each `P_c` a short series in I: twelve
//! series of few terms, fitted to every tumble station of every band at
//! once, where the balance cells fit 36 numbers to one band's stations and
//! drown in the stand's error on a real stand.

use crate::core::{series, tumble};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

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
/// tool-face harmonic out. `axial: false` leaves the tool axis's (z)
/// series out of the fit (held at zero).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    pub two: Option<usize>,
    pub three: Option<usize>,
    pub axial: bool,
}

impl Counts {
    /// With the vanishing envelope, the prior the held-out blocks must beat
    /// to depart from: a 2T of constant size times `sin² I` on the
    /// transverse axes, four numbers. It is what a sensor's second-order
    /// error (`K₂ a_x²`, cross-coupling `K a_x a_y`), the first beyond any
    /// linear correction, leaves in tool face.
    pub const SECOND_ORDER: Counts = Counts {
        two: Some(0),
        three: None,
        axial: false,
    };

    /// Every pair with something in it, the 2T alone first, on all axes.
    pub fn candidates() -> Vec<Counts> {
        let each = || std::iter::once(None).chain((0..=MAX_HARMONICS).map(Some));
        each()
            .flat_map(|three| {
                each().map(move |two| Counts {
                    two,
                    three,
                    axial: true,
                })
            })
            .filter(|c| c.two.is_some() || c.three.is_some())
            .collect()
    }

    /// Terms of series `q` (axis-major, then cos 2T, sin 2T, cos 3T, sin 3T)
    /// as a file holds them: the tool axis's too, zero where not fitted.
    pub fn terms(self, q: usize) -> usize {
        let count = if q % COMPONENTS < 2 {
            self.two
        } else {
            self.three
        };
        count.map_or(0, |h| 1 + 2 * h)
    }

    /// Terms of series `q` that are fitted.
    pub fn fitted_terms(self, q: usize) -> usize {
        if self.axial || q < 2 * COMPONENTS {
            self.terms(q)
        } else {
            0
        }
    }
}

/// The correction `P(I) h(T)`, coefficients padded to `MAX_TERMS` (unused
/// terms zero).
pub fn correction(
    coefficients: &[[f64; MAX_TERMS]; SERIES],
    envelope: Envelope,
    cos_i: f64,
    sin_i: f64,
    cos_t: f64,
    sin_t: f64,
) -> Vector3<f64> {
    let basis: [f64; MAX_TERMS] = series::basis_array(cos_i, sin_i);
    let values = std::array::from_fn(|q| {
        coefficients[q]
            .iter()
            .zip(&basis)
            .map(|(a, b)| a * b)
            .sum::<f64>()
    });
    along_toolface(&values, envelope, sin_i, cos_t, sin_t)
}

/// How the harmonics' size may go towards vertical; both are tried, and
/// held-out blocks choose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Envelope {
    /// Any series in I: a rotating part or a case asymmetry turns with the
    /// tool whatever its tilt.
    #[default]
    Free,
    /// The nT series times sinⁿ I: an error that is a smooth function of
    /// gravity has its nT part in its terms of order n in `G_xy`, which
    /// vanish at vertical (cross-coupling `K a_x a_y` is `K sin² I sin 2T / 2`).
    /// Near vertical a free series fitted to a real stand's references
    /// carries their noise into a term such a sensor does not have there.
    Vanishing,
}

impl Envelope {
    pub const ALL: [Envelope; 2] = [Envelope::Free, Envelope::Vanishing];

    pub fn is_free(&self) -> bool {
        *self == Envelope::Free
    }

    pub fn name(self) -> &'static str {
        match self {
            Envelope::Free => "free",
            Envelope::Vanishing => "vanishing",
        }
    }

    /// What each of `h = [cos 2T, sin 2T, cos 3T, sin 3T]` is multiplied by.
    pub fn factors(self, sin_i: f64) -> [f64; COMPONENTS] {
        match self {
            Envelope::Free => [1.0; COMPONENTS],
            Envelope::Vanishing => {
                let two = sin_i * sin_i;
                [two, two, two * sin_i, two * sin_i]
            }
        }
    }
}

/// `h(T)` times the envelope's factors at `sin_i`.
fn enveloped_harmonics(
    envelope: Envelope,
    sin_i: f64,
    cos_t: f64,
    sin_t: f64,
) -> [f64; COMPONENTS] {
    let (h, f) = (toolface_harmonics(cos_t, sin_t), envelope.factors(sin_i));
    std::array::from_fn(|c| h[c] * f[c])
}

/// `Σ_c P_c h_c(T)` per axis, enveloped, from the twelve series' values
/// `P` at one inclination.
pub fn along_toolface(
    values: &[f64; SERIES],
    envelope: Envelope,
    sin_i: f64,
    cos_t: f64,
    sin_t: f64,
) -> Vector3<f64> {
    let h = enveloped_harmonics(envelope, sin_i, cos_t, sin_t);
    Vector3::from_fn(|axis, _| {
        let p = &values[axis * COMPONENTS..(axis + 1) * COMPONENTS];
        p.iter().zip(&h).map(|(p, h)| p * h).sum()
    })
}

/// Per band the nine numbers of its linear correction (`Correction`: L
/// row-major, then m), fitted jointly with the harmonics.
pub const BAND_TERMS: usize = 9;

/// The unknowns every station shares: the twelve series.
const SHARED: usize = SERIES * MAX_TERMS;

/// What the harmonics move a band's correction by, `Correction::to_array`
/// order.
pub type BandAdjustment = [f64; BAND_TERMS];

/// One band's part of the normal equations: its correction's own block,
/// its coupling to the harmonics and its right-hand side.
#[derive(Debug, Clone)]
struct BandSums {
    own: DMatrix<f64>,
    coupling: DMatrix<f64>,
    right: DVector<f64>,
}

impl Default for BandSums {
    fn default() -> Self {
        Self {
            own: DMatrix::zeros(BAND_TERMS, BAND_TERMS),
            coupling: DMatrix::zeros(BAND_TERMS, SHARED),
            right: DVector::zeros(BAND_TERMS),
        }
    }
}

/// Normal equations of the twelve series at the most harmonics, jointly
/// with each band's nine correction numbers; fewer harmonics take a
/// sub-block. Sums add and subtract, so a tool-face block is held out by
/// one subtraction.
///
/// Why jointly: on a real stand a station's reference is weak along the
/// inclination (radial at low tilt) and strong across it, and that uneven
/// weight couples a 2T term to a band's bias. The band fits, made first,
/// take the part of `x cos 2T + y sin 2T` they can (the tangential half,
/// which a bias also makes), and harmonics fitted to what they leave see
/// only the radial half, which their own tangential half contradicts: the
/// sequential fit kept 0.3-0.9 µg of 1.6-3.9 µg (family (c), real stand
/// with independent errors). Fitted with each band's correction free, the
/// harmonics are what the data hold; a held-out block is scored with its
/// band's correction moved by what the harmonics had pushed into it
/// (`Solution::adjustments`), and the fit then fits the bands again to the
/// references less the harmonics (`fit::tumble_and_harmonics`).
#[derive(Debug, Clone)]
pub struct PeriodicSums {
    envelope: Envelope,
    normal: DMatrix<f64>,
    right: DVector<f64>,
    bands: Vec<BandSums>,
}

impl Default for PeriodicSums {
    fn default() -> Self {
        Self::new(Envelope::Free)
    }
}

/// A station for `PeriodicSums::add_station`.
pub struct PeriodicStation<'a> {
    /// cos and sin of the sensor's inclination and tool face.
    pub inclination: (f64, f64),
    pub toolface: (f64, f64),
    /// The stage-before input (EF+PF's output), which a band's correction
    /// takes.
    pub first: &'a Vector3<f64>,
    /// Reference minus the stage before's output.
    pub target: &'a Vector3<f64>,
    pub whiten: &'a Matrix3<f64>,
    /// The band whose correction applies here, if one does.
    pub band: Option<usize>,
}

impl PeriodicSums {
    pub fn new(envelope: Envelope) -> Self {
        let n = SHARED;
        Self {
            envelope,
            normal: DMatrix::zeros(n, n),
            right: DVector::zeros(n),
            bands: Vec::new(),
        }
    }

    pub fn add_station(&mut self, s: &PeriodicStation) {
        let (cos_i, sin_i) = s.inclination;
        let (cos_t, sin_t) = s.toolface;
        let basis: [f64; MAX_TERMS] = series::basis_array(cos_i, sin_i);
        let h = enveloped_harmonics(self.envelope, sin_i, cos_t, sin_t);
        // The correction's derivative: axis a's row holds h_c φ_j in the
        // columns of (a, c, j).
        let mut phi = nalgebra::OMatrix::<f64, nalgebra::U3, nalgebra::Dyn>::zeros(SHARED);
        for axis in 0..3 {
            for c in 0..COMPONENTS {
                for j in 0..MAX_TERMS {
                    phi[(axis, (axis * COMPONENTS + c) * MAX_TERMS + j)] = h[c] * basis[j];
                }
            }
        }
        let a = s.whiten * &phi;
        let b = s.whiten * s.target;
        self.normal += a.transpose() * &a;
        self.right += a.transpose() * b;
        let Some(band) = s.band else { return };
        if self.bands.len() <= band {
            self.bands.resize_with(band + 1, BandSums::default);
        }
        let w = s.whiten * tumble::correction_design(s.first);
        let sums = &mut self.bands[band];
        sums.own += DMatrix::from_fn(BAND_TERMS, BAND_TERMS, |r, c| w.column(r).dot(&w.column(c)));
        sums.coupling += w.transpose() * &a;
        sums.right += DVector::from_fn(BAND_TERMS, |r, _| w.column(r).dot(&b));
    }

    pub fn add(&mut self, other: &Self) {
        self.combine(other, 1.0);
    }

    pub fn without(&self, other: &Self) -> Self {
        let mut out = self.clone();
        out.combine(other, -1.0);
        out
    }

    fn combine(&mut self, other: &Self, sign: f64) {
        assert_eq!(self.envelope, other.envelope, "sums of one envelope");
        self.normal += &other.normal * sign;
        self.right += &other.right * sign;
        if self.bands.len() < other.bands.len() {
            self.bands.resize_with(other.bands.len(), BandSums::default);
        }
        for (mine, theirs) in self.bands.iter_mut().zip(&other.bands) {
            mine.own += &theirs.own * sign;
            mine.coupling += &theirs.coupling * sign;
            mine.right += &theirs.right * sign;
        }
    }

    /// The harmonics' equations with every band's correction solved out
    /// (Schur complement, band by band). A band whose own block is
    /// singular (too few tool faces left) is not solved out.
    pub fn reduced(&self) -> Reduced {
        let mut normal = self.normal.clone();
        let mut right = self.right.clone();
        let response = self
            .bands
            .iter()
            .map(|b| {
                let response = series::conditioned_cholesky(b.own.clone())?.solve(&b.coupling);
                normal -= b.coupling.transpose() * &response;
                right -= response.transpose() * &b.right;
                Some(response)
            })
            .collect();
        Reduced {
            envelope: self.envelope,
            normal,
            right,
            response,
        }
    }
}

/// The harmonics' normal equations with the bands' corrections solved out,
/// and per band how its correction responds to the harmonics.
#[derive(Debug, Clone)]
pub struct Reduced {
    envelope: Envelope,
    normal: DMatrix<f64>,
    right: DVector<f64>,
    /// Per band `own⁻¹ coupling`: the band's correction fitted to the
    /// harmonics' pattern.
    response: Vec<Option<DMatrix<f64>>>,
}

/// The harmonics of some counts, and what they move each band's correction by.
#[derive(Debug, Clone)]
pub struct Solution {
    pub coefficients: [[f64; MAX_TERMS]; SERIES],
    pub envelope: Envelope,
    /// Per band (the index `add_station` was given); zero where the band
    /// was not solved out.
    pub adjustments: Vec<BandAdjustment>,
}

impl Solution {
    /// The harmonics and the adjustment of `band` at a station whose
    /// stage-before input is `first`.
    pub fn correction_at(
        &self,
        band: Option<usize>,
        first: &Vector3<f64>,
        (cos_i, sin_i): (f64, f64),
        (cos_t, sin_t): (f64, f64),
    ) -> Vector3<f64> {
        let p = correction(
            &self.coefficients,
            self.envelope,
            cos_i,
            sin_i,
            cos_t,
            sin_t,
        );
        match band.and_then(|b| self.adjustments.get(b)) {
            Some(d) => p + adjustment(d, first),
            None => p,
        }
    }
}

/// What a band adjustment adds at stage-before input `first`: `L G_xy + m`.
pub fn adjustment(d: &BandAdjustment, first: &Vector3<f64>) -> Vector3<f64> {
    tumble::correction_design(first) * nalgebra::SVector::from(*d)
}

impl Reduced {
    /// The twelve series of `counts`, padded, with each band's adjustment:
    /// minus its correction's response to them, which the band fit had
    /// taken in. `None` where singular.
    pub fn solve(&self, counts: Counts) -> Option<Solution> {
        let index: Vec<usize> = (0..SERIES)
            .flat_map(|q| (0..counts.fitted_terms(q)).map(move |j| q * MAX_TERMS + j))
            .collect();
        if index.is_empty() {
            return None;
        }
        let x = series::solve_subsystem(&self.normal, &self.right, &index)?;
        let mut coefficients = [[0.0; MAX_TERMS]; SERIES];
        let mut full = DVector::zeros(SHARED);
        for (k, &n) in index.iter().enumerate() {
            coefficients[n / MAX_TERMS][n % MAX_TERMS] = x[k];
            full[n] = x[k];
        }
        let adjustments = self
            .response
            .iter()
            .map(|r| match r {
                Some(r) => {
                    let d = -(r * &full);
                    std::array::from_fn(|k| d[k])
                }
                None => [0.0; BAND_TERMS],
            })
            .collect();
        Some(Solution {
            coefficients,
            envelope: self.envelope,
            adjustments,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::attitude::Attitude;

    fn station<'a>(
        i: f64,
        t: f64,
        first: &'a Vector3<f64>,
        target: &'a Vector3<f64>,
        whiten: &'a Matrix3<f64>,
        band: usize,
    ) -> PeriodicStation<'a> {
        PeriodicStation {
            inclination: i.sin_cos().swap(),
            toolface: t.sin_cos().swap(),
            first,
            target,
            whiten,
            band: Some(band),
        }
    }

    /// Tumbles at `degrees`, tool face every 15°, each a band, fitted to
    /// `truth` with 1 µg isotropic errors.
    fn tumbles(
        envelope: Envelope,
        degrees: &[f64],
        truth: impl Fn(f64, f64) -> Vector3<f64>,
    ) -> PeriodicSums {
        let mut sums = PeriodicSums::new(envelope);
        let whiten = Matrix3::identity() / 1e-6;
        for (band, deg) in degrees.iter().enumerate() {
            for k in 0..24 {
                let (i, t) = (deg.to_radians(), (15.0 * k as f64).to_radians());
                let first = Attitude {
                    inclination: i,
                    toolface: t,
                }
                .gravity();
                sums.add_station(&station(i, t, &first, &truth(i, t), &whiten, band));
            }
        }
        sums
    }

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
        let sums = tumbles(
            Envelope::Free,
            &[2.0, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0],
            truth,
        );
        let counts = Counts {
            two: Some(2),
            three: Some(0),
            axial: true,
        };
        let p = sums.reduced().solve(counts).expect("determined");
        for (deg, tdeg) in [(7.0f64, 33.0f64), (50.0, 200.0)] {
            let (i, t) = (deg.to_radians(), tdeg.to_radians());
            let got = p.correction_at(
                None,
                &Vector3::zeros(),
                i.sin_cos().swap(),
                t.sin_cos().swap(),
            );
            assert!((got - truth(i, t)).norm() < 1e-9, "{deg} {tdeg}: {got:?}");
        }
        // Nothing of these was in the bands' corrections.
        assert!(p.adjustments.iter().flatten().all(|d| d.abs() < 1e-12));
    }

    #[test]
    fn the_vanishing_envelope_takes_a_smooth_sensor_error_with_one_number_per_term() {
        // Cross-coupling K a_x a_y on x and a cubic a_x³ on y: sin² I sin 2T
        // and sin³ I cos 3T.
        let truth = |i: f64, t: f64| {
            Vector3::new(
                8e-6 * i.sin().powi(2) * (2.0 * t).sin(),
                4e-6 * i.sin().powi(3) * (3.0 * t).cos(),
                0.0,
            )
        };
        let fitted = |envelope: Envelope| {
            let sums = tumbles(envelope, &[2.0, 10.0, 30.0, 60.0, 90.0], truth);
            let counts = Counts {
                two: Some(0),
                three: Some(0),
                axial: true,
            };
            sums.reduced().solve(counts).expect("determined")
        };
        let worst = |p: &Solution| {
            [1.0f64, 7.0, 45.0, 75.0]
                .iter()
                .map(|deg| {
                    let (i, t) = (deg.to_radians(), 0.3f64);
                    let got = p.correction_at(
                        None,
                        &Vector3::zeros(),
                        i.sin_cos().swap(),
                        t.sin_cos().swap(),
                    );
                    (got - truth(i, t)).norm()
                })
                .fold(0.0, f64::max)
        };
        let vanishing = fitted(Envelope::Vanishing);
        assert!(worst(&vanishing) < 1e-11, "{}", worst(&vanishing));
        // A constant of the free envelope is wrong somewhere by a micro-g.
        let free = fitted(Envelope::Free);
        assert!(worst(&free) > 1e-6, "{}", worst(&free));
    }

    /// A station weak along the inclination (radial, as a real stand's
    /// positioning error leaves it) and strong across it.
    fn uneven_whitening(i: f64, t: f64) -> Matrix3<f64> {
        let along = Attitude {
            inclination: i,
            toolface: t,
        };
        let radial = (along.gravity()
            - Attitude {
                inclination: i - 1e-6,
                ..along
            }
            .gravity())
        .normalize();
        let covariance = Matrix3::identity() * 3.5e-6f64.powi(2)
            + radial * radial.transpose() * 17.5e-6f64.powi(2);
        crate::core::stations::whitening(&covariance).expect("positive definite")
    }

    #[test]
    fn harmonics_a_band_fit_took_half_of_are_recovered_whole() {
        // x cos 2T + y sin 2T, 3 µg, constant in I: on uneven weights a
        // band's bias takes its tangential half.
        let truth = |t: f64| Vector3::new(3e-6 * (2.0 * t).cos(), 3e-6 * (2.0 * t).sin(), 0.0);
        let degrees = [1.8f64, 3.0, 4.8, 10.0, 30.0, 60.0];
        let mut sums = PeriodicSums::default();
        let mut sequential = PeriodicSums::default();
        let mut left = Vec::new();
        for (band, deg) in degrees.into_iter().enumerate() {
            let i = deg.to_radians();
            let stations: Vec<(f64, Vector3<f64>, Matrix3<f64>)> = (0..72)
                .map(|k| {
                    let t = (5.0 * k as f64).to_radians();
                    (
                        t,
                        Attitude {
                            inclination: i,
                            toolface: t,
                        }
                        .gravity(),
                        uneven_whitening(i, t),
                    )
                })
                .collect();
            // The band's own correction fitted first, by the same weights.
            let mut own = nalgebra::SMatrix::<f64, BAND_TERMS, BAND_TERMS>::zeros();
            let mut right = nalgebra::SVector::<f64, BAND_TERMS>::zeros();
            let design = |g: &Vector3<f64>| {
                let mut psi = nalgebra::SMatrix::<f64, 3, BAND_TERMS>::zeros();
                for axis in 0..3 {
                    psi[(axis, 2 * axis)] = g.x;
                    psi[(axis, 2 * axis + 1)] = g.y;
                    psi[(axis, 6 + axis)] = 1.0;
                }
                psi
            };
            for (t, g, w) in &stations {
                let a = w * design(g);
                own += a.transpose() * a;
                right += a.transpose() * (w * truth(*t));
            }
            let fitted = own.cholesky().unwrap().solve(&right);
            for (t, g, w) in stations {
                let target = truth(t) - design(&g) * fitted;
                sums.add_station(&station(i, t, &g, &target, &w, band));
                sequential.add_station(&PeriodicStation {
                    band: None,
                    ..station(i, t, &g, &target, &w, band)
                });
                left.push((band, i, t, g, target));
            }
        }
        let counts = Counts {
            two: Some(0),
            three: None,
            axial: true,
        };
        let amplitude = |p: &[[f64; MAX_TERMS]; SERIES]| (p[0][0] + p[COMPONENTS + 1][0]) / 2.0;
        let joint = sums.reduced().solve(counts).expect("determined");
        let alone = sequential.reduced().solve(counts).expect("determined");
        assert!(
            (amplitude(&joint.coefficients) - 3e-6).abs() < 1e-9,
            "{:?}",
            joint.coefficients
        );
        assert!(
            amplitude(&alone.coefficients) < 2e-6,
            "{:?}",
            alone.coefficients
        );
        // With each band's correction moved back, the stations' whole
        // pattern is taken out.
        for (band, i, t, g, target) in left {
            let got = joint.correction_at(Some(band), &g, i.sin_cos().swap(), t.sin_cos().swap());
            assert!(
                (got - target).norm() < 1e-10,
                "{}° {}°: {got:?} {target:?}",
                i.to_degrees(),
                t.to_degrees()
            );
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
