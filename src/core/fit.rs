//! The calibration pipeline: rows in, a validated calibration file out.

use crate::core::balance::{self, BalanceVariant, Residual, quadrant_of};
use crate::core::calibration::{Calibration, InvalidRecord, TumbleSeries};
use crate::core::efpf::{self, EfPfError};
use crate::core::record::{
    self, BandRecord, BandTumbleRecord, CalibrationRecord, CellRecord, GlobalRecord,
    QuadrantRecord, StageRms, Statistics, TumbleRecord,
};
use crate::core::series;
use crate::core::stations::{self, FitRow};
use crate::core::tumble::{self, Correction};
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
    #[error(transparent)]
    Global(#[from] EfPfError),
    #[error("the fitted calibration failed validation: {0}")]
    Invalid(#[from] InvalidRecord),
}

/// What the caller supplies that the math cannot know.
#[derive(Debug, Clone, Default)]
pub struct FitOptions {
    /// Creation time, RFC 3339.
    pub created: String,
    pub tool_serial: Option<String>,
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

pub fn fit(rows: &[FitRow], options: &FitOptions) -> Result<Calibration, FitError> {
    if rows.is_empty() {
        return Err(FitError::NoRows);
    }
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
    let corrected: Vec<Vector3<f64>> = stations.iter().map(|s| global.apply(&s.mean_g)).collect();
    let references: Vec<Vector3<f64>> = stations.iter().map(|s| s.reference.gravity()).collect();
    let tumbles = stations::tumbles(&stations);
    if tumbles.is_empty() {
        notes.push(format!(
            "tumble and balance stages left out: no inclination has {} or more tool faces",
            stations::MIN_TUMBLE_TOOLFACES
        ));
    }

    // Tumble fit per band.
    let mut band_fits = Vec::new();
    for t in &tumbles {
        let mut band_notes = Vec::new();
        let mut quadrants = [0usize; 4];
        for &i in &t.stations {
            quadrants[quadrant_of(stations[i].reference.toolface.to_degrees())] += 1;
        }
        let covered = quadrants.iter().filter(|&&n| n > 0).count();
        let fit = if covered < 3 {
            band_notes.push(format!(
                "tumble left out: stations in {covered} quadrants, needs at least 3 (per quadrant: {quadrants:?})"
            ));
            None
        } else {
            let g: Vec<_> = t.stations.iter().map(|&i| corrected[i]).collect();
            let tf: Vec<_> = t
                .stations
                .iter()
                .map(|&i| stations[i].reference.toolface)
                .collect();
            let sig: Vec<_> = t
                .stations
                .iter()
                .map(|&i| noise / (stations[i].count as f64).sqrt())
                .collect();
            let fit = tumble::fit_tumble(t.inclination, &g, &tf, &sig);
            if fit.is_none() {
                band_notes.push("tumble left out: singular scale matrix".into());
            }
            fit
        };
        band_fits.push((t, quadrants, fit, band_notes));
    }

    // Across inclination (Fig. 5).
    let fitted: Vec<(f64, usize, Correction)> = band_fits
        .iter()
        .filter_map(|(t, _, f, _)| {
            f.as_ref()
                .map(|f| (t.inclination, t.stations.len(), f.correction))
        })
        .collect();
    let series = if fitted.is_empty() {
        None
    } else {
        let incl: Vec<f64> = fitted.iter().map(|f| f.0).collect();
        let columns: Vec<Vec<f64>> = (0..9)
            .map(|q| fitted.iter().map(|f| f.2.to_array()[q]).collect())
            .collect();
        // L multiplies Ĝxy (∝ sin I), so its error counts in proportion.
        let weights: Vec<Vec<f64>> = (0..9)
            .map(|q| {
                fitted
                    .iter()
                    .map(|f| f.1 as f64 * if q < 6 { f.0.sin().powi(2) } else { 1.0 })
                    .collect()
            })
            .collect();
        let (harmonics, cv) =
            series::choose_harmonics(&incl, &columns, &weights, series::MAX_HARMONICS);
        let coefficients: Option<Vec<Vec<f64>>> = (0..9)
            .map(|q| series::fit(&incl, &columns[q], &weights[q], harmonics))
            .collect();
        match coefficients {
            Some(c) => {
                let band_residuals = fitted
                    .iter()
                    .map(|f| {
                        let own = f.2.to_array();
                        std::array::from_fn(|q| own[q] - series::evaluate(&c[q], f.0))
                    })
                    .collect();
                Some(TumbleRecord {
                    harmonics,
                    coefficients: c,
                    cross_validation: cv,
                    band_inclinations_deg: incl.iter().map(|i| i.to_degrees()).collect(),
                    band_residuals,
                })
            }
            None => {
                notes.push("tumble series left out: singular fit across inclination".into());
                None
            }
        }
    };
    let live_series = series.as_ref().map(TumbleSeries::from_record);

    // Balance cells and per-stage residuals per band.
    let mut bands = Vec::new();
    for (t, quadrant_counts, fit, mut band_notes) in band_fits {
        let efpf_g = rms(t
            .stations
            .iter()
            .map(|&i| (corrected[i] - references[i]).norm()));
        let residuals: Option<Vec<Residual>> = live_series.as_ref().map(|s| {
            t.stations
                .iter()
                .map(|&i| Residual {
                    toolface_deg: stations[i].reference.toolface.to_degrees(),
                    gravity: references[i],
                    residual: tumble_at(s, &corrected[i]).apply(&corrected[i]) - references[i],
                })
                .collect()
        });
        let mut three = [(); 4].map(|_| Err("no tumble correction".to_string()));
        let mut all: Result<[Matrix3<f64>; 4], String> = Err("no tumble correction".into());
        if let Some(res) = &residuals {
            three = std::array::from_fn(|q| balance::three_point_cell(q, res));
            all = balance::all_station_cells(res);
        }
        let after = |cells: &[Matrix3<f64>; 4], res: &[Residual]| {
            rms(res.iter().map(|r| {
                let w = balance::quadrant_weights(r.toolface_deg);
                let ds: Matrix3<f64> = cells.iter().zip(w).map(|(c, w)| c * w).sum();
                let g = r.gravity + r.residual;
                (g - ds * g - r.gravity).norm()
            }))
        };
        // Gate (an F test): the cells' 36 numbers must explain more of the
        // residual than the same number of noise directions would. The noise
        // level comes from what the cells leave, so it includes what sample
        // noise alone does not: a stand's positioning error per station.
        if let (Some(res), Ok(cells)) = (&residuals, &all) {
            let before: f64 = res.iter().map(|r| r.residual.norm_squared()).sum();
            let left = after(cells, res).powi(2) * res.len() as f64;
            let dof = (3 * res.len()).saturating_sub(36);
            let f = ((before - left) / 36.0) / (left / dof.max(1) as f64);
            if dof < 36 {
                // With fewer equations to spare than unknowns, the noise level
                // cannot be told from what the cells leave: no test, no cells.
                let reason = format!(
                    "left out: {} stations leave {dof} degrees of freedom, the significance test needs 36 (24 stations)",
                    res.len()
                );
                three = [(); 4].map(|_| Err(reason.clone()));
                all = Err(reason);
            } else if f < BALANCE_SIGNIFICANCE {
                let reason = format!(
                    "not significant: F = {f:.2} < {BALANCE_SIGNIFICANCE} (the cells explain no more than noise)"
                );
                three = [(); 4].map(|_| Err(reason.clone()));
                all = Err(reason);
            } else {
                // Positive-part James-Stein shrinkage: the all-stations cells
                // are scaled by 1 - 1/F, so that cells fitted mostly to noise
                // (a stand's positioning error) add less of it back.
                let keep = 1.0 - 1.0 / f;
                all = Ok(cells.map(|c| c * keep));
            }
        }
        let three_ok: Option<[Matrix3<f64>; 4]> = three
            .iter()
            .map(|c| c.as_ref().ok().copied())
            .collect::<Option<Vec<_>>>()
            .map(|v| v.try_into().unwrap());
        let stage_rms = StageRms {
            efpf_g,
            tumble_g: residuals
                .as_ref()
                .map(|r| rms(r.iter().map(|r| r.residual.norm()))),
            three_point_g: residuals
                .as_ref()
                .zip(three_ok.as_ref())
                .map(|(r, c)| after(c, r)),
            all_stations_g: residuals
                .as_ref()
                .zip(all.as_ref().ok())
                .map(|(r, c)| after(c, r)),
        };
        for (variant, missing) in [
            (BalanceVariant::ThreePoint, three.iter().any(|c| c.is_err())),
            (BalanceVariant::AllStations, all.is_err()),
        ] {
            if missing && residuals.is_some() {
                band_notes.push(format!(
                    "balance ({}) left out for this band",
                    variant.name()
                ));
            }
        }
        let quadrants = (0..4)
            .map(|q| {
                let positions = balance::balance_positions_deg()[3 * q..3 * q + 3]
                    .iter()
                    .copied()
                    .filter(|p| {
                        t.stations.iter().any(|&i| {
                            crate::core::attitude::angle_difference(
                                stations[i].reference.toolface,
                                p.to_radians(),
                            )
                            .to_degrees()
                            .abs()
                                <= balance::POSITION_TOLERANCE_DEG
                        })
                    })
                    .collect();
                let cell = |r: Result<&Matrix3<f64>, &String>| match r {
                    Ok(m) => CellRecord {
                        matrix: Some(rows_of(m)),
                        reason: None,
                    },
                    Err(e) => CellRecord {
                        matrix: None,
                        reason: Some(e.clone()),
                    },
                };
                QuadrantRecord {
                    stations: quadrant_counts[q],
                    balance_positions_deg: positions,
                    three_point: cell(three[q].as_ref()),
                    all_stations: cell(all.as_ref().map(|a| &a[q])),
                }
            })
            .collect();
        bands.push(BandRecord {
            inclination_deg: t.inclination.to_degrees(),
            stations: t.stations.len(),
            tumble: fit.map(|f| BandTumbleRecord {
                x: f.axes[0].clone(),
                y: f.axes[1].clone(),
                z: f.axes[2].clone(),
                correction: f.correction.to_array(),
            }),
            quadrants,
            stage_rms,
            notes: band_notes,
        });
    }

    let file = CalibrationRecord {
        format_version: record::FORMAT_VERSION,
        id: String::new(),
        created: options.created.clone(),
        input_hash: record::input_hash(rows.iter().flat_map(|r| {
            [
                r.accel_g.x,
                r.accel_g.y,
                r.accel_g.z,
                r.reference.inclination,
                r.reference.toolface,
            ]
        })),
        tool_serial: options.tool_serial.clone(),
        noise_sigma_g: noise,
        balance_variant: DEFAULT_BALANCE_VARIANT,
        global: GlobalRecord {
            matrix: rows_of(&global.matrix),
            offset_g: global.offset.into(),
        },
        tumble: series,
        bands,
        statistics: Statistics {
            rows: rows.len(),
            stations: stations.len(),
            ellipsoid,
            planes,
            notes,
        },
    }
    .with_id();
    Ok(Calibration::from_record(file)?)
}
