//! A refit from a recording session, with the quality gates it must pass
//! before it may replace the active calibration. Pure: stations in, a
//! calibration and a report (or the failed gate) out.

use crate::core::balance::{POSITION_TOLERANCE_DEG, balance_positions_deg};
use crate::core::calibration::{Calibration, Stage};
use crate::core::fit::{self, FitOptions};
use crate::core::recorder::{self, RecordedStation};
use nalgebra::Vector3;
use thiserror::Error;

/// Why a refit may not replace the active calibration: a gate that failed,
/// and by how much.
#[derive(Debug, Error)]
pub enum RefitError {
    #[error("refused: no stations recorded in this session")]
    NoStations,
    #[error("refused: the fit failed: {0}")]
    Fit(#[from] fit::FitError),
    #[error("gate coverage failed: no band supports the tumble stage ({notes})")]
    Coverage { notes: String },
    #[error(
        "gate residuals failed: band {band_deg:.3}°: tumble residual RMS {rms_g:.3e} g exceeds max_residual_g {max_g:.3e} g ({:.1}×); the band's notes: {notes}",
        rms_g / max_g
    )]
    Residuals {
        band_deg: f64,
        rms_g: f64,
        max_g: f64,
        notes: String,
    },
    #[error(
        "gate improvement failed: at the session's {samples} balance-position samples the new calibration's error is {new_rad:.3e} rad RMS against {old_rad:.3e} for the active {active} ({:+.1}%, margin {:.1}%)",
        100.0 * (new_rad / old_rad - 1.0),
        100.0 * margin
    )]
    Improvement {
        samples: usize,
        new_rad: f64,
        old_rad: f64,
        active: String,
        margin: f64,
    },
}

/// Limits a new calibration must meet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefitGates {
    /// Largest tumble-stage residual RMS of any band, g.
    pub max_residual_g: f64,
    /// How much worse than the active calibration the new one may be at the
    /// session's own balance positions, as a fraction (0.05 = 5%).
    pub margin: f64,
}

impl Default for RefitGates {
    fn default() -> Self {
        Self {
            max_residual_g: 2e-4,
            margin: 0.05,
        }
    }
}

#[derive(Debug, Clone)]
pub struct RefitResult {
    pub calibration: Calibration,
    /// One line per band and the comparison, for the service reply.
    pub summary: String,
}

/// RMS attitude error (rad; dI and sin I·dT together) of a calibration at
/// the stations that sit on the balance positions of `bands` (degrees), and
/// their count.
pub fn balance_position_error(
    cal: &Calibration,
    stations: &[RecordedStation],
    bands: &[f64],
) -> (f64, usize) {
    let on_position = |s: &RecordedStation| {
        bands.iter().any(|b| (b - s.inclination_deg).abs() < 1e-6)
            && balance_positions_deg().iter().any(|p| {
                crate::core::attitude::angle_difference(s.toolface_deg.to_radians(), p.to_radians())
                    .to_degrees()
                    .abs()
                    <= POSITION_TOLERANCE_DEG
            })
    };
    let (mut sum, mut n) = (0.0, 0usize);
    for s in stations.iter().filter(|s| on_position(s)) {
        let reference =
            crate::core::attitude::Attitude::from_degrees(s.inclination_deg, s.toolface_deg);
        for a in &s.samples {
            let got = cal
                .correct(
                    &(Vector3::from(*a) / crate::core::attitude::STANDARD_GRAVITY),
                    Stage::Balance,
                )
                .attitude;
            let di = got.inclination - reference.inclination;
            let dt = crate::core::attitude::angle_difference(got.toolface, reference.toolface)
                * reference.inclination.sin();
            sum += di * di + dt * dt;
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), n)
}

/// A line per band for the reply, with its held-out validation, and one
/// for the stations past the last band where they were held out; refused
/// where a band's tumble leaves more than the gate allows.
fn band_lines(cal: &Calibration, gates: &RefitGates) -> Result<Vec<String>, RefitError> {
    let mut lines = Vec::new();
    for band in &cal.record.bands {
        let stages: Vec<&str> = [
            Some("efpf"),
            band.tumble.as_ref().map(|_| "tumble"),
            band.stage_rms.all_stations_g.map(|_| "balance"),
        ]
        .into_iter()
        .flatten()
        .collect();
        if let Some(rms) = band.stage_rms.tumble_g
            && rms > gates.max_residual_g
        {
            return Err(RefitError::Residuals {
                band_deg: band.inclination_deg,
                rms_g: rms,
                max_g: gates.max_residual_g,
                notes: band.notes.join("; "),
            });
        }
        let mut line = format!(
            "band {:.3}°: {} stations, residual RMS {}, stages {}",
            band.inclination_deg,
            band.stations,
            band.stage_rms
                .tumble_g
                .map(|r| format!("{r:.2e} g"))
                .unwrap_or_else(|| format!("{:.2e} g (EF+PF)", band.stage_rms.efpf_g)),
            stages.join("+")
        );
        if !band.notes.is_empty() {
            line.push_str(&format!(" ({})", band.notes.join("; ")));
        }
        if let Some(v) = &band.validation {
            line.push_str(&format!(", {}", v.summary()));
        }
        lines.push(line);
    }
    if let Some(beyond) = &cal.record.beyond_last_band {
        lines.push(beyond.summary());
    }
    if let Some(shared) = &cal.record.shared_errors_fitted {
        lines.push(shared.summary());
    }
    Ok(lines)
}

pub fn refit(
    stations: &[RecordedStation],
    active: Option<&Calibration>,
    gates: &RefitGates,
    options: &FitOptions,
) -> Result<RefitResult, RefitError> {
    if stations.is_empty() {
        return Err(RefitError::NoStations);
    }
    let rows = recorder::fit_rows(stations);
    let options = FitOptions {
        sample_noise_g: options
            .sample_noise_g
            .or_else(|| recorder::sample_noise_g(stations)),
        ..options.clone()
    };
    let cal = fit::fit(&rows, &options)?;
    if cal.best_stage() < Stage::Tumble {
        // Why no band does: the fit's notes and each band's.
        let bands = cal
            .record
            .bands
            .iter()
            .map(|b| format!("band {:.3}°: {}", b.inclination_deg, b.notes.join("; ")));
        let notes: Vec<String> = cal
            .record
            .statistics
            .notes
            .iter()
            .cloned()
            .chain(bands)
            .collect();
        return Err(RefitError::Coverage {
            notes: notes.join("; "),
        });
    }
    let mut lines = band_lines(&cal, gates)?;
    let bands: Vec<f64> = cal.record.bands.iter().map(|b| b.inclination_deg).collect();
    let (new_err, n) = balance_position_error(&cal, stations, &bands);
    match active {
        Some(old) if n > 0 => {
            let (old_err, _) = balance_position_error(old, stations, &bands);
            if new_err > old_err * (1.0 + gates.margin) {
                return Err(RefitError::Improvement {
                    samples: n,
                    new_rad: new_err,
                    old_rad: old_err,
                    active: old.id().to_string(),
                    margin: gates.margin,
                });
            }
            lines.push(format!(
                "at {n} balance-position samples: {new_err:.3e} rad RMS, active {} {old_err:.3e}",
                old.id()
            ));
        }
        Some(_) => lines
            .push("no balance positions recorded: not compared with the active calibration".into()),
        None => lines.push(format!(
            "at {n} balance-position samples: {new_err:.3e} rad RMS (no active calibration)"
        )),
    }
    Ok(RefitResult {
        summary: format!(
            "calibration {}: {} stations; {}",
            cal.id(),
            stations.len(),
            lines.join("; ")
        ),
        calibration: cal,
    })
}
