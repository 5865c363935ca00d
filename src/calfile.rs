//! The calibration file: a versioned YAML document.
//!
//! Loading validates everything once, at the edge, and names the key and the
//! reason on any error. The `id` is a hash of the content (everything but
//! the id itself, as serialised), so two files with the same id hold the same
//! calibration, and an edited file is noticed.

use crate::balance::{BalanceTable, BalanceVariant};
use crate::calibration::{Calibration, TumbleSeries};
use crate::efpf::{EllipsoidReport, Global, PlaneReport};
use crate::series::MAX_HARMONICS;
use crate::tumble::AxisFit;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use thiserror::Error;

pub const FORMAT_VERSION: u32 = 1;

/// The four quadrant cells of one band.
type Cells = [Matrix3<f64>; 4];

#[derive(Debug, Error)]
pub enum CalibrationFileError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: String, message: String },
    #[error("{path}: key `{key}`: {reason}")]
    Invalid {
        path: String,
        key: String,
        reason: String,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlobalFile {
    /// `Ĝ = matrix · (E - offset_g)`, rows.
    pub matrix: [[f64; 3]; 3],
    pub offset_g: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TumbleFile {
    pub harmonics: usize,
    /// Nine series (L row-major, then m), each `[a0, a1, b1, a2, b2, ...]`.
    pub coefficients: Vec<Vec<f64>>,
    /// Cross-validation error for each harmonic count tried.
    pub cross_validation: Vec<(usize, f64)>,
    /// Band inclinations (degrees, ascending) and, per band, its own fit
    /// minus the series, interpolated linearly (in `1 - cos I`) between bands.
    pub band_inclinations_deg: Vec<f64>,
    pub band_residuals: Vec<[f64; 9]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BandTumbleFile {
    pub x: AxisFit,
    pub y: AxisFit,
    pub z: AxisFit,
    /// This band's own correction (L row-major, then m).
    pub correction: [f64; 9],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellFile {
    /// `dS`, rows; absent when the cell could not be fitted.
    pub matrix: Option<[[f64; 3]; 3]>,
    /// Why the cell is absent.
    pub reason: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadrantFile {
    pub stations: usize,
    pub balance_positions_deg: Vec<f64>,
    pub three_point: CellFile,
    pub all_stations: CellFile,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageRms {
    pub efpf_g: f64,
    pub tumble_g: Option<f64>,
    pub three_point_g: Option<f64>,
    pub all_stations_g: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BandFile {
    pub inclination_deg: f64,
    pub stations: usize,
    /// Absent when the band could not be fitted; see `notes`.
    pub tumble: Option<BandTumbleFile>,
    pub quadrants: Vec<QuadrantFile>,
    /// RMS of |G - G_ref| over the band's stations after each stage, g.
    pub stage_rms: StageRms,
    pub notes: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Statistics {
    pub rows: usize,
    pub stations: usize,
    pub ellipsoid: EllipsoidReport,
    pub planes: Vec<PlaneReport>,
    pub notes: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    pub format_version: u32,
    pub id: String,
    pub created: String,
    pub input_hash: String,
    pub tool_serial: Option<String>,
    pub noise_sigma_g: f64,
    pub balance_variant: BalanceVariant,
    pub global: GlobalFile,
    pub tumble: Option<TumbleFile>,
    pub bands: Vec<BandFile>,
    pub statistics: Statistics,
}

impl TumbleFile {
    pub fn to_series(&self) -> TumbleSeries {
        TumbleSeries::new(
            self.harmonics,
            std::array::from_fn(|q| self.coefficients[q].clone()),
            self.band_inclinations_deg
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            self.band_residuals.clone(),
        )
    }
}

const HEADER: &str = "# tiltcal calibration (format 1). Written by `tiltcal fit`; read by
# `tiltcal correct` and the tiltcal_correct node. Do not edit by hand: the id
# is a hash of the content and a changed file is refused. Accelerations in g
# (1 g = 9.80665 m/s²), angles in degrees unless a key says otherwise.
";

/// What each key means: unit, range, default. Shown once per key.
const KEY_DOCS: &[(&str, &str)] = &[
    (
        "format_version",
        "Schema version of this file; this tiltcal reads 1.",
    ),
    (
        "id",
        "First 16 hex digits of the SHA-256 of the content without the id.\nPublished as Attitude.calibration_id.",
    ),
    ("created", "When the fit ran, RFC 3339 UTC."),
    (
        "input_hash",
        "SHA-256 of the fit input (every row's ax, ay, az, inclination, tool face, in order).",
    ),
    (
        "tool_serial",
        "Serial number of the tool, if given to `tiltcal fit --tool-serial`; null otherwise.",
    ),
    (
        "noise_sigma_g",
        "Per-sample noise 1σ (g), pooled from the spread within stations;\nused for the sigmas of the live attitude. > 0.",
    ),
    (
        "balance_variant",
        "Balance cells used by default: three_point (the paper, eq. 11) or\nall_stations (every station of the band; measured better, the default).",
    ),
    (
        "global",
        "EF+PF: reference-free global calibration, Ĝ = matrix · (E - offset_g).",
    ),
    (
        "matrix",
        "3×3, rows; scale, non-orthogonality (EF) and misalignment (PF). Determinant near 1.",
    ),
    (
        "offset_g",
        "Sensor bias as seen at the output (g), the ellipsoid centre.",
    ),
    (
        "tumble",
        "Tumble correction across inclination, G = Ĝ + L·Ĝxy + m; null if no tumble was fitted.",
    ),
    (
        "harmonics",
        "Sine/cosine harmonics of I in each series (0..3), chosen by cross-validation.",
    ),
    (
        "coefficients",
        "Nine series, in order L00 L01 L10 L11 L20 L21 m_x m_y m_z; each\n[a0, a1, b1, a2, b2, ...] for a0 + Σ a_k cos kI + b_k sin kI.",
    ),
    (
        "cross_validation",
        "[harmonics, leave-one-inclination-out error] for each count tried.",
    ),
    (
        "band_inclinations_deg",
        "Inclinations (degrees, ascending) of the bands whose own fit the series is corrected to.",
    ),
    (
        "band_residuals",
        "Per band: its own fit minus the series (same nine numbers),\ninterpolated linearly in 1 - cos I between bands so each band gets exactly its fit.",
    ),
    (
        "bands",
        "One entry per tumble inclination found in the fit data, ascending.",
    ),
    (
        "inclination_deg",
        "The band's reference inclination, degrees, [0, 180].",
    ),
    ("stations", "Stations (distinct stand positions) used."),
    (
        "x",
        "Eq. 4 for the x axis: params [β (g), K, δ (rad)] of β + sin I·K·cos(θ + δ),\nwith the solver's report (termination, iterations, residual_rms in g).",
    ),
    (
        "y",
        "Eq. 4 for the y axis: [β, K, δ] of β + sin I·K·sin(θ + δ).",
    ),
    (
        "z",
        "z axis: [β, Kc, Ks] of β - cos I + sin I·(Kc cos θ + Ks sin θ).",
    ),
    ("params", "Fitted parameters, see the axis."),
    ("report", "How the Levenberg-Marquardt fit ended."),
    (
        "termination",
        "converged, cost_stalled, max_iterations or singular.",
    ),
    ("iterations", "Gauss-Newton / LM iterations taken."),
    (
        "residual_rms",
        "RMS of the unweighted residuals at the solution, g.",
    ),
    (
        "correction",
        "This band's own correction (L row-major, then m).",
    ),
    (
        "quadrants",
        "Four tool-face quadrants, [0°, 90°), [90°, 180°), ...",
    ),
    (
        "balance_positions_deg",
        "Balance positions (n - 0.5)·30° found among the stations (within 0.1°).",
    ),
    (
        "three_point",
        "Paper eq. 11 cell: dS = dÊ·G⁻¹ from the quadrant's three balance positions.",
    ),
    (
        "all_stations",
        "Cell fitted with the band's other cells from every station (blended as applied),\nshrunk by 1 - 1/F.",
    ),
    (
        "reason",
        "Why the cell is absent (missing positions, not significant, singular); null if present.",
    ),
    (
        "stage_rms",
        "RMS of |G - G_ref| over the band's stations after each stage, g.",
    ),
    ("efpf_g", "After EF+PF."),
    ("tumble_g", "After the tumble correction."),
    (
        "three_point_g",
        "After balance with three-point cells (null if not used).",
    ),
    (
        "all_stations_g",
        "After balance with all-station cells (null if not used).",
    ),
    ("notes", "What was left out and why."),
    ("statistics", "Fit statistics."),
    ("rows", "Input rows."),
    (
        "ellipsoid",
        "EF: stations used, RMS of |Ĝ| - 1 (g), condition number of the fit.",
    ),
    (
        "planes",
        "PF: one entry per rotation set: tool axis, level of the reference component\nalong it, stations, fitted normal, RMS distance from the plane (g).",
    ),
];

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Hash of fit input rows, order included.
pub fn input_hash(values: impl Iterator<Item = f64>) -> String {
    let mut h = Sha256::new();
    for v in values {
        h.update(v.to_le_bytes());
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

fn matrix(rows: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| rows[r][c])
}

impl CalibrationFile {
    /// A calibration that changes nothing (identity, no bias, no later
    /// stages): the corrector's start before a stand has been calibrated.
    pub fn identity(created: &str, noise_sigma_g: f64) -> Self {
        CalibrationFile {
            format_version: FORMAT_VERSION,
            id: String::new(),
            created: created.to_string(),
            input_hash: String::new(),
            tool_serial: None,
            noise_sigma_g,
            balance_variant: crate::fit::DEFAULT_BALANCE_VARIANT,
            global: GlobalFile {
                matrix: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                offset_g: [0.0; 3],
            },
            tumble: None,
            bands: vec![],
            statistics: Statistics {
                rows: 0,
                stations: 0,
                ellipsoid: EllipsoidReport {
                    stations: 0,
                    radius_rms_g: 0.0,
                    condition: 0.0,
                },
                planes: vec![],
                notes: vec!["identity: no calibration fitted yet".into()],
            },
        }
        .with_id()
    }

    /// The id this content should carry.
    pub fn content_id(&self) -> String {
        let mut unnamed = self.clone();
        unnamed.id = String::new();
        let text = serde_yaml::to_string(&unnamed).expect("calibration serialises");
        sha256_hex(text.as_bytes())[..16].to_string()
    }

    pub fn with_id(mut self) -> Self {
        self.id = self.content_id();
        self
    }

    /// The file text: the YAML with each key explained once, where it first
    /// appears. Comments do not enter the id (it hashes the data alone).
    pub fn to_yaml(&self) -> String {
        let plain = serde_yaml::to_string(self).expect("calibration serialises");
        let mut out = String::from(HEADER);
        let mut explained = std::collections::HashSet::new();
        for line in plain.lines() {
            let body = line.trim_start();
            let indent = line.len() - body.len();
            let key = body
                .trim_start_matches("- ")
                .split(':')
                .next()
                .unwrap_or("");
            if body.contains(':')
                && !key.contains(' ')
                && explained.insert(key.to_string())
                && let Some((_, text)) = KEY_DOCS.iter().find(|(k, _)| *k == key)
            {
                let pad = " ".repeat(indent + if body.starts_with("- ") { 2 } else { 0 });
                for l in text.lines() {
                    out.push_str(&format!("{pad}# {l}\n"));
                }
            }
            out.push_str(line);
            out.push('\n');
        }
        out
    }

    pub fn from_yaml(path: &str, text: &str) -> Result<Calibration, CalibrationFileError> {
        let version: Option<u32> = serde_yaml::from_str::<serde_yaml::Value>(text)
            .ok()
            .and_then(|v| v.get("format_version").and_then(|v| v.as_u64()))
            .map(|v| v as u32);
        if let Some(v) = version.filter(|&v| v != FORMAT_VERSION) {
            return Err(CalibrationFileError::Invalid {
                path: path.into(),
                key: "format_version".into(),
                reason: format!(
                    "version {v} is not supported (this tiltcal reads {FORMAT_VERSION})"
                ),
            });
        }
        let file: CalibrationFile =
            serde_yaml::from_str(text).map_err(|e| CalibrationFileError::Syntax {
                path: path.into(),
                message: e.to_string(),
            })?;
        file.into_calibration(path)
    }

    pub fn load(path: &str) -> Result<Calibration, CalibrationFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationFileError::Io {
            path: path.into(),
            source,
        })?;
        Self::from_yaml(path, &text)
    }

    /// Validates and builds the lookup tables.
    pub fn into_calibration(self, path: &str) -> Result<Calibration, CalibrationFileError> {
        let invalid = |key: &str, reason: String| CalibrationFileError::Invalid {
            path: path.into(),
            key: key.into(),
            reason,
        };
        let finite = |key: &str, values: &[f64]| -> Result<(), CalibrationFileError> {
            match values.iter().position(|v| !v.is_finite()) {
                Some(i) => Err(invalid(
                    key,
                    format!("element {i} is {}, not a finite number", values[i]),
                )),
                None => Ok(()),
            }
        };
        if self.format_version != FORMAT_VERSION {
            return Err(invalid(
                "format_version",
                format!("{} is not {FORMAT_VERSION}", self.format_version),
            ));
        }
        let expected = self.content_id();
        if self.id != expected {
            return Err(invalid(
                "id",
                format!(
                    "`{}` does not match the content (expected `{expected}`): the file was edited or damaged",
                    self.id
                ),
            ));
        }
        finite("noise_sigma_g", &[self.noise_sigma_g])?;
        if self.noise_sigma_g <= 0.0 {
            return Err(invalid("noise_sigma_g", "must be positive".into()));
        }
        finite("global.matrix", &self.global.matrix.concat())?;
        finite("global.offset_g", &self.global.offset_g)?;
        let m = matrix(&self.global.matrix);
        let det = m.determinant();
        if det.abs() < 0.5 || det.abs() > 2.0 {
            return Err(invalid(
                "global.matrix",
                format!("determinant {det} is singular or far from a scale near 1"),
            ));
        }
        let global = Global {
            matrix: m,
            offset: Vector3::from(self.global.offset_g),
        };
        let tumble = match &self.tumble {
            None => None,
            Some(t) => {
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
                    return Err(invalid(
                        "tumble.band_inclinations_deg",
                        "must be ascending".into(),
                    ));
                }
                for (b, r) in t.band_residuals.iter().enumerate() {
                    finite(&format!("tumble.band_residuals[{b}]"), r)?;
                }
                Some(t.to_series())
            }
        };
        let mut last = f64::NEG_INFINITY;
        let mut tables: [(Vec<f64>, Vec<Option<Cells>>); 2] = Default::default();
        for (b, band) in self.bands.iter().enumerate() {
            let key = format!("bands[{b}]");
            finite(&format!("{key}.inclination_deg"), &[band.inclination_deg])?;
            if band.inclination_deg <= last || !(0.0..=180.0).contains(&band.inclination_deg) {
                return Err(invalid(
                    &format!("{key}.inclination_deg"),
                    "bands must be in ascending inclination within [0, 180]".into(),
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
                        if mx.concat().iter().any(|v| v.abs() > 0.1) {
                            return Err(invalid(
                                &ckey,
                                "entries above 0.1: not a residual correction".into(),
                            ));
                        }
                        cells.push(matrix(mx));
                    }
                }
                // A band's balance is used only when all four cells exist.
                let (inclinations, table) = &mut tables[variant as usize];
                inclinations.push(band.inclination_deg.to_radians());
                table.push(Cells::try_from(cells).ok());
            }
        }
        let band_edges = self
            .bands
            .windows(2)
            .map(|w| {
                1.0 - ((w[0].inclination_deg + w[1].inclination_deg) / 2.0)
                    .to_radians()
                    .cos()
            })
            .collect();
        Ok(Calibration {
            file: self,
            global,
            tumble,
            band_edges,
            balance: tables.map(|(i, c)| BalanceTable::new(i, c)),
        })
    }
}
