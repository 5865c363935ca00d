//! The calibration in memory and the live correction.
//!
//! Per sample: a first pass with the global EF+PF calibration gives
//! `(I₀, T₀)`; the tumble correction interpolated at `I₀` follows; then the
//! balance cells blended at `(I₀, T₀)`. Every step is continuous in the
//! sample, so no band or quadrant edge makes a step.

use crate::attitude::{Attitude, STANDARD_GRAVITY};
use crate::balance::{BalanceTable, BalanceVariant, quadrant_of};
use crate::calfile::CalibrationFile;
use crate::efpf::Global;
use crate::series;
use crate::tumble::Correction;
use nalgebra::Vector3;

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
}

impl Corrected {
    pub fn gravity_mps2(&self) -> f64 {
        self.gravity_g.norm() * STANDARD_GRAVITY
    }

    /// Status against a near-vertical threshold and a relative |g| tolerance.
    pub fn status(&self, near_vertical: f64, gravity_tolerance: f64) -> Status {
        if (self.gravity_g.norm() - 1.0).abs() > gravity_tolerance {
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
        let g = self.gravity_g.norm().max(1e-12);
        let s = self.attitude.inclination.sin().abs().max(1e-12);
        (noise_g / g, noise_g / (g * s))
    }
}

/// The tumble correction as series in inclination, plus what the series
/// leaves at each band, interpolated linearly between bands, so that every
/// band gets exactly its own fit and the series carries the shape between.
#[derive(Debug, Clone, PartialEq)]
pub struct TumbleSeries {
    pub harmonics: usize,
    /// Nine series, in the order of `Correction::to_array`.
    pub coefficients: [Vec<f64>; 9],
    /// Band inclinations (radians, ascending) and the band fit minus the series there.
    pub band_inclinations: Vec<f64>,
    pub band_residuals: Vec<[f64; 9]>,
}

impl TumbleSeries {
    pub fn at(&self, cos_i: f64, sin_i: f64, inclination: f64) -> Correction {
        let mut basis = [0.0; 1 + 2 * series::MAX_HARMONICS];
        let n = 1 + 2 * self.harmonics;
        series::basis_into(cos_i, sin_i, self.harmonics, &mut basis[..n]);
        let local = crate::series::piecewise_linear(
            &self.band_inclinations,
            &self.band_residuals,
            inclination,
        );
        let values = std::array::from_fn(|q| {
            self.coefficients[q]
                .iter()
                .zip(&basis[..n])
                .map(|(c, b)| c * b)
                .sum::<f64>()
                + local[q]
        });
        Correction::from_array(&values)
    }
}

/// A validated calibration with its lookup tables built.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub file: CalibrationFile,
    pub global: Global,
    pub tumble: Option<TumbleSeries>,
    pub balance: [BalanceTable; 2],
}

impl Calibration {
    pub fn id(&self) -> &str {
        &self.file.id
    }

    pub fn noise_g(&self) -> f64 {
        self.file.noise_sigma_g
    }

    pub fn default_variant(&self) -> BalanceVariant {
        self.file.balance_variant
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
            return self.finish(*e, 0.0, 0.0, Stage::Raw);
        }
        let first = self.global.apply(e);
        let norm = first.norm();
        let radial = first.x.hypot(first.y);
        let first_pass = Attitude::from_gravity(&first);
        let (incl0, tf0) = (first_pass.inclination, first_pass.toolface.to_degrees());
        let Some(tumble) = self.tumble.as_ref().filter(|_| stage >= Stage::Tumble) else {
            return self.finish(first, incl0, tf0, Stage::EfPf);
        };
        let (cos_i, sin_i) = if norm > 0.0 {
            (-first.z / norm, radial / norm)
        } else {
            (1.0, 0.0)
        };
        let g = tumble.at(cos_i, sin_i, incl0).apply(&first);
        let table = self.table(variant);
        if stage < Stage::Balance || table.cells.iter().all(Option::is_none) {
            return self.finish(g, incl0, tf0, Stage::Tumble);
        }
        let delta = table.correction(incl0, first_pass.toolface);
        self.finish(g - delta, incl0, tf0, Stage::Balance)
    }

    fn finish(&self, g: Vector3<f64>, incl0: f64, tf0: f64, stage: Stage) -> Corrected {
        Corrected {
            gravity_g: g,
            attitude: Attitude::from_gravity(&g),
            band: self.nearest_band(incl0),
            quadrant: quadrant_of(tf0) as u8,
            stage,
        }
    }

    fn nearest_band(&self, inclination: f64) -> u8 {
        let bands = &self.balance[0].inclinations;
        bands
            .iter()
            .enumerate()
            .min_by(|a, b| {
                (a.1 - inclination)
                    .abs()
                    .total_cmp(&(b.1 - inclination).abs())
            })
            .map(|(k, _)| k as u8)
            .unwrap_or(0)
    }
}
