//! The calibration pipeline: rows in, a validated calibration out, as a
//! chain of stages, each starting from the one before: EF+PF
//! ([`global_stage`]), the tumble fit per band ([`tumble_stage`]), the series
//! across inclination ([`series_stage`]), the balance cells per band
//! ([`balance_stage`]), and the record that holds them all.

use crate::core::attitude::Attitude;
use crate::core::balance::{self, BalanceVariant, CellError, Residual, quadrant_of};
use crate::core::calibration::{
    BEYOND_RAMP_DEG, Calibration, InvalidRecord, Stage, TumbleSeries, candidate_of,
};
use crate::core::efpf::{self, EfPfError, EllipsoidReport, Global, PlaneReport};
use crate::core::lm::Termination;
use crate::core::periodic;
use crate::core::record::{
    self, BandRecord, BandTumbleRecord, BeyondRecord, CalibrationRecord, CellRecord, GlobalRecord,
    PeriodicRecord, QuadrantRecord, StageRms, Statistics, TumbleRecord,
};
use crate::core::record::{HeldOutScore, SharedErrorsRecord, ValidationRecord, candidate};
use crate::core::series;
use crate::core::stand_errors::{self, SharedPrior, SharedStation};
use crate::core::stations::{self, FitRow, StandAccuracy, Station, Tumble};
use crate::core::tumble::{self, Correction, TumbleFit};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use thiserror::Error;

/// The F ratio a band's balance cells must reach to be used: about the
/// 0.1% point of F(36, 180), so noise alone passes about once in a thousand.
pub const BALANCE_SIGNIFICANCE: f64 = 2.0;

pub use crate::core::balance::DEFAULT_BALANCE_VARIANT;

#[derive(Debug, Error)]
pub enum FitError {
    #[error("no rows to fit")]
    NoRows,
    #[error("fit row {row}: {source}")]
    Implausible {
        row: usize,
        source: stations::Implausible,
    },
    #[error(transparent)]
    Global(#[from] EfPfError),
    #[error("the fitted calibration failed validation: {0}")]
    Invalid(#[from] InvalidRecord),
    #[error(
        "the per-sample noise from the stations' spread (spread_x..z) is {0:e} g, outside (0, 0.01] g: the spreads are implausible"
    )]
    SampleNoise(f64),
}

/// What the caller supplies that the math cannot know.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// Creation time, RFC 3339.
    pub created: String,
    pub tool_serial: Option<String>,
    /// How well the stand's references are known.
    pub stand_accuracy: StandAccuracy,
    /// The noise of one raw sample (g) where the rows are means of many (a
    /// recorder's journal keeps the raw spread beside them): what the live
    /// sigmas need. `None`: the rows are raw samples, and their pooled
    /// spread within stations is it.
    pub sample_noise_g: Option<f64>,
    /// Whether to fit the tool-face harmonics across inclination (stage
    /// 3b). Off for a stand whose tool-face axis wobbles: near vertical a
    /// wobble and a sensor's `x cos 2T + y sin 2T` leave the same pattern,
    /// and the harmonics would correct the sensor for the stand's error.
    pub toolface_harmonics: bool,
    /// The harmonics' envelope towards vertical; `None`: both are tried and
    /// held-out blocks choose (`periodic::Envelope`).
    pub toolface_envelope: Option<periodic::Envelope>,
    /// Whether the tool axis (z) carries harmonics too; `None`: every
    /// candidate is tried both ways, and held-out blocks choose.
    pub toolface_axial: Option<bool>,
    /// Whether each harmonic term of the series across inclination has a
    /// prior set by the stations' evidence (`StationSeries::relevance`);
    /// off: plain generalised least squares, for comparison.
    pub series_relevance: bool,
    /// Whether a station whose reference disagrees with the calibration of
    /// all the others far beyond the stated accuracy (`slipped_stations`)
    /// is left out and the fit run again without it; off, for comparison.
    pub leave_out_slipped: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            created: String::new(),
            tool_serial: None,
            stand_accuracy: StandAccuracy::from_degrees(StandAccuracy::DEFAULT_DEG),
            sample_noise_g: None,
            toolface_harmonics: true,
            toolface_envelope: None,
            toolface_axial: None,
            series_relevance: true,
            leave_out_slipped: true,
        }
    }
}

/// A held-out score (residual² over its stated variance, about 1 when the
/// stated errors are all) beyond which a band's references are suspect.
pub const IMPLAUSIBLE_HELD_OUT_SCORE: f64 = 100.0;

/// Tool-face blocks a band's stations are held out by, in turn: 30° each,
/// so that a held-out station's neighbours are held out with it. (60°
/// blocks took two thirds of a quadrant away from its balance cell, which
/// then failed on what it had to extrapolate to, however real the term.)
pub const FOLDS: usize = record::VALIDATION_FOLDS;

fn fold_of(toolface: f64) -> usize {
    let block = std::f64::consts::TAU / FOLDS as f64;
    (toolface.rem_euclid(std::f64::consts::TAU) / block) as usize % FOLDS
}

fn rows_of(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    (sum / n.max(1) as f64).sqrt()
}

/// cos I and sin I of `g` as the live path takes them.
fn inclination_of(g: &Vector3<f64>) -> (f64, f64) {
    let n = g.norm();
    (-g.z / n, g.x.hypot(g.y) / n)
}

fn tumble_at(series: &TumbleSeries, g: &Vector3<f64>) -> Correction {
    let (cos_i, sin_i) = inclination_of(g);
    series.at(cos_i, sin_i)
}

/// Stage 1, EF+PF: the reference-free global calibration of the stations.
pub struct GlobalStage {
    pub stations: Vec<Station>,
    pub global: Global,
    pub ellipsoid: EllipsoidReport,
    pub planes: Vec<PlaneReport>,
    /// Per-sample noise (g).
    pub noise: f64,
    /// Each station's mean after EF+PF, and its reference gravity.
    pub corrected: Vec<Vector3<f64>>,
    pub references: Vec<Vector3<f64>>,
    /// Per station `W` with `Wᵀ W` the inverse of its covariance
    /// (`StandAccuracy::covariance`), and the variances of its residual
    /// along the inclination and the tool-face directions.
    pub whiten: Vec<Matrix3<f64>>,
    pub tangential_variances: Vec<(f64, f64)>,
    /// Each station's tool-face harmonic correction, as the live path
    /// adds it to the tumble's (zero until `periodic_stage` keeps one).
    pub periodic: Vec<Vector3<f64>>,
    /// The kept harmonics fitted without each tool-face block in turn
    /// (empty while none are kept): what a held-out score of a later stage
    /// takes instead of `periodic`.
    pub periodic_folds: Vec<periodic::Solution>,
    /// The stand's tilt offsets were fitted and taken out of the references
    /// (`fit_shared_errors`): what is left of each is common to the
    /// stations of its inclination, and so to every held-out block of a band.
    pub references_share_offsets: bool,
    pub notes: Vec<String>,
}

impl GlobalStage {
    /// Whether station `i`'s references are declared better than EF+PF's
    /// direction: only then can a held-out score weigh what they say.
    fn validates(&self, i: usize) -> bool {
        let geometry = tumble::GEOMETRY_SIGMA.powi(2);
        let (vi, vt) = self.tangential_variances[i];
        vi < geometry && vt < geometry
    }

    /// `a · b` of station `i` along the inclination and the tool-face
    /// directions, each over its stated variance.
    fn tangential_dot(&self, i: usize, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        let (e_i, e_t) = self.stations[i].reference.tangents();
        let (vi, vt) = self.tangential_variances[i];
        e_i.dot(a) * e_i.dot(b) / vi + e_t.dot(a) * e_t.dot(b) / vt
    }

    /// One station's residual `predicted - G_ref` along the inclination and
    /// tool-face directions, each over its stated variance, averaged; and
    /// each square less that variance (g²).
    fn held_out(&self, i: usize, predicted: &Vector3<f64>) -> HeldOutSums {
        let (e_i, e_t) = self.stations[i].reference.tangents();
        let r = predicted - self.references[i];
        let (along_i, along_t) = (e_i.dot(&r), e_t.dot(&r));
        let (vi, vt) = self.tangential_variances[i];
        HeldOutSums {
            score: (along_i * along_i / vi + along_t * along_t / vt) / 2.0,
            excess: [along_i * along_i - vi, along_t * along_t - vt],
            // r² of a residual of variance v scatters by 2v²: what the
            // stated errors alone would put into the excess.
            excess_variance: [2.0 * vi * vi, 2.0 * vt * vt],
            stations: 1,
        }
    }
}

pub fn global_stage(rows: &[FitRow], stand: StandAccuracy) -> Result<GlobalStage, FitError> {
    let mut notes = Vec::new();
    let stations = stations::group_stations(rows);
    let sets = stations::rotation_sets(&stations);
    let (global, ellipsoid, planes) = efpf::fit_global(&stations, &sets)?;
    let noise = match stations::pooled_noise(&stations) {
        Some(n) if n > 0.0 => n,
        _ => {
            notes
                .push("no station has two samples: noise taken from the ellipsoid residual".into());
            ellipsoid.radius_rms_g.max(1e-9)
        }
    };
    for (set, plane) in sets.iter().zip(&planes) {
        let off = set.stations.len() - plane.stations;
        if off > 0 {
            notes.push(format!(
                "rotation set about {} at level {:.4}: {off} of its {} stations read more than \
                 {} g off its plane and were left out of it (references that put them on the \
                 circle where the stand was not)",
                plane.axis,
                plane.level,
                set.stations.len(),
                efpf::OFF_PLANE_G
            ));
        }
    }
    if let Some(note) = visits_note(rows, &stations) {
        notes.push(note);
    }
    let noisy = stations::noisy_stations(&stations);
    if let Some(&first) = noisy.first() {
        let s = &stations[first];
        notes.push(format!(
            "{} station(s) scatter more than {} times the median station's variance and are left \
             out of the pooled noise (the first at I {:.3}° T {:.3}°, 1σ {:.3e} g a sample): a \
             glitched sample, which moves its station's mean too",
            noisy.len(),
            stations::NOISY_STATION_VARIANCE,
            s.reference.inclination.to_degrees(),
            s.reference.toolface.to_degrees(),
            (s.spread_g.norm_squared() / 3.0).sqrt()
        ));
    }
    for (deg, faces) in stations::short_tumbles(&stations) {
        notes.push(format!(
            "inclination {deg:.3}°: {faces} tool faces, a tumble needs {}: no band there",
            stations::MIN_TUMBLE_TOOLFACES
        ));
    }
    let corrected = stations.iter().map(|s| global.apply(&s.mean_g)).collect();
    let references = stations.iter().map(|s| s.reference.gravity()).collect();
    let (whiten, tangential_variances) = stations
        .iter()
        .map(|s| {
            let c = stand.covariance(&s.reference, s.count, noise);
            let (e_i, e_t) = s.reference.tangents();
            (
                stations::whitening(&c).unwrap_or_else(|| Matrix3::identity() / noise),
                (
                    (e_i.transpose() * c * e_i)[0],
                    (e_t.transpose() * c * e_t)[0],
                ),
            )
        })
        .unzip();
    Ok(GlobalStage {
        periodic: vec![Vector3::zeros(); stations.len()],
        periodic_folds: Vec::new(),
        references_share_offsets: false,
        stations,
        global,
        ellipsoid,
        planes,
        noise,
        corrected,
        references,
        whiten,
        tangential_variances,
        notes,
    })
}

/// One band after the tumble stage.
#[derive(Debug, Clone)]
pub struct BandFit {
    pub tumble: Tumble,
    /// Stations per tool-face quadrant.
    pub quadrants: [usize; 4],
    /// Absent where the band cannot support the stage; see `notes`.
    pub fit: Option<TumbleFit>,
    /// The held-out comparison with EF+PF; the tumble is used only where
    /// it validated better.
    pub validation: Option<TumbleValidation>,
    pub notes: Vec<String>,
    /// Its correction was no residual correction (`BandError::Implausible`):
    /// its stations stay out of the fits across bands.
    pub suspect: bool,
}

impl BandFit {
    /// The correction the live path uses at this band: the band's own where
    /// it validated, none (EF+PF) where it did not.
    fn used_correction(&self) -> Option<Correction> {
        let fit = self.fit.as_ref()?;
        Some(match &self.validation {
            Some(v) if !v.kept => Correction::NONE,
            _ => fit.correction,
        })
    }
}

/// EF+PF against the tumble on held-out tool-face blocks.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TumbleValidation {
    /// Each tool-face block that held stations, with the tumble fitted
    /// without it; empty where the band could not be validated.
    pub folds: Vec<(usize, Correction)>,
    /// Held-out sums of EF+PF and of the fold tumbles.
    pub efpf: HeldOutSums,
    pub tumble: HeldOutSums,
    pub kept: bool,
    /// The band's fit blended with the series across inclination, as the
    /// live path uses it; absent where the band keeps its own fit.
    pub blend: Option<Blend>,
}

/// One candidate's held-out sums: score, excess g² along inclination and
/// tool face (with the variance the stated errors give it), and the
/// stations they are summed over.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HeldOutSums {
    pub score: f64,
    pub excess: [f64; 2],
    pub excess_variance: [f64; 2],
    pub stations: usize,
}

impl std::ops::AddAssign for HeldOutSums {
    fn add_assign(&mut self, other: Self) {
        self.score += other.score;
        for k in 0..2 {
            self.excess[k] += other.excess[k];
            self.excess_variance[k] += other.excess_variance[k];
        }
        self.stations += other.stations;
    }
}

impl HeldOutSums {
    /// The error beyond the stated ones, g² along inclination and tool
    /// face. Where the stand's error dominates, the excess scatters by as
    /// much as the noise of one sample: it is taken less one standard
    /// error, so that scatter alone is not reported as an error of ours
    /// (and a live sigma not inflated by it).
    pub fn calibration_variance(&self) -> [f64; 2] {
        let n = self.stations.max(1) as f64;
        std::array::from_fn(|k| ((self.excess[k] - self.excess_variance[k].sqrt()) / n).max(0.0))
    }

    /// The file's record of these sums: the mean score, and the error
    /// beyond the stated ones as 1σ along inclination and tool face.
    fn record(&self, candidate: &str) -> HeldOutScore {
        HeldOutScore {
            candidate: candidate.into(),
            score: self.score / self.stations.max(1) as f64,
            stations: self.stations,
            sigma_g: Some(self.calibration_variance().map(f64::sqrt)),
        }
    }
}

/// What the stations' visits did to the noise, where it matters: readings
/// the stand came back to (their spread taken within each visit), or rows
/// out of station order, where a reading's rows are one sample set.
fn visits_note(rows: &[FitRow], stations: &[stations::Station]) -> Option<String> {
    if !stations::in_station_order(rows) {
        return (rows.len() > 2 * stations.len()).then(|| {
            "rows out of station order (fewer than half follow a row of their own reading): \
             each reading's rows are one sample set, so a position the stand came back to \
             adds the difference of its positionings to the noise"
                .into()
        });
    }
    let again: Vec<&stations::Station> = stations.iter().filter(|s| s.visits > 1).collect();
    let first = again.first()?;
    Some(format!(
        "{} stations read again after the stand had moved away (the first {:.3}°/{:.3}°, {} \
         visits): each positioned anew, their noise is taken within each visit",
        again.len(),
        first.reference.inclination.to_degrees(),
        first.reference.toolface.to_degrees(),
        first.visits
    ))
}

/// The band's stations other than fold `k`, and fold `k`'s.
fn split(g: &GlobalStage, t: &Tumble, k: usize) -> (Vec<usize>, Vec<usize>) {
    t.stations
        .iter()
        .partition(|&&i| fold_of(g.stations[i].reference.toolface) != k)
}

/// Stations per tool-face quadrant.
fn quadrant_counts(g: &GlobalStage, stations: &[usize]) -> [usize; 4] {
    let mut quadrants = [0usize; 4];
    for &i in stations {
        quadrants[quadrant_of(g.stations[i].reference.toolface.to_degrees())] += 1;
    }
    quadrants
}

/// The tumble correction of `stations` by weighted least squares.
fn weighted_tumble(g: &GlobalStage, stations: &[usize]) -> Option<Correction> {
    let pick = |v: &[Vector3<f64>]| stations.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let whiten: Vec<_> = stations.iter().map(|&i| g.whiten[i]).collect();
    tumble::weighted_correction(&pick(&g.corrected), &pick(&g.references), &whiten)
}

/// Scores EF+PF and the tumble on each tool-face block the tumble was not
/// fitted to; `Err` says why the band cannot be validated.
fn validate_tumble(g: &GlobalStage, t: &Tumble) -> Result<TumbleValidation, String> {
    let mut v = TumbleValidation::default();
    for k in 0..FOLDS {
        let (train, test) = split(g, t, k);
        if test.is_empty() {
            continue;
        }
        if quadrant_counts(g, &train)
            .iter()
            .filter(|&&n| n > 0)
            .count()
            < 3
        {
            return Err(format!(
                "holding out tool-face block {k} leaves stations in fewer than 3 quadrants"
            ));
        }
        let c = weighted_tumble(g, &train)
            .ok_or_else(|| format!("the tumble without tool-face block {k} is singular"))?;
        for &i in &test {
            v.efpf += g.held_out(i, &g.corrected[i]);
            v.tumble += g.held_out(i, &c.apply(&g.corrected[i]));
        }
        v.folds.push((k, c));
    }
    if v.folds.len() < 2 {
        return Err("fewer than two tool-face blocks hold stations".into());
    }
    v.kept = v.tumble.score < v.efpf.score;
    Ok(v)
}

/// Why a band's tumble fit is not used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BandError {
    #[error(
        "tumble left out: stations in {covered} quadrants, needs at least 3 (per quadrant: {quadrants:?})"
    )]
    Quadrants {
        covered: usize,
        quadrants: [usize; 4],
    },
    #[error("tumble left out: singular scale matrix")]
    SingularScale,
    #[error(
        "tumble left out: the {axis} axis fit did not converge ({termination:?} after {iterations} iterations)"
    )]
    NotConverged {
        axis: &'static str,
        termination: Termination,
        iterations: usize,
    },
    #[error(
        "tumble left out: its correction's {} is {value:e}, beyond the ±{limit} a calibration \
         file may hold (the band's references disagree with the sensor, or the sensor is far \
         from linear here)",
        correction_entry(*index)
    )]
    Implausible {
        index: usize,
        value: f64,
        limit: f64,
    },
}

/// A band's tumble fit, or why it is not used.
fn tumble_band(
    g: &GlobalStage,
    t: &Tumble,
    quadrants: &[usize; 4],
) -> Result<TumbleFit, BandError> {
    let covered = quadrants.iter().filter(|&&n| n > 0).count();
    if covered < 3 {
        return Err(BandError::Quadrants {
            covered,
            quadrants: *quadrants,
        });
    }
    let corrected: Vec<_> = t.stations.iter().map(|&i| g.corrected[i]).collect();
    let toolfaces: Vec<_> = t
        .stations
        .iter()
        .map(|&i| g.stations[i].reference.toolface)
        .collect();
    let sigmas: Vec<_> = t
        .stations
        .iter()
        .map(|&i| g.noise / (g.stations[i].count as f64).sqrt())
        .collect();
    let mut fit = tumble::fit_tumble(t.inclination, &corrected, &toolfaces, &sigmas)
        .ok_or(BandError::SingularScale)?;
    converged(&fit)?;
    // Eq. 4's axes are fitted one by one with the noise as weight; the
    // correction used is the same model fitted with each station's whole
    // covariance (the stand's accuracy included).
    fit.correction = plausible_tumble(weighted_tumble(g, &t.stations))?;
    Ok(fit)
}

/// The name of entry `index` of `Correction::to_array` (L row-major, then m).
fn correction_entry(index: usize) -> String {
    const AXES: [&str; 3] = ["x", "y", "z"];
    match index {
        0..6 => format!("L[{}][{}]", index / 2, index % 2),
        _ => format!("m.{}", AXES[(index - 6).min(2)]),
    }
}

/// A band's weighted correction where it is one a calibration file may hold.
fn plausible_tumble(correction: Option<Correction>) -> Result<Correction, BandError> {
    let correction = correction.ok_or(BandError::SingularScale)?;
    let limit = crate::core::calibration::limits::TUMBLE;
    match correction
        .to_array()
        .into_iter()
        .enumerate()
        .find(|(_, v)| v.is_nan() || v.abs() > limit)
    {
        Some((index, value)) => Err(BandError::Implausible {
            index,
            value,
            limit,
        }),
        None => Ok(correction),
    }
}

/// A band's fit is used only where every axis's solver converged (or its
/// cost stopped falling): one that ran out of iterations or went singular is
/// refused with the reason.
fn converged(fit: &TumbleFit) -> Result<(), BandError> {
    for (axis, a) in ["x", "y", "z"].into_iter().zip(&fit.axes) {
        let r = &a.report;
        if matches!(
            r.termination,
            Termination::MaxIterations | Termination::Singular
        ) {
            return Err(BandError::NotConverged {
                axis,
                termination: r.termination,
                iterations: r.iterations,
            });
        }
    }
    Ok(())
}

/// Stage 2, the tumble fit (eq. 4) of every band.
pub fn tumble_stage(g: &GlobalStage) -> Vec<BandFit> {
    let mut bands: Vec<BandFit> = stations::tumbles(&g.stations)
        .into_iter()
        .map(|t| {
            let quadrants = quadrant_counts(g, &t.stations);
            let fit = tumble_band(g, &t, &quadrants);
            validated_band(g, t, quadrants, fit)
        })
        .collect();
    leave_out_disagreeing(g, &mut bands);
    bands
}

/// How far a band's references score from the sensor beyond what any
/// sensor error could leave: what its tumble leaves on held-out tool-face
/// blocks, less its best fit in tool-face harmonics up to 3T along each
/// tangent (a rotating part or a case asymmetry, fitted to these residuals
/// themselves), as a mean score (about 1 where the stated errors are all).
fn score_past_harmonics(g: &GlobalStage, t: &Tumble, v: &TumbleValidation) -> Option<f64> {
    const TERMS: usize = 7;
    let mut rows: Vec<[f64; 2 * TERMS]> = Vec::new();
    let mut target = Vec::new();
    for &(k, c) in &v.folds {
        for &i in &t.stations {
            let reference = g.stations[i].reference;
            if fold_of(reference.toolface) != k {
                continue;
            }
            let r = c.apply(&g.corrected[i]) - g.references[i];
            let (e_i, e_t) = reference.tangents();
            let (vi, vt) = g.tangential_variances[i];
            // [1, cos T, sin T, ..., sin 3T]: the series basis, in T.
            let (sin_t, cos_t) = reference.toolface.sin_cos();
            let basis: [f64; TERMS] = series::basis_array(cos_t, sin_t);
            for (side, (e, variance)) in [(e_i, vi), (e_t, vt)].into_iter().enumerate() {
                let s = variance.sqrt();
                let mut row = [0.0; 2 * TERMS];
                for (j, b) in basis.iter().enumerate() {
                    row[side * TERMS + j] = b / s;
                }
                rows.push(row);
                target.push(e.dot(&r) / s);
            }
        }
    }
    if rows.len() <= 4 * TERMS {
        return None;
    }
    let a = DMatrix::from_fn(rows.len(), 2 * TERMS, |r, c| rows[r][c]);
    let b = DVector::from_vec(target);
    let x = crate::core::efpf::svd(a.clone())?.solve(&b, 1e-12).ok()?;
    Some((&b - &a * x).norm_squared() / rows.len() as f64)
}

/// Bands whose references disagree with the sensor far beyond anything the
/// sensor could leave (`score_past_harmonics` over
/// `IMPLAUSIBLE_HELD_OUT_SCORE`) and far beyond the other bands (100 times
/// their median: a stand accuracy declared too small for every band is
/// the user's to correct, and the bands' warnings say so) are left out like
/// a band whose correction no file may hold: no tumble of their own (the
/// live path gives them the series), their stations out of the fits
/// across bands, and the note names both possible causes.
fn leave_out_disagreeing(g: &GlobalStage, bands: &mut [BandFit]) {
    let scores: Vec<Option<f64>> = bands
        .iter()
        .map(|b| {
            let v = b.validation.as_ref().filter(|v| !v.folds.is_empty())?;
            b.fit.as_ref()?;
            score_past_harmonics(g, &b.tumble, v)
        })
        .collect();
    let mut all: Vec<f64> = scores.iter().flatten().copied().collect();
    all.sort_by(f64::total_cmp);
    let Some(&median) = all.get(all.len() / 2) else {
        return;
    };
    for (band, score) in bands.iter_mut().zip(scores) {
        let Some(score) = score.filter(|&s| s > IMPLAUSIBLE_HELD_OUT_SCORE && s > 100.0 * median)
        else {
            continue;
        };
        band.fit = None;
        band.validation = None;
        band.suspect = true;
        band.notes.push(format!(
            "tumble left out: on held-out tool-face blocks, with tool-face harmonics up to 3T \
             taken out, its residuals still score {score:.0} (about 1 is expected; the bands' \
             median {median:.2}): the band's references disagree with the sensor; check its \
             reference angles, or whether the stand accuracy declared holds at this \
             inclination. Its stations are kept out of the fits across bands"
        ));
    }
}

/// Stage 2 again, on references that changed (less the tool-face
/// harmonics). Eq. 4's axes are fitted to EF+PF's output and the tool
/// faces alone, so they stand; the correction used, which weighs the
/// references, and its validation are fitted again.
fn refit_tumble_stage(g: &GlobalStage, bands: &[BandFit]) -> Vec<BandFit> {
    bands
        .iter()
        .map(|b| {
            // A band kept out of the first pass stays out: the harmonics
            // were fitted without its stations.
            if b.suspect {
                return b.clone();
            }
            let fit = match &b.fit {
                Some(f) => {
                    plausible_tumble(weighted_tumble(g, &b.tumble.stations)).map(|correction| {
                        TumbleFit {
                            correction,
                            ..f.clone()
                        }
                    })
                }
                None => tumble_band(g, &b.tumble, &b.quadrants),
            };
            validated_band(g, b.tumble.clone(), b.quadrants, fit)
        })
        .collect()
}

fn validated_band(
    g: &GlobalStage,
    tumble: Tumble,
    quadrants: [usize; 4],
    fit: Result<TumbleFit, BandError>,
) -> BandFit {
    let suspect = matches!(fit, Err(BandError::Implausible { .. }));
    let (fit, mut notes) = match fit {
        Ok(fit) => (Some(fit), vec![]),
        Err(why) => (None, vec![why.to_string()]),
    };
    if suspect {
        notes.push(
            "its stations are kept out of the fits across bands (series, tool-face harmonics): \
             references that give such a correction would bend them everywhere"
                .into(),
        );
    }
    let validation = match fit.as_ref().map(|_| validate_tumble(g, &tumble)) {
        Some(Ok(v)) => Some(v),
        Some(Err(why)) => {
            notes.push(format!("tumble not validated, EF+PF kept: {why}"));
            Some(TumbleValidation::default())
        }
        None => None,
    };
    BandFit {
        tumble,
        quadrants,
        fit,
        validation,
        notes,
        suspect,
    }
}

/// A band's used correction as the interpolant passes through it.
struct SeriesInput {
    inclination: f64,
    values: [f64; 9],
    band: usize,
}

/// How near a band's inclination (degrees) another station counts as the
/// band's for holding out.
const NEAR_BAND_DEG: f64 = 0.5;

/// The station sums of the series fit: every station with a reference
/// (the tumbles and the plan's rotations, at their own inclinations), and
/// each band's tumble stations by tool-face block apart, so that a band or
/// one block of it can be left out.
struct SeriesSums {
    total: series::StationSeries,
    /// Per group (each band, then the other stations), per tool-face block.
    blocks: Vec<Vec<series::StationSeries>>,
    /// Each band's inclination (radians).
    inclinations: Vec<f64>,
    /// Per station: of a band left out (`BandFit::suspect`), so neither
    /// fitted nor scored.
    left_out: Vec<bool>,
    /// The harmonic terms' prior (`StationSeries::relevance`), once the
    /// count is chosen; none until then.
    relevance: series::Relevance,
}

impl SeriesSums {
    fn new(g: &GlobalStage, bands: &[BandFit]) -> Self {
        // A station of the plan's rotations at a band's inclination sees
        // the sensor where the band's stations do: it is held out with
        // them, or it would let the series validate on what it was fitted to.
        let near = |i: usize| {
            let inclination = g.stations[i].reference.inclination;
            bands
                .iter()
                .position(|b| {
                    !b.suspect
                        && (b.tumble.inclination - inclination).abs() < NEAR_BAND_DEG.to_radians()
                })
                .unwrap_or(bands.len())
        };
        let mut group: Vec<usize> = (0..g.stations.len()).map(near).collect();
        for (k, b) in bands.iter().enumerate() {
            for &i in &b.tumble.stations {
                group[i] = k;
            }
        }
        let left_out: Vec<bool> = group
            .iter()
            .map(|&k| bands.get(k).is_some_and(|b| b.suspect))
            .collect();
        let mut total = series::StationSeries::default();
        let mut blocks = vec![vec![series::StationSeries::default(); FOLDS]; bands.len() + 1];
        for (i, &k) in group.iter().enumerate() {
            if left_out[i] {
                continue;
            }
            let first = &g.corrected[i];
            let (normal, right) = tumble::station_normal(first, &g.references[i], &g.whiten[i]);
            blocks[k][fold_of(g.stations[i].reference.toolface)].add_station(
                Attitude::from_gravity(first).inclination,
                &normal,
                &right,
            );
        }
        for group in &blocks {
            for block in group {
                total.add(block);
            }
        }
        let inclinations = bands.iter().map(|b| b.tumble.inclination).collect();
        Self {
            total,
            blocks,
            inclinations,
            left_out,
            relevance: series::Relevance::none(),
        }
    }

    fn without_band(&self, band: usize) -> series::StationSeries {
        let mut out = self.blocks[band][0].clone();
        for block in &self.blocks[band][1..] {
            out.add(block);
        }
        self.total.without(&out)
    }

    /// Without tool-face block `block` of `band` and of every band within
    /// `NEAR_BAND_DEG` of it (two tumbles half a degree apart see the
    /// sensor alike).
    fn without_band_block(&self, band: usize, block: usize) -> series::StationSeries {
        let mut out = series::StationSeries::default();
        for (other, &inclination) in self.inclinations.iter().enumerate() {
            if (inclination - self.inclinations[band]).abs() < NEAR_BAND_DEG.to_radians() {
                out.add(&self.blocks[other][block]);
            }
        }
        self.total.without(&out)
    }

    /// Without one tool-face block of every group.
    fn without_block(&self, block: usize) -> series::StationSeries {
        let mut out = self.blocks[0][block].clone();
        for group in &self.blocks[1..] {
            out.add(&group[block]);
        }
        self.total.without(&out)
    }
}

/// The nine series at `inclination`, the basis taken once for all nine.
fn series_at(coefficients: &[Vec<f64>], inclination: f64) -> Correction {
    let basis = series::basis(inclination, (coefficients[0].len() - 1) / 2);
    Correction::from_array(&std::array::from_fn(|q| {
        coefficients[q].iter().zip(&basis).map(|(c, b)| c * b).sum()
    }))
}

/// The nine series' correction at `first` (an EF+PF output).
fn series_correction(coefficients: &[Vec<f64>], first: &Vector3<f64>) -> Correction {
    series_at(coefficients, Attitude::from_gravity(first).inclination)
}

/// Each harmonic count scored by holding out each tool-face block of every
/// station in turn (tumbles and rotations alike): the series fitted without
/// the block, scored on it against the references with their stated
/// variance. What the series alone predicts where it was not fitted, at
/// every inclination the plan has, with the blocks' sums; a count some
/// block leaves undetermined is left out.
fn block_cross_validation(
    g: &GlobalStage,
    sums: &SeriesSums,
) -> Vec<(usize, f64, [HeldOutSums; FOLDS])> {
    (0..=series::MAX_HARMONICS)
        .filter_map(|h| {
            let blocks = block_sums(g, sums, h, None)?;
            Some((h, blocks_mean(&blocks)?, blocks))
        })
        .collect()
}

/// Steps of the evidence prior's fixed point on all stations, and inside
/// each held-out fit, started from the one on all stations.
const RELEVANCE_STEPS: usize = 50;
const FOLD_RELEVANCE_STEPS: usize = 5;

/// The mean held-out score of `block_sums`; `None` where they hold no
/// station.
fn blocks_mean(blocks: &[HeldOutSums; FOLDS]) -> Option<f64> {
    let mut total = HeldOutSums::default();
    for block in blocks {
        total += *block;
    }
    (total.stations > 0).then(|| total.score / total.stations as f64)
}

/// The held-out sums of series of `harmonics` by tool-face block, every
/// station's block held out in turn: least squares, or with `prior` the
/// evidence prior estimated again without each block (from `prior`), so
/// that the prior is scored on stations it did not see. `None` where a
/// block leaves the count undetermined.
fn block_sums(
    g: &GlobalStage,
    sums: &SeriesSums,
    harmonics: usize,
    prior: Option<&series::Relevance>,
) -> Option<[HeldOutSums; FOLDS]> {
    let mut out = [HeldOutSums::default(); FOLDS];
    for (block, total) in out.iter_mut().enumerate() {
        let without = sums.without_block(block);
        let relevance = match prior {
            Some(p) => without
                .relevance(harmonics, Some(p), FOLD_RELEVANCE_STEPS)
                .unwrap_or_else(|| p.clone()),
            None => series::Relevance::none(),
        };
        let coefficients = without.solve(harmonics, &relevance)?;
        for i in 0..g.stations.len() {
            if fold_of(g.stations[i].reference.toolface) == block && !sums.left_out[i] {
                let first = g.corrected[i];
                *total += g.held_out(i, &series_correction(&coefficients, &first).apply(&first));
            }
        }
    }
    Some(out)
}

/// The series `coefficients` with what they leave at each band of
/// `inputs`: the tumble correction as the live path interpolates it.
fn interpolant(
    coefficients: Vec<Vec<f64>>,
    inputs: &[&SeriesInput],
    harmonics: usize,
) -> TumbleRecord {
    let band_residuals = inputs
        .iter()
        .map(|f| {
            let series = series_at(&coefficients, f.inclination).to_array();
            std::array::from_fn(|q| f.values[q] - series[q])
        })
        .collect();
    TumbleRecord {
        harmonics,
        coefficients,
        cross_validation: Vec::new(),
        band_inclinations_deg: inputs.iter().map(|f| f.inclination.to_degrees()).collect(),
        band_residuals,
        periodic: None,
    }
}

/// A band left out of the series: its inclination (degrees), mean
/// held-out score and stations.
type BandLeftOut = (f64, f64, usize);

/// The band interpolation validated by leaving each interior band out in
/// turn: the series of `harmonics` fitted without that band's stations,
/// through the other bands, applied to the left-out band's stations and
/// scored against their references with their stated variance (as the
/// bands' own validation scores). End bands are not left out: the series
/// is for interpolating, and an end would score extrapolation. Each left-out
/// band's inclination (degrees), mean score and stations.
fn leave_one_band_out(
    g: &GlobalStage,
    bands: &[BandFit],
    inputs: &[SeriesInput],
    series_sums: &SeriesSums,
    harmonics: usize,
    prior: &series::Relevance,
) -> Vec<BandLeftOut> {
    let mut order: Vec<usize> = (0..inputs.len()).collect();
    order.sort_by(|&a, &b| inputs[a].inclination.total_cmp(&inputs[b].inclination));
    let interior = &order[1..order.len().saturating_sub(1).max(1)];
    let mut scores = Vec::new();
    for &out in interior {
        let band = inputs[out].band;
        let without = series_sums.without_band(band);
        // A prior is estimated again without the band, as `block_sums`
        // does without each block, so that it is scored on stations it did
        // not see (the terms pruned on every station stay pruned).
        let prior = if prior.is_least_squares() {
            prior.clone()
        } else {
            without
                .relevance(harmonics, Some(prior), FOLD_RELEVANCE_STEPS)
                .unwrap_or_else(|| prior.clone())
        };
        let Some(coefficients) = without.solve(harmonics, &prior) else {
            continue;
        };
        let kept: Vec<&SeriesInput> = order
            .iter()
            .filter(|&&k| k != out)
            .map(|&k| &inputs[k])
            .collect();
        let live = TumbleSeries::from_record(&interpolant(coefficients, &kept, harmonics));
        let mut sums = HeldOutSums::default();
        for &i in &bands[band].tumble.stations {
            let first = g.corrected[i];
            sums += g.held_out(i, &tumble_at(&live, &first).apply(&first));
        }
        if sums.stations > 0 {
            scores.push((
                inputs[out].inclination.to_degrees(),
                sums.score / sums.stations as f64,
                sums.stations,
            ));
        }
    }
    scores
}

/// Each band with a tumble the live path uses, and its correction.
fn series_inputs(bands: &[BandFit]) -> Vec<SeriesInput> {
    bands
        .iter()
        .enumerate()
        .filter_map(|(band, b)| {
            Some(SeriesInput {
                inclination: b.tumble.inclination,
                values: b.used_correction()?.to_array(),
                band,
            })
        })
        .collect()
}

/// The criterion a harmonic count is chosen by: the mean of its held-out
/// blocks' score and, where interior bands were left out, of theirs.
fn count_score(blocks: f64, bands_out: &[BandLeftOut]) -> f64 {
    let n: usize = bands_out.iter().map(|b| b.2).sum();
    if n == 0 {
        return blocks;
    }
    let mean = bands_out.iter().map(|b| b.1 * b.2 as f64).sum::<f64>() / n as f64;
    (blocks + mean) / 2.0
}

/// The bands and what the series is fitted to at each.
#[derive(Clone, Copy)]
struct SeriesInputs<'a> {
    bands: &'a [BandFit],
    inputs: &'a [SeriesInput],
}

/// The most harmonics with the evidence prior, where they score better
/// than the count least squares chose (with that count's prior where it
/// validated, `sums.relevance`) by the criterion that chose it
/// (`count_score`, each series with its prior), by more than
/// `MOST_HARMONICS_Z` standard errors: with their prior, and the bands
/// left out. A count short of what the sensor needs can score best
/// by least squares, since the most harmonics take more of the stations'
/// noise there, while the prior keeps of them only the terms the
/// stations need (probe: family (b) seed 58 chose 2 harmonics, 1.106 of
/// the exact form at 45°; with 3 and the prior 1.02). Each prior is
/// estimated again without each block and each band left out, from the
/// one of every station (whose pruned terms stay pruned: a small leak
/// towards the candidate with a prior). The chosen count's blocks and
/// bands are taken as `choose_series` scored them where it did (`scored`),
/// the rest scored here. Where the two cannot be compared, the note says
/// why.
fn most_harmonics(
    g: &GlobalStage,
    inputs: SeriesInputs,
    sums: &SeriesSums,
    chosen: usize,
    scored: (Option<[HeldOutSums; FOLDS]>, Option<Vec<BandLeftOut>>),
    notes: &mut Vec<String>,
) -> Option<(series::Relevance, Vec<BandLeftOut>)> {
    let most = series::MAX_HARMONICS;
    if chosen >= most {
        return None;
    }
    let score = |harmonics: usize, prior: &series::Relevance| {
        let least_squares = prior.is_least_squares();
        Some(CountScore {
            blocks: block_sums(g, sums, harmonics, (!least_squares).then_some(prior))?,
            bands: leave_one_band_out(g, inputs.bands, inputs.inputs, sums, harmonics, prior),
        })
    };
    let not_tried = |notes: &mut Vec<String>, why: &str| {
        notes.push(format!(
            "tumble series: {most} harmonics with the evidence prior not tried against \
             {chosen}: {why}"
        ));
        None
    };
    let Some(prior) = sums.total.relevance(most, None, RELEVANCE_STEPS) else {
        return not_tried(notes, "the stations do not determine them");
    };
    let chosen_score = match scored {
        (Some(blocks), bands) => Some(CountScore {
            blocks,
            bands: bands.unwrap_or_else(|| {
                leave_one_band_out(
                    g,
                    inputs.bands,
                    inputs.inputs,
                    sums,
                    chosen,
                    &sums.relevance,
                )
            }),
        }),
        (None, _) => score(chosen, &sums.relevance),
    };
    let (Some(chosen_score), Some(most_score)) = (chosen_score, score(most, &prior)) else {
        return not_tried(notes, "a held-out block leaves one of the two undetermined");
    };
    let (kept, all) = prior.kept(most);
    let (with, without) = (most_score.mean(), chosen_score.mean());
    let standard_error = chosen_score.standard_error_against(&most_score);
    let taken = without - with > MOST_HARMONICS_Z * standard_error;
    let how = if sums.relevance.is_least_squares() {
        "by least squares"
    } else {
        "with its prior"
    };
    notes.push(format!(
        "tumble series: {most} harmonics with the evidence prior ({kept} of {all} harmonic \
         terms kept) {} {chosen} {how} ({with:.3} against {without:.3}, standard error of \
         the difference {standard_error:.4}, held-out blocks and bands left out)",
        if taken {
            "taken over"
        } else {
            "not better by a standard error than"
        }
    ));
    taken.then_some((prior, most_score.bands))
}

/// How many standard errors of the difference the most harmonics must
/// score better by to take over: the simpler series stays where the two
/// are within one (over 80 seeds of (a) and (b), real stand, seeds missing
/// a bound 2 and 7 taken on any difference, 3 and 8 with one standard
/// error, 3 and 13 with two; at 5 µg of noise (40 seeds) 19, 17 and 15 of
/// (a), 27 of (b) each; with the bands' prior estimated again without
/// each, one standard error: 3 and 9, at 5 µg 17 and 27).
const MOST_HARMONICS_Z: f64 = 1.0;

/// A series' held-out sums by tool-face block, and its bands left out.
struct CountScore {
    blocks: [HeldOutSums; FOLDS],
    bands: Vec<BandLeftOut>,
}

impl CountScore {
    fn stations(&self) -> f64 {
        self.blocks.iter().map(|b| b.stations).sum::<usize>().max(1) as f64
    }

    fn mean(&self) -> f64 {
        let blocks = self.blocks.iter().map(|b| b.score).sum::<f64>() / self.stations();
        count_score(blocks, &self.bands)
    }

    /// The standard error of `self.mean() - other.mean()`, from the
    /// scatter of the difference over the blocks that hold stations and
    /// over the bands both left out (paired by inclination). Where fewer
    /// than two bands give a scatter, their half takes the blocks' standard
    /// error. The two halves score the same stations and are taken as
    /// independent: the error is rather too small than too large.
    fn standard_error_against(&self, other: &CountScore) -> f64 {
        let n = self.stations();
        let blocks: Vec<f64> = (self.blocks.iter().zip(&other.blocks))
            .filter(|(a, b)| a.stations > 0 && b.stations > 0)
            .map(|(a, b)| (a.score - b.score) / n)
            .collect();
        let blocks = sum_standard_error(&blocks);
        if self.bands.is_empty() && other.bands.is_empty() {
            return blocks;
        }
        let paired: Vec<(&BandLeftOut, &BandLeftOut)> = self
            .bands
            .iter()
            .filter_map(|a| Some((a, other.bands.iter().find(|b| b.0 == a.0)?)))
            .collect();
        let stations: usize = paired.iter().map(|(a, _)| a.2).sum();
        let bands: Vec<f64> = paired
            .iter()
            .map(|(a, b)| (a.1 - b.1) * a.2 as f64 / stations.max(1) as f64)
            .collect();
        let bands = if bands.len() < 2 {
            blocks
        } else {
            sum_standard_error(&bands)
        };
        0.5 * blocks.hypot(bands)
    }
}

/// The standard error of the sum of `d`, from its scatter; infinite with
/// fewer than two.
fn sum_standard_error(d: &[f64]) -> f64 {
    let n = d.len() as f64;
    if n < 2.0 {
        return f64::INFINITY;
    }
    let mean = d.iter().sum::<f64>() / n;
    (n / (n - 1.0) * d.iter().map(|x| (x - mean).powi(2)).sum::<f64>()).sqrt()
}

/// The evidence prior of the chosen count's terms
/// (`StationSeries::relevance`), kept only where its held-out blocks
/// (the prior estimated again without each) score no worse than least
/// squares' (`least_squares`, the count's block score): it weighs the stations by their stated covariance, and where
/// the stand is declared worse than it is the evidence would shrink terms
/// the stations hold (hostile pass: (b) seed 6 declared 0.01°, dI at
/// 19.998° 1.70 times the floor against 1.02). The note says which, with
/// both scores; where the prior is kept, its held-out blocks' sums too.
fn evidence_prior(
    g: &GlobalStage,
    sums: &SeriesSums,
    harmonics: usize,
    least_squares: Option<f64>,
    notes: &mut Vec<String>,
) -> (series::Relevance, Option<[HeldOutSums; FOLDS]>) {
    let Some(prior) = sums.total.relevance(harmonics, None, RELEVANCE_STEPS) else {
        notes.push("tumble series by least squares: no evidence prior (singular)".into());
        return (series::Relevance::none(), None);
    };
    let (kept, all) = prior.kept(harmonics);
    let blocks = block_sums(g, sums, harmonics, Some(&prior));
    match (blocks.as_ref().and_then(blocks_mean), least_squares) {
        (Some(with), Some(without)) if with <= without => {
            notes.push(format!(
                "tumble series: the stations' evidence keeps {kept} of its {all} harmonic \
                 terms (the others held at zero), held out by tool-face blocks {with:.3} \
                 against {without:.3} by least squares"
            ));
            (prior, blocks)
        }
        (with, without) => {
            let score = |s: Option<f64>| s.map_or("-".into(), |s| format!("{s:.3}"));
            notes.push(format!(
                "tumble series by least squares: the evidence prior ({kept} of {all} harmonic \
                 terms) held out by tool-face blocks {} against {}",
                score(with),
                score(without)
            ));
            (series::Relevance::none(), None)
        }
    }
}

/// The series stage's record, with what the tool-face harmonics' joint fit
/// takes from it (`periodic::PeriodicSums`).
pub struct SeriesFit {
    pub record: TumbleRecord,
    /// The series' terms as fitted, with their evidence prior.
    pub terms: Vec<periodic::SeriesTerm>,
    /// Per station: of a band left out, so not fitted.
    pub left_out: Vec<bool>,
    /// The series without each tool-face block holding a station past the
    /// last band (`beyond_last_band`).
    beyond_folds: FoldSeries,
}

impl SeriesFit {
    fn new(record: TumbleRecord, sums: SeriesSums, beyond_folds: FoldSeries) -> Self {
        let terms = sums
            .relevance
            .free(record.harmonics)
            .into_iter()
            .map(|(index, precision)| periodic::SeriesTerm {
                index,
                precision,
                value: record.coefficients[index / series::MAX_TERMS][index % series::MAX_TERMS],
            })
            .collect();
        Self {
            record,
            terms,
            left_out: sums.left_out,
            beyond_folds,
        }
    }

    /// The stations the series was fitted to, for the harmonics' joint
    /// fit: a tumble's with its band; another (the plan's rotations) where
    /// its references validate (else it is left out: its references
    /// cannot weigh the harmonics, hostile pass: a tool face declared
    /// 0.062° failed at the rotations' 90° and dropped every harmonic),
    /// each with the harmonics where it has a tool face. Below the lowest
    /// band, where the live path holds the harmonics at that band, the
    /// stations take them too: with the series alone there, (c) real
    /// pooled dI went 1.219 → 1.231 at 1.8° (40 seeds), though a plan with
    /// a tumble at 0° gained (1.217 → 1.126).
    fn stations(&self, g: &GlobalStage, bands: &[BandFit]) -> Vec<FitStation> {
        let mut band_of = vec![None; self.left_out.len()];
        for (k, b) in bands.iter().enumerate() {
            for &i in &b.tumble.stations {
                band_of[i] = Some(k);
            }
        }
        (0..self.left_out.len())
            .filter(|&i| !self.left_out[i] && (band_of[i].is_some() || g.validates(i)))
            .map(|i| FitStation {
                band: band_of[i],
                index: i,
                toolface: periodic::toolface_of(&g.corrected[i]),
            })
            .collect()
    }
}

/// A station of the harmonics' joint fit (`SeriesFit::stations`).
#[derive(Debug, Clone, Copy)]
struct FitStation {
    band: Option<usize>,
    index: usize,
    /// The measured tool face, where the harmonics are fitted (none:
    /// the series alone).
    toolface: Option<(f64, f64)>,
}

/// The series' harmonic count and its prior (into `sums.relevance`), with
/// the notes that say how they were chosen; and each count's score by
/// least squares (`TumbleRecord::cross_validation`).
fn choose_series(
    g: &GlobalStage,
    bands: &[BandFit],
    inputs: &[SeriesInput],
    sums: &mut SeriesSums,
    relevance: bool,
    notes: &mut Vec<String>,
) -> Option<(usize, Vec<(usize, f64)>)> {
    // Two held-out scores for each count: blocks of every station (what
    // the series predicts where stations are) and each interior band left
    // out (what it predicts between them, which blocks never test). The
    // count is the one with the best mean of the two.
    let by_blocks = block_cross_validation(g, sums);
    let candidates: Vec<(usize, f64, Vec<BandLeftOut>)> = by_blocks
        .iter()
        .filter_map(|&(h, blocks, _)| {
            let bands_out = leave_one_band_out(g, bands, inputs, sums, h, &sums.relevance);
            let score = count_score(blocks, &bands_out);
            (bands_out.is_empty() || score.is_finite()).then_some((h, score, bands_out))
        })
        .collect();
    let Some((mut harmonics, _, mut interpolation)) = candidates
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .cloned()
    else {
        notes
            .push("tumble series left out: no harmonic count is determined by the stations".into());
        return None;
    };
    let scores: Vec<(usize, f64)> = candidates.iter().map(|c| (c.0, c.1)).collect();
    // The count is chosen by least squares, each held-out series fitted
    // without the prior: a prior set by every station's evidence would
    // have seen the held-out ones, and favour more harmonics. Then the
    // chosen count's terms take the prior where it validates, and the most
    // harmonics with it are tried against them.
    let mut interpolation_by = "by least squares";
    if relevance {
        // The chosen count's held-out scores as computed here, for the
        // most harmonics to be compared with: least squares' blocks and
        // bands, or the prior's blocks where it is kept (its bands are
        // scored only if the comparison is made).
        let by_least_squares = by_blocks.iter().find(|b| b.0 == harmonics);
        let mut chosen_score = (by_least_squares.map(|b| b.2), Some(interpolation.clone()));
        if harmonics > 0 {
            let least_squares = by_least_squares.map(|b| b.1);
            let (prior, blocks) = evidence_prior(g, sums, harmonics, least_squares, notes);
            if !prior.is_least_squares() {
                chosen_score = (blocks, None);
            }
            sums.relevance = prior;
        }
        if !g.references_share_offsets {
            let inputs = SeriesInputs { bands, inputs };
            if let Some((prior, bands_out)) =
                most_harmonics(g, inputs, sums, harmonics, chosen_score, notes)
            {
                harmonics = series::MAX_HARMONICS;
                sums.relevance = prior;
                interpolation = bands_out;
                interpolation_by = "with the evidence prior";
            }
        }
    }
    if !interpolation.is_empty() {
        let each: Vec<String> = interpolation
            .iter()
            .map(|(deg, score, _)| format!("{deg:.3}° {score:.3}"))
            .collect();
        notes.push(format!(
            "band interpolation (the series {interpolation_by} that chose the count), each \
             band left out and predicted from the others: {}",
            each.join(", ")
        ));
    }
    Some((harmonics, scores))
}

/// Stage 3, across inclination (Fig. 5): the nine numbers as sine and
/// cosine series of I, fitted by generalised least squares to every
/// station with a reference (the tumbles and the plan's rotations, each
/// weighted by its whole covariance as in the band fits), with what the
/// series leaves at each band's used correction, weighted by how much of
/// its own fit the band's held-out blocks keep (`own_weight`). The harmonic
/// count is the one whose series best predicts, on the mean, held-out
/// tool-face blocks of every station and interior bands left out; the
/// chosen count's score per band left out goes into the notes. With
/// `relevance`, the chosen count's harmonic terms then take the evidence
/// prior where it validates (`evidence_prior`), and the most harmonics
/// with the prior take over where they score better by a standard error
/// (`most_harmonics`).
pub fn series_stage(
    g: &GlobalStage,
    bands: &mut [BandFit],
    relevance: bool,
    notes: &mut Vec<String>,
) -> Option<SeriesFit> {
    let inputs = series_inputs(bands);
    if inputs.is_empty() {
        notes.push(
            "tumble series left out: no band's tumble is used (see each band's notes)".into(),
        );
        return None;
    }
    let mut sums = SeriesSums::new(g, bands);
    let (harmonics, scores) = choose_series(g, bands, &inputs, &mut sums, relevance, notes)?;
    let Some(coefficients) = sums.total.solve(harmonics, &sums.relevance) else {
        notes.push("tumble series left out: singular fit across inclination".into());
        return None;
    };
    let all: Vec<&SeriesInput> = inputs.iter().collect();
    let mut knots: Vec<f64> = inputs.iter().map(|input| input.inclination).collect();
    knots.sort_by(f64::total_cmp);
    let mut record = interpolant(coefficients, &all, harmonics);
    record.cross_validation = scores;
    for (residual, input) in record.band_residuals.iter_mut().zip(&inputs) {
        let band = &mut bands[input.band];
        // The series at the band, where what the band leaves of it (its
        // own fit's or its mean tilt) may be kept.
        let spread = tilt_spread(&knots, input.inclination);
        let series_here =
            (spread <= MAX_TILT_SPREAD).then(|| series_at(&record.coefficients, input.inclination));
        if series_here.is_none() {
            band.notes.push(format!(
                "the band keeps the series: what it leaves of it, near the tool axis mostly a \
                 radial scale, would reach {spread:.1} times itself at other inclinations \
                 (interpolated towards a distant band), more than {MAX_TILT_SPREAD}"
            ));
        }
        let blend = match own_weight(g, band, &sums, input.band, harmonics, series_here.as_ref()) {
            Ok(blend) => blend,
            Err(why) => {
                band.notes.extend(why);
                continue;
            }
        };
        if blend.efpf {
            // What the series leaves of EF+PF (a zero correction) there.
            for (v, own) in residual.iter_mut().zip(input.values) {
                *v -= own;
            }
        } else if let Some((delta, tilt)) = blend.tilt.zip(unit_tilt(input.inclination)) {
            *residual = tilt.to_array().map(|v| delta * v);
        } else {
            for v in residual.iter_mut() {
                *v *= blend.alpha;
            }
        }
        if let Some(v) = band.validation.as_mut() {
            v.blend = Some(blend);
        }
    }
    let folds = beyond_folds(g, &sums, harmonics, bands);
    Some(SeriesFit::new(record, sums, folds))
}

/// The series fitted without one tool-face block, for each block given.
type FoldSeries = Vec<(usize, Vec<Vec<f64>>)>;

/// The stations past inclination `from` (radians; the last band's) by
/// more than `NEAR_BAND_DEG`, whose references validate: where the live
/// path extrapolates the series.
fn stations_beyond(g: &GlobalStage, from: f64) -> Vec<usize> {
    (0..g.stations.len())
        .filter(|&i| {
            g.stations[i].reference.inclination > from + NEAR_BAND_DEG.to_radians()
                && g.validates(i)
        })
        .collect()
}

/// The series of the chosen count and prior fitted without each
/// tool-face block that holds a station past the last of `bands` (the
/// prior estimated again without the block, as `block_sums` does): what
/// `beyond_last_band` scores those stations by.
fn beyond_folds(
    g: &GlobalStage,
    sums: &SeriesSums,
    harmonics: usize,
    bands: &[BandFit],
) -> FoldSeries {
    let last = bands
        .iter()
        .map(|b| b.tumble.inclination)
        .fold(f64::NEG_INFINITY, f64::max);
    let blocks: std::collections::BTreeSet<usize> = stations_beyond(g, last)
        .iter()
        .map(|&i| fold_of(g.stations[i].reference.toolface))
        .collect();
    blocks
        .into_iter()
        .filter_map(|block| {
            let without = sums.without_block(block);
            let relevance = if sums.relevance.is_least_squares() {
                series::Relevance::none()
            } else {
                without
                    .relevance(harmonics, Some(&sums.relevance), FOLD_RELEVANCE_STEPS)
                    .unwrap_or_else(|| sums.relevance.clone())
            };
            Some((block, without.solve(harmonics, &relevance)?))
        })
        .collect()
}

/// Fewest stations past the last band whose held-out error the file
/// keeps; with fewer the live sigmas there stay the conservative bound.
pub const MIN_BEYOND_STATIONS: usize = 8;

/// Fewest tool-face blocks those stations must lie in: one rotation plane
/// holds two, and a single plane says nothing of the tool faces between.
pub const MIN_BEYOND_BLOCKS: usize = 3;

/// What the calibration leaves past its last band (`from_deg`): each of
/// `cal`'s stations there corrected as the live path does, but with the
/// series fitted without the station's tool-face block (`folds`: the
/// live correction less the difference of the two series there, plus
/// `weight` of their difference at the last band, `weight` being how much
/// of the series' residual the last band keeps), scored per stage
/// against the references with their stated variance. `None` with fewer
/// than `MIN_BEYOND_STATIONS` (`beyond_shortfall`) or without a series,
/// the reason in `notes`.
fn beyond_last_band(
    g: &GlobalStage,
    cal: &Calibration,
    folds: &FoldSeries,
    weight: f64,
    notes: &mut Vec<String>,
) -> Option<BeyondRecord> {
    let from_deg = cal.record.last_band_deg()?;
    let beyond = stations_beyond(g, from_deg.to_radians());
    let tumble = cal.record.tumble.as_ref()?;
    if beyond.is_empty() && from_deg + NEAR_BAND_DEG >= 180.0 {
        return None;
    }
    let last = tumble
        .band_inclinations_deg
        .iter()
        .fold(f64::NEG_INFINITY, |a, &b| a.max(b))
        .to_radians();
    let stages: Vec<Stage> = [Stage::EfPf, Stage::Tumble, Stage::Balance]
        .into_iter()
        .filter(|&s| s <= cal.best_stage())
        .collect();
    let mut sums = vec![HeldOutSums::default(); stages.len()];
    let mut scored = Vec::new();
    let mut blocks = 0;
    for (block, coefficients) in folds {
        let delta: Vec<Vec<f64>> = tumble
            .coefficients
            .iter()
            .zip(coefficients)
            .map(|(all, without)| all.iter().zip(without).map(|(a, w)| a - w).collect())
            .collect();
        let at_last = series_at(&delta, last).to_array();
        let before = scored.len();
        for &i in beyond
            .iter()
            .filter(|&&i| fold_of(g.stations[i].reference.toolface) == *block)
        {
            let first = g.corrected[i];
            let here = series_correction(&delta, &first).to_array();
            let shift =
                Correction::from_array(&std::array::from_fn(|q| here[q] - weight * at_last[q]))
                    .apply(&first)
                    - first;
            for (sum, &stage) in sums.iter_mut().zip(&stages) {
                let corrected = cal.correct(&g.stations[i].mean_g, stage).gravity_g;
                let held_out = if stage == Stage::EfPf {
                    corrected
                } else {
                    corrected - shift
                };
                *sum += g.held_out(i, &held_out);
            }
            scored.push(g.stations[i].reference.inclination.to_degrees());
        }
        blocks += usize::from(scored.len() > before);
    }
    let least = scored.iter().copied().fold(f64::INFINITY, f64::min);
    let greatest = scored.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if let Some(short) = beyond_shortfall(scored.len(), blocks, least - from_deg) {
        notes.push(format!(
            "past the last band ({from_deg:.3}°): {short}, so the file keeps no held-out \
             error there; the live sigmas there rise to the largest EF+PF error of any band"
        ));
        return None;
    }
    Some(BeyondRecord {
        from_deg,
        inclinations_deg: [least, greatest],
        folds: blocks,
        scores: stages
            .iter()
            .zip(&sums)
            .map(|(&stage, s)| s.record(candidate_of(stage)))
            .collect(),
    })
}

/// Why `stations` past the last band, in `blocks` tool-face blocks, the
/// first `first_past` degrees past it, are too few to keep as a
/// measurement; `None` when they are not.
fn beyond_shortfall(stations: usize, blocks: usize, first_past: f64) -> Option<String> {
    if stations < MIN_BEYOND_STATIONS {
        Some(format!(
            "{} with references that validate, fewer than the {MIN_BEYOND_STATIONS} needed",
            record::counted(stations, "station")
        ))
    } else if blocks < MIN_BEYOND_BLOCKS {
        Some(format!(
            "stations in {}, fewer than the {MIN_BEYOND_BLOCKS} needed (more than one \
             rotation plane)",
            record::counted(blocks, "tool-face block")
        ))
    } else if first_past > BEYOND_RAMP_DEG + 1e-9 {
        Some(format!(
            "the first station {first_past:.3}° past it, more than {BEYOND_RAMP_DEG}°"
        ))
    } else {
        None
    }
}

/// How much of the series' residual at its last band the live path adds
/// past it: the band's blend weight (1 where the band passes through
/// EF+PF, cancelling the series, or keeps its own fit).
fn last_band_weight(bands: &[BandFit], series: &TumbleRecord) -> f64 {
    let Some(last) = series
        .band_inclinations_deg
        .iter()
        .copied()
        .reduce(f64::max)
    else {
        return 1.0;
    };
    bands
        .iter()
        .min_by(|a, b| {
            let off = |x: &BandFit| (x.tumble.inclination.to_degrees() - last).abs();
            off(a).total_cmp(&off(b))
        })
        .and_then(|b| b.validation.as_ref()?.blend.as_ref())
        .map_or(1.0, |blend| match blend.tilt {
            // A tilt fitted to what the series leaves moves with it.
            Some(_) => 0.0,
            None if blend.efpf => 1.0,
            None => blend.alpha,
        })
}

/// Bands further apart than this (degrees of inclination) leave the
/// tool-face harmonics constant in I: a plan with tumbles to 3° only and
/// the horizontal rotation took a series that was 3.8 times the floor at
/// 45° where the tumble without harmonics gave 1.6 (hostile pass); held
/// constant there, better than without at every test inclination. The
/// paper plan's widest gap is 30°; the limit lies between the two.
pub const MAX_PERIODIC_GAP_DEG: f64 = 45.0;

/// Which tool-face harmonics `periodic_stage` tries: the envelopes, and
/// whether the tool axis (z) carries them (`None`: held-out blocks choose).
#[derive(Debug, Clone, Copy)]
pub struct HarmonicsChoice<'a> {
    pub envelopes: &'a [periodic::Envelope],
    pub axial: Option<bool>,
}

/// Stage 3b, the tool-face harmonics across inclination (`core::periodic`),
/// fitted to what the live tumble (the series with each band's blend)
/// leaves at every station the series was fitted to, jointly with the
/// series (`series.terms`, each with its evidence prior). Validated by 30°
/// tool-face blocks of all bands' stations at once: each block is scored
/// with the band's blend and the harmonics both fitted without it.
/// The second-order prior (`periodic::Counts::SECOND_ORDER`, vanishing) is
/// kept where it stands (`candidate_order`: tried, a band at
/// `PRIOR_MIN_TILT_DEG` or more, and no rival, no harmonics included,
/// better by `PRIOR_DISPLACED_Z` standard errors); elsewhere the
/// harmonic counts and the envelope (of `envelopes`) with the best score,
/// where they beat the blend alone. Returned with the harmonics fitted
/// without each block (for `rescore_with_harmonics`). `None`, with the
/// reason in `notes`, where nothing is kept.
pub fn periodic_stage(
    g: &GlobalStage,
    bands: &[BandFit],
    series: &SeriesFit,
    choice: &HarmonicsChoice,
    notes: &mut Vec<String>,
) -> Option<(PeriodicRecord, Vec<periodic::Solution>)> {
    let envelopes = choice.envelopes;
    let live = &TumbleSeries::from_record(&series.record);
    let stations = series.stations(g, bands);
    let joint = joint_note(&stations, series.terms.len());
    if !stations.iter().all(|s| g.validates(s.index)) {
        notes.push(
            "tool-face harmonics left out: references declared weaker than EF+PF's direction \
             (1σ 1e-3) cannot weigh them"
                .into(),
        );
        return None;
    }
    let (blocks, held) = periodic_inputs(g, bands, live, stations, envelopes);
    let terms = &series.terms;
    let scored = held.len().max(1) as f64;
    // The tumble's score without harmonics, per station; each candidate's
    // is this times its mean ratio over bands (`per_band_score`).
    let mut band_without = vec![0.0; bands.len()];
    for h in &held {
        band_without[h.band] += g.held_out(h.station, &h.before).score;
    }
    let without = band_without.iter().sum::<f64>() / scored;
    let counts = admissible_counts(bands, choice.axial, notes);
    let mut totals = Vec::new();
    let mut scores = Vec::new();
    let mut folds_of = Vec::new();
    for (&envelope, blocks) in envelopes.iter().zip(&blocks) {
        let mut total = periodic::PeriodicSums::new(envelope);
        for b in blocks {
            total.add(b);
        }
        let reduced_folds = held_out_folds(&total, blocks, terms, notes);
        totals.push(total);
        let Some(reduced_folds) = reduced_folds else {
            continue;
        };
        for (c, score, folds) in score_counts(g, &held, &reduced_folds, &counts, &band_without) {
            scores.push((envelope, c, score * without));
            folds_of.push(folds);
        }
    }
    if scores.is_empty() || held.is_empty() {
        notes.push(
            "tool-face harmonics left out: no count of them is determined by these bands \
             (too few tool faces or inclinations)"
                .into(),
        );
        return None;
    }
    let inputs = PriorInputs::new(g, &held, &band_without);
    let (order, prior) = candidate_order(&inputs, &scores, &folds_of, without, notes);
    if order.is_empty() {
        let best = (0..scores.len()).min_by(|&a, &b| scores[a].2.total_cmp(&scores[b].2));
        notes.push(format!(
            "tool-face harmonics left out: none beats the tumble without them on held-out \
             tool-face blocks ({without:.3}; {})",
            best_text(&scores, best.unwrap_or(0))
        ));
        return None;
    }
    let solve = |envelope: periodic::Envelope, counts: periodic::Counts| {
        let total: &periodic::PeriodicSums =
            &totals[envelopes.iter().position(|&e| e == envelope)?];
        Some(total.reduced(terms)?.solve(counts)?.coefficients)
    };
    let (best, coefficients) = plausible_best(&scores, order, solve, notes)?;
    if let Some((_, note)) = prior.filter(|p| p.0 == best) {
        notes.push(note);
    }
    let (envelope, counts, _) = scores[best];
    notes.push(kept_note(envelopes, &scores, best, without));
    notes.push(joint);
    Some((
        periodic_record(counts, envelope, &coefficients, without, &scores),
        folds_of.swap_remove(best),
    ))
}

/// The note on the stations of the harmonics' joint fit with the series.
fn joint_note(stations: &[FitStation], terms: usize) -> String {
    let with_harmonics = stations.iter().filter(|s| s.toolface.is_some()).count();
    format!(
        "tool-face harmonics fitted jointly with the series across inclination (its {terms} \
         terms in I, with the evidence prior where the series keeps it), at {with_harmonics} \
         stations of the series; {} without a tool face took the series alone",
        stations.len() - with_harmonics
    )
}

/// The harmonics' equations without each tool-face block of `total`, the
/// series' `terms` solved out; `None`, with a note, where the series is
/// singular without one.
fn held_out_folds(
    total: &periodic::PeriodicSums,
    blocks: &[periodic::PeriodicSums],
    terms: &[periodic::SeriesTerm],
    notes: &mut Vec<String>,
) -> Option<Vec<periodic::Reduced>> {
    let folds: Option<Vec<periodic::Reduced>> = blocks
        .iter()
        .map(|b| total.without(b).reduced(terms))
        .collect();
    if folds.is_none() {
        notes.push(format!(
            "tool-face harmonics ({} envelope) not tried: the series across inclination is \
             singular without a tool-face block",
            total.envelope().name()
        ));
    }
    folds
}

/// The note on the harmonics kept, `scores[best]`.
fn kept_note(
    envelopes: &[periodic::Envelope],
    scores: &[(periodic::Envelope, periodic::Counts, f64)],
    best: usize,
    without: f64,
) -> String {
    let (envelope, counts, score) = scores[best];
    // The same counts on the other axes, where tried.
    let other = periodic::Counts {
        axial: !counts.axial,
        ..counts
    };
    let other = scores
        .iter()
        .find(|s| s.0 == envelope && s.1 == other)
        .map(|s| {
            let axes = if other.axial {
                "on every axis"
            } else {
                "not on the tool axis (z)"
            };
            format!("; {axes} {:.3}", s.2)
        })
        .unwrap_or_default();
    let lists = match envelopes {
        [periodic::Envelope::Free] => "cross_validation",
        [periodic::Envelope::Vanishing] => "cross_validation_vanishing",
        _ => "cross_validation and cross_validation_vanishing",
    };
    // Which of each list's two forms hold what was tried.
    let (on, off) = (
        scores.iter().any(|s| s.1.axial),
        scores.iter().any(|s| !s.1.axial),
    );
    let axes = match (on, off) {
        (true, true) => ", each also _off_axis",
        (false, _) => " (each _off_axis)",
        (true, false) => "",
    };
    format!(
        "tool-face harmonics kept, {}: held out {score:.3} against {without:.3} without them{other} \
         (the first plausible of {} candidates tried, the prior first where it stands, then by score: tumble.periodic.{lists}{axes})",
        counts_text(envelope, counts),
        scores.len(),
    )
}

/// The first of the candidates `scores[order]` with coefficients from
/// `solve` that a calibration file may hold: one that has none gives way
/// to the next, named in `notes` (as is none left).
fn plausible_best(
    scores: &[(periodic::Envelope, periodic::Counts, f64)],
    order: Vec<usize>,
    solve: impl Fn(
        periodic::Envelope,
        periodic::Counts,
    ) -> Option<[[f64; periodic::MAX_TERMS]; periodic::SERIES]>,
    notes: &mut Vec<String>,
) -> Option<(usize, [[f64; periodic::MAX_TERMS]; periodic::SERIES])> {
    let limit = crate::core::calibration::limits::PERIODIC_G;
    let mut implausible = Vec::new();
    let chosen = order.into_iter().find_map(|b| {
        let (envelope, counts, _) = scores[b];
        let Some(coefficients) = solve(envelope, counts) else {
            implausible.push(format!(
                "{} (singular on all stations)",
                counts_text(envelope, counts)
            ));
            return None;
        };
        if coefficients
            .iter()
            .flatten()
            .any(|c| c.is_nan() || c.abs() > limit)
        {
            implausible.push(counts_text(envelope, counts));
            return None;
        }
        Some((b, coefficients))
    });
    if !implausible.is_empty() {
        notes.push(format!(
            "tool-face harmonics passed over, {}: a coefficient beyond the plausible ±{limit} g \
             or none at all",
            implausible.join("; ")
        ));
    }
    if chosen.is_none() {
        notes.push(
            "tool-face harmonics left out: no candidate that beats the tumble has plausible \
             coefficients"
                .into(),
        );
    }
    chosen
}

/// Each determined count's held-out score relative to the tumble without
/// harmonics (`per_band_score`), with its fits without each block.
fn score_counts(
    g: &GlobalStage,
    held: &[PeriodicHeldOut],
    reduced_folds: &[periodic::Reduced],
    counts: &[periodic::Counts],
    band_without: &[f64],
) -> Vec<(periodic::Counts, f64, Vec<periodic::Solution>)> {
    counts
        .iter()
        .filter_map(|&c| {
            let folds: Vec<_> = reduced_folds
                .iter()
                .map(|r| r.solve(c))
                .collect::<Option<_>>()?;
            Some((c, per_band_score(g, held, &folds, band_without), folds))
        })
        .collect()
}

fn periodic_record(
    counts: periodic::Counts,
    envelope: periodic::Envelope,
    coefficients: &[[f64; periodic::MAX_TERMS]; periodic::SERIES],
    without: f64,
    scores: &[(periodic::Envelope, periodic::Counts, f64)],
) -> PeriodicRecord {
    let tried = |e: periodic::Envelope, axial: bool| {
        scores
            .iter()
            .filter(|s| s.0 == e && s.1.axial == axial)
            .map(|(_, c, s)| (c.two, c.three, *s))
            .collect()
    };
    PeriodicRecord {
        harmonics_2t: counts.two,
        harmonics_3t: counts.three,
        coefficients: coefficients
            .iter()
            .enumerate()
            .map(|(q, c)| c[..counts.terms(q)].to_vec())
            .collect(),
        held_out_without: without,
        cross_validation: tried(periodic::Envelope::Free, true),
        envelope,
        cross_validation_vanishing: tried(periodic::Envelope::Vanishing, true),
        tool_axis: counts.axial,
        cross_validation_off_axis: tried(periodic::Envelope::Free, false),
        cross_validation_vanishing_off_axis: tried(periodic::Envelope::Vanishing, false),
    }
}

/// Each band's held-out sums against the references themselves, after
/// the bands were fitted again to the references less the harmonics: EF+PF
/// alone (what the live path gives at that stage), and the band's own fit
/// and its blend each with the harmonics fitted without the block.
fn rescore_with_harmonics(g: &GlobalStage, bands: &mut [BandFit], folds: &[periodic::Solution]) {
    let harmonics =
        |i: usize| held_out_harmonics(g, folds, fold_of(g.stations[i].reference.toolface), i);
    for b in bands.iter_mut() {
        let Some(v) = b.validation.as_mut() else {
            continue;
        };
        let (mut efpf, mut tumble) = (HeldOutSums::default(), HeldOutSums::default());
        for &(k, c) in &v.folds {
            for &i in &split(g, &b.tumble, k).1 {
                let first = g.corrected[i];
                efpf += g.held_out(i, &first);
                tumble += g.held_out(i, &(c.apply(&first) + harmonics(i)));
            }
        }
        (v.efpf, v.tumble) = (efpf, tumble);
        if let Some(blend) = v.blend.as_mut() {
            let mut sums = HeldOutSums::default();
            for &(i, p) in &blend.held_out {
                sums += g.held_out(i, &(p + harmonics(i)));
            }
            blend.sums = sums;
        }
    }
}

/// Station `i`'s tool-face harmonics as fitted without block `block`
/// (zero where there are none, or no tool face).
fn held_out_harmonics(
    g: &GlobalStage,
    folds: &[periodic::Solution],
    block: usize,
    i: usize,
) -> Vector3<f64> {
    let first = g.corrected[i];
    match (folds.get(block), periodic::toolface_of(&first)) {
        (Some(fold), Some(toolface)) => {
            fold.correction_at(false, &first, inclination_of(&first), toolface)
        }
        _ => Vector3::zeros(),
    }
}

/// The best candidate of `scores`, for a note.
fn best_text(scores: &[(periodic::Envelope, periodic::Counts, f64)], best: usize) -> String {
    format!(
        "the best of {} counts tried, {}, {:.3}",
        scores.len(),
        counts_text(scores[best].0, scores[best].1),
        scores[best].2
    )
}

fn counts_text(envelope: periodic::Envelope, c: periodic::Counts) -> String {
    let one = |name: &str, h: Option<usize>| match h {
        Some(h) => format!("{name} with {h} in I"),
        None => format!("no {name}"),
    };
    let shape = match envelope {
        periodic::Envelope::Free => "",
        periodic::Envelope::Vanishing => " (times sinⁿ I: vanishing at vertical)",
    };
    let axes = if c.axial {
        ""
    } else {
        ", not on the tool axis (z)"
    };
    format!("{}, {}{shape}{axes}", one("2T", c.two), one("3T", c.three))
}

/// How many standard errors of the paired held-out difference a rival (the
/// best other candidate, or no harmonics) must gain over the second-order
/// prior (`periodic::Counts::SECOND_ORDER`) to displace it: one-sided,
/// with the 12 tool-face blocks as the units (about 3.5% by Student's t
/// with 11 degrees of freedom where nothing is to gain). A gain the blocks
/// cannot tell from chance does not decide.
pub const PRIOR_DISPLACED_Z: f64 = 2.0;

/// The prior stands only where a band reaches this tilt, where a
/// second-order term has a quarter of its size (sin² I = 1/4) or more.
/// Below it the term is too small to pin its four numbers: with tumbles
/// at 1.8° and 3.006° only they came out at 450-1100 µg against about 9
/// µg on the paper plan, and dI near vertical 1.06-1.08 times the floor
/// where no harmonics gave 1.01-1.04 (hostile pass). There the prior is a
/// candidate like the others.
pub const PRIOR_MIN_TILT_DEG: f64 = 30.0;

/// What the held-out scores of `candidate_order` are summed from.
struct PriorInputs<'a> {
    g: &'a GlobalStage,
    held: &'a [PeriodicHeldOut],
    band_without: &'a [f64],
}

impl<'a> PriorInputs<'a> {
    fn new(g: &'a GlobalStage, held: &'a [PeriodicHeldOut], band_without: &'a [f64]) -> Self {
        Self {
            g,
            held,
            band_without,
        }
    }

    /// Each tool-face block's share of a candidate's score
    /// (`per_band_score` is their sum) with its fits without each block,
    /// summed over bands: a block's fit is one for all bands, so their
    /// residuals are not independent; `None`: without harmonics.
    fn shares(&self, folds: Option<&[periodic::Solution]>) -> [f64; FOLDS] {
        let bands = self
            .band_without
            .iter()
            .filter(|w| **w > 0.0)
            .count()
            .max(1) as f64;
        let mut shares = [0.0; FOLDS];
        for h in self.held {
            let without = self.band_without[h.band];
            if without > 0.0 {
                let score = match folds {
                    Some(f) => h.score(self.g, f).score,
                    None => self.g.held_out(h.station, &h.before).score,
                };
                shares[h.block] += score / (bands * without);
            }
        }
        shares
    }

    /// The blocks scored, and whether a band reaches `PRIOR_MIN_TILT_DEG`.
    fn blocks_and_reach(&self) -> (Vec<usize>, bool) {
        let mut blocks: Vec<usize> = self.held.iter().map(|h| h.block).collect();
        blocks.sort_unstable();
        blocks.dedup();
        let reach = PRIOR_MIN_TILT_DEG.to_radians().sin();
        (blocks, self.held.iter().any(|h| h.inclination.1 >= reach))
    }
}

/// The standard error of the sum over `units` of `a - b`, from the units'
/// scatter; infinite with fewer than two.
fn paired_standard_error(a: &[f64], b: &[f64], units: &[usize]) -> f64 {
    let d: Vec<f64> = units.iter().map(|&u| a[u] - b[u]).collect();
    sum_standard_error(&d)
}

/// The order in which candidates are tried: the second-order prior first
/// where it stands (scored, a band at `PRIOR_MIN_TILT_DEG` or more, and
/// neither the best other candidate nor no harmonics better by
/// `PRIOR_DISPLACED_Z` standard errors), then every candidate that beats
/// the tumble without harmonics, best first (empty: none is kept). With
/// the prior's index and the note to give where it is what is kept.
fn candidate_order(
    inputs: &PriorInputs,
    scores: &[(periodic::Envelope, periodic::Counts, f64)],
    folds_of: &[Vec<periodic::Solution>],
    without: f64,
    notes: &mut Vec<String>,
) -> (Vec<usize>, Option<(usize, String)>) {
    let mut order: Vec<usize> = (0..scores.len())
        .filter(|&b| scores[b].2 < without)
        .collect();
    order.sort_by(|&a, &b| scores[a].2.total_cmp(&scores[b].2));
    let prior = scores.iter().position(|s| {
        s.0 == periodic::Envelope::Vanishing && s.1 == periodic::Counts::SECOND_ORDER
    });
    let (blocks, reach) = inputs.blocks_and_reach();
    let Some(prior) = prior.filter(|_| reach) else {
        return (order, None);
    };
    let prior_text = counts_text(scores[prior].0, scores[prior].1);
    let prior_score = scores[prior].2;
    let prior_shares = inputs.shares(Some(&folds_of[prior]));
    let best_other = (0..scores.len())
        .filter(|&b| b != prior)
        .min_by(|&a, &b| scores[a].2.total_cmp(&scores[b].2));
    let mut rivals = vec![("no harmonics".to_string(), without, inputs.shares(None))];
    if let Some(b) = best_other {
        let text = counts_text(scores[b].0, scores[b].1);
        rivals.push((text, scores[b].2, inputs.shares(Some(&folds_of[b]))));
    }
    let mut judged = Vec::new();
    for (rival, score, shares) in rivals {
        let se = paired_standard_error(&shares, &prior_shares, &blocks) * without;
        let gain = prior_score - score;
        // Where the blocks give no finite judgement the prior has no standing.
        if !(gain.is_finite() && se.is_finite()) || gain > PRIOR_DISPLACED_Z * se {
            notes.push(format!(
                "tool-face harmonics: the second-order prior ({prior_text}, held out \
                 {prior_score:.3}) gives way to {rival} ({score:.3}): better by {gain:.4}, \
                 {PRIOR_DISPLACED_Z} standard errors being {:.4}",
                PRIOR_DISPLACED_Z * se
            ));
            return (order, None);
        }
        judged.push(format!("{rival} {score:.3} (standard error {se:.4})"));
    }
    let mut note = format!(
        "tool-face harmonics: the second-order prior ({prior_text}) is kept, held out \
         {prior_score:.3}: no rival beats it by {PRIOR_DISPLACED_Z} standard errors ({})",
        judged.join(", ")
    );
    // The same terms on the tool axis too: a product of the transverse
    // components on the z sensor (`K_po a_x a_y`) is as second-order as
    // any; two numbers more, nested in the prior, need a standard error.
    let mut kept = prior;
    let axial = periodic::Counts {
        axial: true,
        ..periodic::Counts::SECOND_ORDER
    };
    if let Some(on_axis) = scores
        .iter()
        .position(|s| s.0 == periodic::Envelope::Vanishing && s.1 == axial)
    {
        let shares = inputs.shares(Some(&folds_of[on_axis]));
        let se = paired_standard_error(&shares, &prior_shares, &blocks) * without;
        let gain = prior_score - scores[on_axis].2;
        if gain.is_finite() && se.is_finite() && gain > PRIOR_AXIAL_Z * se {
            note.push_str(&format!(
                "; on the tool axis too ({:.3}): better by {gain:.4}, {PRIOR_AXIAL_Z} standard \
                 error being {:.4}",
                scores[on_axis].2,
                PRIOR_AXIAL_Z * se
            ));
            kept = on_axis;
        }
    }
    order.retain(|&b| b != kept);
    order.insert(0, kept);
    (order, Some((kept, note)))
}

/// How many standard errors of the paired held-out difference the
/// second-order prior on every axis must gain over the prior off the tool
/// axis to be kept instead: nested, two numbers more, one standard error
/// (as `MOST_HARMONICS_Z`).
pub const PRIOR_AXIAL_Z: f64 = 1.0;

/// A candidate's held-out score over the tumble's without harmonics, per
/// band, averaged over bands: every band counts alike, so that the many
/// stations near vertical, where 2T is small, do not outvote the few
/// bands where it is large.
fn per_band_score(
    g: &GlobalStage,
    held: &[PeriodicHeldOut],
    folds: &[periodic::Solution],
    band_without: &[f64],
) -> f64 {
    let mut with = vec![0.0; band_without.len()];
    for h in held {
        with[h.band] += h.score(g, folds).score;
    }
    let ratios: Vec<f64> = with
        .iter()
        .zip(band_without)
        .filter(|(_, w)| **w > 0.0)
        .map(|(a, w)| a / w)
        .collect();
    ratios.iter().sum::<f64>() / ratios.len().max(1) as f64
}

/// The harmonic counts the bands can determine. As the series across
/// inclination, a count needs more distinct inclinations than terms; and a
/// series that varies in I is pinned only where bands are near enough:
/// across a wider gap it is held constant (`MAX_PERIODIC_GAP_DEG`).
///
/// Each count on every axis and with the tool axis's (z) series held at
/// zero (`axial`: `None` both, else that one). A sensor error that is a
/// smooth function of gravity gives an axis a 2T or 3T through that
/// axis's products of the transverse components (`K a_x a_y`, `a_x³`):
/// the transverse axes have them, the tool axis only through its small
/// misalignment. Fitted there anyway, the z series take the references'
/// error along the inclination, which at 60° lies mostly along z: on
/// seeds of family (a), real stand, the calibration added 2.5-3.3 µrad
/// RMS to dI at 59.994°, most of it 2T, and 1.3-1.9 without them. A
/// rotating part or a case asymmetry can put them on z (family c): the
/// held-out blocks choose.
fn admissible_counts(
    bands: &[BandFit],
    axial: Option<bool>,
    notes: &mut Vec<String>,
) -> Vec<periodic::Counts> {
    let mut inclinations: Vec<f64> = bands
        .iter()
        .filter(|b| !b.tumble.stations.is_empty() && !b.suspect)
        .map(|b| b.tumble.inclination.to_degrees())
        .collect();
    inclinations.sort_by(f64::total_cmp);
    let gap = inclinations
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(0.0, f64::max);
    let most_terms = if gap > MAX_PERIODIC_GAP_DEG {
        notes.push(format!(
            "tool-face harmonics held constant in I: the bands leave a gap of {gap:.1}° \
             (more than {MAX_PERIODIC_GAP_DEG}°) that no series in I is pinned across"
        ));
        1
    } else {
        periodic::MAX_TERMS
    };
    let axes = axial.map_or(vec![true, false], |a| vec![a]);
    periodic::Counts::candidates()
        .into_iter()
        .flat_map(|c| {
            axes.iter()
                .map(move |&axial| periodic::Counts { axial, ..c })
        })
        .filter(|c| {
            (0..periodic::SERIES)
                .all(|q| c.terms(q) < inclinations.len() && c.terms(q) <= most_terms)
        })
        .collect()
}

/// A band station the tool-face harmonics are scored on.
struct PeriodicHeldOut {
    band: usize,
    station: usize,
    block: usize,
    /// The band's blend fitted without the station's block.
    before: Vector3<f64>,
    /// Whether the live path takes the series here, which the harmonics
    /// adjust (not where the band passes through EF+PF).
    adjusted: bool,
    inclination: (f64, f64),
    toolface: (f64, f64),
}

impl PeriodicHeldOut {
    fn score(&self, g: &GlobalStage, folds: &[periodic::Solution]) -> HeldOutSums {
        let first = g.corrected[self.station];
        let p =
            folds[self.block].correction_at(self.adjusted, &first, self.inclination, self.toolface);
        g.held_out(self.station, &(self.before + p))
    }
}

/// The harmonics' sums per tool-face block, fitted to what the live tumble
/// leaves at `stations` (each with its band, if a tumble's), and the
/// stations they are scored on: those whose band has a held-out blend.
fn periodic_inputs(
    g: &GlobalStage,
    bands: &[BandFit],
    live: &TumbleSeries,
    stations: Vec<FitStation>,
    envelopes: &[periodic::Envelope],
) -> (Vec<Vec<periodic::PeriodicSums>>, Vec<PeriodicHeldOut>) {
    let mut held_blend: Vec<Option<Vector3<f64>>> = vec![None; g.stations.len()];
    for b in bands {
        if let Some(blend) = b.validation.as_ref().and_then(|v| v.blend.as_ref()) {
            for &(i, p) in &blend.held_out {
                held_blend[i] = Some(p);
            }
        }
    }
    // Whether the series applies at each band's stations, and so took in
    // part of the harmonics there: not where the band's own fit is not
    // used (not kept, or the band passes through EF+PF).
    let series_applies: Vec<bool> = bands
        .iter()
        .map(|b| {
            let unused = b
                .validation
                .as_ref()
                .is_some_and(|v| !v.kept || v.blend.as_ref().is_some_and(|b| b.efpf));
            let in_series = live
                .band_inclinations
                .iter()
                .any(|&i| (i - b.tumble.inclination).abs() < 1e-12);
            in_series && !unused
        })
        .collect();
    let mut blocks: Vec<Vec<periodic::PeriodicSums>> = envelopes
        .iter()
        .map(|&e| vec![periodic::PeriodicSums::new(e); FOLDS])
        .collect();
    let mut held = Vec::new();
    for FitStation {
        band,
        index: i,
        toolface,
    } in stations
    {
        let across = band.is_none_or(|k| series_applies[k]);
        let first = g.corrected[i];
        // Without a tool face the harmonics' design is zero whatever it is
        // given.
        let harmonics = toolface.is_some();
        let toolface = toolface.unwrap_or((1.0, 0.0));
        let inclination = inclination_of(&first);
        let before = tumble_at(live, &first).apply(&first);
        let block = fold_of(g.stations[i].reference.toolface);
        let station = periodic::PeriodicStation {
            inclination,
            toolface,
            first: &first,
            target: &(g.references[i] - before),
            whiten: &g.whiten[i],
            across,
            harmonics,
        };
        for sums in &mut blocks {
            sums[block].add_station(&station);
        }
        if let (Some(before), Some(band), true) = (held_blend[i], band, harmonics) {
            held.push(PeriodicHeldOut {
                band,
                station: i,
                block,
                before,
                adjusted: across,
                inclination,
                toolface,
            });
        }
    }
    (blocks, held)
}

/// How far out of its standard error (squared) the held-out blocks must
/// find a weight on a band's own fit before the blend takes any: 4
/// standard errors. Below it the blocks see the own fit's nine numbers as
/// much as the sensor: fitted without a block, they put what they leave
/// of the band's tool-face pattern into it, and the blocks can favour the
/// own fit where the series is better (probe: family (a) seed 24 at
/// 10.008°, z² 11.5 for a weight of 0.80, 1.099 of the exact form on the
/// test points where the series alone gives 1.001). A series that misses
/// a band stands out by far more.
const OWN_FIT_Z2: f64 = 16.0;

/// How much of its own fit a band keeps over the series, from its held-out
/// blocks: for each block, the series fitted without the block's stations
/// and the band's correction fitted without them, blended `s + α (own -
/// s)`; α minimises the blend's held-out score over all blocks, shrunk by
/// `1 - OWN_FIT_Z2/z²`, in [0, 1]. With α, each block's blend (the series
/// taken at the band's inclination) and the blend's held-out sums; where
/// the band keeps its own fit, why
/// (`None` where there is nothing to say: no blocks, or nothing to blend).
/// Or, where it validates better, the series and the band's mean tilt
/// against it (`unit_tilt`). `series_here`: the series at the band, `None`
/// where what the band leaves would spread too far (`tilt_spread`), and
/// the band keeps the series.
fn own_weight(
    g: &GlobalStage,
    band: &BandFit,
    sums: &SeriesSums,
    index: usize,
    harmonics: usize,
    series_here: Option<&Correction>,
) -> Result<Blend, Option<String>> {
    let tv = band.validation.as_ref().ok_or(None)?;
    // Where the references are declared weaker than EF+PF's direction, the
    // held-out score cannot see the series' error along that direction;
    // the band's own fit leans on the geometry there, and stays.
    let validates = band.tumble.stations.iter().all(|&i| g.validates(i));
    if tv.folds.is_empty() {
        return Err(None);
    }
    if !validates {
        return Err(Some(
            "the band keeps its own fit over the series: its references are declared weaker \
             than EF+PF's direction (1σ 1e-3), so its held-out blocks cannot weigh the two"
                .into(),
        ));
    }
    // Per block: the series' and the band's corrections without it.
    let mut pairs = Vec::new();
    for &(k, own) in &tv.folds {
        let own = if tv.kept { own } else { Correction::NONE };
        let coefficients = sums
            .without_band_block(index, k)
            .solve(harmonics, &sums.relevance)
            .ok_or_else(|| {
                Some(format!(
                    "the band keeps its own fit over the series: the series without \
                     tool-face block {k} is singular"
                ))
            })?;
        pairs.push((k, series_at(&coefficients, band.tumble.inclination), own));
    }
    let test = |k: usize| {
        band.tumble
            .stations
            .iter()
            .copied()
            .filter(move |&i| fold_of(g.stations[i].reference.toolface) == k)
    };
    // What is left of a band's tilt offset after the shared errors' fit
    // is in every one of its held-out blocks alike: they would score the
    // band's own fit taking it as if it were the sensor's, and the series,
    // fitted across inclinations, cannot take it (probe: family (c) seed
    // 25, 59.994°, 1.19 times the exact form with the band's own fit, 1.05
    // with the series). The band keeps the series.
    // Nor where what the band leaves would reach far beyond it
    // (`tilt_spread`): its own numbers there are mostly a radial scale.
    let Some(series_here) = series_here else {
        return Ok(blend_of(g, band, tv, pairs, 0.0));
    };
    if g.references_share_offsets {
        return Ok(blend_of(g, band, tv, pairs, 0.0));
    }
    let alpha = held_out_weight(g, &pairs, test, OWN_FIT_Z2).ok_or(None)?;
    let own = blend_of(g, band, tv, pairs.clone(), alpha);
    // The band's mean tilt over the series: one number where the own fit
    // has nine, so that a band whose references all lean one way against
    // the series is taken where the nine numbers' noise would hide it.
    let Some(tilt) = unit_tilt(band.tumble.inclination) else {
        return Ok(own);
    };
    let tilted: Vec<_> = pairs
        .iter()
        .map(|&(k, from_series, _)| {
            let others = band
                .tumble
                .stations
                .iter()
                .copied()
                .filter(|&i| fold_of(g.stations[i].reference.toolface) != k);
            let delta = band_tilt(g, others, &from_series, &tilt);
            let (series, unit) = (from_series.to_array(), tilt.to_array());
            let along = std::array::from_fn(|q| series[q] + delta * unit[q]);
            (k, from_series, Correction::from_array(&along))
        })
        .collect();
    let Some(beta) = held_out_weight(g, &tilted, test, TILT_Z2) else {
        return Ok(own);
    };
    let by_tilt = blend_of(g, band, tv, tilted, beta);
    if by_tilt.efpf || by_tilt.sums.score >= own.sums.score {
        return Ok(own);
    }
    let delta = band_tilt(g, band.tumble.stations.iter().copied(), series_here, &tilt);
    Ok(Blend {
        tilt: Some(beta * delta),
        ..by_tilt
    })
}

/// How far out of its standard error (squared) the held-out blocks must
/// find a weight on a band's mean tilt over the series before the blend
/// takes any: 2 standard errors. One number, orthogonal to every tool-face
/// pattern, has none of the own fit's reasons for more (`OWN_FIT_Z2`).
const TILT_Z2: f64 = 4.0;

/// The weight `w` on each block's `(series, candidate)` that minimises the
/// held-out score of `s + w (candidate - s)` over the blocks' stations
/// (`test(k)`), shrunk by the positive part of `1 - threshold/z²`, in
/// [0, 1]; `None` where the blocks hold nothing to weigh.
fn held_out_weight<I: Iterator<Item = usize>>(
    g: &GlobalStage,
    pairs: &[(usize, Correction, Correction)],
    test: impl Fn(usize) -> I,
    threshold: f64,
) -> Option<f64> {
    let (mut num, mut den, mut series_sq, mut terms) = (0.0, 0.0, 0.0, 0usize);
    for &(k, from_series, candidate) in pairs {
        for i in test(k) {
            let first = g.corrected[i];
            let p_s = from_series.apply(&first);
            let d = candidate.apply(&first) - p_s;
            let r0 = p_s - g.references[i];
            num -= g.tangential_dot(i, &r0, &d);
            den += g.tangential_dot(i, &d, &d);
            series_sq += g.tangential_dot(i, &r0, &r0);
            terms += 2;
        }
    }
    if den <= 0.0 || terms < 2 {
        return None;
    }
    // The weight is itself estimated from the held-out stations: z² is how
    // far it stands out of its own standard error, with the residual's
    // scatter measured rather than assumed. The shrink makes a weight the
    // blocks cannot tell from 0 add the band's stand errors back no more
    // than its evidence says.
    let fitted = num / den;
    let scatter = ((series_sq - num * num / den) / (terms - 1) as f64).max(f64::MIN_POSITIVE);
    let z2 = fitted * fitted * den / scatter;
    let shrink = (1.0 - threshold / z2).max(0.0);
    Some((fitted * shrink).clamp(0.0, 1.0))
}

/// A tilt of 1 (radian) about the tool-face axis at a band of
/// `inclination` as a correction of the band's EF+PF output: gravity
/// moved along `∂G/∂I = (cos I cos T, cos I sin T, sin I)`, the radial
/// part by `cot I` on the transverse axes and the axial by `m_z = sin I`,
/// which keeps |G|. `None` within `NEAR_BAND_DEG` of vertical or upside
/// down, where the radial part has no direction to scale.
fn unit_tilt(inclination: f64) -> Option<Correction> {
    let (sin_i, cos_i) = inclination.sin_cos();
    (sin_i > NEAR_BAND_DEG.to_radians().sin()).then(|| {
        let radial = cos_i / sin_i;
        Correction::from_array(&[radial, 0.0, 0.0, radial, 0.0, 0.0, 0.0, 0.0, sin_i])
    })
}

/// How far a band's mean tilt, kept as its residual (`unit_tilt`: `cot I`
/// of the band on the transverse scales), reaches where the live path
/// interpolates it (linearly in `1 - cos I` to the neighbouring bands,
/// held past the end ones): the largest `sin I · w(I)` over the band's
/// `sin I`, `w` the band's weight at I, against the 1 it has at the band.
/// Near vertical a tilt is a radial scale of `cot I` times it, which a
/// distant neighbour carries far: a 0.594° band beside 30.006° spreads it
/// elevenfold at 7°, and 0.01° of references at 179.468° put 0.4° into
/// dI at 150° (hostile pass). `knots`: every band's inclination, ascending.
fn tilt_spread(knots: &[f64], inclination: f64) -> f64 {
    let versine = |i: f64| 1.0 - i.cos();
    let at = inclination.sin();
    let below = knots.iter().rev().copied().find(|&k| k < inclination);
    let above = knots.iter().copied().find(|&k| k > inclination);
    let mut worst: f64 = 1.0;
    for (to, neighbour) in [(below, 0.0), (above, std::f64::consts::PI)] {
        let end = to.unwrap_or(neighbour);
        for k in 1..=TILT_SPREAD_STEPS {
            let i = inclination + (end - inclination) * k as f64 / TILT_SPREAD_STEPS as f64;
            let weight = match to {
                Some(n) => {
                    1.0 - (versine(i) - versine(inclination)) / (versine(n) - versine(inclination))
                }
                None => 1.0,
            };
            worst = worst.max(i.sin().abs() * weight / at);
        }
    }
    worst
}

/// Points on each side of a band at which `tilt_spread` looks.
const TILT_SPREAD_STEPS: usize = 64;

/// The most what a band leaves of the series (its own fit's or its mean
/// tilt) may spread (`tilt_spread`) and be kept; beyond it the band keeps
/// the series. On the paper plan every band is within 1.3.
const MAX_TILT_SPREAD: f64 = 2.0;

/// The tilt (radians, as `unit_tilt` scales it) that best takes the
/// residuals of `stations` after `series`, each weighted by its stated
/// variances along inclination and tool face.
fn band_tilt(
    g: &GlobalStage,
    stations: impl Iterator<Item = usize>,
    series: &Correction,
    tilt: &Correction,
) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for i in stations {
        let first = g.corrected[i];
        let r0 = series.apply(&first) - g.references[i];
        let d = tilt.apply(&first) - first;
        num -= g.tangential_dot(i, &r0, &d);
        den += g.tangential_dot(i, &d, &d);
    }
    if den > 0.0 { num / den } else { 0.0 }
}

/// The blend of `weight` on each block of `pairs` (block, series, own
/// fit), with its held-out sums; EF+PF where it does not beat EF+PF.
fn blend_of(
    g: &GlobalStage,
    band: &BandFit,
    tv: &TumbleValidation,
    pairs: Vec<(usize, Correction, Correction)>,
    alpha: f64,
) -> Blend {
    let mut blend = Blend {
        alpha,
        efpf: false,
        tilt: None,
        sums: HeldOutSums::default(),
        held_out: Vec::new(),
    };
    for (k, from_series, own) in pairs {
        let (s, o) = (from_series.to_array(), own.to_array());
        let c = Correction::from_array(&std::array::from_fn(|q| s[q] + alpha * (o[q] - s[q])));
        for &i in &band.tumble.stations {
            if fold_of(g.stations[i].reference.toolface) == k {
                let predicted = c.apply(&g.corrected[i]);
                blend.sums += g.held_out(i, &predicted);
                blend.held_out.push((i, predicted));
            }
        }
    }
    // A blend no better than EF+PF on the band's blocks (the shrink can
    // leave one so) is not applied: the band passes through EF+PF, as the
    // stage it then records.
    if blend.sums.score >= tv.efpf.score {
        blend = Blend {
            alpha: 1.0,
            efpf: true,
            tilt: None,
            sums: tv.efpf,
            held_out: blend
                .held_out
                .iter()
                .map(|&(i, _)| (i, g.corrected[i]))
                .collect(),
        };
    }
    blend
}

/// A band's correction as the series and its own fit blended.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Blend {
    /// The weight of the band's own fit, 0 (the series) to 1 (its own).
    pub alpha: f64,
    /// The band passes through EF+PF instead (no blend beat it).
    pub efpf: bool,
    /// Instead of its own fit, the band takes its mean tilt over the
    /// series (radians, `unit_tilt`'s scale; `alpha` its weight, which
    /// this includes) where that validates better.
    pub tilt: Option<f64>,
    /// The blend's held-out sums.
    pub sums: HeldOutSums,
    /// Each of the band's stations with its held-out prediction: the
    /// blend fitted without the station's block (EF+PF's output where the
    /// band passes through EF+PF).
    pub held_out: Vec<(usize, Vector3<f64>)>,
}

/// Station `i` after the tumble stage as the live path applies it: the
/// series with the band's blend, and the tool-face harmonics.
fn live_tumble(g: &GlobalStage, series: &TumbleSeries, i: usize) -> Vector3<f64> {
    let first = g.corrected[i];
    tumble_at(series, &first).apply(&first) + g.periodic[i]
}

/// Station `i`'s balance-stage input: its stage-before output `corrected`
/// minus its reference, with its weight.
fn residual_of(g: &GlobalStage, i: usize, corrected: Vector3<f64>) -> Residual {
    Residual {
        toolface_deg: g.stations[i].reference.toolface.to_degrees(),
        gravity: g.references[i],
        residual: corrected - g.references[i],
        whiten: g.whiten[i],
    }
}

/// The balance cells scored on each tool-face block they were not fitted
/// to, on top of the stage before as it is used (the tumble where it
/// validated, EF+PF where not).
fn validate_balance(g: &GlobalStage, t: &Tumble, tumble: &TumbleValidation) -> HeldOutSums {
    let mut sum = HeldOutSums::default();
    for &(k, fold_tumble) in &tumble.folds {
        let (train, test) = split(g, t, k);
        // As in `balance_stage`, the cells take what the band's own fit
        // leaves. They are scored on top of that fit, not of its blend with
        // the series: a fit without a block takes some of the block's
        // tool-face harmonics into its own numbers, and the cells fitted
        // beside it make up for that, which the blend has no part in.
        // The harmonics too are those fitted without the block.
        let before = if tumble.kept {
            fold_tumble
        } else {
            Correction::NONE
        };
        let first = |i: usize| {
            before.apply(&g.corrected[i]) + held_out_harmonics(g, &g.periodic_folds, k, i)
        };
        let res: Vec<Residual> = train.iter().map(|&i| residual_of(g, i, first(i))).collect();
        let cells = gated_cells(&res).1.ok();
        for &i in &test {
            let first = first(i);
            let predicted = match &cells {
                Some(c) => {
                    first - balance::blend(c, g.stations[i].reference.toolface.to_degrees()) * first
                }
                None => first,
            };
            sum += g.held_out(i, &predicted);
        }
    }
    sum
}

/// What the tumble did at a band, with the held-out scores of the stage
/// it applies (`tumble`) and of EF+PF.
fn tumble_text(tv: &TumbleValidation, used: bool, tumble: f64, efpf: f64) -> String {
    let own_score = tv.tumble.score / tv.tumble.stations.max(1) as f64;
    let verb = if used { "beats" } else { "does not beat" };
    match &tv.blend {
        // The tumble's score is EF+PF's then: say what happened instead.
        Some(b) if b.efpf => format!(
            "neither the band's own fit ({own_score:.3}) nor its blend with the series beats \
             EF+PF ({efpf:.3}): the band passes through EF+PF"
        ),
        Some(Blend {
            tilt: Some(tilt), ..
        }) => format!(
            "the tumble (the series across inclination and the band's mean tilt against it, \
             {:.2} µrad, which its held-out blocks prefer to its own fit, {own_score:.3}) \
             {verb} EF+PF ({tumble:.3} against {efpf:.3})",
            tilt * 1e6
        ),
        Some(b) if tv.kept => format!(
            "the tumble (the series across inclination with {:.2} of the band's own fit; the own \
             fit alone {own_score:.3}) {verb} EF+PF ({tumble:.3} against {efpf:.3})",
            b.alpha
        ),
        Some(b) => format!(
            "the tumble (the series across inclination with {:.2} of EF+PF; the band's own fit \
             {own_score:.3} does not beat EF+PF) {verb} EF+PF ({tumble:.3} against {efpf:.3})",
            b.alpha
        ),
        None => format!("the tumble {verb} EF+PF ({tumble:.3} against {efpf:.3})"),
    }
}

/// The band's validation record and whether its balance cells are used.
fn validate_band(
    g: &GlobalStage,
    band: &BandFit,
    cells_fitted: bool,
) -> (Option<ValidationRecord>, bool) {
    let Some(tv) = &band.validation else {
        return (None, false);
    };
    if tv.folds.is_empty() {
        let record = ValidationRecord {
            folds: 0,
            scores: vec![],
            chosen: Stage::EfPf.name().into(),
            reason: "the band's stations cannot be held out by tool-face blocks; the simpler stage is kept".into(),
            calibration_sigma_g: 0.0,
        };
        return (Some(record), false);
    }
    // The tumble as the live path uses it: blended with the series where
    // the blend validated.
    let tumble = tv.blend.as_ref().map_or(tv.tumble, |b| b.sums);
    let tumble_used = tumble.score < tv.efpf.score;
    // The cells are scored against the band's own fit (`validate_balance`).
    let before = if tv.kept { tv.tumble } else { tv.efpf };
    let balance = validate_balance(g, &band.tumble, tv);
    let scores = vec![
        tv.efpf.record(candidate::EFPF),
        tumble.record(candidate::TUMBLE),
        balance.record(candidate::BALANCE),
    ];
    // The cells must beat the band's own fit they are fitted beside, and
    // the tumble the band applies (the blend), as every later stage must
    // beat the one before. Before the tool-face harmonics took the 2T,
    // requiring the blend as well lost cells where they helped; with them,
    // cells that beat only the own fit were kept where the blend was
    // better, and were worse on test points (README).
    let through_efpf = tv.blend.as_ref().is_some_and(|b| b.efpf);
    let keep = cells_fitted
        && !through_efpf
        && balance.score < before.score
        // Means: the blend and the cells need not have scored the same stations.
        && scores[2].score < scores[1].score;
    let (chosen, kept) = match (keep, tumble_used) {
        (true, _) => (Stage::Balance, balance),
        (false, true) => (Stage::Tumble, tumble),
        (false, false) => (Stage::EfPf, tv.efpf),
    };
    let tumble_clause = tumble_text(tv, tumble_used, scores[1].score, scores[0].score);
    let reason = format!(
        "held out by {} tool-face blocks of {}°: {tumble_clause}; the balance cells {}",
        tv.folds.len(),
        360 / FOLDS,
        if !cells_fitted {
            "were not fitted (see the quadrants)".to_string()
        } else {
            let (own, tumble, balance) = (
                before.score / before.stations.max(1) as f64,
                scores[1].score,
                scores[2].score,
            );
            if keep {
                format!(
                    "score {balance:.3}: they beat the band's own fit they are fitted on ({own:.3}) and the tumble applied ({tumble:.3})"
                )
            } else {
                format!(
                    "score {balance:.3}, not kept: they must beat the band's own fit they are fitted on ({own:.3}) and the tumble applied ({tumble:.3})"
                )
            }
        },
    );
    let record = ValidationRecord {
        folds: tv.folds.len(),
        scores,
        chosen: chosen.name().into(),
        reason,
        calibration_sigma_g: {
            let [along_i, along_t] = kept.calibration_variance();
            ((along_i + along_t) / 2.0).sqrt()
        },
    };
    (Some(record), keep)
}

/// RMS of what `cells`, blended as the live correction blends them, leave.
fn after_cells(cells: &[Matrix3<f64>; 4], res: &[Residual]) -> f64 {
    rms(res.iter().map(|r| r.after(cells).norm()))
}

type Cells = (
    [Result<Matrix3<f64>, CellError>; 4],
    Result<[Matrix3<f64>; 4], CellError>,
);

/// Both variants' cells of one band, through the significance gate.
///
/// Gate (an F test), joined by the held-out validation (`validate_band`):
/// the cells' 36 numbers must explain more of the whitened residual than the
/// same number of noise directions would. The noise level comes from what
/// the cells leave, so it includes what the stated errors miss. The F value
/// also sets the shrinkage; the validation decides whether the band uses
/// the cells at all.
fn gated_cells(res: &[Residual]) -> Cells {
    let three: [_; 4] = std::array::from_fn(|q| balance::three_point_cell(q, res));
    let all = match balance::all_station_cells(res) {
        Ok(cells) => cells,
        Err(e) => return (three, Err(e)),
    };
    let before: f64 = res
        .iter()
        .map(|r| (r.whiten * r.residual).norm_squared())
        .sum();
    let left: f64 = res
        .iter()
        .map(|r| (r.whiten * r.after(&all)).norm_squared())
        .sum();
    let dof = (3 * res.len()).saturating_sub(36);
    let f = ((before - left) / 36.0) / (left / dof.max(1) as f64);
    let refused = if dof < 36 {
        // With fewer equations to spare than unknowns, the noise level
        // cannot be told from what the cells leave: no test, no cells.
        CellError::TooFewStations {
            stations: res.len(),
            dof,
        }
    } else if f < BALANCE_SIGNIFICANCE {
        CellError::NotSignificant {
            f,
            threshold: BALANCE_SIGNIFICANCE,
        }
    } else {
        // Positive-part James-Stein shrinkage: the all-stations cells are
        // scaled by 1 - 1/F, so that cells fitted mostly to noise (a stand's
        // positioning error) add less of it back.
        let keep = 1.0 - 1.0 / f;
        return (three, Ok(all.map(|c| c * keep)));
    };
    ([(); 4].map(|_| Err(refused.clone())), Err(refused))
}

fn cell_record(r: Result<&Matrix3<f64>, &CellError>) -> CellRecord {
    match r {
        Ok(m) => CellRecord {
            matrix: Some(rows_of(m)),
            reason: None,
        },
        Err(e) => CellRecord {
            matrix: None,
            reason: Some(e.to_string()),
        },
    }
}

fn quadrant_records(g: &GlobalStage, band: &BandFit, cells: &Cells) -> Vec<QuadrantRecord> {
    let (three, all) = cells;
    (0..4)
        .map(|q| {
            let positions = balance::balance_positions_deg()[3 * q..3 * q + 3]
                .iter()
                .copied()
                .filter(|p| {
                    band.tumble.stations.iter().any(|&i| {
                        crate::core::attitude::angle_difference(
                            g.stations[i].reference.toolface,
                            p.to_radians(),
                        )
                        .to_degrees()
                        .abs()
                            <= balance::POSITION_TOLERANCE_DEG
                    })
                })
                .collect();
            QuadrantRecord {
                stations: band.quadrants[q],
                balance_positions_deg: positions,
                three_point: cell_record(three[q].as_ref()),
                all_stations: cell_record(all.as_ref().map(|a| &a[q])),
            }
        })
        .collect()
}

/// What the balance cells of `band` are fitted to: what the band's own
/// tumble leaves (the tool-face harmonics beyond 1T), not what the series
/// leaves there, whose own error at the band is not the cells' to carry
/// between bands. `None` without a series.
fn cell_inputs(
    g: &GlobalStage,
    band: &BandFit,
    series: Option<&TumbleSeries>,
) -> Option<Vec<Residual>> {
    let own = band.used_correction();
    let series = series?;
    let residuals = band.tumble.stations.iter().map(|&i| {
        let first = g.corrected[i];
        let before = match &own {
            Some(c) => c.apply(&first),
            None => tumble_at(series, &first).apply(&first),
        };
        residual_of(g, i, before + g.periodic[i])
    });
    Some(residuals.collect())
}

/// Stage 4, the equiangular balance cells of one band, and its record.
pub fn balance_stage(g: &GlobalStage, band: BandFit, series: Option<&TumbleSeries>) -> BandRecord {
    let t = &band.tumble;
    let efpf_g = rms(t
        .stations
        .iter()
        .map(|&i| (g.corrected[i] - g.references[i]).norm()));
    let residuals = cell_inputs(g, &band, series);
    let mut cells: Cells = match &residuals {
        Some(res) => gated_cells(res),
        None => (
            [(); 4].map(|_| Err(CellError::NoTumble)),
            Err(CellError::NoTumble),
        ),
    };
    let (validation, keep_cells) = validate_band(g, &band, cells.1.is_ok());
    if !keep_cells && cells.1.is_ok() {
        // The paper's three-point cells cannot be held out (their three
        // stations define them): they are used only where the band's
        // all-station cells validated.
        let refused = CellError::NotValidated;
        cells = ([(); 4].map(|_| Err(refused.clone())), Err(refused));
    }
    let three_ok: Option<[Matrix3<f64>; 4]> = cells
        .0
        .iter()
        .map(|c| c.as_ref().ok().copied())
        .collect::<Option<Vec<_>>>()
        .map(|v| v.try_into().expect("four cells"));
    // The stage RMS as the corrector applies the stages: the tumble as the
    // series and the band's blend give it, the cells on top.
    let live: Option<Vec<Residual>> = series.map(|s| {
        t.stations
            .iter()
            .map(|&i| residual_of(g, i, live_tumble(g, s, i)))
            .collect()
    });
    let res = live.as_deref();
    let stage_rms = StageRms {
        efpf_g,
        tumble_g: res.map(|r| rms(r.iter().map(|r| r.residual.norm()))),
        three_point_g: res.zip(three_ok.as_ref()).map(|(r, c)| after_cells(c, r)),
        all_stations_g: res
            .zip(cells.1.as_ref().ok())
            .map(|(r, c)| after_cells(c, r)),
    };
    let mut notes = band.notes.clone();
    for (variant, missing) in [
        (
            BalanceVariant::ThreePoint,
            cells.0.iter().any(|c| c.is_err()),
        ),
        (BalanceVariant::AllStations, cells.1.is_err()),
    ] {
        if missing && residuals.is_some() {
            notes.push(format!(
                "balance ({}) left out for this band",
                variant.name()
            ));
        }
    }
    // Every candidate far beyond the stated errors on stations it did not
    // see: the references disagree with the sensor, not the model.
    if let Some(best) = validation
        .as_ref()
        .and_then(|v| v.scores.iter().map(|s| s.score).min_by(f64::total_cmp))
        && best > IMPLAUSIBLE_HELD_OUT_SCORE
    {
        notes.push(format!(
            "warning: the best held-out score is {best:.0} (about 1 is expected): this band's \
             references disagree with the sensor far beyond the stated stand accuracy; check \
             its reference angles, or the stand accuracy"
        ));
    }
    BandRecord {
        inclination_deg: t.inclination.to_degrees(),
        stations: t.stations.len(),
        tumble: band.fit.as_ref().map(|f| BandTumbleRecord {
            x: f.axes[0].clone(),
            y: f.axes[1].clone(),
            z: f.axes[2].clone(),
            correction: f.correction.to_array(),
        }),
        quadrants: quadrant_records(g, &band, &cells),
        stage_rms,
        notes,
        validation,
    }
}

/// Stages 3 and 3b: the series across inclination with each band's blend,
/// then the tool-face harmonics; where these are kept, the bands and the
/// series fitted again to the references less the harmonics, so that the
/// part of the harmonics the first fits took in (`periodic::PeriodicSums`)
/// is not corrected twice. `g.periodic` holds each station's harmonics.
fn tumble_and_harmonics(
    g: &mut GlobalStage,
    mut bands: Vec<BandFit>,
    harmonics: Option<&HarmonicsChoice>,
    relevance: bool,
) -> (Option<TumbleRecord>, FoldSeries, Vec<BandFit>) {
    let mut series_notes = Vec::new();
    let first = series_stage(g, &mut bands, relevance, &mut series_notes);
    let mut series = first.as_ref().map(|s| s.record.clone());
    let mut beyond = first
        .as_ref()
        .map(|s| s.beyond_folds.clone())
        .unwrap_or_default();
    let mut notes = Vec::new();
    if first.is_some() && harmonics.is_none() {
        notes.push(
            "tool-face harmonics left out: not asked for (fit --no-toolface-harmonics)".into(),
        );
    }
    let kept = first.as_ref().zip(harmonics).and_then(|(fit, choice)| {
        let (p, folds) = periodic_stage(g, &bands, fit, choice, &mut notes)?;
        let mut with = fit.record.clone();
        with.periodic = Some(p.clone());
        Some((p, folds, TumbleSeries::from_record(&with)))
    });
    if let Some((periodic, folds, live)) = kept {
        for (h, first) in g.periodic.iter_mut().zip(&g.corrected) {
            if let Some((ct, st)) = periodic::toolface_of(first) {
                let (ci, si) = inclination_of(first);
                *h = live.periodic_at(ci, si, ct, st);
            }
        }
        let references = g.references.clone();
        for (r, h) in g.references.iter_mut().zip(&g.periodic) {
            *r -= h;
        }
        let mut again = refit_tumble_stage(g, &bands);
        // A band the refit leaves out had its stations in the harmonics.
        let newly_suspect = again
            .iter()
            .zip(&bands)
            .any(|(a, b)| a.suspect && !b.suspect);
        let mut refit_notes = Vec::new();
        let refit =
            series_stage(g, &mut again, relevance, &mut refit_notes).filter(|_| !newly_suspect);
        g.references = references;
        if let Some(SeriesFit {
            mut record,
            beyond_folds,
            ..
        }) = refit
        {
            beyond = beyond_folds;
            rescore_with_harmonics(g, &mut again, &folds);
            g.periodic_folds = folds;
            series_notes = refit_notes;
            notes.push(
                "bands and series fitted again to the references less the tool-face harmonics"
                    .into(),
            );
            record.periodic = Some(periodic);
            series = Some(record);
            bands = again;
        } else {
            // Without a series on the refit the first fits stand, which
            // took in part of the harmonics: they would be corrected twice.
            g.periodic.iter_mut().for_each(|h| *h = Vector3::zeros());
            notes.push(if newly_suspect {
                "tool-face harmonics left out: fitted again without them, a band's correction \
                 was no longer plausible, and the harmonics had its stations"
                    .into()
            } else {
                "tool-face harmonics left out: the series could not be fitted again without them"
                    .into()
            });
        }
    }
    g.notes.extend(series_notes);
    g.notes.extend(notes);
    (series, beyond, bands)
}

/// The lowest format that holds a fit's content: 8 with the stand's
/// shared errors fitted, 6 with the harmonics' choice of axes, 5 with the
/// stand's shared errors declared, else 4.
fn format_for(shared_fitted: bool, shared_errors: bool, periodic: Option<&PeriodicRecord>) -> u32 {
    if shared_fitted {
        record::SHARED_FIT_FORMAT_VERSION
    } else if periodic.is_some_and(PeriodicRecord::has_tool_axis_choice) {
        record::TOOL_AXIS_FORMAT_VERSION
    } else if shared_errors {
        record::SHARED_ERRORS_FORMAT_VERSION
    } else {
        record::FORMAT_VERSION
    }
}

/// The calibration's `input_hash` of these rows.
pub fn rows_hash(rows: &[FitRow]) -> String {
    record::input_hash(rows.iter().flat_map(|r| {
        let (a, i, t) = (r.accel_g, r.reference.inclination, r.reference.toolface);
        [a.x, a.y, a.z, i, t]
    }))
}

/// A station's score (residual² over its stated variance along inclination
/// and tool face, halved: about 1 where the stated errors are all) above
/// which, and above `SLIPPED_OVER_MEDIAN` times the median station's, its
/// reference is taken to have slipped. The median keeps a fit's own misfit
/// out of it: on an ideal stand (variance the noise alone) a short plan's
/// misfit scored its worst stations 30 times the median (hostile pass).
pub const SLIPPED_SCORE: f64 = 100.0;
pub const SLIPPED_OVER_MEDIAN: f64 = 100.0;

/// And more than this far off (degrees): a stand declared exact leaves the
/// noise alone in the variance, and a plan too short for its sensor left
/// stations 0.004° off by the fit's own misfit (hostile pass, family b, 5
/// µg, the short plan); a slip of 0.03° among stations good to 0.001° is
/// caught.
pub const SLIPPED_MIN_DEG: f64 = 0.005;

/// At most this share of the stations is left out as slipped: more is too
/// many to call slipped (a whole inclination or tumble off, or a stated
/// accuracy wrong), and is only named.
pub const MAX_SLIPPED_SHARE: f64 = 0.05;

/// Rounds of leaving out and fitting again (each leaves out one station
/// or more).
const MAX_SLIPPED_ROUNDS: usize = 10;

/// One station of the fit input with its score against a calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationScore {
    pub reference: Attitude,
    pub rows: usize,
    pub score: f64,
    /// How far the calibrated reading is from the reference, degrees.
    pub off_deg: f64,
}

/// Every station of `rows` scored against `cal`, its full pipeline: the
/// calibrated station mean against the reference, along inclination and
/// tool face, over the variance that `stand` and the noise pooled within
/// stations give it.
pub fn station_scores(
    cal: &Calibration,
    rows: &[FitRow],
    stand: StandAccuracy,
) -> Vec<StationScore> {
    let stations = stations::group_stations(rows);
    let noise = stations::pooled_noise(&stations)
        .filter(|&n| n > 0.0)
        .unwrap_or(cal.record.statistics.ellipsoid.radius_rms_g.max(1e-9));
    stations
        .iter()
        .map(|s| {
            let c = stand.covariance(&s.reference, s.count, noise);
            let (e_i, e_t) = s.reference.tangents();
            let (vi, vt) = (
                (e_i.transpose() * c * e_i)[0],
                (e_t.transpose() * c * e_t)[0],
            );
            let g = cal.correct(&s.mean_g, Stage::Balance).gravity_g;
            let r = g / g.norm() - s.reference.gravity();
            let (ri, rt) = (e_i.dot(&r), e_t.dot(&r));
            StationScore {
                reference: s.reference,
                rows: s.count,
                score: (ri * ri / vi + rt * rt / vt) / 2.0,
                off_deg: ri.hypot(rt).to_degrees(),
            }
        })
        .collect()
}

/// The stations whose references slipped: scored against the calibration
/// of every station, over `SLIPPED_SCORE` and `SLIPPED_OVER_MEDIAN` times
/// the median, and more than `SLIPPED_MIN_DEG` off. A station a tenth of
/// a degree off among 540 good to 0.001° scores about 5000; it would bend
/// the series there and go unnoticed. In order of score, worst first.
pub fn slipped_stations(scores: &[StationScore]) -> Vec<StationScore> {
    let mut sorted: Vec<f64> = scores.iter().map(|s| s.score).collect();
    sorted.sort_by(f64::total_cmp);
    let Some(&median) = sorted.get(sorted.len() / 2) else {
        return Vec::new();
    };
    let mut slipped: Vec<StationScore> = scores
        .iter()
        .filter(|s| {
            s.score > SLIPPED_SCORE
                && s.score > SLIPPED_OVER_MEDIAN * median
                && s.off_deg > SLIPPED_MIN_DEG
        })
        .copied()
        .collect();
    slipped.sort_by(|a, b| b.score.total_cmp(&a.score));
    slipped
}

/// Stations as the notes name them, comma-separated.
fn named_stations(stations: &[StationScore]) -> String {
    stations
        .iter()
        .map(named_station)
        .collect::<Vec<_>>()
        .join(", ")
}

fn named_station(s: &StationScore) -> String {
    format!(
        "{:.3}°/{:.3}° ({} rows, {:.4}° off, score {:.0})",
        s.reference.inclination.to_degrees(),
        s.reference.toolface.to_degrees(),
        s.rows,
        s.off_deg,
        s.score
    )
}

/// The note of a fit that left out `left_out`.
fn slipped_note(left_out: &[StationScore]) -> String {
    format!(
        "left out, their references slipped (inclination/tool face; each scored against the \
         calibration of the stations kept, over {SLIPPED_SCORE} and {SLIPPED_OVER_MEDIAN} times \
         the median, and over {SLIPPED_MIN_DEG}° off; about 1 is expected), and the fit run again \
         without them: {}",
        named_stations(left_out)
    )
}

/// The warning of a fit that found more than `limit` of its `stations` off.
fn too_many_slipped(limit: usize, stations: usize, worst: &[StationScore]) -> String {
    format!(
        "warning: more than {limit} of the {stations} stations ({:.0}%) disagree with the \
         calibration of the others far beyond the stated stand accuracy (score over \
         {SLIPPED_SCORE} and {SLIPPED_OVER_MEDIAN} times the median, and over {SLIPPED_MIN_DEG}° \
         off; about 1 is expected): too many to leave out as slipped stations; every station \
         kept. Check the references (a whole inclination or tumble off?) and the stand \
         accuracy. Worst: {}",
        MAX_SLIPPED_SHARE * 100.0,
        named_stations(worst)
    )
}

/// Fits the calibration; stations whose references slipped (above) are
/// left out and the fit run again without them, in rounds: each round
/// leaves out the worst station and those within a tenth of its score,
/// and scores the rest against the fit without them, since a grossly
/// slipped station bends the fit enough to push good ones over the line
/// (five stations 10° off pushed 30 more over it, hostile pass). The note
/// names each. The input hash stays that of all `rows`: it names the input
/// given.
pub fn fit(rows: &[FitRow], options: &FitOptions) -> Result<Calibration, FitError> {
    let first = fit_every_row(rows, options)?;
    if !options.leave_out_slipped {
        return Ok(first);
    }
    let stations = first.record.statistics.stations;
    let limit = (MAX_SLIPPED_SHARE * stations as f64).floor() as usize;
    let mut left_out: Vec<StationScore> = Vec::new();
    let mut kept: Vec<FitRow> = rows.to_vec();
    let mut current = first.clone();
    let mut warning = None;
    // Still over the line when the rounds are spent: kept, and said so.
    let mut still = Vec::new();
    for round in 0..=MAX_SLIPPED_ROUNDS {
        let slipped = slipped_stations(&station_scores(&current, &kept, options.stand_accuracy));
        let Some(worst) = slipped.first().map(|s| s.score) else {
            break;
        };
        if round == MAX_SLIPPED_ROUNDS {
            still = slipped;
            break;
        }
        let round: Vec<StationScore> = slipped
            .into_iter()
            .filter(|s| s.score >= worst / 10.0)
            .collect();
        if left_out.len() + round.len() > limit {
            let worst: Vec<StationScore> = left_out.iter().chain(&round).take(5).copied().collect();
            warning = Some(too_many_slipped(limit, stations, &worst));
            break;
        }
        let keys: Vec<(i64, i64)> = round.iter().map(|s| station_key(&s.reference)).collect();
        let without: Vec<FitRow> = kept
            .iter()
            .filter(|r| !keys.contains(&station_key(&r.reference)))
            .copied()
            .collect();
        match fit_every_row(&without, options) {
            Ok(cal) => {
                current = cal;
                kept = without;
                left_out.extend(round);
            }
            Err(e) => {
                warning = Some(format!(
                    "warning: stations whose references look slipped were kept, since the fit \
                     without them fails ({e}): {}",
                    named_stations(&round)
                ));
                break;
            }
        }
    }
    if let Some(w) = warning {
        return noted(first, rows, vec![w]);
    }
    if left_out.is_empty() {
        return Ok(first);
    }
    let mut notes = vec![slipped_note(&left_out)];
    if !still.is_empty() {
        notes.push(format!(
            "warning: after {MAX_SLIPPED_ROUNDS} rounds of leaving out slipped stations, {} more \
             look slipped and were kept: {}",
            still.len(),
            named_stations(&still[..still.len().min(5)])
        ));
    }
    noted(current, rows, notes)
}

/// `cal` with `notes` first among its notes and the input hash of all
/// `rows`.
fn noted(cal: Calibration, rows: &[FitRow], notes: Vec<String>) -> Result<Calibration, FitError> {
    let mut record = cal.record;
    record.input_hash = rows_hash(rows);
    record.statistics.notes.splice(0..0, notes);
    Ok(Calibration::from_record(record.with_id())?)
}

/// The station a row belongs to, as `stations::group_stations` keys it.
fn station_key(reference: &Attitude) -> (i64, i64) {
    (
        stations::angle_key(reference.inclination),
        stations::angle_key(reference.toolface),
    )
}

/// The fit of every row as given.
fn fit_every_row(rows: &[FitRow], options: &FitOptions) -> Result<Calibration, FitError> {
    if rows.is_empty() {
        return Err(FitError::NoRows);
    }
    if let Some(n) = options.sample_noise_g
        && !(n > 0.0 && n <= crate::core::calibration::limits::NOISE_G.1)
    {
        return Err(FitError::SampleNoise(n));
    }
    // Plausible input first: a fit of absurd numbers would only overflow.
    for (row, r) in rows.iter().enumerate() {
        let (i, t) = (r.reference.inclination, r.reference.toolface);
        stations::check_fit_values(r.accel_g.into(), i.to_degrees(), t.to_degrees())
            .map_err(|source| FitError::Implausible { row, source })?;
    }
    let mut g = global_stage(rows, options.stand_accuracy)?;
    let shared = fit_shared_errors(&mut g, options.stand_accuracy);
    let bands = tumble_stage(&g);
    if bands.is_empty() {
        g.notes.push(format!(
            "tumble and balance stages left out: no inclination has {} or more tool faces",
            stations::MIN_TUMBLE_TOOLFACES
        ));
    }
    let envelopes = match options.toolface_envelope {
        Some(only) => vec![only],
        None => periodic::Envelope::ALL.to_vec(),
    };
    let choice = HarmonicsChoice {
        envelopes: &envelopes,
        axial: options.toolface_axial,
    };
    let harmonics = options.toolface_harmonics.then_some(&choice);
    let (series, folds, bands) =
        tumble_and_harmonics(&mut g, bands, harmonics, options.series_relevance);
    let last_weight = series.as_ref().map_or(1.0, |s| last_band_weight(&bands, s));
    let live = series.as_ref().map(TumbleSeries::from_record);
    let band_records = bands
        .into_iter()
        .map(|b| balance_stage(&g, b, live.as_ref()))
        .collect();
    let record = CalibrationRecord {
        format_version: format_for(
            shared.is_some(),
            options.stand_accuracy.has_shared_errors(),
            series.as_ref().and_then(|t| t.periodic.as_ref()),
        ),
        id: String::new(),
        created: options.created.clone(),
        input_hash: rows_hash(rows),
        tool_serial: options.tool_serial.clone(),
        noise_sigma_g: options.sample_noise_g.unwrap_or(g.noise),
        balance_variant: DEFAULT_BALANCE_VARIANT,
        global: GlobalRecord {
            matrix: rows_of(&g.global.matrix),
            offset_g: g.global.offset.into(),
        },
        tumble: series,
        bands: band_records,
        beyond_last_band: None,
        shared_errors_fitted: shared,
        statistics: Statistics {
            rows: rows.len(),
            stations: g.stations.len(),
            ellipsoid: g.ellipsoid.clone(),
            planes: std::mem::take(&mut g.planes),
            notes: std::mem::take(&mut g.notes),
        },
        input: None,
        stand_accuracy_deg: Some(options.stand_accuracy.declared_degrees()),
        signature: None,
    }
    .with_id();
    with_beyond_last_band(&g, Calibration::from_record(record)?, &folds, last_weight)
}

/// Where the stand declares errors its stations share (a tilt offset per
/// commanded inclination, a wobble of the tool-face axis): those errors
/// fitted to the stations (`stand_errors::fit`), and every reference
/// tilted by them, so that the stages after take the tool where it was;
/// what was found, as the file keeps it.
fn fit_shared_errors(g: &mut GlobalStage, stand: StandAccuracy) -> Option<SharedErrorsRecord> {
    if !stand.has_shared_errors() {
        return None;
    }
    let stations = (0..g.stations.len()).map(|i| SharedStation {
        reference: &g.stations[i].reference,
        corrected: &g.corrected[i],
        whiten: &g.whiten[i],
    });
    let prior = SharedPrior {
        offset: stand.shared_offset,
        wobble: stand.shared_wobble,
    };
    let Some(fit) = stand_errors::fit(stations, prior) else {
        g.notes.push(
            "the stand's shared errors are declared but could not be fitted (too few stations \
             or singular equations): the references are taken as read"
                .into(),
        );
        return None;
    };
    if !fit.fits() {
        g.notes.push(format!(
            "the stand's shared errors not used: the stations do not fit the model they are \
             fitted with (whitened RMS {:.3} at {} degrees of freedom); a sensor error of a \
             shape it does not know, or references worse than declared, would go into them; \
             the references are taken as read",
            fit.whitened_rms, fit.residual_dof
        ));
        return None;
    }
    // Beyond what a stand accuracy may be (1°), the fit chased something
    // else: the references are better as read.
    let record = fit.record();
    let limit = StandAccuracy::MAX_DEG;
    let values = record.offsets.iter().map(|o| o.offset_deg);
    if !values.chain(record.wobble_deg).all(|v| v.abs() <= limit) {
        g.notes.push(format!(
            "the stand's shared errors were fitted beyond {limit}° ({}): not used, the \
             references are taken as read",
            record.summary()
        ));
        return None;
    }
    for (r, s) in g.references.iter_mut().zip(&g.stations) {
        *r = fit.corrected_reference(&s.reference);
    }
    g.notes.push(shared_errors_note(&fit, &record, stand));
    g.notes.extend(overdeclared_note(&record, stand));
    if prior.offset > 0.0 {
        g.references_share_offsets = true;
        g.notes.push(
            "bands take the series across inclination, not their own fits: what is left of a \
             band's tilt offset is common to all its stations, which its held-out blocks cannot \
             tell from the sensor's error"
                .into(),
        );
    }
    Some(record)
}

/// What the shared errors' fit found and how, for the notes.
fn shared_errors_note(
    fit: &stand_errors::SharedFit,
    record: &SharedErrorsRecord,
    stand: StandAccuracy,
) -> String {
    let scores: Vec<String> = fit
        .harmonic_scores
        .iter()
        .enumerate()
        .map(|(h, score)| match score.excess.is_finite() {
            true if score.bound > 0.0 => {
                format!("{} {:.1} (bound {:.1})", h + 1, score.excess, score.bound)
            }
            true => format!("{} the most the stations carry", h + 1),
            false => format!("{} beyond what the stations carry", h + 1),
        })
        .collect();
    let plural = if fit.harmonics == 1 { "" } else { "s" };
    let without_offsets = if record.offsets.is_empty() {
        ""
    } else {
        ", fitted without the offsets"
    };
    // As declared, not the radians' round trip.
    let declared = stand.declared_degrees();
    format!(
        "{}; the stations fit its model at a whitened RMS of {:.3}, the sensor's series of {} \
         harmonic{plural} in I (the fewest the most do not beat by more than chance\
         {without_offsets}; residual squares over the most's, by harmonics: {}); \
         declared 1σ {}° an offset, {}° a wobble component; every reference tilted by them",
        record.summary(),
        fit.whitened_rms,
        fit.harmonics,
        scores.join(", "),
        declared[2],
        declared[3]
    )
}

/// How many times what the stations show a declared spread of the shared
/// errors may be before the notes say so.
const OVERDECLARED: f64 = 100.0;

/// Where the declared spread of the shared errors is far wider than what
/// the stations show, a note that says so: the fit stands, but where the
/// stations cannot tell them from the sensor the live inclination sigmas
/// carry them at the declared spread (hostile pass: 1° declared, offsets
/// found within 0.0009°, a published inclination sigma of 0.136° where
/// the error was 0.0006°). Nothing where either spread is found within
/// `OVERDECLARED` times, or is 0 (not declared).
fn overdeclared_note(record: &SharedErrorsRecord, stand: StandAccuracy) -> Option<String> {
    let declared = stand.declared_degrees();
    let (offset, wobble) = (declared[2], declared[3]);
    let n = record.offsets.len().max(1) as f64;
    let offsets_rms = (record
        .offsets
        .iter()
        .map(|o| o.offset_deg.powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    let wobble_rms = (record.wobble_deg.iter().map(|w| w * w).sum::<f64>() / 2.0).sqrt();
    // Below a microdegree the stations show nothing either way.
    let shown = |found: f64| OVERDECLARED * found.max(1e-6);
    let offsets_wide = offset > 0.0 && !record.offsets.is_empty() && offset > shown(offsets_rms);
    let wobble_wide = wobble > 0.0 && wobble > shown(wobble_rms);
    (offsets_wide || wobble_wide).then(|| {
        format!(
            "the stand's shared errors are declared over {OVERDECLARED} times wider than the \
             stations show them ({offset}° an offset against an RMS of {offsets_rms:.6}° fitted, \
             {wobble}° a wobble component against {wobble_rms:.6}°): where the stations cannot \
             tell them from the sensor the live inclination sigmas carry them at the declared \
             spread; declare what the stand's specification states"
        )
    })
}

/// `cal` with what it leaves past its last band (`beyond_last_band`), or
/// the note why nothing was measured there.
fn with_beyond_last_band(
    g: &GlobalStage,
    cal: Calibration,
    folds: &FoldSeries,
    last_weight: f64,
) -> Result<Calibration, FitError> {
    let mut notes = Vec::new();
    let beyond = beyond_last_band(g, &cal, folds, last_weight, &mut notes);
    let mut record = cal.record;
    record.statistics.notes.extend(notes);
    if let Some(beyond) = beyond {
        record.statistics.notes.push(beyond.summary());
        record.beyond_last_band = Some(beyond);
        record.format_version = record.format_version.max(record::BEYOND_FORMAT_VERSION);
    }
    Ok(Calibration::from_record(record.with_id())?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::lm::SolverReport;
    use crate::core::tumble::AxisFit;

    /// A band's mean tilt spreads no further than twice its size on the
    /// paper plan's bands, and far further beside a distant neighbour near
    /// vertical or upside down.
    #[test]
    fn a_tilt_spreads_far_only_from_a_band_near_the_axis() {
        let rad = |d: &[f64]| d.iter().map(|x: &f64| x.to_radians()).collect::<Vec<f64>>();
        let paper = rad(&[1.8, 3.006, 4.806, 10.008, 30.006, 59.994, 90.0]);
        for &b in &paper {
            let spread = tilt_spread(&paper, b);
            assert!((1.0..1.3).contains(&spread), "{} {spread}", b.to_degrees());
        }
        let near = rad(&[0.594, 30.006, 59.994]);
        assert!(tilt_spread(&near, near[0]) > 10.0);
        assert!(tilt_spread(&near, near[1]) < MAX_TILT_SPREAD);
        let upside = rad(&[30.006, 120.0, 179.468]);
        assert!(tilt_spread(&upside, upside[2]) > 10.0);
        // A last band short of 90° holds its tilt's scale up to horizontal.
        let short = rad(&[1.8, 10.008]);
        assert!(tilt_spread(&short, short[1]) > MAX_TILT_SPREAD);
    }

    /// The paired standard error comes from the units' scatter, and a
    /// single unit cannot give one.
    #[test]
    fn the_paired_standard_error_is_that_of_a_sum_over_units() {
        let (a, b) = ([1.0, 2.0, 9.0, 3.0, 4.0], [0.0; 5]);
        // Units 0, 1, 3 and 4: differences 1..4, mean 2.5, scatter 5.
        let se = paired_standard_error(&a, &b, &[0, 1, 3, 4]);
        assert!((se - (4.0 / 3.0 * 5.0_f64).sqrt()).abs() < 1e-12, "{se}");
        assert!(paired_standard_error(&a, &b, &[2]).is_infinite());
    }

    /// Two counts' scores are compared unit by unit: bands by their
    /// inclination, not their place in the list (a band whose series was
    /// singular for one count is missing from its list), blocks only where
    /// both hold stations; fewer than two bands take the blocks' scatter.
    #[test]
    fn two_counts_are_compared_band_by_band_and_block_by_block() {
        let block = |score: f64, stations: usize| HeldOutSums {
            score,
            stations,
            ..HeldOutSums::default()
        };
        let mut a = CountScore {
            blocks: [block(10.0, 10); FOLDS],
            bands: vec![(3.006, 1.0, 72), (10.008, 1.2, 72), (30.006, 0.9, 72)],
        };
        let b = CountScore {
            blocks: [block(9.0, 10); FOLDS],
            bands: vec![(10.008, 1.1, 72), (3.006, 0.9, 72), (30.006, 0.8, 72)],
        };
        // Every difference the same: no scatter.
        assert!(a.standard_error_against(&b) < 1e-12);
        a.blocks[0] = block(0.0, 0);
        assert!(
            a.standard_error_against(&b) < 1e-12,
            "an empty block is no unit"
        );
        a.blocks[1] = block(12.0, 10);
        let without_bands = |s: &CountScore| CountScore {
            blocks: s.blocks,
            bands: Vec::new(),
        };
        let blocks_only = without_bands(&a).standard_error_against(&without_bands(&b));
        assert!(blocks_only > 0.0);
        a.bands.truncate(1);
        let one_band = a.standard_error_against(&b);
        assert!(
            (one_band - blocks_only / 2f64.sqrt()).abs() < 1e-15,
            "{one_band} against {blocks_only}"
        );
    }

    /// A harmonics candidate with a coefficient no file may hold gives way
    /// to the next in order, by name; none left, the harmonics are left out.
    #[test]
    fn an_implausible_harmonics_candidate_gives_way_to_the_next() {
        use periodic::{Counts, Envelope};
        let two = |n| Counts {
            two: Some(n),
            three: None,
            axial: true,
        };
        let scores = [
            (Envelope::Free, two(0), 0.9),
            (Envelope::Free, two(1), 0.8),
            (Envelope::Vanishing, two(0), 1.2),
        ];
        let value = |v: f64| [[v; periodic::MAX_TERMS]; periodic::SERIES];
        let mut notes = Vec::new();
        let solve = |_, c: Counts| Some(value(if c.two == Some(1) { 0.5 } else { 1e-6 }));
        let (best, coefficients) = plausible_best(&scores, vec![1, 0], solve, &mut notes).unwrap();
        assert_eq!(best, 0);
        assert_eq!(coefficients, value(1e-6));
        assert!(
            notes.len() == 1 && notes[0].contains("passed over"),
            "{notes:?}"
        );
        notes.clear();
        let solve = |_, _| Some(value(f64::NAN));
        assert!(plausible_best(&scores, vec![1, 0], solve, &mut notes).is_none());
        assert!(notes.iter().any(|n| n.contains("left out")), "{notes:?}");
    }

    /// Rows of a paper-like plan (rotations about x, y and z, a tumble at
    /// 30°) from a sensor with a small z bias, two samples a station.
    fn plan_rows() -> Vec<FitRow> {
        let mut stations = Vec::new();
        for i in (0..=180).step_by(10) {
            for t in [0, 90, 180, 270] {
                stations.push((i as f64, t as f64));
            }
        }
        for t in (0..360).step_by(10) {
            stations.push((90.0, t as f64));
        }
        for t in (0..360).step_by(5) {
            stations.push((30.0, t as f64));
        }
        let mut rows = Vec::new();
        for (i, t) in stations {
            let reference = Attitude {
                inclination: f64::to_radians(i),
                toolface: f64::to_radians(t),
            };
            for sign in [-1.0, 1.0] {
                let accel_g = reference.gravity() + Vector3::new(sign * 1e-5, 0.0, 2e-4);
                rows.push(FitRow { accel_g, reference });
            }
        }
        rows
    }

    #[test]
    fn a_fit_writes_the_lowest_format_that_holds_it() {
        let mut periodic = PeriodicRecord {
            harmonics_2t: Some(0),
            harmonics_3t: None,
            coefficients: vec![],
            held_out_without: 1.0,
            cross_validation: vec![(Some(0), None, 0.9)],
            envelope: periodic::Envelope::Free,
            cross_validation_vanishing: vec![],
            tool_axis: true,
            cross_validation_off_axis: vec![],
            cross_validation_vanishing_off_axis: vec![],
        };
        assert_eq!(format_for(false, false, None), 4);
        assert_eq!(format_for(false, true, None), 5);
        assert_eq!(format_for(false, true, Some(&periodic)), 5);
        periodic.cross_validation_off_axis = vec![(Some(0), None, 0.8)];
        assert_eq!(format_for(false, false, Some(&periodic)), 6);
        periodic.cross_validation_off_axis.clear();
        periodic.tool_axis = false;
        assert_eq!(format_for(false, true, Some(&periodic)), 6);
        assert_eq!(format_for(true, true, Some(&periodic)), 8);
    }

    /// The global stage and the bands of `plan_rows`, stand 0.001°.
    fn plan_stages() -> (GlobalStage, Vec<BandFit>) {
        let g = global_stage(&plan_rows(), StandAccuracy::from_degrees([0.001, 0.001])).unwrap();
        let bands = tumble_stage(&g);
        (g, bands)
    }

    fn tumble_at_30(bands: &[BandFit]) -> &BandFit {
        bands
            .iter()
            .find(|b| (b.tumble.inclination.to_degrees() - 30.0).abs() < 0.1)
            .unwrap()
    }

    /// A blend that does not beat EF+PF on the band's blocks is not
    /// applied: the band passes through EF+PF, with EF+PF's held-out sums.
    #[test]
    fn a_blend_no_better_than_efpf_passes_through_efpf() {
        let (g, bands) = plan_stages();
        let band = tumble_at_30(&bands);
        let tv = band.validation.as_ref().unwrap();
        assert!(tv.folds.len() >= 2, "{tv:?}");
        let mut far = [0.0; 9];
        far[6] = 1e-3;
        let pairs = |series: Correction| {
            tv.folds
                .iter()
                .map(|&(k, _)| (k, series, Correction::NONE))
                .collect::<Vec<_>>()
        };
        let blend = blend_of(&g, band, tv, pairs(Correction::from_array(&far)), 0.0);
        assert!(blend.efpf, "{blend:?}");
        assert_eq!(blend.sums, tv.efpf);
        // The same series at half weight toward EF+PF is still worse than EF+PF.
        let half = blend_of(&g, band, tv, pairs(Correction::from_array(&far)), 0.5);
        assert!(half.efpf);
    }

    /// The balance cells' held-out score takes the tool-face harmonics
    /// fitted without the block it scores, not those fitted with it.
    #[test]
    fn the_cells_are_scored_with_harmonics_fitted_without_the_block() {
        let (mut g, bands) = plan_stages();
        let band = tumble_at_30(&bands);
        // One held-out block, not block 0, as the only fold: its position
        // in the folds (0) and its block differ.
        let mut tv = band.validation.clone().unwrap();
        let (k, fold_tumble) = tv.folds[5];
        assert_ne!(k, 0);
        tv.folds = vec![(k, fold_tumble)];
        let clean = validate_balance(&g, &band.tumble, &tv);
        // Harmonics fitted with every block, and none without: the score
        // must not see them.
        g.periodic
            .iter_mut()
            .for_each(|h| *h = Vector3::new(1e-3, 0.0, 0.0));
        assert_eq!(validate_balance(&g, &band.tumble, &tv), clean);
        let mut coefficients = [[0.0; periodic::MAX_TERMS]; periodic::SERIES];
        coefficients[0][0] = 1e-3;
        let folds_with = |with: &dyn Fn(usize) -> bool| {
            (0..FOLDS)
                .map(|b| periodic::Solution {
                    coefficients: if with(b) {
                        coefficients
                    } else {
                        [[0.0; periodic::MAX_TERMS]; periodic::SERIES]
                    },
                    envelope: periodic::Envelope::Free,
                    across: Vec::new(),
                })
                .collect()
        };
        // Fitted without every other block: they do not score this one.
        g.periodic_folds = folds_with(&|b| b != k);
        assert_eq!(validate_balance(&g, &band.tumble, &tv), clean);
        // Fitted without this block: they move its score.
        g.periodic_folds = folds_with(&|b| b == k);
        assert!(validate_balance(&g, &band.tumble, &tv).score > clean.score);
    }

    #[test]
    fn a_band_whose_solver_did_not_converge_is_refused_with_the_reason() {
        let axis = |termination| AxisFit {
            params: [0.0, 1.0, 0.0],
            report: SolverReport {
                termination,
                iterations: 100,
                residual_rms: 1e-5,
            },
        };
        let fit = |y| TumbleFit {
            axes: [
                axis(Termination::Converged),
                axis(y),
                axis(Termination::CostStalled),
            ],
            correction: Correction::from_array(&[0.0; 9]),
        };
        assert!(converged(&fit(Termination::Converged)).is_ok());
        let e = converged(&fit(Termination::MaxIterations))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("y axis") && e.contains("MaxIterations after 100"),
            "{e}"
        );
        assert!(converged(&fit(Termination::Singular)).is_err());
    }
}
