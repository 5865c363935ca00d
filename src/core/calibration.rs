//! The calibration in memory and the live correction.
//!
//! Per sample: a first pass with the global EF+PF calibration gives
//! `(I₀, T₀)`; the tumble correction interpolated at `I₀` follows; then the
//! balance cells blended at `(I₀, T₀)`. Every step is continuous in the
//! sample, so no band or quadrant edge makes a step.

use crate::core::attitude::{Attitude, STANDARD_GRAVITY};
use crate::core::balance::{BalanceTable, BalanceVariant};
use crate::core::efpf::Global;
use crate::core::periodic;
use crate::core::record::{
    CalibrationRecord, PeriodicRecord, TumbleRecord, ValidationRecord, candidate,
};
use crate::core::series;
use crate::core::series::MAX_HARMONICS;
use crate::core::stations::StandAccuracy;
use crate::core::tumble::Correction;
use nalgebra::{Matrix3, Vector3};

/// How far the correction goes. The numbers are those of `Attitude.stage`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    Raw = 0,
    EfPf = 1,
    Tumble = 2,
    Balance = 3,
}

impl Stage {
    pub const ALL: [Stage; 4] = [Stage::Raw, Stage::EfPf, Stage::Tumble, Stage::Balance];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Raw => "raw",
            Stage::EfPf => "efpf",
            Stage::Tumble => "tumble",
            Stage::Balance => "balance",
        }
    }

    pub fn parse(s: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|st| st.name() == s)
    }
}

/// `Attitude.status`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Ok = 0,
    NearVertical = 1,
    GravityOutOfRange = 2,
}

/// One corrected sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corrected {
    /// Corrected gravity, g.
    pub gravity_g: Vector3<f64>,
    pub attitude: Attitude,
    /// Nearest band (0 when there are none).
    pub band: u8,
    /// Quadrant of the first-pass tool face.
    pub quadrant: u8,
    /// The stage actually applied (a calibration may lack later stages).
    pub stage: Stage,
    /// `1 - cos I` of the first pass, where the band lookups are made.
    pub versine: f64,
}

impl Corrected {
    pub fn gravity_mps2(&self) -> f64 {
        self.gravity_g.norm() * STANDARD_GRAVITY
    }

    /// Status against a near-vertical threshold and a relative |g| tolerance.
    pub fn status(&self, near_vertical: f64, gravity_tolerance: f64) -> Status {
        self.status_at(near_vertical, gravity_tolerance, 1.0)
    }

    /// `status` with |g| expected at `expected_g` (the site's gravity in the
    /// calibration's g) instead of 1.
    pub fn status_at(&self, near_vertical: f64, gravity_tolerance: f64, expected_g: f64) -> Status {
        if (self.gravity_g.norm() / expected_g - 1.0).abs() > gravity_tolerance {
            Status::GravityOutOfRange
        } else if self.attitude.inclination < near_vertical
            || self.attitude.inclination > std::f64::consts::PI - near_vertical
        {
            Status::NearVertical
        } else {
            Status::Ok
        }
    }

    /// 1σ of inclination and tool face from the per-sample noise (g).
    pub fn sigmas(&self, noise_g: f64) -> (f64, f64) {
        self.sigmas_with(noise_g, [0.0; 2])
    }

    /// 1σ of inclination and tool face from the per-sample noise and the
    /// calibration's own error variance along inclination and tool face (g²).
    pub fn sigmas_with(&self, noise_g: f64, calibration_variance: [f64; 2]) -> (f64, f64) {
        // |g| sin I is the radial component: no trigonometry on the live path.
        // One square root each, of the variance over |g|² and radial².
        let v = &self.gravity_g;
        let noise = noise_g * noise_g;
        let along = [
            noise + calibration_variance[0],
            noise + calibration_variance[1],
        ];
        let measured_radial_sq = v.x * v.x + v.y * v.y;
        // The errors across the radial component lengthen it on average by
        // their variances: near vertical, where it is no longer than they
        // are, the sigma of the measured one would be too small.
        let radial_sq = (measured_radial_sq - along[0] - along[1]).max(1e-24);
        let g_sq = (measured_radial_sq + v.z * v.z).max(1e-24);
        (
            (along[0] / g_sq).sqrt(),
            (along[1] / radial_sq).sqrt().min(UNDEFINED_TOOLFACE_SIGMA),
        )
    }
}

/// At vertical tool face is undefined, its error uniform over the turn:
/// the RMS of that, π/√3, caps the tool-face sigma.
pub const UNDEFINED_TOOLFACE_SIGMA: f64 = std::f64::consts::PI / 1.732_050_807_568_877_2;

/// The tumble correction as series in inclination, plus what the series
/// leaves at each band, interpolated linearly between bands, so that every
/// band gets exactly its own fit and the series carries the shape between.
///
/// Between bands the live path interpolates in `1 - cos I` rather than in I:
/// it is monotone over [0, π], continuous, and needs no `atan2` per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct TumbleSeries {
    pub harmonics: usize,
    /// Nine series, in the order of `Correction::to_array`.
    pub coefficients: [Vec<f64>; 9],
    /// Band inclinations (radians, ascending) and what the series leaves of the
    /// band's used correction there.
    pub band_inclinations: Vec<f64>,
    pub band_residuals: Vec<[f64; 9]>,
    /// The coefficients padded and term-major (`series::add_series`), the
    /// terms the live path evaluates (`used_terms`), and `1 - cos I` of the
    /// bands.
    by_term: [[f64; 9]; TERMS],
    terms: usize,
    knots: Vec<f64>,
    /// Tool-face harmonics (padded, term-major), the terms evaluated, and
    /// their envelope, where the fit kept them.
    periodic: Option<(
        [[f64; periodic::SERIES]; periodic::MAX_TERMS],
        usize,
        periodic::Envelope,
    )>,
    /// cos and sin of the first and the last band's inclination, and
    /// `1 - cos I` where the harmonics have faded out past the last band
    /// (`periodic_at`).
    band_range: [(f64, f64); 2],
    fade_end: f64,
}

const TERMS: usize = 1 + 2 * series::MAX_HARMONICS;

/// The terms of term-major series up to the last that has a coefficient
/// other than 0: the live path leaves the rest out. The evidence prior
/// prunes terms to exactly 0 and the padding is 0, so a calibration of
/// fewer harmonics costs fewer products (a tool-face harmonic of 0
/// harmonics in I, the common case, one term of five). Leaving out a 0
/// product changes nothing but, at most, the sign of a 0 sum.
fn used_terms<const N: usize>(by_term: &[[f64; N]]) -> usize {
    by_term
        .iter()
        .rposition(|row| row.iter().any(|&c| c != 0.0))
        .map_or(0, |j| j + 1)
}

/// `[1, cos I, sin I, ...]` at the most harmonics; a series of fewer has
/// zeros past its own terms.
fn basis_at(cos_i: f64, sin_i: f64) -> [f64; TERMS] {
    series::basis_array(cos_i, sin_i)
}

impl TumbleSeries {
    pub fn at(&self, cos_i: f64, sin_i: f64) -> Correction {
        Correction::from_array(&self.values_at(cos_i, &basis_at(cos_i, sin_i)))
    }

    fn values_at(&self, cos_i: f64, basis: &[f64; TERMS]) -> [f64; 9] {
        let mut values = series::piecewise_linear(&self.knots, &self.band_residuals, 1.0 - cos_i);
        series::add_series(&mut values, &self.by_term[..self.terms], basis);
        values
    }

    /// The tumble stage's output for first-pass gravity `first`, whose
    /// inclination and tool face are given by cosine and sine: the
    /// correction and the tool-face harmonics, from one basis in I.
    pub fn apply(
        &self,
        first: &Vector3<f64>,
        (cos_i, sin_i): (f64, f64),
        (cos_t, sin_t): (f64, f64),
    ) -> Vector3<f64> {
        let basis = basis_at(cos_i, sin_i);
        Correction::from_array(&self.values_at(cos_i, &basis)).apply(first)
            + self.periodic_with(cos_i, sin_i, &basis, cos_t, sin_t)
    }

    pub fn has_periodic(&self) -> bool {
        self.periodic.is_some()
    }

    /// With tool-face harmonics: twelve padded series, as
    /// `PeriodicRecord::coefficients` orders them, and their envelope.
    pub fn with_periodic(
        mut self,
        rows: &[[f64; periodic::MAX_TERMS]; periodic::SERIES],
        envelope: periodic::Envelope,
    ) -> Self {
        let by_term = series::term_major(rows);
        self.periodic = Some((by_term, used_terms(&by_term), envelope));
        self
    }

    /// The tool-face harmonics' correction (zero where none were kept).
    /// Their series in I are validated between the first and the last band
    /// only, so outside the bands they fade to nothing, the tumble without
    /// them: past the last band from its value there to zero over
    /// `PERIODIC_FADE_DEG` (linearly in `1 - cos I`), rather than a series
    /// extrapolated; below the first band held at it, to zero at vertical,
    /// where the tool face they follow is undefined (the free envelope
    /// fading with sin I, the vanishing one by its own sinⁿ I).
    pub fn periodic_at(&self, cos_i: f64, sin_i: f64, cos_t: f64, sin_t: f64) -> Vector3<f64> {
        self.periodic_with(cos_i, sin_i, &basis_at(cos_i, sin_i), cos_t, sin_t)
    }

    /// `periodic_at` given the basis at `(cos_i, sin_i)`.
    fn periodic_with(
        &self,
        cos_i: f64,
        sin_i: f64,
        basis: &[f64; TERMS],
        cos_t: f64,
        sin_t: f64,
    ) -> Vector3<f64> {
        let Some((p, terms, envelope)) = &self.periodic else {
            return Vector3::zeros();
        };
        let along = |basis: &[f64; TERMS], sin_at: f64| {
            let mut values = [0.0; periodic::SERIES];
            // The harmonics' series are the basis's first terms.
            series::add_series(&mut values, &p[..*terms], basis);
            periodic::along_toolface(&values, *envelope, sin_at, cos_t, sin_t)
        };
        let [(cos_first, sin_first), (cos_last, sin_last)] = self.band_range;
        if cos_i > cos_first {
            // The series held at the first band; the vanishing envelope's
            // sinⁿ I goes to zero at vertical itself, the free one fades.
            let fade = match envelope {
                periodic::Envelope::Vanishing => 1.0,
                periodic::Envelope::Free if sin_first > 0.0 => (sin_i / sin_first).min(1.0),
                periodic::Envelope::Free => 0.0,
            };
            along(&basis_at(cos_first, sin_first), sin_i) * fade
        } else if cos_i < cos_last {
            let span = self.fade_end - (1.0 - cos_last);
            let fade = if span > 0.0 {
                (1.0 - (cos_last - cos_i) / span).clamp(0.0, 1.0)
            } else {
                0.0
            };
            along(&basis_at(cos_last, sin_last), sin_last) * fade
        } else {
            along(basis, sin_i)
        }
    }

    pub fn from_record(t: &TumbleRecord) -> Self {
        let series = Self::new(
            t.harmonics,
            std::array::from_fn(|q| t.coefficients[q].clone()),
            t.band_inclinations_deg
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            t.band_residuals.clone(),
        );
        match &t.periodic {
            Some(p) => {
                let mut padded = [[0.0; periodic::MAX_TERMS]; periodic::SERIES];
                for (row, c) in padded.iter_mut().zip(&p.coefficients) {
                    row[..c.len()].copy_from_slice(c);
                }
                series.with_periodic(&padded, p.envelope)
            }
            None => series,
        }
    }

    /// Panics unless each series has the `1 + 2 × harmonics` terms of at
    /// most `MAX_HARMONICS` harmonics (`Calibration` validates a record so).
    pub fn new(
        harmonics: usize,
        coefficients: [Vec<f64>; 9],
        band_inclinations: Vec<f64>,
        band_residuals: Vec<[f64; 9]>,
    ) -> Self {
        assert!(
            harmonics <= MAX_HARMONICS && coefficients.iter().all(|c| c.len() == 1 + 2 * harmonics),
            "a tumble series of {harmonics} harmonics has 1 + 2 × {harmonics} terms per number"
        );
        let by_term = std::array::from_fn(|j| {
            std::array::from_fn(|q| coefficients[q].get(j).copied().unwrap_or(0.0))
        });
        let knots = band_inclinations.iter().map(|i| 1.0 - i.cos()).collect();
        let ends = |i: Option<&f64>| i.map_or((1.0, 0.0), |i| (i.cos(), i.sin()));
        let band_range = [
            ends(band_inclinations.first()),
            ends(band_inclinations.last()),
        ];
        let fade_end = band_inclinations.last().map_or(0.0, |last| {
            1.0 - (last + PERIODIC_FADE_DEG.to_radians())
                .min(std::f64::consts::PI)
                .cos()
        });
        Self {
            harmonics,
            coefficients,
            band_inclinations,
            band_residuals,
            terms: used_terms(&by_term),
            by_term,
            knots,
            periodic: None,
            band_range,
            fade_end,
        }
    }
}

/// A validated calibration with its lookup tables built.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub record: CalibrationRecord,
    pub global: Global,
    pub tumble: Option<TumbleSeries>,
    pub balance: [BalanceTable; 2],
    /// `1 - cos I` half way between neighbouring bands.
    pub band_edges: Vec<f64>,
    /// The calibration's own error per band, as its validation held it out.
    pub uncertainty: Uncertainty,
}

/// The calibration's own error variance (g², along inclination and tool
/// face) at each validated band, for the stage a sample gets there:
/// `[efpf I, efpf T, tumble I, tumble T, balance I, balance T]`, a stage
/// above the band's chosen one taking the chosen one's (that is what the
/// band applies). Interpolated in `1 - cos I` between bands like the
/// tumble series; the first band's below it, and past the last band
/// rising to `beyond`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Uncertainty {
    knots: Vec<f64>,
    variances: Vec<[f64; 6]>,
    /// Past the last band what its stations held out measured
    /// (`BeyondRecord`), or where nothing was measured there `unmeasured`;
    /// reached linearly over the `BEYOND_RAMP_DEG` past the last band or
    /// at the last station measured, whichever is nearer (`beyond_knot`).
    beyond: [f64; 6],
    beyond_knot: f64,
    /// Past the last station measured (`measured_until`) the variance
    /// rises over `BEYOND_RAMP_DEG` (to `unmeasured_knot`) to `unmeasured`:
    /// the largest EF+PF variance of any band (what no validated
    /// correction leaves), never less than the last band's own nor than
    /// what was measured. Without a measurement `beyond` is `unmeasured`.
    measured_until: f64,
    unmeasured: [f64; 6],
    unmeasured_knot: f64,
}

/// Inclination past the last band over which its error grows to the
/// extrapolated one.
pub const BEYOND_RAMP_DEG: f64 = 15.0;

/// Past the last band the tool-face harmonics fade out over this many
/// degrees: nothing validated their series in I there, and the fade keeps
/// the correction free of a step at the last band.
pub const PERIODIC_FADE_DEG: f64 = 1.0;

/// The validation candidate that scores what `stage` applies at a band.
pub fn candidate_of(stage: Stage) -> &'static str {
    match stage {
        Stage::Balance => candidate::BALANCE,
        Stage::Tumble => candidate::TUMBLE,
        Stage::EfPf | Stage::Raw => candidate::EFPF,
    }
}

/// The stand accuracy a record states, where it states a valid one.
fn declared_stand(record: &CalibrationRecord) -> Option<StandAccuracy> {
    StandAccuracy::checked_degrees(record.stand_accuracy_deg.as_deref()?).ok()
}

/// The shared errors' spread a band at `inclination_deg` is left with:
/// their 1σ after the fit where the fit took them out of the references
/// (`shared_errors_fitted`), else as declared.
fn remaining_shared(
    record: &CalibrationRecord,
    declared: StandAccuracy,
    inclination_deg: f64,
) -> StandAccuracy {
    let Some(fitted) = &record.shared_errors_fitted else {
        return declared;
    };
    StandAccuracy {
        shared_offset: if declared.shared_offset > 0.0 {
            fitted
                .offset_sigma_at(inclination_deg)
                .unwrap_or(declared.shared_offset)
        } else {
            0.0
        },
        shared_wobble: if declared.shared_wobble > 0.0 {
            fitted.wobble_sigma_deg.to_radians()
        } else {
            0.0
        },
        ..declared
    }
}

impl Uncertainty {
    pub fn from_record(record: &CalibrationRecord) -> Self {
        let mut out = Self::default();
        let stand = declared_stand(record).unwrap_or(StandAccuracy::EXACT);
        // Per band what its references' shared errors leave in a stage
        // fitted to them (what is left of them after the fit where it
        // fitted them), and its row, `None` where nothing was validated.
        let shared: Vec<f64> = record
            .bands
            .iter()
            .map(|b| {
                let sin_sq = b.inclination_deg.to_radians().sin().powi(2);
                remaining_shared(record, stand, b.inclination_deg).shared_variance_taken_in(sin_sq)
            })
            .collect();
        let rows: Vec<Option<[f64; 6]>> = record
            .bands
            .iter()
            .zip(&shared)
            .map(|(band, &shared)| {
                let v = band.validation.as_ref().filter(|v| !v.scores.is_empty())?;
                Some(Self::band_row(v, shared))
            })
            .collect();
        if rows.iter().all(Option::is_none) {
            // A file before validation: no knot says anything.
            return out;
        }
        let widest = rows
            .iter()
            .flatten()
            .fold([0.0f64; 2], |w, v| [w[0].max(v[0]), w[1].max(v[1])]);
        // A band left out (too few quadrants, a correction no file may
        // hold, references that disagree) gets the series from its
        // neighbours, which nothing validated there: the largest EF+PF
        // error of any band, as beyond the last one, rather than its
        // neighbours' interpolated; with the shared stand errors the series
        // took in from the references it was fitted to.
        for ((band, row), &shared) in record.bands.iter().zip(&rows).zip(&shared) {
            out.knots
                .push(1.0 - band.inclination_deg.to_radians().cos());
            out.variances.push(row.unwrap_or(std::array::from_fn(|k| {
                widest[k % 2] + if k == 2 || k == 4 { shared } else { 0.0 }
            })));
        }
        let last = rows.iter().rposition(Option::is_some);
        if let Some(j) = last {
            let last_row = rows[j].expect("validated");
            let from = record.bands[j].inclination_deg;
            let fallback: [f64; 6] = std::array::from_fn(|k| last_row[k].max(widest[k % 2]));
            let knot = |deg: f64| 1.0 - deg.min(180.0).to_radians().cos();
            // A measurement counts only past the last band, validated, and
            // from within the ramp past it: otherwise it would be carried
            // over inclinations no station was held out at.
            let measured = record
                .beyond_last_band
                .as_ref()
                .filter(|b| j + 1 == rows.len() && b.from_deg == from)
                .filter(|b| b.inclinations_deg[0] <= from + BEYOND_RAMP_DEG + 1e-9)
                .and_then(|b| Some((Self::beyond_row(b)?, b.inclinations_deg[1])));
            match measured {
                Some((measured, until_deg)) => {
                    // Never below the last band's own: a few dozen stations
                    // at four tool faces can hold out less than the live
                    // path meets between them (hostile pass: 1.4-1.9).
                    let row: [f64; 6] = std::array::from_fn(|k| measured[k].max(last_row[k]));
                    out.beyond = row;
                    out.beyond_knot = knot(until_deg.min(from + BEYOND_RAMP_DEG));
                    out.measured_until = knot(until_deg);
                    out.unmeasured = std::array::from_fn(|k| fallback[k].max(row[k]));
                    out.unmeasured_knot = knot(until_deg + BEYOND_RAMP_DEG);
                }
                None => {
                    out.beyond = fallback;
                    out.beyond_knot = knot(from + BEYOND_RAMP_DEG);
                    out.measured_until = f64::INFINITY;
                    out.unmeasured = fallback;
                }
            }
        }
        out
    }

    /// The variances per stage past the last band as its stations held
    /// out measured them (a stage not scored there takes the one below);
    /// `None` without EF+PF's.
    fn beyond_row(b: &crate::core::record::BeyondRecord) -> Option<[f64; 6]> {
        let sigma = |stage: Stage| {
            let name = candidate_of(stage);
            b.scores.iter().find(|s| s.candidate == name)?.sigma_g
        };
        let mut row = [0.0; 6];
        let mut below = sigma(Stage::EfPf)?;
        for (k, stage) in [Stage::EfPf, Stage::Tumble, Stage::Balance]
            .into_iter()
            .enumerate()
        {
            below = sigma(stage).unwrap_or(below);
            row[2 * k] = below[0] * below[0];
            row[2 * k + 1] = below[1] * below[1];
        }
        Some(row)
    }

    /// A validated band's variances per stage (EF+PF, tumble, balance; each
    /// along inclination and tool face): the held-out error of the stage
    /// it applies for each, and along inclination the shared stand errors'
    /// `shared` where that stage is fitted to the band's references (EF+PF
    /// takes no reference's angle: its held-out residual shows them all).
    fn band_row(v: &ValidationRecord, shared: f64) -> [f64; 6] {
        let chosen = Stage::parse(&v.chosen).unwrap_or(Stage::EfPf);
        let mut row = [0.0; 6];
        for (k, stage) in [Stage::EfPf, Stage::Tumble, Stage::Balance]
            .into_iter()
            .enumerate()
        {
            let applied = stage.min(chosen);
            let name = candidate_of(applied);
            let sigma = v
                .scores
                .iter()
                .find(|s| s.candidate == name)
                .and_then(|s| s.sigma_g)
                .unwrap_or([0.0; 2]);
            let unseen = if applied >= Stage::Tumble {
                shared
            } else {
                0.0
            };
            row[2 * k] = sigma[0] * sigma[0] + unseen;
            row[2 * k + 1] = sigma[1] * sigma[1];
        }
        row
    }

    /// The variance along inclination and tool face where `c` was corrected.
    pub fn at(&self, c: &Corrected) -> [f64; 2] {
        let k = match c.stage {
            Stage::Raw => return [0.0; 2],
            Stage::EfPf => 0,
            Stage::Tumble => 2,
            Stage::Balance => 4,
        };
        let x = c.versine;
        // Only the two numbers of this stage are interpolated.
        let between = |a: &[f64; 6], b: &[f64; 6], t: f64| {
            [
                a[k] + t * (b[k] - a[k]),
                a[k + 1] + t * (b[k + 1] - a[k + 1]),
            ]
        };
        match self.knots.iter().position(|&knot| knot > x) {
            _ if self.knots.is_empty() => [0.0; 2],
            Some(0) => [self.variances[0][k], self.variances[0][k + 1]],
            Some(j) => {
                let (lo, hi) = (self.knots[j - 1], self.knots[j]);
                between(
                    &self.variances[j - 1],
                    &self.variances[j],
                    (x - lo) / (hi - lo),
                )
            }
            None if x > self.measured_until => {
                let from = self.measured_until;
                let t = ((x - from) / (self.unmeasured_knot - from).max(1e-12)).min(1.0);
                between(&self.beyond, &self.unmeasured, t)
            }
            None => {
                let last = self.knots[self.knots.len() - 1];
                let t = ((x - last) / (self.beyond_knot - last).max(1e-12)).min(1.0);
                between(&self.variances[self.knots.len() - 1], &self.beyond, t)
            }
        }
    }
}

impl Calibration {
    pub fn id(&self) -> &str {
        &self.record.id
    }

    pub fn noise_g(&self) -> f64 {
        self.record.noise_sigma_g
    }

    /// 1σ of inclination and tool face of `c`: the per-sample noise
    /// `noise_g` and the calibration's own error there.
    pub fn sigmas(&self, c: &Corrected, noise_g: f64) -> (f64, f64) {
        c.sigmas_with(noise_g, self.uncertainty.at(c))
    }

    /// A sample in the calibration's input unit (m/s² unless its `input`
    /// says otherwise) as the g that `global` is applied to.
    pub fn to_g(&self, raw: &Vector3<f64>) -> Vector3<f64> {
        match &self.record.input {
            None => raw / STANDARD_GRAVITY,
            Some(input) => (raw - Vector3::from(input.zero)) * input.g_per_unit,
        }
    }

    /// What |Ĝ| = 1 is in m/s²: the local gravity of a stand-free fit,
    /// standard gravity otherwise.
    pub fn mps2_per_g(&self) -> f64 {
        self.record
            .input
            .as_ref()
            .map_or(STANDARD_GRAVITY, |i| i.gravity_mps2)
    }

    /// The unit of the samples this calibration takes.
    pub fn input_unit(&self) -> &str {
        self.record.input.as_ref().map_or("m/s^2", |i| &i.unit)
    }

    /// The stand accuracy the references were weighted by (and the shared
    /// errors declared with it, which weight nothing but the live sigmas):
    /// the file's, or the default for files written before format 4.
    pub fn stand_accuracy(&self) -> StandAccuracy {
        declared_stand(&self.record)
            .unwrap_or(StandAccuracy::from_degrees(StandAccuracy::DEFAULT_DEG))
    }

    /// Fitted without a stand: misalignment to the tool axes is not in it.
    pub fn is_reference_free(&self) -> bool {
        self.record.input.as_ref().is_some_and(|i| i.reference_free)
    }

    pub fn default_variant(&self) -> BalanceVariant {
        self.record.balance_variant
    }

    fn table(&self, variant: BalanceVariant) -> &BalanceTable {
        &self.balance[variant as usize]
    }

    /// The highest stage this calibration has.
    pub fn best_stage(&self) -> Stage {
        if self.tumble.is_none() {
            Stage::EfPf
        } else if self
            .balance
            .iter()
            .any(|t| t.cells.iter().any(Option::is_some))
        {
            Stage::Balance
        } else {
            Stage::Tumble
        }
    }

    /// Corrects one sample (g) with the default balance variant.
    pub fn correct(&self, e: &Vector3<f64>, stage: Stage) -> Corrected {
        self.correct_with(e, stage, self.default_variant())
    }

    pub fn correct_with(
        &self,
        e: &Vector3<f64>,
        stage: Stage,
        variant: BalanceVariant,
    ) -> Corrected {
        if stage == Stage::Raw {
            let attitude = Attitude::from_gravity(e);
            let quadrant = crate::core::balance::quadrant_from_signs(e.y, e.x) as u8;
            return self.finish(
                *e,
                attitude,
                1.0 - attitude.inclination.cos(),
                quadrant,
                Stage::Raw,
            );
        }
        let first = self.global.apply(e);
        // Both roots from the squares, so that neither waits for the other.
        let radial_sq = first.x * first.x + first.y * first.y;
        let radial = radial_sq.sqrt();
        let norm = (radial_sq + first.z * first.z).sqrt();
        let (cos_i, sin_i) = if norm > 0.0 {
            (-first.z / norm, radial / norm)
        } else {
            (1.0, 0.0)
        };
        let versine = 1.0 - cos_i;
        let quadrant = crate::core::balance::quadrant_from_signs(first.y, first.x) as u8;
        let Some(tumble) = self.tumble.as_ref().filter(|_| stage >= Stage::Tumble) else {
            return self.finish(
                first,
                Attitude::from_gravity(&first),
                versine,
                quadrant,
                Stage::EfPf,
            );
        };
        let (sin_t, cos_t) = if radial > 0.0 {
            (first.y / radial, first.x / radial)
        } else {
            (0.0, 1.0)
        };
        let g = tumble.apply(&first, (cos_i, sin_i), (cos_t, sin_t));
        let table = self.table(variant);
        // The stage a sample reaches is the one applied to it: a band
        // without cells passes its samples through at the tumble's.
        let balance = (stage >= Stage::Balance)
            .then(|| table.correction(versine, sin_t, cos_t))
            .flatten();
        match balance {
            Some(correction) => {
                let corrected = g - correction;
                self.finish(
                    corrected,
                    Attitude::from_gravity(&corrected),
                    versine,
                    quadrant,
                    Stage::Balance,
                )
            }
            None => self.finish(
                g,
                Attitude::from_gravity(&g),
                versine,
                quadrant,
                Stage::Tumble,
            ),
        }
    }

    fn finish(
        &self,
        g: Vector3<f64>,
        attitude: Attitude,
        versine: f64,
        quadrant: u8,
        stage: Stage,
    ) -> Corrected {
        Corrected {
            gravity_g: g,
            attitude,
            versine,
            // Bands are centred on their inclinations; the edges lie half way.
            band: self
                .band_edges
                .iter()
                .take_while(|&&edge| edge < versine)
                .count() as u8,
            quadrant,
            stage,
        }
    }
}

/// A record that cannot be a calibration: the key and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("key `{key}`: {reason}")]
pub struct InvalidRecord {
    pub key: String,
    pub reason: String,
}

fn invalid(key: &str, reason: impl Into<String>) -> InvalidRecord {
    InvalidRecord {
        key: key.into(),
        reason: reason.into(),
    }
}

fn finite(key: &str, values: &[f64]) -> Result<(), InvalidRecord> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(invalid(
            key,
            format!("element {i} is {}, not a finite number", values[i]),
        )),
        None => Ok(()),
    }
}

fn matrix(rows: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| rows[r][c])
}

/// The four quadrant cells of one band.
type Cells = [Matrix3<f64>; 4];

/// Plausibility limits of a calibration's numbers, beyond finiteness. The
/// corrections of a real sensor are a few mg; these leave a wide margin and
/// still refuse what would make every output absurd.
pub mod limits {
    /// Per-sample noise, g.
    pub const NOISE_G: (f64, f64) = (0.0, 0.01);
    /// Singular values of the global matrix: a scale near 1.
    pub const SCALE: (f64, f64) = (0.8, 1.25);
    /// Largest condition number of the global matrix.
    pub const CONDITION: f64 = 1.2;
    /// Largest bias, g, per axis.
    pub const OFFSET_G: f64 = 0.1;
    /// Largest tumble series coefficient or band residual, and band correction.
    pub const TUMBLE: f64 = 0.05;
    /// Largest tool-face harmonic series coefficient, g.
    pub const PERIODIC_G: f64 = 0.01;
    /// Largest number in a band's eq. 4 parameters (K is near 1).
    pub const BAND_PARAMS: f64 = 10.0;
    /// Largest stage RMS, g: two unit vectors are at most 2 apart (a band
    /// whose references disagree with the sensor entirely, left out).
    pub const STAGE_RMS_G: f64 = 2.0;
    /// Longest string (a serial number, a note).
    pub const MAX_STRING_CHARS: usize = 4096;
    /// The self-check: unit gravity, read through the inverse of EF+PF and
    /// corrected by every stage, comes back within this of itself (g).
    pub const SPHERE_G: f64 = 0.01;
    /// Local gravity on Earth's surface is 9.76 to 9.84 m/s².
    pub const GRAVITY_MPS2: (f64, f64) = (9.7, 9.9);
    pub const MAX_UNIT_CHARS: usize = 32;
}

fn validation_of(record: &CalibrationRecord) -> Result<(), InvalidRecord> {
    use crate::core::record::VALIDATION_FORMAT_VERSION;
    let newer = if record.stand_accuracy_deg.is_some() {
        Some("stand_accuracy_deg")
    } else {
        record
            .bands
            .iter()
            .any(|b| b.validation.is_some())
            .then_some("bands[].validation")
    };
    if let Some(key) = newer
        && record.format_version < VALIDATION_FORMAT_VERSION
    {
        return Err(invalid(
            key,
            format!(
                "appears only from format_version {VALIDATION_FORMAT_VERSION}, the file says {}",
                record.format_version
            ),
        ));
    }
    // A stand fit of format 4 says what its references were weighted by.
    if record.format_version >= VALIDATION_FORMAT_VERSION
        && record.input.is_none()
        && !record.bands.is_empty()
        && record.stand_accuracy_deg.is_none()
    {
        return Err(invalid(
            "stand_accuracy_deg",
            "is missing: a stand calibration of format 4 states the accuracy its references were weighted by",
        ));
    }
    if let Some(a) = &record.stand_accuracy_deg {
        StandAccuracy::checked_degrees(a)
            .map_err(|reason| invalid("stand_accuracy_deg", reason))?;
        let shared = crate::core::record::SHARED_ERRORS_FORMAT_VERSION;
        if a.len() > 2 && record.format_version < shared {
            return Err(invalid(
                "stand_accuracy_deg",
                format!(
                    "holds shared errors, which appear only from format_version {shared}, \
                     the file says {}",
                    record.format_version
                ),
            ));
        }
    }
    let tool_axis = crate::core::record::TOOL_AXIS_FORMAT_VERSION;
    if record
        .tumble
        .as_ref()
        .and_then(|t| t.periodic.as_ref())
        .is_some_and(PeriodicRecord::has_tool_axis_choice)
        && record.format_version < tool_axis
    {
        return Err(invalid(
            "tumble.periodic",
            format!(
                "says which axes carry the harmonics (tool_axis, cross_validation*_off_axis), \
                 which appears only from format_version {tool_axis}, the file says {}",
                record.format_version
            ),
        ));
    }
    for (b, band) in record.bands.iter().enumerate() {
        if let Some(v) = &band.validation {
            band_validation_of(b, band, v)?;
        }
    }
    if let Some(beyond) = &record.beyond_last_band {
        beyond_of(record, beyond)?;
    }
    if let Some(fitted) = &record.shared_errors_fitted {
        shared_fit_of(record, fitted)?;
    }
    Ok(())
}

/// The shared errors as fitted: of format 8, where `stand_accuracy_deg`
/// declares them, each angle finite and within 1° (the most any stand
/// accuracy may be), offsets ascending by inclination.
fn shared_fit_of(
    record: &CalibrationRecord,
    fitted: &crate::core::record::SharedErrorsRecord,
) -> Result<(), InvalidRecord> {
    use crate::core::record::SHARED_FIT_FORMAT_VERSION;
    const KEY: &str = "shared_errors_fitted";
    let key = |k: &str| format!("{KEY}.{k}");
    if record.format_version < SHARED_FIT_FORMAT_VERSION {
        return Err(invalid(
            KEY,
            format!(
                "appears only from format_version {SHARED_FIT_FORMAT_VERSION}, the file says {}",
                record.format_version
            ),
        ));
    }
    let Some(declared) = declared_stand(record).filter(|s| s.has_shared_errors()) else {
        return Err(invalid(
            KEY,
            "needs stand_accuracy_deg to declare the shared errors it fitted (four values)",
        ));
    };
    // What the fit leaves of an error is never more than was declared, and
    // an error not declared is not fitted.
    if declared.shared_wobble == 0.0 && fitted.wobble_deg != [0.0; 2] {
        return Err(invalid(
            &key("wobble_deg"),
            "is not [0, 0], and no wobble is declared",
        ));
    }
    not_wider(
        &key("wobble_sigma_deg"),
        fitted.wobble_sigma_deg,
        declared.shared_wobble,
    )?;
    if declared.shared_offset == 0.0 && !fitted.offsets.is_empty() {
        return Err(invalid(
            &key("offsets"),
            "is not empty, and no offset is declared",
        ));
    }
    shared_angles(&key("wobble_deg"), &fitted.wobble_deg, -1.0)?;
    shared_angles(&key("wobble_sigma_deg"), &[fitted.wobble_sigma_deg], 0.0)?;
    offsets_of(&fitted.offsets, declared)
}

/// A 1σ after the fit (degrees) no wider than the one declared (rad).
fn not_wider(key: &str, fitted_deg: f64, declared_rad: f64) -> Result<(), InvalidRecord> {
    let declared_deg = declared_rad.to_degrees();
    if fitted_deg > declared_deg * (1.0 + 1e-9) {
        return Err(invalid(
            key,
            format!("{fitted_deg}° is more than the declared {declared_deg}°"),
        ));
    }
    Ok(())
}

/// Angles of the fitted shared errors, degrees: finite, in [lowest, 1].
fn shared_angles(key: &str, values: &[f64], lowest: f64) -> Result<(), InvalidRecord> {
    finite(key, values)?;
    match values.iter().position(|v| !(lowest..=1.0).contains(v)) {
        Some(i) => Err(invalid(
            key,
            format!("element {i} is {}°, outside [{lowest}, 1]", values[i]),
        )),
        None => Ok(()),
    }
}

/// The fitted offsets: ascending within [0, 180]°, each offset and 1σ
/// within 1°, no 1σ wider than declared.
fn offsets_of(
    offsets: &[crate::core::record::OffsetRecord],
    declared: StandAccuracy,
) -> Result<(), InvalidRecord> {
    let key = |k: &str| format!("shared_errors_fitted.{k}");
    let mut last = f64::NEG_INFINITY;
    for (i, o) in offsets.iter().enumerate() {
        let at = |k: &str| format!("offsets[{i}].{k}");
        finite(&key(&at("inclination_deg")), &[o.inclination_deg])?;
        if !(last < o.inclination_deg && o.inclination_deg <= 180.0 && o.inclination_deg >= 0.0) {
            return Err(invalid(
                &key(&at("inclination_deg")),
                format!(
                    "{}° is not past the one before and within [0, 180]",
                    o.inclination_deg
                ),
            ));
        }
        last = o.inclination_deg;
        shared_angles(&key(&at("offset_deg")), &[o.offset_deg], -1.0)?;
        shared_angles(&key(&at("sigma_deg")), &[o.sigma_deg], 0.0)?;
        not_wider(&key(&at("sigma_deg")), o.sigma_deg, declared.shared_offset)?;
    }
    Ok(())
}

/// The record past the last band: of format 7, past the file's last band,
/// its inclinations ascending from there up to 180°, scores as a band's.
fn beyond_of(
    record: &CalibrationRecord,
    beyond: &crate::core::record::BeyondRecord,
) -> Result<(), InvalidRecord> {
    use crate::core::record::{BEYOND_FORMAT_VERSION, VALIDATION_FOLDS};
    let key = |k: &str| format!("beyond_last_band.{k}");
    if record.format_version < BEYOND_FORMAT_VERSION {
        return Err(invalid(
            "beyond_last_band",
            format!(
                "appears only from format_version {BEYOND_FORMAT_VERSION}, the file says {}",
                record.format_version
            ),
        ));
    }
    finite(&key("from_deg"), &[beyond.from_deg])?;
    finite(&key("inclinations_deg"), &beyond.inclinations_deg)?;
    let Some(last) = record.last_band_deg() else {
        return Err(invalid(
            "beyond_last_band",
            "needs bands to lie past, and the file has none".to_string(),
        ));
    };
    if beyond.from_deg != last {
        return Err(invalid(
            &key("from_deg"),
            format!(
                "{} is not the last band's inclination {last}",
                beyond.from_deg
            ),
        ));
    }
    let [from, to] = beyond.inclinations_deg;
    if !(beyond.from_deg < from && from <= to && to <= 180.0) {
        return Err(invalid(
            &key("inclinations_deg"),
            format!(
                "[{from}, {to}] must ascend past {} up to 180",
                beyond.from_deg
            ),
        ));
    }
    if beyond.folds == 0 || beyond.folds > VALIDATION_FOLDS || beyond.scores.is_empty() {
        return Err(invalid(
            &key("folds"),
            format!(
                "{} blocks with {} scores: 1 to {VALIDATION_FOLDS} blocks and a score each stage",
                beyond.folds,
                beyond.scores.len()
            ),
        ));
    }
    for (k, s) in beyond.scores.iter().enumerate() {
        let problem = score_problem(&beyond.scores[..k], s, record.statistics.stations);
        if let Some(reason) = problem {
            return Err(invalid(&key(&format!("scores[{k}]")), reason));
        }
    }
    Ok(())
}

/// One band's validation record: a stage it can use, scores of known
/// candidates for stations it has.
fn band_validation_of(
    b: usize,
    band: &crate::core::record::BandRecord,
    v: &crate::core::record::ValidationRecord,
) -> Result<(), InvalidRecord> {
    use crate::core::record::VALIDATION_FOLDS;
    let key = |k: &str| format!("bands[{b}].validation.{k}");
    let chosen = Stage::parse(&v.chosen).filter(|s| *s != Stage::Raw);
    let Some(chosen) = chosen else {
        return Err(invalid(
            &key("chosen"),
            format!("`{}` is not efpf, tumble or balance", v.chosen),
        ));
    };
    let has_cells = band
        .quadrants
        .iter()
        .any(|q| q.all_stations.matrix.is_some());
    if chosen == Stage::Balance && !has_cells {
        return Err(invalid(
            &key("chosen"),
            "says balance, but the band has no all-station cells",
        ));
    }
    let chosen_name = candidate_of(chosen);
    if v.folds == 0 && !v.scores.is_empty() {
        return Err(invalid(&key("folds"), "is 0, yet scores are given"));
    }
    if v.folds > 0 && !v.scores.iter().any(|s| s.candidate == chosen_name) {
        return Err(invalid(
            &key("scores"),
            format!("hold no score of the chosen `{chosen_name}`"),
        ));
    }
    if v.folds > VALIDATION_FOLDS {
        return Err(invalid(
            &key("folds"),
            format!(
                "{} is more than the {VALIDATION_FOLDS} tool-face blocks",
                v.folds
            ),
        ));
    }
    // A candidate's held-out error may be large (wrong references): up to
    // what a stage may leave at all.
    let sigma = v.calibration_sigma_g;
    if !(0.0..=limits::STAGE_RMS_G).contains(&sigma) {
        return Err(invalid(
            &key("calibration_sigma_g"),
            format!("{sigma:e} g must lie in 0..{} g", limits::STAGE_RMS_G),
        ));
    }
    for (k, s) in v.scores.iter().enumerate() {
        let problem = score_problem(&v.scores[..k], s, band.stations);
        if let Some(reason) = problem {
            return Err(invalid(&key(&format!("scores[{k}]")), reason));
        }
    }
    Ok(())
}

/// What is wrong with one held-out score, given the scores before it and
/// the band's station count.
fn score_problem(
    before: &[crate::core::record::HeldOutScore],
    s: &crate::core::record::HeldOutScore,
    band_stations: usize,
) -> Option<String> {
    use crate::core::record::candidate;
    if !candidate::ALL.contains(&s.candidate.as_str()) {
        Some(format!(
            "`{}` is no candidate ({:?})",
            s.candidate,
            candidate::ALL
        ))
    } else if before.iter().any(|t| t.candidate == s.candidate) {
        Some(format!("`{}` is scored twice", s.candidate))
    } else if s.score < 0.0 {
        Some(format!("score {} of {} is negative", s.score, s.candidate))
    } else if let Some(bad) = s
        .sigma_g
        .into_iter()
        .flatten()
        .find(|v| !(0.0..=limits::STAGE_RMS_G).contains(v))
    {
        Some(format!(
            "sigma_g {bad:e} of {} must lie in 0..{} g",
            s.candidate,
            limits::STAGE_RMS_G
        ))
    } else if s.stations > band_stations {
        Some(format!(
            "{} held-out stations of {}, the band has {}",
            s.stations, s.candidate, band_stations
        ))
    } else {
        None
    }
}

fn input_of(record: &CalibrationRecord) -> Result<(), InvalidRecord> {
    let Some(input) = &record.input else {
        return Ok(());
    };
    if record.format_version < crate::core::record::INPUT_FORMAT_VERSION {
        return Err(invalid(
            "input",
            format!(
                "appears only from format_version {}, the file says {}",
                crate::core::record::INPUT_FORMAT_VERSION,
                record.format_version
            ),
        ));
    }
    let unit = input.unit.trim();
    if unit.is_empty() || unit.chars().count() > limits::MAX_UNIT_CHARS {
        return Err(invalid(
            "input.unit",
            format!(
                "must name the unit in 1 to {} characters",
                limits::MAX_UNIT_CHARS
            ),
        ));
    }
    finite("input.zero", &input.zero)?;
    finite("input.g_per_unit", &[input.g_per_unit])?;
    if input.g_per_unit <= 0.0 {
        return Err(invalid("input.g_per_unit", "must be positive"));
    }
    let (lo, hi) = limits::GRAVITY_MPS2;
    if !(lo..=hi).contains(&input.gravity_mps2) {
        return Err(invalid(
            "input.gravity_mps2",
            format!("{} m/s² is outside [{lo}, {hi}]", input.gravity_mps2),
        ));
    }
    // Full scale of the unit within the plausible range of a sample, so that
    // a sample's limits still mean something after the scale.
    if input
        .zero
        .iter()
        .any(|z| (z * input.g_per_unit).abs() > 1e6)
    {
        return Err(invalid(
            "input.zero",
            "more than 1e6 g from the unit's zero: not a sensor's offset",
        ));
    }
    if input.reference_free && (record.tumble.is_some() || !record.bands.is_empty()) {
        return Err(invalid(
            "input.reference_free",
            "a stand-free calibration has no tumble or bands",
        ));
    }
    Ok(())
}

/// Every number of the record, reports included, is finite, and every string
/// within its limit: the error names the key path of the first that is not.
fn all_finite(record: &CalibrationRecord) -> Result<(), InvalidRecord> {
    fn walk(v: &serde_yaml::Value, key: &str) -> Result<(), InvalidRecord> {
        use serde_yaml::Value;
        match v {
            Value::Number(n) if !n.as_f64().is_some_and(f64::is_finite) => {
                Err(invalid(key, format!("{n} is not a finite number")))
            }
            Value::String(s) if s.chars().count() > limits::MAX_STRING_CHARS => Err(invalid(
                key,
                format!(
                    "a string of {} characters, beyond the limit of {}",
                    s.chars().count(),
                    limits::MAX_STRING_CHARS
                ),
            )),
            Value::Sequence(items) => items
                .iter()
                .enumerate()
                .try_for_each(|(i, item)| walk(item, &format!("{key}[{i}]"))),
            Value::Mapping(map) => map.iter().try_for_each(|(k, item)| {
                let name = k.as_str().unwrap_or("?");
                let path = if key.is_empty() {
                    name.to_string()
                } else {
                    format!("{key}.{name}")
                };
                walk(item, &path)
            }),
            _ => Ok(()),
        }
    }
    let tree = serde_yaml::to_value(record).map_err(|e| invalid("(record)", e.to_string()))?;
    walk(&tree, "")
}

fn within(key: &str, values: &[f64], limit: f64) -> Result<(), InvalidRecord> {
    match values.iter().position(|v| v.abs() > limit) {
        Some(i) => Err(invalid(
            key,
            format!(
                "element {i} is {}, beyond the plausible ±{limit}",
                values[i]
            ),
        )),
        None => Ok(()),
    }
}

/// Bounds on the numbers the correction does not use directly: the bands'
/// own fits and their RMS.
fn band_reports(record: &CalibrationRecord) -> Result<(), InvalidRecord> {
    for (b, band) in record.bands.iter().enumerate() {
        if let Some(t) = &band.tumble {
            for (axis, fit) in [("x", &t.x), ("y", &t.y), ("z", &t.z)] {
                let key = format!("bands[{b}].tumble.{axis}.params");
                within(&key, &fit.params, limits::BAND_PARAMS)?;
            }
            within(
                &format!("bands[{b}].tumble.correction"),
                &t.correction,
                limits::TUMBLE,
            )?;
        }
        let r = &band.stage_rms;
        let rms = [
            Some(r.efpf_g),
            r.tumble_g,
            r.three_point_g,
            r.all_stations_g,
        ];
        for v in rms.into_iter().flatten() {
            if !(0.0..=limits::STAGE_RMS_G).contains(&v) {
                return Err(invalid(
                    &format!("bands[{b}].stage_rms"),
                    format!("{v} g is outside [0, {}]", limits::STAGE_RMS_G),
                ));
            }
        }
    }
    Ok(())
}

fn global_of(record: &CalibrationRecord) -> Result<Global, InvalidRecord> {
    finite("noise_sigma_g", &[record.noise_sigma_g])?;
    if record.noise_sigma_g <= 0.0 {
        return Err(invalid("noise_sigma_g", "must be positive"));
    }
    if record.noise_sigma_g > limits::NOISE_G.1 {
        return Err(invalid(
            "noise_sigma_g",
            format!(
                "{} g is above the plausible {} g",
                record.noise_sigma_g,
                limits::NOISE_G.1
            ),
        ));
    }
    finite("global.matrix", &record.global.matrix.concat())?;
    finite("global.offset_g", &record.global.offset_g)?;
    let m = matrix(&record.global.matrix);
    let det = m.determinant();
    if det.abs() < 0.5 || det.abs() > 2.0 {
        return Err(invalid(
            "global.matrix",
            format!("determinant {det} is singular or far from a scale near 1"),
        ));
    }
    let sv = m.singular_values();
    let (lo, hi) = (sv.min(), sv.max());
    if lo < limits::SCALE.0 || hi > limits::SCALE.1 || hi / lo > limits::CONDITION {
        return Err(invalid(
            "global.matrix",
            format!(
                "singular values {lo:.6} to {hi:.6} (condition {:.3}): not a scale within [{}, {}] with condition at most {}",
                hi / lo,
                limits::SCALE.0,
                limits::SCALE.1,
                limits::CONDITION
            ),
        ));
    }
    within("global.offset_g", &record.global.offset_g, limits::OFFSET_G)?;
    Ok(Global {
        matrix: m,
        offset: Vector3::from(record.global.offset_g),
    })
}

/// Each count pair tried, with its held-out score, of either envelope.
type TriedPairs = Vec<(Option<usize>, Option<usize>, f64)>;

/// Each list of pairs tried: its key, its envelope, whether on every axis.
fn tried_lists(p: &PeriodicRecord) -> [(&'static str, periodic::Envelope, bool, &TriedPairs); 4] {
    use periodic::Envelope::{Free, Vanishing};
    [
        ("cross_validation", Free, true, &p.cross_validation),
        (
            "cross_validation_vanishing",
            Vanishing,
            true,
            &p.cross_validation_vanishing,
        ),
        (
            "cross_validation_off_axis",
            Free,
            false,
            &p.cross_validation_off_axis,
        ),
        (
            "cross_validation_vanishing_off_axis",
            Vanishing,
            false,
            &p.cross_validation_vanishing_off_axis,
        ),
    ]
}

fn tried_counts_of(p: &PeriodicRecord) -> Result<(), InvalidRecord> {
    for (list, _, _, pairs) in tried_lists(p) {
        for (k, &(two, three, score)) in pairs.iter().enumerate() {
            let bad_count = [two, three]
                .iter()
                .flatten()
                .any(|&h| h > periodic::MAX_HARMONICS);
            let key = format!("tumble.periodic.{list}[{k}]");
            if bad_count || !(score.is_finite() && score >= 0.0) {
                return Err(invalid(
                    &key,
                    format!(
                        "[{two:?}, {three:?}, {score}] is not a count pair (each 0..{} or null) \
                         with a held-out score (finite, 0 or more)",
                        periodic::MAX_HARMONICS
                    ),
                ));
            }
            // A pair is tried once: two scores for one pair say one of them
            // is not what the fit measured.
            if let Some(j) = pairs[..k]
                .iter()
                .position(|&(a, b, _)| (a, b) == (two, three))
            {
                return Err(invalid(
                    &key,
                    format!("repeats the pair [{two:?}, {three:?}] of {list}[{j}]"),
                ));
            }
        }
    }
    Ok(())
}

/// The counts kept are among those tried with their envelope and axes,
/// where the file lists any of those.
fn kept_among_tried(p: &PeriodicRecord) -> Result<(), InvalidRecord> {
    let (name, _, _, list) = tried_lists(p)
        .into_iter()
        .find(|&(_, envelope, axial, _)| envelope == p.envelope && axial == p.tool_axis)
        .expect("one list per envelope and axes");
    let kept = (p.harmonics_2t, p.harmonics_3t);
    if list.is_empty() || list.iter().any(|&(two, three, _)| (two, three) == kept) {
        return Ok(());
    }
    Err(invalid(
        "tumble.periodic.harmonics_2t",
        format!(
            "the kept counts [{:?}, {:?}] are not among the pairs tried in tumble.periodic.{name}",
            kept.0, kept.1
        ),
    ))
}

fn periodic_of(p: &PeriodicRecord) -> Result<(), InvalidRecord> {
    let counts = periodic::Counts {
        two: p.harmonics_2t,
        three: p.harmonics_3t,
        axial: true,
    };
    for (key, h, first) in [
        ("tumble.periodic.harmonics_2t", p.harmonics_2t, 0),
        ("tumble.periodic.harmonics_3t", p.harmonics_3t, 2),
    ] {
        if let Some(h) = h.filter(|&h| h > periodic::MAX_HARMONICS) {
            return Err(invalid(
                key,
                format!("{h} exceeds {}", periodic::MAX_HARMONICS),
            ));
        }
        // A count that is null (or missing) leaves its series empty.
        if h.is_none() && p.coefficients.get(first).is_some_and(|c| !c.is_empty()) {
            return Err(invalid(
                key,
                "is null or missing, but its series hold coefficients",
            ));
        }
    }
    if counts.two.is_none() && counts.three.is_none() {
        return Err(invalid(
            "tumble.periodic",
            "holds neither 2T nor 3T (harmonics_2t and harmonics_3t both null): leave it out instead",
        ));
    }
    if !(p.held_out_without.is_finite() && p.held_out_without >= 0.0) {
        return Err(invalid(
            "tumble.periodic.held_out_without",
            format!(
                "{} is not a held-out score (finite, 0 or more)",
                p.held_out_without
            ),
        ));
    }
    tried_counts_of(p)?;
    kept_among_tried(p)?;
    if p.coefficients.len() != periodic::SERIES {
        return Err(invalid(
            "tumble.periodic.coefficients",
            format!(
                "has {} series, needs {}",
                p.coefficients.len(),
                periodic::SERIES
            ),
        ));
    }
    for (q, c) in p.coefficients.iter().enumerate() {
        let key = format!("tumble.periodic.coefficients[{q}]");
        if c.len() != counts.terms(q) {
            return Err(invalid(
                &key,
                format!("has {} terms, needs {}", c.len(), counts.terms(q)),
            ));
        }
        finite(&key, c)?;
        within(&key, c, limits::PERIODIC_G)?;
        // Series 8..12 are the tool axis's.
        if !p.tool_axis && q >= 2 * periodic::COMPONENTS && c.iter().any(|&v| v != 0.0) {
            return Err(invalid(
                &key,
                "holds a tool-axis (z) coefficient, but tool_axis is false: they are held at zero",
            ));
        }
    }
    Ok(())
}

fn tumble_of(t: &TumbleRecord) -> Result<TumbleSeries, InvalidRecord> {
    if t.harmonics > MAX_HARMONICS {
        return Err(invalid(
            "tumble.harmonics",
            format!("{} exceeds {MAX_HARMONICS}", t.harmonics),
        ));
    }
    if t.coefficients.len() != 9 {
        return Err(invalid(
            "tumble.coefficients",
            format!("has {} series, needs 9", t.coefficients.len()),
        ));
    }
    for (q, c) in t.coefficients.iter().enumerate() {
        let key = format!("tumble.coefficients[{q}]");
        if c.len() != 1 + 2 * t.harmonics {
            return Err(invalid(
                &key,
                format!("has {} terms, needs {}", c.len(), 1 + 2 * t.harmonics),
            ));
        }
        finite(&key, c)?;
        within(&key, c, limits::TUMBLE)?;
    }
    if let Some(p) = &t.periodic {
        periodic_of(p)?;
    }
    if t.band_residuals.len() != t.band_inclinations_deg.len() {
        return Err(invalid(
            "tumble.band_residuals",
            format!(
                "has {} entries for {} band inclinations",
                t.band_residuals.len(),
                t.band_inclinations_deg.len()
            ),
        ));
    }
    finite("tumble.band_inclinations_deg", &t.band_inclinations_deg)?;
    if t.band_inclinations_deg.windows(2).any(|w| w[1] <= w[0]) {
        return Err(invalid("tumble.band_inclinations_deg", "must be ascending"));
    }
    for (b, r) in t.band_residuals.iter().enumerate() {
        finite(&format!("tumble.band_residuals[{b}]"), r)?;
        within(&format!("tumble.band_residuals[{b}]"), r, limits::TUMBLE)?;
    }
    Ok(TumbleSeries::from_record(t))
}

/// One balance table per variant; a band's balance is used only when all
/// four of its cells exist.
fn balance_of(record: &CalibrationRecord) -> Result<[BalanceTable; 2], InvalidRecord> {
    let mut last = f64::NEG_INFINITY;
    let mut tables: [(Vec<f64>, Vec<Option<Cells>>); 2] = Default::default();
    for (b, band) in record.bands.iter().enumerate() {
        let key = format!("bands[{b}]");
        finite(&format!("{key}.inclination_deg"), &[band.inclination_deg])?;
        if band.inclination_deg <= last || !(0.0..=180.0).contains(&band.inclination_deg) {
            return Err(invalid(
                &format!("{key}.inclination_deg"),
                "bands must be in ascending inclination within [0, 180]",
            ));
        }
        last = band.inclination_deg;
        if band.quadrants.len() != 4 {
            return Err(invalid(
                &format!("{key}.quadrants"),
                format!("has {}, needs 4", band.quadrants.len()),
            ));
        }
        for variant in BalanceVariant::ALL {
            let mut cells = Vec::new();
            for (q, quadrant) in band.quadrants.iter().enumerate() {
                let cell = match variant {
                    BalanceVariant::ThreePoint => &quadrant.three_point,
                    BalanceVariant::AllStations => &quadrant.all_stations,
                };
                let ckey = format!("{key}.quadrants[{q}].{}.matrix", variant.name());
                if let Some(mx) = &cell.matrix {
                    finite(&ckey, &mx.concat())?;
                    if mx
                        .concat()
                        .iter()
                        .any(|v| v.abs() > crate::core::balance::MAX_CELL_ENTRY)
                    {
                        return Err(invalid(
                            &ckey,
                            "entries above 0.1: not a residual correction",
                        ));
                    }
                    cells.push(matrix(mx));
                }
            }
            let (inclinations, table) = &mut tables[variant as usize];
            inclinations.push(band.inclination_deg.to_radians());
            table.push(Cells::try_from(cells).ok());
        }
    }
    Ok(tables.map(|(i, c)| BalanceTable::new(i, c)))
}

impl Calibration {
    /// Unit gravity in many directions, read through the inverse of EF+PF
    /// (the raw reading that EF+PF maps to it) and corrected by every stage,
    /// must come back within [`limits::SPHERE_G`] of itself: the later stages
    /// are small corrections, whatever their numbers say.
    fn self_check(&self) -> Result<(), InvalidRecord> {
        let inverse = self
            .global
            .matrix
            .try_inverse()
            .ok_or_else(|| invalid("global.matrix", "singular"))?;
        // A Fibonacci sphere (directions spread evenly), and a ring of tool
        // faces at each band and half way between bands, where the per-band
        // numbers act.
        let n = 200;
        let mut directions: Vec<Vector3<f64>> = (0..n)
            .map(|k| {
                let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = k as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
                Vector3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect();
        let bands: Vec<f64> = self
            .record
            .bands
            .iter()
            .map(|b| b.inclination_deg)
            .collect();
        let between = bands.windows(2).map(|w| (w[0] + w[1]) / 2.0);
        for i in bands.iter().copied().chain(between) {
            for t in 0..24 {
                directions.push(Attitude::from_degrees(i, t as f64 * 15.0 + 7.5).gravity());
            }
        }
        for u in directions {
            let raw = inverse * u + self.global.offset;
            for variant in BalanceVariant::ALL {
                let got = self.correct_with(&raw, Stage::Balance, variant).gravity_g;
                let off = (got - u).norm();
                if off.is_nan() || off > limits::SPHERE_G {
                    let a = Attitude::from_gravity(&u);
                    return Err(invalid(
                        "calibration",
                        format!(
                            "self-check failed: gravity at I {:.1}° T {:.1}° comes back {off:e} g away ({} balance), more than {} g: the tumble or balance numbers are absurd",
                            a.inclination.to_degrees(),
                            a.toolface.to_degrees(),
                            variant.name(),
                            limits::SPHERE_G
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Validates a record and builds its lookup tables. The id is the file's
    /// business (`io::calfile`); this checks that the numbers make a calibration.
    pub fn from_record(record: CalibrationRecord) -> Result<Self, InvalidRecord> {
        all_finite(&record)?;
        input_of(&record)?;
        validation_of(&record)?;
        band_reports(&record)?;
        let global = global_of(&record)?;
        let tumble = record.tumble.as_ref().map(tumble_of).transpose()?;
        let balance = balance_of(&record)?;
        let band_edges = record
            .bands
            .windows(2)
            .map(|w| {
                1.0 - ((w[0].inclination_deg + w[1].inclination_deg) / 2.0)
                    .to_radians()
                    .cos()
            })
            .collect();
        let uncertainty = Uncertainty::from_record(&record);
        let cal = Calibration {
            record,
            global,
            tumble,
            balance,
            band_edges,
            uncertainty,
        };
        cal.self_check()?;
        Ok(cal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::balance::quadrant_of;

    /// No tumble correction, bands at 2° and 60°, and tool-face harmonics
    /// constant in I: `(series, value)` pairs of `PeriodicRecord` order.
    fn harmonics_alone(terms: &[(usize, f64)], envelope: periodic::Envelope) -> TumbleSeries {
        let mut p = [[0.0; periodic::MAX_TERMS]; periodic::SERIES];
        for &(q, value) in terms {
            p[q][0] = value;
        }
        TumbleSeries::new(
            0,
            std::array::from_fn(|_| vec![0.0]),
            vec![2f64.to_radians(), 60f64.to_radians()],
            vec![[0.0; 9]; 2],
        )
        .with_periodic(&p, envelope)
    }

    /// The live path evaluates each series up to its last term other than
    /// 0: a series whose last harmonic alone is set still gets it, in the
    /// nine numbers and in the tool-face harmonics.
    #[test]
    fn the_live_series_leave_out_only_their_zero_terms() {
        let mut rows = [[0.0; 3]; 5];
        assert_eq!(used_terms(&rows), 0);
        rows[3][2] = 1e-9;
        rows[0][0] = 1.0;
        assert_eq!(used_terms(&rows), 4);
        let mut coefficients: [Vec<f64>; 9] = std::array::from_fn(|_| vec![0.0; TERMS]);
        coefficients[8][TERMS - 1] = 1e-4;
        let mut p = [[0.0; periodic::MAX_TERMS]; periodic::SERIES];
        p[2][periodic::MAX_TERMS - 1] = 1e-5;
        let t = TumbleSeries::new(
            series::MAX_HARMONICS,
            coefficients,
            vec![2f64.to_radians(), 60f64.to_radians()],
            vec![[0.0; 9]; 2],
        )
        .with_periodic(&p, periodic::Envelope::Free);
        let (i, toolface) = (0.5f64, 0.3f64);
        let last = |n: usize, x: f64| (n as f64 * x).sin();
        let m_z = t.at(i.cos(), i.sin()).m.z;
        assert!(
            (m_z - 1e-4 * last(series::MAX_HARMONICS, i)).abs() < 1e-18,
            "{m_z}"
        );
        let h = t.periodic_at(i.cos(), i.sin(), toolface.cos(), toolface.sin());
        let x = 1e-5 * last(periodic::MAX_HARMONICS, i) * (3.0 * toolface).cos();
        assert!((h.x - x).abs() < 1e-18 && h.y == 0.0, "{h} against x {x}");
    }

    #[test]
    fn shared_stand_errors_need_format_5_and_a_stage_fitted_to_references() {
        let mut record = CalibrationRecord::identity("2026-12-17T00:00:00Z", 1e-5);
        record.stand_accuracy_deg = Some(vec![0.001, 0.001, 0.0003, 0.0004]);
        let err = Calibration::from_record(record.clone()).unwrap_err();
        assert!(
            err.key == "stand_accuracy_deg" && err.reason.contains("format_version 5"),
            "{err}"
        );
        record.format_version = crate::core::record::SHARED_ERRORS_FORMAT_VERSION;
        let cal = Calibration::from_record(record).unwrap();
        // No band was fitted to references: no stage took the errors in.
        let g = Attitude::from_degrees(20.0, 40.0).gravity();
        for stage in [Stage::Raw, Stage::EfPf, Stage::Balance] {
            let c = cal.correct(&g, stage);
            assert_eq!(cal.sigmas(&c, 1e-5), c.sigmas(1e-5), "{stage:?}");
        }
    }

    /// Tool-face harmonics held off the tool axis: format 6, and the z
    /// series zeros, or the file is refused naming the key.
    #[test]
    fn harmonics_off_the_tool_axis_need_format_6_and_zeros_on_z() {
        let mut record = CalibrationRecord::identity("2026-12-17T00:00:00Z", 1e-5);
        let mut coefficients = vec![vec![1e-6]; periodic::SERIES];
        coefficients[8..].iter_mut().for_each(|c| c[0] = 0.0);
        record.tumble = Some(TumbleRecord {
            harmonics: 0,
            coefficients: vec![vec![0.0]; 9],
            cross_validation: vec![(0, 1.0)],
            band_inclinations_deg: vec![2.0, 60.0],
            band_residuals: vec![[0.0; 9]; 2],
            periodic: Some(PeriodicRecord {
                harmonics_2t: Some(0),
                harmonics_3t: Some(0),
                coefficients,
                held_out_without: 1.0,
                cross_validation: vec![(Some(0), Some(0), 0.99)],
                envelope: periodic::Envelope::Free,
                cross_validation_vanishing: vec![],
                tool_axis: false,
                cross_validation_off_axis: vec![(Some(0), Some(0), 0.98)],
                cross_validation_vanishing_off_axis: vec![],
            }),
        });
        let err = Calibration::from_record(record.clone()).unwrap_err();
        assert!(
            err.key == "tumble.periodic" && err.reason.contains("format_version 6"),
            "{err}"
        );
        record.format_version = crate::core::record::TOOL_AXIS_FORMAT_VERSION;
        Calibration::from_record(record.clone()).unwrap();
        let periodic = record.tumble.as_mut().unwrap().periodic.as_mut().unwrap();
        periodic.coefficients[9][0] = 1e-7;
        let err = Calibration::from_record(record).unwrap_err();
        assert!(
            err.key == "tumble.periodic.coefficients[9]" && err.reason.contains("tool_axis"),
            "{err}"
        );
    }

    #[test]
    fn tool_face_harmonics_fade_out_beyond_the_bands() {
        // cos 2T on x.
        let series = harmonics_alone(&[(0, 5e-6)], periodic::Envelope::Free);
        let at = |deg: f64| {
            let i = deg.to_radians();
            series.periodic_at(i.cos(), i.sin(), 1.0, 0.0).x
        };
        for deg in [2.0, 30.0, 60.0] {
            assert!((at(deg) - 5e-6).abs() < 1e-15, "{deg}°: {}", at(deg));
        }
        // Below the first band it fades with sin I, to zero at vertical.
        assert_eq!(at(0.0), 0.0);
        assert!((at(1.0) - 5e-6 * 1f64.to_radians().sin() / 2f64.to_radians().sin()).abs() < 1e-15);
        // Past the last band it is gone within PERIODIC_FADE_DEG, halfway
        // at about half of it.
        assert_eq!(at(60.0 + PERIODIC_FADE_DEG + 0.01), 0.0);
        let half = at(60.0 + PERIODIC_FADE_DEG / 2.0);
        assert!(half > 2e-6 && half < 3e-6, "{half}");
    }

    #[test]
    fn the_vanishing_envelope_scales_each_harmonic_live() {
        // cos 2T on x, cos 3T on y.
        let series = harmonics_alone(&[(0, 5e-6), (6, 3e-6)], periodic::Envelope::Vanishing);
        for deg in [30.0f64, 1.0] {
            // Below the first band (2°) as well: sinⁿ I, not a fade.
            let (s, c) = deg.to_radians().sin_cos();
            let got = series.periodic_at(c, s, 1.0, 0.0);
            assert!((got.x - 5e-6 * s.powi(2)).abs() < 1e-18, "{deg}°: {got:?}");
            assert!((got.y - 3e-6 * s.powi(3)).abs() < 1e-18, "{deg}°: {got:?}");
        }
    }

    #[test]
    fn quadrant_from_signs_matches_the_tool_face() {
        // A grid off the axes (an irrational step never lands on zero).
        let step = std::f64::consts::SQRT_2 / 40.0;
        let mut cases: Vec<Vector3<f64>> = (-28..=28)
            .flat_map(|i| {
                (-28..=28).map(move |j| {
                    Vector3::new(i as f64 * step + 1e-3, j as f64 * step - 1e-3, -1.0)
                })
            })
            .collect();
        for (x, y) in [
            (1.0, 0.0),
            (0.0, 1.0),
            (-1.0, 0.0),
            (0.0, -1.0),
            (0.0, 0.0),
            (-1.0, -0.0),
            (1.0, -0.0),
        ] {
            cases.push(Vector3::new(x, y, -1.0));
        }
        for g in cases {
            let t = Attitude::from_gravity(&g).toolface.to_degrees();
            assert_eq!(
                crate::core::balance::quadrant_from_signs(g.y, g.x),
                quadrant_of(t),
                "{g:?} at {t}"
            );
        }
    }
}
