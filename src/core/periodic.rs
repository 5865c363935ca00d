//! Tool-face harmonics across inclination: the 2T and 3T terms a linear
//! correction cannot take (cross-coupling `K a_x a_y` leaves 2T that grows
//! with sin² I; a rotating part or a case asymmetry leaves 2T and 3T of
//! constant size). Per sensor
//! axis, `Σ_c P_c(I) h_c(T)` with `h = [cos 2T, sin 2T, cos 3T, sin 3T]`
//! of the measured tool face and each `P_c` a short series in I: twelve
//! series of few terms, fitted at once to every station the series across
//! inclination takes (the tumbles and the plan's rotations), jointly with
//! that series, where the balance cells fit 36 numbers to one band's
//! stations and drown in the stand's error on a real stand.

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

/// The nine numbers of the linear correction (`Correction`: L row-major,
/// then m) whose series across inclination are fitted jointly with the
/// harmonics.
pub const CORRECTION_TERMS: usize = 9;

/// The unknowns of the harmonics: the twelve series.
const SHARED: usize = SERIES * MAX_TERMS;

/// The harmonics' unknowns of one axis: its four series.
const PER_AXIS: usize = COMPONENTS * MAX_TERMS;

/// The unknowns of the series across inclination: nine numbers, each of
/// `series::MAX_TERMS` terms (index `q * series::MAX_TERMS + j`, as
/// `series::StationSeries`).
const ACROSS: usize = CORRECTION_TERMS * series::MAX_TERMS;

/// A term of the series across inclination, fitted jointly with the
/// harmonics: its index (`q * series::MAX_TERMS + j`), the precision of
/// its prior (0 for none) and its value as fitted without harmonics (the
/// prior's zero-mean pull is on the term itself, not on its change).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesTerm {
    pub index: usize,
    pub precision: f64,
    pub value: f64,
}

/// Normal equations of the twelve series at the most harmonics, jointly
/// with the nine series across inclination of the linear correction; fewer
/// harmonics take a sub-block. Sums add and subtract, so a tool-face
/// block is held out by one subtraction.
///
/// Why jointly: on a real stand a station's reference is weak along the
/// inclination (radial at low tilt) and strong across it, and that uneven
/// weight couples a 2T term to the linear correction's bias. A linear
/// correction fitted first takes the part of `x cos 2T + y sin 2T` it can
/// (the tangential half, which a bias also makes), and harmonics fitted to
/// what it leaves see only the radial half, which their own tangential
/// half contradicts: the sequential fit kept 0.3-0.9 µg of 1.6-3.9 µg
/// (family (c), real stand with independent errors).
///
/// Why with the series, not with each band's nine numbers free: in the
/// well-measured |g| direction a transverse 2T's 1T part is what a band's
/// bias and tool-axis tilt make too, so free band numbers traded with the
/// harmonics band by band, and the trade left a 1T in dI (family (b), real
/// stand: 4-6 µrad at 45-60° against 1.4-2.1 for its exact-form fit). The
/// series, smooth in I and held by its evidence prior, and fitted to the
/// plan's rotations too, cannot follow each band. A held-out block is
/// scored with the series moved by what the harmonics had pushed into it
/// (`Solution::across`), and the fit then fits the bands and the series
/// again to the references less the harmonics (`fit::tumble_and_harmonics`).
#[derive(Debug, Clone)]
pub struct PeriodicSums {
    envelope: Envelope,
    normal: DMatrix<f64>,
    right: DVector<f64>,
    /// The series across inclination's own block, its coupling to the
    /// harmonics and its right-hand side.
    across_own: DMatrix<f64>,
    across_coupling: DMatrix<f64>,
    across_right: DVector<f64>,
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
    /// The stage-before input (EF+PF's output), which the linear
    /// correction takes.
    pub first: &'a Vector3<f64>,
    /// Reference minus the stage before's output.
    pub target: &'a Vector3<f64>,
    pub whiten: &'a Matrix3<f64>,
    /// Whether the series across inclination's correction applies here
    /// (not where the live path passes the station through EF+PF).
    pub across: bool,
    /// Whether the harmonics are fitted here (else the station holds the
    /// series alone).
    pub harmonics: bool,
}

impl PeriodicSums {
    pub fn new(envelope: Envelope) -> Self {
        Self {
            envelope,
            normal: DMatrix::zeros(SHARED, SHARED),
            right: DVector::zeros(SHARED),
            across_own: DMatrix::zeros(ACROSS, ACROSS),
            across_coupling: DMatrix::zeros(ACROSS, SHARED),
            across_right: DVector::zeros(ACROSS),
        }
    }

    pub fn envelope(&self) -> Envelope {
        self.envelope
    }

    pub fn add_station(&mut self, s: &PeriodicStation) {
        let (cos_i, sin_i) = s.inclination;
        let (cos_t, sin_t) = s.toolface;
        let basis: [f64; MAX_TERMS] = series::basis_array(cos_i, sin_i);
        let h = enveloped_harmonics(self.envelope, sin_i, cos_t, sin_t);
        // The correction's derivative: axis a's row holds `v = h_c φ_j` in
        // the columns of (a, c, j), so with the weight `G = Wᵀ W` the
        // normal matrix is `G[a, a'] v vᵀ` block by block, taken so rather
        // than as a product of mostly zeros.
        let v: [f64; PER_AXIS] = if s.harmonics {
            std::array::from_fn(|n| h[n / MAX_TERMS] * basis[n % MAX_TERMS])
        } else {
            [0.0; PER_AXIS]
        };
        let gram = s.whiten.transpose() * s.whiten;
        let weighted_target = gram * s.target;
        // Column by column (the matrices are column-major), each entry
        // taking `(G[a, a'] v_n) v_m` as a row-wise loop would.
        for axis in 0..3 {
            for (n, vn) in v.iter().enumerate() {
                self.right[axis * PER_AXIS + n] += weighted_target[axis] * vn;
            }
            for other in 0..3 {
                let scaled: [f64; PER_AXIS] = v.map(|vn| gram[(axis, other)] * vn);
                for (m, vm) in v.iter().enumerate() {
                    let start = (other * PER_AXIS + m) * SHARED + axis * PER_AXIS;
                    let column = &mut self.normal.as_mut_slice()[start..start + PER_AXIS];
                    for (x, g) in column.iter_mut().zip(&scaled) {
                        *x += g * vm;
                    }
                }
            }
        }
        if !s.across {
            return;
        }
        // The series' derivative is the correction's design D times the
        // basis in I, column (q, j): its sums are the nine numbers' (`Dᵀ G
        // D`, `Dᵀ G` times the harmonics' v) spread over the basis, as
        // `series::StationSeries` spreads them.
        let design = tumble::correction_design(s.first);
        let design_gram = design.transpose() * gram;
        let own = design_gram * design;
        let right = design_gram * s.target;
        const T: usize = series::MAX_TERMS;
        let across_basis: [f64; T] = series::basis_array(cos_i, sin_i);
        // `spread(c)[(q, j)] = c(q) f_j`, the rows of one column.
        fn spread(c: impl Fn(usize) -> f64, basis: &[f64; T]) -> [f64; ACROSS] {
            std::array::from_fn(|row| c(row / T) * basis[row % T])
        }
        for (row, r) in spread(|q| right[q], &across_basis).iter().enumerate() {
            self.across_right[row] += r;
        }
        for axis in 0..3 {
            let scaled = spread(|q| design_gram[(q, axis)], &across_basis);
            for (n, vn) in v.iter().enumerate() {
                let start = (axis * PER_AXIS + n) * ACROSS;
                let column = &mut self.across_coupling.as_mut_slice()[start..start + ACROSS];
                for (x, g) in column.iter_mut().zip(&scaled) {
                    *x += g * vn;
                }
            }
        }
        for r in 0..CORRECTION_TERMS {
            let scaled = spread(|q| own[(q, r)], &across_basis);
            for (k, g) in across_basis.iter().enumerate() {
                let start = (r * T + k) * ACROSS;
                let column = &mut self.across_own.as_mut_slice()[start..start + ACROSS];
                for (x, m) in column.iter_mut().zip(&scaled) {
                    *x += m * g;
                }
            }
        }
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
        self.across_own += &other.across_own * sign;
        self.across_coupling += &other.across_coupling * sign;
        self.across_right += &other.across_right * sign;
    }

    /// The harmonics' equations with the series across inclination's
    /// `terms` solved out (Schur complement), each with its prior; `None`
    /// where their block is singular.
    pub fn reduced(&self, terms: &[SeriesTerm]) -> Option<Reduced> {
        let mut normal = self.normal.clone();
        let mut right = self.right.clone();
        let index: Vec<usize> = terms.iter().map(|t| t.index).collect();
        let n = index.len();
        let across = if n == 0 {
            None
        } else {
            let (own, own_right) = series::subsystem(&self.across_own, &self.across_right, &index);
            let coupling = DMatrix::from_fn(n, SHARED, |r, c| self.across_coupling[(index[r], c)]);
            // The prior pulls each term, not its change, towards zero.
            let own_right =
                own_right - DVector::from_fn(n, |r, _| terms[r].precision * terms[r].value);
            let precision: Vec<f64> = terms.iter().map(|t| t.precision).collect();
            // With own = L Lᵀ and Y = L⁻¹ coupling the complement is
            // coupling ᵀ own⁻¹ coupling = Yᵀ Y: one triangular solve, and
            // the series' response (L⁻ᵀ Y) taken only for a solution.
            let factor = series::prior_cholesky(own, &precision)?.unpack();
            let scaled = factor.solve_lower_triangular(&coupling)?;
            normal -= scaled.transpose() * &scaled;
            right -= scaled.transpose() * factor.solve_lower_triangular(&own_right)?;
            Some(AcrossResponse {
                index,
                factor,
                scaled,
            })
        };
        Some(Reduced {
            envelope: self.envelope,
            normal,
            right,
            across,
        })
    }
}

/// The harmonics' normal equations with the series across inclination
/// solved out, and how the series responds to the harmonics.
#[derive(Debug, Clone)]
pub struct Reduced {
    envelope: Envelope,
    normal: DMatrix<f64>,
    right: DVector<f64>,
    across: Option<AcrossResponse>,
}

/// How the series across inclination responds to the harmonics: its
/// unknowns, the Cholesky factor L of their block (prior included) and
/// `L⁻¹ coupling`; the series fitted to the harmonics' pattern `x` is
/// `L⁻ᵀ (L⁻¹ coupling) x`.
#[derive(Debug, Clone)]
struct AcrossResponse {
    index: Vec<usize>,
    factor: DMatrix<f64>,
    scaled: DMatrix<f64>,
}

/// The harmonics of some counts, and what they move the series across
/// inclination by.
#[derive(Debug, Clone)]
pub struct Solution {
    pub coefficients: [[f64; MAX_TERMS]; SERIES],
    pub envelope: Envelope,
    /// The change of each of the series' terms (`q * series::MAX_TERMS +
    /// j`): minus its response to the harmonics, which the series fitted
    /// without them had taken in. Empty where none was solved out.
    pub across: Vec<f64>,
}

impl Solution {
    /// The harmonics, and with `adjusted` the series' change, at a station
    /// whose stage-before input is `first`.
    pub fn correction_at(
        &self,
        adjusted: bool,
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
        if !adjusted || self.across.is_empty() {
            return p;
        }
        let basis: [f64; series::MAX_TERMS] = series::basis_array(cos_i, sin_i);
        let change: [f64; CORRECTION_TERMS] = std::array::from_fn(|q| {
            let terms = &self.across[q * series::MAX_TERMS..(q + 1) * series::MAX_TERMS];
            terms.iter().zip(&basis).map(|(t, b)| t * b).sum()
        });
        p + tumble::correction_design(first) * nalgebra::SVector::from(change)
    }
}

impl Reduced {
    /// The twelve series of `counts`, padded, with the series across
    /// inclination's change. `None` where singular.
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
        let across = match &self.across {
            Some(r) => {
                let change = -r.factor.tr_solve_lower_triangular(&(&r.scaled * &full))?;
                let mut out = vec![0.0; ACROSS];
                for (k, &u) in r.index.iter().enumerate() {
                    out[u] = change[k];
                }
                out
            }
            None => Vec::new(),
        };
        Some(Solution {
            coefficients,
            envelope: self.envelope,
            across,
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
        across: bool,
    ) -> PeriodicStation<'a> {
        PeriodicStation {
            inclination: i.sin_cos().swap(),
            toolface: t.sin_cos().swap(),
            first,
            target,
            whiten,
            across,
            harmonics: true,
        }
    }

    /// The series across inclination's terms of `harmonics`, no prior,
    /// fitted without harmonics to `values` (zero where not given).
    fn series_terms(harmonics: usize, values: &[f64]) -> Vec<SeriesTerm> {
        (0..CORRECTION_TERMS)
            .flat_map(|q| (0..1 + 2 * harmonics).map(move |j| q * series::MAX_TERMS + j))
            .enumerate()
            .map(|(k, index)| SeriesTerm {
                index,
                precision: 0.0,
                value: values.get(k).copied().unwrap_or(0.0),
            })
            .collect()
    }

    /// Tumbles at `degrees`, tool face every 15°, fitted to `truth` with
    /// 1 µg isotropic errors, jointly with a linear correction constant in I.
    fn tumbles(
        envelope: Envelope,
        degrees: &[f64],
        truth: impl Fn(f64, f64) -> Vector3<f64>,
    ) -> PeriodicSums {
        let mut sums = PeriodicSums::new(envelope);
        let whiten = Matrix3::identity() / 1e-6;
        for deg in degrees {
            for k in 0..24 {
                let (i, t) = (deg.to_radians(), (15.0 * k as f64).to_radians());
                let first = Attitude {
                    inclination: i,
                    toolface: t,
                }
                .gravity();
                sums.add_station(&station(i, t, &first, &truth(i, t), &whiten, true));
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
        let p = sums
            .reduced(&series_terms(0, &[]))
            .and_then(|r| r.solve(counts))
            .expect("determined");
        for (deg, tdeg) in [(7.0f64, 33.0f64), (50.0, 200.0)] {
            let (i, t) = (deg.to_radians(), tdeg.to_radians());
            let got = p.correction_at(
                false,
                &Vector3::zeros(),
                i.sin_cos().swap(),
                t.sin_cos().swap(),
            );
            assert!((got - truth(i, t)).norm() < 1e-9, "{deg} {tdeg}: {got:?}");
        }
        // Nothing of these was in the linear correction.
        assert!(p.across.iter().all(|d| d.abs() < 1e-12), "{:?}", p.across);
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
            sums.reduced(&series_terms(0, &[]))
                .and_then(|r| r.solve(counts))
                .expect("determined")
        };
        let worst = |p: &Solution| {
            [1.0f64, 7.0, 45.0, 75.0]
                .iter()
                .map(|deg| {
                    let (i, t) = (deg.to_radians(), 0.3f64);
                    let got = p.correction_at(
                        false,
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
    fn harmonics_a_linear_fit_took_half_of_are_recovered_whole() {
        // x cos 2T + y sin 2T, 3 µg, constant in I: on uneven weights a
        // linear correction's bias takes its tangential half.
        let truth = |t: f64| Vector3::new(3e-6 * (2.0 * t).cos(), 3e-6 * (2.0 * t).sin(), 0.0);
        let harmonics = 1;
        let terms = CORRECTION_TERMS * (1 + 2 * harmonics);
        let design = |i: f64, g: &Vector3<f64>| {
            let basis = series::basis(i, harmonics);
            let psi = tumble::correction_design(g);
            DMatrix::from_fn(3, terms, |r, c| {
                psi[(r, c / basis.len())] * basis[c % basis.len()]
            })
        };
        let mut stations = Vec::new();
        for deg in [1.8f64, 3.0, 4.8, 10.0, 30.0, 60.0] {
            let i = deg.to_radians();
            for k in 0..72 {
                let t = (5.0 * k as f64).to_radians();
                let g = Attitude {
                    inclination: i,
                    toolface: t,
                }
                .gravity();
                stations.push((i, t, g, uneven_whitening(i, t)));
            }
        }
        // The series across inclination fitted first, by the same weights.
        let (mut own, mut right) = (DMatrix::zeros(terms, terms), DVector::zeros(terms));
        for (i, t, g, w) in &stations {
            let a = w * design(*i, g);
            own += a.transpose() * &a;
            right += a.transpose() * (w * truth(*t));
        }
        let fitted = own.cholesky().unwrap().solve(&right);
        let (mut sums, mut sequential) = (PeriodicSums::default(), PeriodicSums::default());
        let mut left = Vec::new();
        for (i, t, g, w) in stations {
            let target = truth(t) - design(i, &g) * &fitted;
            let target = Vector3::new(target[0], target[1], target[2]);
            sums.add_station(&station(i, t, &g, &target, &w, true));
            sequential.add_station(&station(i, t, &g, &target, &w, false));
            left.push((i, t, g, target));
        }
        let counts = Counts {
            two: Some(0),
            three: None,
            axial: true,
        };
        let amplitude = |p: &[[f64; MAX_TERMS]; SERIES]| (p[0][0] + p[COMPONENTS + 1][0]) / 2.0;
        let fitted: Vec<f64> = fitted.iter().copied().collect();
        let joint = sums
            .reduced(&series_terms(harmonics, &fitted))
            .and_then(|r| r.solve(counts))
            .expect("determined");
        let alone = sequential
            .reduced(&[])
            .and_then(|r| r.solve(counts))
            .expect("determined");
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
        // With the series moved back, the stations' whole pattern is
        // taken out.
        for (i, t, g, target) in left {
            let got = joint.correction_at(true, &g, i.sin_cos().swap(), t.sin_cos().swap());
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
