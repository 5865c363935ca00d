//! The stand's shared errors, fitted where the stand declares them: a tilt
//! offset common to every station at one commanded inclination, and a 1T
//! wobble of the tool-face axis that tilts the tool by `w_c cos T - w_s
//! sin T` (T the stand's tool face). Each puts every reference it touches
//! off along the inclination in a pattern the stations share.
//!
//! To first order the wobble reads as a sensor error of gravity: a constant
//! cross-axis term, which any linear correction takes, and a transverse 2T
//! whose size follows cos I (`tests/exact_reference.rs`); an offset reads
//! as that inclination's own radial scale and axial bias. What tells them
//! from the sensor: a sensor's linear correction changes smoothly with
//! inclination, not from one commanded inclination to the next, and its
//! tool-face terms do not follow cos I. A rotating part or a case
//! asymmetry gives them a constant size, and an error that is a smooth
//! function of gravity gives its 2T and 3T the factors sin² I and sin³ I
//! (the harmonics' two envelopes, `periodic`). So the shared errors are
//! fitted jointly with a linear correction whose nine numbers are free
//! series in I (`series::basis`) and with 2T and 3T terms on every axis of
//! each of those two shapes; for the wobble, the plan's rotations past
//! 90°, where cos I turns negative, and its stations at vertical, where a
//! function of gravity has no 2T at all, are what separate it. Of the
//! offsets only the part no series of that many harmonics makes is fitted
//! (`rough_offsets`): sin I times a smooth function of I is what a
//! sensor's radial scale and axial bias changing with inclination make,
//! which the series takes, so that part keeps its declared spread. The
//! series have as many harmonics as the stations need
//! (`smoothest_harmonics`, a χ² test): the fewer, the more of the offsets
//! is told from the sensor; and their harmonic terms take the evidence
//! prior of the stations (`with_relevance`), so that those the sensor does
//! not need do not share the stand's errors. Each error takes its declared
//! spread as its prior. A sensor whose 2T does follow cos I would be read
//! as wobble.

use crate::core::attitude::Attitude;
use crate::core::record::{OffsetRecord, SharedErrorsRecord};
use crate::core::{periodic, series, stations, tumble};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn, Matrix3, Vector3};
use std::collections::BTreeMap;

/// Per axis: cos 2T, sin 2T, cos 3T, sin 3T, each of constant size and
/// times sinⁿ I.
const TOOLFACE: usize = 3 * periodic::COMPONENTS * 2;

/// Where each group of unknowns starts, for series of `harmonics` in I:
/// the nine numbers' series, the tool-face terms, the wobble's two
/// components, then the rough offsets.
#[derive(Debug, Clone, Copy)]
struct Columns {
    harmonics: usize,
    /// Terms of one series.
    terms: usize,
    /// The first tool-face column (the series' columns come before).
    toolface: usize,
    wobble: usize,
    offsets: usize,
}

impl Columns {
    fn new(harmonics: usize) -> Self {
        let terms = 1 + 2 * harmonics;
        let toolface = periodic::CORRECTION_TERMS * terms;
        let wobble = toolface + TOOLFACE;
        Self {
            harmonics,
            terms,
            toolface,
            wobble,
            offsets: wobble + 2,
        }
    }
}

/// Within this of vertical a station's tool face is the stand's alone: its
/// gravity has no transverse direction a sensor's 2T could follow.
pub const VERTICAL_DEG: f64 = 0.5;

/// One station as the fit takes it.
pub struct SharedStation<'a> {
    /// The stand's reading.
    pub reference: &'a Attitude,
    /// The station's mean after EF+PF.
    pub corrected: &'a Vector3<f64>,
    pub whiten: &'a Matrix3<f64>,
}

/// The declared spread of the shared errors (rad, 1σ): of one offset and
/// of each wobble component. A zero leaves that error out of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SharedPrior {
    pub offset: f64,
    pub wobble: f64,
}

/// The fitted shared errors (rad) and their 1σ after the fit.
#[derive(Debug, Clone, PartialEq)]
pub struct SharedFit {
    /// `w_c`, `w_s`.
    pub wobble: [f64; 2],
    /// 1σ of one wobble component (the mean of the two variances).
    pub wobble_sigma: f64,
    /// By commanded inclination (`stations::angle_key`): the offset and its 1σ.
    pub offsets: BTreeMap<i64, (f64, f64)>,
    pub stations: usize,
    /// RMS of the stations' whitened residuals: about 1 where the model
    /// (the sensor's shapes and the shared errors) fits the stations.
    pub whitened_rms: f64,
    /// The residuals' degrees of freedom.
    pub residual_dof: usize,
    /// Harmonics in I of the sensor's series the offsets were told from.
    pub harmonics: usize,
    /// Each count of harmonics, 1 to the most, against the most
    /// (`smoothest_harmonics`).
    pub harmonic_scores: Vec<HarmonicScore>,
}

impl SharedFit {
    /// Whether the stations fit the model: the whitened RMS within four
    /// standard errors of 1 (`1/√(2 dof)` each). A sensor error of a shape
    /// the model does not know, or references worse than declared, would
    /// otherwise go into the shared errors (probe: a series one harmonic
    /// short put family (b)'s drift there, 2.4 times the floor, at a
    /// whitened RMS of 1.11 where fitting models give 0.97-1.01).
    pub fn fits(&self) -> bool {
        self.whitened_rms <= 1.0 + 4.0 / (2.0 * self.residual_dof as f64).sqrt()
    }

    /// The tilt (rad, along the inclination) the shared errors give the
    /// tool at a station the stand reads as `reference`.
    pub fn tilt_at(&self, reference: &Attitude) -> f64 {
        let (s, c) = reference.toolface.sin_cos();
        let offset = self
            .offsets
            .get(&stations::angle_key(reference.inclination))
            .map_or(0.0, |o| o.0);
        offset + self.wobble[0] * c - self.wobble[1] * s
    }

    /// `reference`'s gravity tilted by the shared errors: where the tool was.
    pub fn corrected_reference(&self, reference: &Attitude) -> Vector3<f64> {
        let (along_i, _) = reference.tangents();
        reference.gravity() + along_i * self.tilt_at(reference)
    }

    /// As the calibration file keeps it, in degrees.
    pub fn record(&self) -> SharedErrorsRecord {
        let deg = f64::to_degrees;
        SharedErrorsRecord {
            stations: self.stations,
            wobble_deg: self.wobble.map(deg),
            wobble_sigma_deg: deg(self.wobble_sigma),
            offsets: self
                .offsets
                .iter()
                .map(|(&key, &(offset, sigma))| OffsetRecord {
                    inclination_deg: key as f64 * stations::SAME_ANGLE_DEG,
                    offset_deg: deg(offset),
                    sigma_deg: deg(sigma),
                })
                .collect(),
        }
    }
}

/// One row of a station's design: its nonzero columns and values.
type SparseRow = Vec<(usize, f64)>;

/// The sensor's and the wobble's columns of one station, row by row (each
/// row holds about 30 of the unknowns, so the normal equations are summed
/// from these rather than from a dense product).
fn design(s: &SharedStation, prior: SharedPrior, columns: Columns) -> [SparseRow; 3] {
    let mut rows: [SparseRow; 3] = Default::default();
    let g = s.corrected;
    let norm = g.norm();
    let (cos_i, sin_i) = (-g.z / norm, g.x.hypot(g.y) / norm);
    let mut basis = [0.0; series::MAX_TERMS];
    let basis = &mut basis[..columns.terms];
    series::basis_into(cos_i, sin_i, columns.harmonics, basis);
    let linear = tumble::correction_design(g);
    for (row, out) in rows.iter_mut().enumerate() {
        for q in 0..periodic::CORRECTION_TERMS {
            let d = linear[(row, q)];
            if d != 0.0 {
                out.extend(
                    basis
                        .iter()
                        .enumerate()
                        .map(|(j, b)| (q * columns.terms + j, d * b)),
                );
            }
        }
    }
    let stand_inclination = s.reference.inclination.to_degrees();
    let toolface = periodic::toolface_of(g)
        .filter(|_| (VERTICAL_DEG..180.0 - VERTICAL_DEG).contains(&stand_inclination));
    if let Some((cos_t, sin_t)) = toolface {
        let h = periodic::toolface_harmonics(cos_t, sin_t);
        let vanishing = periodic::Envelope::Vanishing.factors(sin_i);
        for (axis, out) in rows.iter_mut().enumerate() {
            for (c, hc) in h.iter().enumerate() {
                let column = columns.toolface + (axis * periodic::COMPONENTS + c) * 2;
                out.push((column, *hc));
                out.push((column + 1, hc * vanishing[c]));
            }
        }
    }
    // reference - corrected = correction - tilt ∂G/∂I: the tilt's columns.
    if prior.wobble > 0.0 {
        let (along_i, _) = s.reference.tangents();
        let (st, ct) = s.reference.toolface.sin_cos();
        for (row, out) in rows.iter_mut().enumerate() {
            out.push((columns.wobble, -ct * along_i[row]));
            out.push((columns.wobble + 1, st * along_i[row]));
        }
    }
    rows
}

/// The shared errors of `stations`, each whitened by its covariance, with
/// the declared spread as their prior, beside a sensor's series of the
/// harmonics in I the stations need (`smoothest_harmonics`); `None` where
/// nothing is declared, the equations are singular or there are too few
/// stations.
pub fn fit<'a>(
    stations: impl IntoIterator<Item = SharedStation<'a>>,
    prior: SharedPrior,
) -> Option<SharedFit> {
    let (stations, keys) = prepared(stations, prior)?;
    let sums = Sums::new(&stations, &keys, prior);
    let (harmonics, scores) = smoothest_harmonics(&sums, prior)?;
    let mut fit = solve(&sums, &keys, prior, harmonics)?;
    fit.harmonic_scores = scores;
    Some(fit)
}

/// `fit` with the sensor's series of `harmonics` in I (1 to the series'
/// most) rather than the count the stations need.
pub fn fit_with_harmonics<'a>(
    stations: impl IntoIterator<Item = SharedStation<'a>>,
    prior: SharedPrior,
    harmonics: usize,
) -> Option<SharedFit> {
    if !(1..=series::MAX_HARMONICS).contains(&harmonics) {
        return None;
    }
    let (stations, keys) = prepared(stations, prior)?;
    solve(&Sums::new(&stations, &keys, prior), &keys, prior, harmonics)
}

/// The stations, and the index of each commanded inclination's offset
/// (none where no offset is declared); `None` where the prior is not one.
fn prepared<'a>(
    stations: impl IntoIterator<Item = SharedStation<'a>>,
    prior: SharedPrior,
) -> Option<(Vec<SharedStation<'a>>, BTreeMap<i64, usize>)> {
    let valid = |s: f64| s.is_finite() && s >= 0.0;
    if !(valid(prior.offset) && valid(prior.wobble)) || prior.offset + prior.wobble <= 0.0 {
        return None;
    }
    let stations: Vec<SharedStation> = stations.into_iter().collect();
    let mut keys: BTreeMap<i64, usize> = BTreeMap::new();
    if prior.offset > 0.0 {
        for s in &stations {
            let next = keys.len();
            keys.entry(stations::angle_key(s.reference.inclination))
                .or_insert(next);
        }
    }
    Some((stations, keys))
}

/// How many harmonics in I the sensor's series need: the fewest, from 1
/// to the series' most, whose fit (the sensor and the wobble, without the
/// offsets) the most do not beat by more than chance: its whitened
/// residual squares less the most's within the 99.9% point of χ² with
/// the unknowns the most add (`chi_square_999`: 42.4 for a harmonic's 18,
/// the exact 42.3).
/// A smooth run of offsets is what the series' higher harmonics take as
/// well, so the fewer the sensor needs, the more of the offsets the fit
/// can tell from it. Too few is the dear side: a drift the series cannot
/// follow then goes into the offsets and the references (hostile pass:
/// a 40 µg third harmonic of I that BIC took for chance, 1.33-1.42 times
/// the floor at 20-45°), hence a test rather than BIC. Without the
/// offsets in the choice, a loosely declared offset spread cannot make a
/// sensor's own drift look smoother than it is. With the choice, for each
/// count: its squares less the most's (infinite where the stations cannot
/// carry the count; over the most's whitened residual variance where that
/// is below 1: hostile pass, the stand declared at 0.003° where it was
/// 0.001° took a drift's excess from 127 to 49); `None` where they carry
/// none.
fn smoothest_harmonics(sums: &Sums, prior: SharedPrior) -> Option<(usize, Vec<HarmonicScore>)> {
    let no_offsets = DMatrix::zeros(sums.keys, 0);
    let fitted: Vec<Option<(f64, usize)>> = (1..=series::MAX_HARMONICS)
        .map(|harmonics| {
            least_squares(sums, harmonics, &no_offsets, prior).map(|l| (l.squares, l.unknowns))
        })
        .collect();
    // Against the most that the stations carry.
    let (top, (top_squares, top_unknowns)) = fitted
        .iter()
        .enumerate()
        .rev()
        .find_map(|(h, f)| f.map(|f| (h, f)))?;
    // Where the stations scatter less than their declared covariance (a
    // stand declared worse than it is), the excess is taken in units of
    // the scatter found, as an F test would; never the other way, which
    // would make the dear side likelier.
    let scatter = (top_squares / (sums.rows - top_unknowns) as f64).clamp(1e-6, 1.0);
    let scores: Vec<HarmonicScore> = fitted
        .iter()
        .map(|f| match f {
            Some((squares, unknowns)) => {
                let added = top_unknowns - unknowns;
                HarmonicScore {
                    excess: (squares - top_squares) / scatter,
                    bound: if added == 0 {
                        0.0
                    } else {
                        chi_square_999(added)
                    },
                }
            }
            None => HarmonicScore {
                excess: f64::INFINITY,
                bound: 0.0,
            },
        })
        .collect();
    let chosen = (0..=top).find(|&h| scores[h].excess <= scores[h].bound)?;
    Some((chosen + 1, scores))
}

/// One harmonic count's fit against the most the stations carry: its
/// whitened residual squares less the most's, and the 99.9% point of χ²
/// with the unknowns the most add (0 for the most itself).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HarmonicScore {
    pub excess: f64,
    pub bound: f64,
}

/// The 99.9% point of χ² with `dof` degrees of freedom (Wilson-Hilferty:
/// within 1% from 10 degrees of freedom).
fn chi_square_999(dof: usize) -> f64 {
    let k = dof as f64;
    let z = 3.090_232;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The sums of every station's whitened normal equations, taken once for
/// the series' most harmonics and one offset column per commanded
/// inclination: a fit of fewer harmonics takes their sub-block (each
/// series' basis is a prefix), and the rough offsets `Z` of each count
/// are `Zᵀ N Z` of the offsets' block.
struct Sums {
    normal: DMatrix<f64>,
    right: DVector<f64>,
    target_squared: f64,
    /// Rows of the design: three per station.
    rows: usize,
    stations: usize,
    /// Commanded inclinations with an offset column.
    keys: usize,
}

impl Sums {
    fn new(stations: &[SharedStation], keys: &BTreeMap<i64, usize>, prior: SharedPrior) -> Self {
        let each_key = DMatrix::identity(keys.len(), keys.len());
        let most = Columns::new(series::MAX_HARMONICS);
        let (normal, right, target_squared) =
            normal_equations(stations, keys, &each_key, prior, most);
        Self {
            normal,
            right,
            target_squared,
            rows: 3 * stations.len(),
            stations: stations.len(),
            keys: keys.len(),
        }
    }

    /// The normal equations of the sensor's series of `harmonics` with the
    /// tool-face terms and the wobble, then the rough offsets `Z`: the
    /// sensor's sub-block, and `Zᵀ N Z` of the offsets' block.
    fn reduced(&self, harmonics: usize, rough: &DMatrix<f64>) -> (DMatrix<f64>, DVector<f64>) {
        let sensor = sensor_columns(harmonics);
        let most = Columns::new(series::MAX_HARMONICS);
        let each_key: Vec<usize> = (most.offsets..most.offsets + self.keys).collect();
        let (n, r) = (sensor.len(), rough.ncols());
        let mut normal = DMatrix::zeros(n + r, n + r);
        let cross = self.normal.select_rows(&sensor).select_columns(&each_key) * rough;
        normal
            .view_mut((0, 0), (n, n))
            .copy_from(&self.normal.select_rows(&sensor).select_columns(&sensor));
        normal.view_mut((0, n), (n, r)).copy_from(&cross);
        normal
            .view_mut((n, 0), (r, n))
            .copy_from(&cross.transpose());
        let offsets_block = self.normal.select_rows(&each_key).select_columns(&each_key);
        normal
            .view_mut((n, n), (r, r))
            .copy_from(&(rough.transpose() * offsets_block * rough));
        let mut right = DVector::zeros(n + r);
        right
            .rows_mut(0, n)
            .copy_from(&self.right.select_rows(&sensor));
        right
            .rows_mut(n, r)
            .copy_from(&(rough.transpose() * self.right.select_rows(&each_key)));
        (normal, right)
    }

    /// A vanishing ridge for terms no station determines (a series term
    /// where no station is), rather than a failed factorisation; from the
    /// data alone, so that a tight prior does not make it large.
    fn ridge(&self) -> f64 {
        self.normal.diagonal().max() * 1e-14
    }
}

/// The columns, in the sums' order, of the sensor's series of `harmonics`
/// and of the tool-face terms and the wobble: in the order of
/// `Columns::new(harmonics)`.
fn sensor_columns(harmonics: usize) -> Vec<usize> {
    let most = Columns::new(series::MAX_HARMONICS);
    (0..most.offsets)
        .filter(|&c| c >= most.toolface || c % most.terms < 1 + 2 * harmonics)
        .collect()
}

/// One count's least squares from the sums: the sensor's series of
/// `harmonics`, the tool-face terms, the wobble and the rough offsets
/// `rough`, each shared error with its declared spread as its prior.
struct LeastSquares {
    factor: Cholesky<f64, Dyn>,
    x: DVector<f64>,
    /// Σ of the whitened residuals squared.
    squares: f64,
    unknowns: usize,
}

fn least_squares(
    sums: &Sums,
    harmonics: usize,
    rough: &DMatrix<f64>,
    prior: SharedPrior,
) -> Option<LeastSquares> {
    System::new(sums, harmonics, rough, prior)?.solve(&[])
}

/// The sensor's terms that take an evidence prior: the harmonic terms of
/// the nine series (their constants have none). Not the tool-face terms:
/// shrunk, what they leave of a sensor's 2T went into the wobble (probe:
/// family (c), 40 seeds, seeds missing a bound 16 -> 24 with them, 13
/// without).
fn relevant_columns(columns: Columns) -> impl Iterator<Item = usize> {
    (0..columns.toolface).filter(move |&k| k % columns.terms != 0)
}

/// `system`'s least-squares solution (`fit`) again, each harmonic term of
/// the sensor's series (`columns`) with the evidence prior of these
/// stations (automatic relevance determination, as
/// `series::StationSeries::relevance`): the fixed point `α = γ / μ²`,
/// `γ = 1 - α Σ`, from least squares, for at
/// most `RELEVANCE_STEPS` steps; a term the stations determine less than
/// a thousandth of is held at zero. The terms the sensor does not need
/// then no longer share what the stand's errors did: family (c), 80
/// seeds, seeds missing a bound 41 -> 33.
fn with_relevance(
    sums: &Sums,
    system: &System,
    columns: Columns,
    mut fit: LeastSquares,
) -> Option<LeastSquares> {
    // A pruned term's precision: 1e12 times the data's largest, which
    // holds it at zero without the factorisation meeting 1/0.
    let pruned = sums.normal.diagonal().max() * 1e12;
    let mut precision = vec![0.0; columns.wobble];
    for k in relevant_columns(columns) {
        precision[k] = (1.0 / (fit.x[k] * fit.x[k]).max(f64::MIN_POSITIVE)).min(pruned);
    }
    for _ in 0..RELEVANCE_STEPS {
        fit = system.solve(&precision)?;
        // Σ_kk with N = L Lᵀ.
        let variances = series::inverse_diagonal(fit.factor.l_dirty())?;
        let mut change: f64 = 0.0;
        for k in relevant_columns(columns) {
            if precision[k] >= pruned {
                continue;
            }
            let variance = variances[k];
            let gamma = (1.0 - precision[k] * variance).max(0.0);
            let next = if gamma < 1e-3 {
                pruned
            } else {
                gamma / (fit.x[k] * fit.x[k]).max(f64::MIN_POSITIVE)
            };
            change = change.max((next / precision[k]).ln().abs());
            precision[k] = next.min(pruned);
        }
        if change < 1e-3 {
            break;
        }
    }
    Some(fit)
}

/// Steps of `with_relevance` at most: terms on their way to being pruned
/// move slowly, but the shared errors have settled by then (family (c),
/// 80 seeds: pooled full/exact within 0.001 of 50 steps', the same seeds
/// missing a bound).
const RELEVANCE_STEPS: usize = 10;

/// One count's normal equations from the sums, with the priors' diagonal:
/// a vanishing ridge on the sensor's terms, each shared error's declared
/// precision on its own.
struct System {
    data_normal: DMatrix<f64>,
    right: DVector<f64>,
    diagonal: Vec<f64>,
    target_squared: f64,
}

impl System {
    fn new(
        sums: &Sums,
        harmonics: usize,
        rough: &DMatrix<f64>,
        prior: SharedPrior,
    ) -> Option<Self> {
        let columns = Columns::new(harmonics);
        let unknowns = columns.offsets + rough.ncols();
        if sums.rows <= unknowns {
            return None;
        }
        let (data_normal, right) = sums.reduced(harmonics, rough);
        let precision = |sigma: f64| if sigma > 0.0 { sigma.powi(-2) } else { 1.0 };
        let ridge = sums.ridge();
        let diagonal = (0..unknowns)
            .map(|k| {
                if k < columns.wobble {
                    ridge
                } else if k < columns.offsets {
                    precision(prior.wobble)
                } else {
                    precision(prior.offset)
                }
            })
            .collect();
        Some(Self {
            data_normal,
            right,
            diagonal,
            target_squared: sums.target_squared,
        })
    }

    /// The solution with `extra` precision added to the first unknowns.
    fn solve(&self, extra: &[f64]) -> Option<LeastSquares> {
        let mut normal = self.data_normal.clone();
        for (k, d) in self.diagonal.iter().enumerate() {
            normal[(k, k)] += d + extra.get(k).copied().unwrap_or(0.0);
        }
        let factor = normal.cholesky()?;
        let x = factor.solve(&self.right);
        // Σ |W (t - A x)|² from the sums: tᵀGt - 2 xᵀ Aᵀ G t + xᵀ Aᵀ G A x.
        let squares =
            self.target_squared - 2.0 * x.dot(&self.right) + x.dot(&(&self.data_normal * &x));
        (squares.is_finite() && x.iter().all(|v| v.is_finite())).then_some(LeastSquares {
            factor,
            x,
            squares: squares.max(0.0),
            unknowns: self.diagonal.len(),
        })
    }
}

/// `fit` with series of `harmonics` in I, from the sums.
fn solve(
    sums: &Sums,
    keys: &BTreeMap<i64, usize>,
    prior: SharedPrior,
    harmonics: usize,
) -> Option<SharedFit> {
    let columns = Columns::new(harmonics);
    let rough = rough_offsets(keys, harmonics);
    let system = System::new(sums, harmonics, &rough, prior)?;
    let plain = system.solve(&[])?;
    let residual_dof = sums.rows - plain.unknowns;
    let whitened_rms = (plain.squares / residual_dof as f64).sqrt();
    // Whether the stations fit the model is least squares' to say; the
    // shared errors are estimated beside the series under the evidence
    // prior.
    let LeastSquares { factor, x, .. } = with_relevance(sums, &system, columns, plain)?;
    let inverse = factor.inverse();
    let w = columns.wobble;
    let (wobble, wobble_sigma) = if prior.wobble > 0.0 {
        let variance = (inverse[(w, w)] + inverse[(w + 1, w + 1)]) / 2.0;
        ([x[w], x[w + 1]], variance.max(0.0).sqrt())
    } else {
        ([0.0; 2], 0.0)
    };
    // The offsets `Z u` and their variance: the fit's for the rough part,
    // the prior's for the smooth part it leaves (`I - Z Zᵀ`).
    let r = rough.ncols();
    let u = x.rows(columns.offsets, r);
    let covariance = inverse.view((columns.offsets, columns.offsets), (r, r));
    let values = &rough * u;
    let fitted = &rough * covariance * rough.transpose();
    let kept = &rough * rough.transpose();
    let offsets = keys
        .iter()
        .map(|(&key, &k)| {
            let left = (1.0 - kept[(k, k)]).max(0.0) * prior.offset.powi(2);
            (key, (values[k], (fitted[(k, k)] + left).max(0.0).sqrt()))
        })
        .collect();
    Some(SharedFit {
        wobble,
        wobble_sigma,
        offsets,
        stations: sums.stations,
        whitened_rms,
        residual_dof,
        harmonics: columns.harmonics,
        harmonic_scores: Vec::new(),
    })
}

/// The normal equations of every station, whitened: `Aᵀ Wᵀ W A` and `Aᵀ
/// Wᵀ W t`, summed row pair by row pair of each station's sparse design.
fn normal_equations(
    stations: &[SharedStation],
    keys: &BTreeMap<i64, usize>,
    rough: &DMatrix<f64>,
    prior: SharedPrior,
    columns: Columns,
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let unknowns = columns.offsets + rough.ncols();
    let mut target_squared = 0.0;
    let mut normal: DMatrix<f64> = DMatrix::zeros(unknowns, unknowns);
    let mut right: DVector<f64> = DVector::zeros(unknowns);
    for s in stations {
        let mut rows = design(s, prior, columns);
        if let Some(&k) = keys.get(&stations::angle_key(s.reference.inclination)) {
            let (along_i, _) = s.reference.tangents();
            for (row, out) in rows.iter_mut().enumerate() {
                // The sums take one column per key: the others are zeros,
                // which would add nothing (and cost two thirds of the time).
                for (m, z) in rough.row(k).iter().enumerate() {
                    if *z != 0.0 {
                        out.push((columns.offsets + m, -along_i[row] * z));
                    }
                }
            }
        }
        let gram = s.whiten.transpose() * s.whiten;
        let target = s.reference.gravity() - s.corrected;
        let weighted = gram * target;
        target_squared += target.dot(&weighted);
        for (r, row) in rows.iter().enumerate() {
            for &(c, v) in row {
                right[c] += v * weighted[r];
            }
            for (r2, other) in rows.iter().enumerate() {
                let g = gram[(r, r2)];
                for &(c, v) in row {
                    let gv = g * v;
                    for &(c2, v2) in other {
                        normal[(c, c2)] += gv * v2;
                    }
                }
            }
        }
    }
    (normal, right, target_squared)
}

/// An orthonormal basis (columns) of the offsets that no smooth change of
/// the sensor makes: the complement, over the commanded inclinations, of
/// sin I times the series' basis in I. An offset δ moves gravity by δ
/// along ∂G/∂I, radially δ cos I and axially -δ sin I; a sensor's radial
/// scale `s(I)` makes the radial part only where `s = δ cot I` is smooth,
/// so the offsets a smooth sensor makes are sin I times a smooth function,
/// and vanish at vertical (a run of offsets one way near vertical is the
/// stand's). Those the fit leaves to the series (and their variance to the
/// prior); with a loose declared spread it otherwise took a sensor's
/// smooth error into the references (hostile pass: declared 0.1°, 128
/// times the floor).
fn rough_offsets(keys: &BTreeMap<i64, usize>, harmonics: usize) -> DMatrix<f64> {
    let terms = 1 + 2 * harmonics;
    let n = keys.len();
    if n <= terms {
        return DMatrix::zeros(n, 0);
    }
    let mut smooth = DMatrix::zeros(n, terms);
    for (&key, &k) in keys {
        let inclination = (key as f64 * stations::SAME_ANGLE_DEG).to_radians();
        for (j, b) in series::basis(inclination, harmonics).iter().enumerate() {
            smooth[(k, j)] = inclination.sin() * b;
        }
    }
    // The projector onto the complement, and its eigenvectors of value 1.
    let Some(inverse) = (smooth.transpose() * &smooth).try_inverse() else {
        return DMatrix::zeros(n, 0);
    };
    let projector = DMatrix::identity(n, n) - &smooth * inverse * smooth.transpose();
    let eigen = projector.symmetric_eigen();
    let columns: Vec<usize> = (0..n).filter(|&c| eigen.eigenvalues[c] > 0.5).collect();
    DMatrix::from_fn(n, columns.len(), |r, c| eigen.eigenvectors[(r, columns[c])])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The share of `pattern` (one offset per key) outside the smooth set.
    fn rough_share(keys: &BTreeMap<i64, usize>, pattern: impl Fn(f64) -> f64) -> f64 {
        let z = rough_offsets(keys, 3);
        let v = DVector::from_fn(keys.len(), |k, _| {
            let (&key, _) = keys.iter().find(|(_, i)| **i == k).unwrap();
            pattern((key as f64 * stations::SAME_ANGLE_DEG).to_radians())
        });
        (z.transpose() * &v).norm_squared() / v.norm_squared()
    }

    /// A sensor makes an offset's radial part only as a radial scale
    /// `δ cot I`, so a smooth sensor makes offsets that vanish at vertical:
    /// those stay the series', while a run of offsets one way near vertical
    /// (a stand's) is fitted (probe: family (c) seed 38, offsets of
    /// -0.00025° to -0.00045° from 0° to 10°, which a smooth set without
    /// the sin I took for the sensor's).
    #[test]
    fn offsets_a_smooth_sensor_cannot_make_near_vertical_are_rough() {
        let mut degrees = vec![0.0, 1.8, 3.006, 4.806];
        degrees.extend((1..=18).map(|k| 10.0 * k as f64));
        let keys: BTreeMap<i64, usize> = degrees
            .iter()
            .enumerate()
            .map(|(k, d)| (stations::angle_key(f64::to_radians(*d)), k))
            .collect();
        let sensor = rough_share(&keys, |i| i.sin() * (1.0 + 0.5 * (2.0 * i).cos()));
        assert!(
            sensor < 1e-20,
            "a smooth sensor's offsets: {sensor:e} rough"
        );
        let run = rough_share(&keys, |i| if i < 0.2 { -1.0 } else { 0.0 });
        assert!(run > 0.3, "a run near vertical: {run:.3} rough");
        let constant = rough_share(&keys, |_| 1.0);
        assert!(constant > 0.1, "a constant offset: {constant:.3} rough");
    }

    /// The approximation against tabled 99.9% points of χ².
    #[test]
    fn chi_square_999_is_within_a_percent_of_the_table() {
        for (dof, table) in [(10, 29.588), (18, 42.312), (36, 67.985), (100, 149.449)] {
            let approx = chi_square_999(dof);
            assert!(
                (approx / table - 1.0).abs() < 0.01,
                "{dof}: {approx} against {table}"
            );
        }
    }
}
