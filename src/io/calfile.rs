//! The calibration file: a versioned YAML document around a
//! [`CalibrationRecord`], with a comment on every key.
//!
//! Loading validates everything once, at the edge, and names the file, the
//! key and the reason on any error. The `id` is a hash of the content's
//! canonical encoding (`core::record`), so two files with the same id hold
//! the same calibration and an edited or damaged file is noticed. Files of
//! format 1, whose id hashed serde_yaml's text, still load.

use crate::core::calibration::{Calibration, InvalidRecord};
use crate::core::record::{CalibrationRecord, READABLE_FORMAT_VERSIONS};
use crate::io::limits::{self, LimitError};
use std::path::Path;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum CalibrationFileError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: String, message: String },
    #[error("{path}: {source}")]
    Limit { path: String, source: LimitError },
    #[error("{path}: {source}")]
    Signature {
        path: String,
        source: crate::io::signing::SigningError,
    },
    #[error("{path}: key `{key}`: {reason}")]
    Invalid {
        path: String,
        key: String,
        reason: String,
    },
}

const HEADER: &str = "# tiltcal calibration (format {version}). Written by `tiltcal fit`; read by
# `tiltcal correct` and the tiltcal_correct node. Do not edit by hand: the id
# is a hash of the content and a changed file is refused. Accelerations in g
# (1 g = 9.80665 m/s²), angles in degrees unless a key says otherwise.
";

/// What each key means: unit, range, default. Shown once per key.
const KEY_DOCS: &[(&str, &str)] = &[
    (
        "format_version",
        "Schema version of this file; this tiltcal reads 8 down to 1 (8: the stand's shared errors\nas fitted; 7: the held-out error past the last band; 6: the harmonics' axes; 5: the\nstand's shared errors; 4: the stand's accuracy and held-out validation).",
    ),
    (
        "input",
        "The samples' unit and how they become g: E = (x - zero) · g_per_unit.\nAbsent: m/s², with |Ĝ| = 1 at standard gravity (every stand calibration).",
    ),
    (
        "unit",
        "The unit of the samples this calibration takes, e.g. counts.",
    ),
    (
        "zero",
        "The ellipsoid centre (the sensor's bias), in that unit.",
    ),
    ("g_per_unit", "g per unit of the samples. > 0."),
    (
        "gravity_mps2",
        "The local gravity |Ĝ| = 1 stands for, m/s² (`fit --gravity-mps2`), in [9.7, 9.9].",
    ),
    (
        "reference_free",
        "true: fitted without a stand (EF only). Misalignment to the tool axes and the\nattitude-dependent stages are not calibrated; applied as the efpf stage.",
    ),
    (
        "id",
        "First 16 hex digits of the SHA-256 of the canonical encoding of the content\nwithout the id (README, the calibration file). Published as Attitude.calibration_id.",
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
        "Per-sample noise 1σ (g), pooled from the spread within each visit of a station;\nused for the sigmas of the live attitude. > 0.",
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
        "Sine/cosine harmonics of I in each series (0..3), the count whose series best\npredicts stations and bands it was not fitted to by least squares (see\ncross_validation), or the most where with the evidence prior they predict better\nby a standard error (the notes say which).",
    ),
    (
        "coefficients",
        "Nine series, in order L00 L01 L10 L11 L20 L21 m_x m_y m_z; each\n[a0, a1, b1, a2, b2, ...] for a0 + Σ a_k cos kI + b_k sin kI.",
    ),
    (
        "cross_validation",
        "[harmonics, held-out score] for each count tried by least squares: the mean of two\nscores (residual² over the stated variance; about 1 where it predicts to the stated\nerrors): the series fitted to every station with a reference without one 30°\ntool-face block, in turn, scored on the block; and without each interior band,\nscored on that band.",
    ),
    (
        "band_inclinations_deg",
        "Inclinations (degrees, ascending) of the bands the series is corrected at.",
    ),
    (
        "band_residuals",
        "Per band: its own fit minus the series (same nine numbers), times the weight its\nheld-out blocks give its own fit against the series (bands[].validation.reason),\ninterpolated linearly in 1 - cos I between bands.",
    ),
    (
        "periodic",
        "Tool-face harmonics across inclination, added to the tumble correction: per axis\nx, y, z the cos 2T, sin 2T, cos 3T, sin 3T terms of the measured tool face, each a\nseries in I, fitted jointly with the series above; where present, the bands and\nthe series above are fitted to the references less them. The z axis's series are\nzeros where they are kept off the tool axis (tool_axis). Absent where nothing was kept: the\nsecond-order prior (2T, 0 in I, vanishing, off the tool axis) gave way to no harmonics on\nheld-out blocks, or no count beat the tumble without them where it was not tried, or with\nfit --no-toolface-harmonics (fit's notes).",
    ),
    (
        "harmonics_2t",
        "Harmonics of I in the 2T series (0..2), null where 2T is left out; harmonics_3t the same\nfor 3T.",
    ),
    (
        "held_out_without",
        "Held-out score of the tumble without harmonics (30° tool-face blocks of every band).",
    ),
    (
        "envelope",
        "vanishing: each nT series is multiplied by sin^n I (an error that is a smooth function\nof gravity, nothing at vertical); absent: free, any series in I (a rotating part).",
    ),
    (
        "cross_validation_vanishing",
        "[2T count, 3T count, held-out score] for each pair tried with the vanishing envelope;\ncross_validation holds those of the free one.",
    ),
    (
        "tool_axis",
        "false: the tool axis's (z) series are held at zero (their coefficients are zeros), as\nthe held-out blocks or the second-order prior chose; absent: the harmonics are on every axis.",
    ),
    (
        "cross_validation_off_axis",
        "As cross_validation, each pair tried with the tool axis's (z) series held at zero.",
    ),
    (
        "cross_validation_vanishing_off_axis",
        "As cross_validation_vanishing, with the tool axis's (z) series held at zero.",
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
    (
        "validation",
        "How the band's stage was chosen: its stations held out by tool-face blocks of\n30° in turn, each candidate scored on the blocks it was not fitted to.",
    ),
    ("folds", "Tool-face blocks that held stations."),
    (
        "scores",
        "Per candidate: mean held-out angular residual² over its stated variance (sensor\nnoise of the mean plus the stand's accuracy; about 1 leaves nothing else), stations,\nand sigma_g: its own error beyond those, 1σ g along inclination and tool face\n(the live sigmas add it).",
    ),
    (
        "chosen",
        "The stage the band uses: efpf, tumble or balance (a later stage only where it\nbeats the one before).",
    ),
    (
        "calibration_sigma_g",
        "The chosen stage's own error at this band beyond the stated ones, g (1σ).",
    ),
    (
        "beyond_last_band",
        "Past the last band the live path extrapolates the series: the stations there (the\nplan's rotations) held out by tool-face blocks of 30°, each scored with the series\nfitted without its block, per stage as the live path corrects it (format 7). The\nlive sigmas there rise to these errors over the 15° past the band, hold them up\nto the last station scored and rise over the 15° past that to the largest EF+PF\nerror of any band, which they take everywhere past the band without this key.",
    ),
    ("from_deg", "The last band's inclination, degrees."),
    (
        "inclinations_deg",
        "The least and the greatest reference inclination of the stations scored, degrees:\nwhere the errors below hold.",
    ),
    (
        "stand_accuracy_deg",
        "The stand's positioning accuracy the references were weighted by, 1σ degrees:\ninclination, tool face (format 4); then, where declared, the errors stations\nshare: a tilt offset per commanded inclination and each component of a 1T\nwobble of the tool-face axis, which the live inclination sigmas carry.",
    ),
    (
        "shared_errors_fitted",
        "The stand's shared errors as the fit found them (format 8; only where\nstand_accuracy_deg declares them): every reference was tilted by them before\nthe stages were fitted, and the live inclination sigmas carry their 1σ after\nthe fit in place of the declared spread.",
    ),
    (
        "wobble_deg",
        "The tool-face axis wobble w cos(T + ψ) as [w cos ψ, w sin ψ], degrees.",
    ),
    (
        "wobble_sigma_deg",
        "1σ of one wobble component after the fit, degrees.",
    ),
    (
        "offsets",
        "Per commanded inclination: its common tilt offset and that offset's 1σ after\nthe fit, degrees.",
    ),
    ("offset_deg", "The common tilt offset, degrees."),
    (
        "signature",
        "Optional ed25519 signature of the canonical content (what the id hashes),\nby `tiltcal fit --sign` or tiltcal_tumble's signing_key_file; checked where\ntrusted keys are set. Absent from unsigned files.",
    ),
    ("public_key", "The signer's public key, hex."),
    ("value", "The signature, hex."),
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

/// The file text: the YAML with each key explained once, where it first
/// appears. Comments do not enter the id (it hashes the content alone).
pub fn to_yaml(record: &CalibrationRecord) -> String {
    let plain = serde_yaml::to_string(record).expect("calibration serialises");
    let mut out = HEADER.replace("{version}", &record.format_version.to_string());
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

fn invalid(path: &str, e: InvalidRecord) -> CalibrationFileError {
    CalibrationFileError::Invalid {
        path: path.into(),
        key: e.key,
        reason: e.reason,
    }
}

/// A parser's message, as a terminal should show it: control characters
/// escaped, and at most 300 characters (a wrong file is quoted in it).
fn printable(message: &str) -> String {
    let clean: String = message
        .chars()
        .flat_map(|c| {
            if c.is_control() && c != '\n' {
                c.escape_default().collect::<Vec<_>>()
            } else {
                vec![c]
            }
        })
        .collect();
    match clean.char_indices().nth(300) {
        Some((cut, _)) => format!("{}... (cut)", &clean[..cut]),
        None => clean,
    }
}

/// Parses, checks the version and the id, and validates. `path` is for messages.
pub fn from_yaml(path: &str, text: &str) -> Result<Calibration, CalibrationFileError> {
    limits::check_yaml(text, limits::MAX_CALIBRATION_BYTES).map_err(|source| {
        CalibrationFileError::Limit {
            path: path.into(),
            source,
        }
    })?;
    let version: Option<u32> = serde_yaml::from_str::<serde_yaml::Value>(text)
        .ok()
        .and_then(|v| v.get("format_version").and_then(|v| v.as_u64()))
        .map(|v| v as u32);
    if let Some(v) = version.filter(|v| !READABLE_FORMAT_VERSIONS.contains(v)) {
        return Err(invalid(
            path,
            InvalidRecord {
                key: "format_version".into(),
                reason: format!(
                    "version {v} is not supported (this tiltcal reads {READABLE_FORMAT_VERSIONS:?})"
                ),
            },
        ));
    }
    let record: CalibrationRecord =
        serde_yaml::from_str(text).map_err(|e| CalibrationFileError::Syntax {
            path: path.into(),
            message: printable(&e.to_string()),
        })?;
    let expected = record.content_id();
    if record.id != expected {
        return Err(invalid(
            path,
            InvalidRecord {
                key: "id".into(),
                reason: format!(
                    "`{}` does not match the content (expected `{expected}`): the file was edited or damaged",
                    record.id
                ),
            },
        ));
    }
    Calibration::from_record(record).map_err(|e| invalid(path, e))
}

/// `load`, and with trusted keys given, a valid signature by one of them.
pub fn load_verified(
    path: &str,
    trusted: &[ed25519_dalek::VerifyingKey],
) -> Result<Calibration, CalibrationFileError> {
    let cal = load(path)?;
    crate::io::signing::verify(&cal.record, trusted).map_err(|source| {
        CalibrationFileError::Signature {
            path: path.into(),
            source,
        }
    })?;
    Ok(cal)
}

pub fn load(path: &str) -> Result<Calibration, CalibrationFileError> {
    let text = match limits::read_bounded(Path::new(path), limits::MAX_CALIBRATION_BYTES) {
        Ok(text) => text,
        Err(LimitError::Io(source)) => {
            return Err(CalibrationFileError::Io {
                path: path.into(),
                source,
            });
        }
        Err(source) => {
            return Err(CalibrationFileError::Limit {
                path: path.into(),
                source,
            });
        }
    };
    from_yaml(path, &text)
}
