//! The calibration pipeline: rows in, a validated calibration out, as a
//! chain of stages, each starting from the one before: EF+PF
//! ([`global_stage`]), the tumble fit per band ([`tumble_stage`]), the series
//! across inclination ([`series_stage`]), the balance cells per band
//! ([`balance_stage`]), and the record that holds them all.

use crate::core::balance::{self, BalanceVariant, CellError, Residual, quadrant_of};
use crate::core::calibration::{Calibration, InvalidRecord, Stage, TumbleSeries};
use crate::core::efpf::{self, EfPfError, EllipsoidReport, Global, PlaneReport};
use crate::core::lm::Termination;
use crate::core::record::{
    self, BandRecord, BandTumbleRecord, CalibrationRecord, CellRecord, GlobalRecord,
    QuadrantRecord, StageRms, Statistics, TumbleRecord,
};
use crate::core::record::{HeldOutScore, ValidationRecord, candidate};
use crate::core::series;
use crate::core::stations::{self, FitRow, StandAccuracy, Station, Tumble};
use crate::core::tumble::{self, Correction, TumbleFit};
use nalgebra::{Matrix3, Vector3};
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
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            created: String::new(),
            tool_serial: None,
            stand_accuracy: StandAccuracy::from_degrees(StandAccuracy::DEFAULT_DEG),
            sample_noise_g: None,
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

fn tumble_at(series: &TumbleSeries, g: &Vector3<f64>) -> Correction {
    let n = g.norm();
    series.at(-g.z / n, g.x.hypot(g.y) / n)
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
    pub notes: Vec<String>,
}

impl GlobalStage {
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
    fit.correction = weighted_tumble(g, &t.stations).ok_or(BandError::SingularScale)?;
    Ok(fit)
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
    stations::tumbles(&g.stations)
        .into_iter()
        .map(|t| {
            let quadrants = quadrant_counts(g, &t.stations);
            let (fit, mut notes) = match tumble_band(g, &t, &quadrants) {
                Ok(fit) => (Some(fit), vec![]),
                Err(why) => (None, vec![why.to_string()]),
            };
            let validation = match fit.as_ref().map(|_| validate_tumble(g, &t)) {
                Some(Ok(v)) => Some(v),
                Some(Err(why)) => {
                    notes.push(format!("tumble not validated, EF+PF kept: {why}"));
                    Some(TumbleValidation::default())
                }
                None => None,
            };
            BandFit {
                tumble: t,
                quadrants,
                fit,
                validation,
                notes,
            }
        })
        .collect()
}

/// The bands' used corrections as the series fit takes them: inclination,
/// weight of each of the nine numbers, the numbers, and the band.
struct SeriesInput {
    inclination: f64,
    weights: [f64; 9],
    values: [f64; 9],
    band: usize,
}

/// The series of `harmonics` through `inputs`, with what it leaves at each
/// of them: the tumble correction as the live path interpolates it.
fn interpolant(inputs: &[&SeriesInput], harmonics: usize) -> Option<TumbleRecord> {
    let incl: Vec<f64> = inputs.iter().map(|f| f.inclination).collect();
    let coefficients = (0..9)
        .map(|q| {
            let values: Vec<f64> = inputs.iter().map(|f| f.values[q]).collect();
            let weights: Vec<f64> = inputs.iter().map(|f| f.weights[q]).collect();
            series::fit(&incl, &values, &weights, harmonics)
        })
        .collect::<Option<Vec<Vec<f64>>>>()?;
    let band_residuals = inputs
        .iter()
        .map(|f| {
            std::array::from_fn(|q| f.values[q] - series::evaluate(&coefficients[q], f.inclination))
        })
        .collect();
    Some(TumbleRecord {
        harmonics,
        coefficients,
        cross_validation: Vec::new(),
        band_inclinations_deg: incl.iter().map(|i| i.to_degrees()).collect(),
        band_residuals,
    })
}

/// Each harmonic count scored by leaving one interior band out in turn:
/// the interpolant of the other bands applied to the left-out band's
/// stations, scored against their references with their stated variance
/// (as the bands' own validation scores). End bands are not left out: the
/// series is for interpolating, and an end would score extrapolation.
fn leave_one_band_out(
    g: &GlobalStage,
    bands: &[BandFit],
    inputs: &[SeriesInput],
) -> Vec<(usize, f64)> {
    let mut order: Vec<usize> = (0..inputs.len()).collect();
    order.sort_by(|&a, &b| inputs[a].inclination.total_cmp(&inputs[b].inclination));
    let interior = &order[1..order.len().saturating_sub(1).max(1)];
    let mut scores = Vec::new();
    for harmonics in 0..=series::MAX_HARMONICS {
        // Without one band, the fit needs 2h+1 bands plus one spare.
        if inputs.len() < 2 * harmonics + 3 {
            break;
        }
        let mut sums = HeldOutSums::default();
        for &out in interior {
            let kept: Vec<&SeriesInput> = order
                .iter()
                .filter(|&&k| k != out)
                .map(|&k| &inputs[k])
                .collect();
            let Some(record) = interpolant(&kept, harmonics) else {
                continue;
            };
            let live = TumbleSeries::from_record(&record);
            for &i in &bands[inputs[out].band].tumble.stations {
                let first = g.corrected[i];
                sums += g.held_out(i, &tumble_at(&live, &first).apply(&first));
            }
        }
        if sums.stations > 0 {
            scores.push((harmonics, sums.score / sums.stations as f64));
        }
    }
    scores
}

/// Stage 3, across inclination (Fig. 5): the bands' corrections as sine and
/// cosine series of I, with what the series leaves at each band. The
/// harmonic count is the one whose interpolant best predicts a band left
/// out, on that band's stations.
pub fn series_stage(
    g: &GlobalStage,
    bands: &[BandFit],
    notes: &mut Vec<String>,
) -> Option<TumbleRecord> {
    let inputs: Vec<SeriesInput> = bands
        .iter()
        .enumerate()
        .filter_map(|(band, b)| {
            let inclination = b.tumble.inclination;
            let n = b.tumble.stations.len() as f64;
            // L multiplies Ĝxy (∝ sin I), so its error counts in proportion.
            let weights = std::array::from_fn(|q| {
                n * if q < 6 {
                    inclination.sin().powi(2)
                } else {
                    1.0
                }
            });
            Some(SeriesInput {
                inclination,
                weights,
                values: b.used_correction()?.to_array(),
                band,
            })
        })
        .collect();
    if inputs.is_empty() {
        return None;
    }
    let scores = leave_one_band_out(g, bands, &inputs);
    let harmonics = scores
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |s| s.0);
    let all: Vec<&SeriesInput> = inputs.iter().collect();
    let Some(mut record) = interpolant(&all, harmonics) else {
        notes.push("tumble series left out: singular fit across inclination".into());
        return None;
    };
    record.cross_validation = scores;
    Some(record)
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
        let before = if tumble.kept {
            fold_tumble
        } else {
            Correction::NONE
        };
        let res: Vec<Residual> = train
            .iter()
            .map(|&i| residual_of(g, i, before.apply(&g.corrected[i])))
            .collect();
        let cells = gated_cells(&res).1.ok();
        for &i in &test {
            let first = before.apply(&g.corrected[i]);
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
    let before = if tv.kept { tv.tumble } else { tv.efpf };
    let balance = validate_balance(g, &band.tumble, tv);
    let scores = vec![
        tv.efpf.record(candidate::EFPF),
        tv.tumble.record(candidate::TUMBLE),
        balance.record(candidate::BALANCE),
    ];
    let keep = cells_fitted && balance.score < before.score;
    let (chosen, kept) = match (keep, tv.kept) {
        (true, _) => (Stage::Balance, balance),
        (false, true) => (Stage::Tumble, tv.tumble),
        (false, false) => (Stage::EfPf, tv.efpf),
    };
    let reason = format!(
        "held out by {} tool-face blocks of {}°: the tumble {} EF+PF ({:.3} against {:.3}); \
         the balance cells {}",
        tv.folds.len(),
        360 / FOLDS,
        if tv.kept { "beats" } else { "does not beat" },
        scores[1].score,
        scores[0].score,
        if !cells_fitted {
            "were not fitted (see the quadrants)".to_string()
        } else if keep {
            format!("beat the stage before ({:.3})", scores[2].score)
        } else {
            format!("do not beat the stage before ({:.3})", scores[2].score)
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

/// Stage 4, the equiangular balance cells of one band, and its record.
pub fn balance_stage(g: &GlobalStage, band: BandFit, series: Option<&TumbleSeries>) -> BandRecord {
    let t = &band.tumble;
    let efpf_g = rms(t
        .stations
        .iter()
        .map(|&i| (g.corrected[i] - g.references[i]).norm()));
    let residuals: Option<Vec<Residual>> = series.map(|s| {
        t.stations
            .iter()
            .map(|&i| residual_of(g, i, tumble_at(s, &g.corrected[i]).apply(&g.corrected[i])))
            .collect()
    });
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
    let res = residuals.as_deref();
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

/// The calibration's `input_hash` of these rows.
pub fn rows_hash(rows: &[FitRow]) -> String {
    record::input_hash(rows.iter().flat_map(|r| {
        let (a, i, t) = (r.accel_g, r.reference.inclination, r.reference.toolface);
        [a.x, a.y, a.z, i, t]
    }))
}

pub fn fit(rows: &[FitRow], options: &FitOptions) -> Result<Calibration, FitError> {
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
    let bands = tumble_stage(&g);
    if bands.is_empty() {
        g.notes.push(format!(
            "tumble and balance stages left out: no inclination has {} or more tool faces",
            stations::MIN_TUMBLE_TOOLFACES
        ));
    }
    let mut notes = Vec::new();
    let series = series_stage(&g, &bands, &mut notes);
    g.notes.extend(notes);
    let live = series.as_ref().map(TumbleSeries::from_record);
    let band_records = bands
        .into_iter()
        .map(|b| balance_stage(&g, b, live.as_ref()))
        .collect();
    let record = CalibrationRecord {
        format_version: record::FORMAT_VERSION,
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
        statistics: Statistics {
            rows: rows.len(),
            stations: g.stations.len(),
            ellipsoid: g.ellipsoid,
            planes: g.planes,
            notes: g.notes,
        },
        input: None,
        stand_accuracy_deg: Some(options.stand_accuracy.degrees()),
        signature: None,
    }
    .with_id();
    Ok(Calibration::from_record(record)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::lm::SolverReport;
    use crate::core::tumble::AxisFit;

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
