//! From unlabeled rows to stations, rotation sets and tumble inclinations.
//!
//! A stand's export carries no labels, so everything is found from the
//! reference angles: rows with the same reference attitude are one station
//! (a reading that comes back after another, a second visit of it);
//! stations whose reference gravity has the same component along a tool axis
//! lie on one circle about that axis (a rotation set, for PF); stations of one
//! inclination that go round in tool face are a tumble (a band).

use crate::core::attitude::Attitude;
use nalgebra::{Matrix3, Vector3};
use std::collections::BTreeMap;

/// Reference angles closer than this (degrees) are the same stand position.
pub const SAME_ANGLE_DEG: f64 = 1e-6;
/// Fewest distinct tool faces that make a tumble.
pub const MIN_TUMBLE_TOOLFACES: usize = 12;
/// Fewest stations that make a rotation set for the plane fit.
pub const MIN_ROTATION_SET: usize = 6;
/// Below this inclination (degrees) tool face is not a rotation: no tumble.
pub const MIN_TUMBLE_INCLINATION_DEG: f64 = 0.5;

/// Largest magnitude of one acceleration component, g, that a fit accepts:
/// a tool on a stand is static and reads 1 g, so a sample beyond this is a
/// fault (a unit mix-up, a broken cable), not a measurement. Applied after
/// the input's unit and scale, so raw counts are welcome once scaled.
pub const MAX_FIT_ACCEL_G: f64 = 4.0;
/// Largest magnitude of a reference tool face, degrees (encoders that count
/// turns are accepted; beyond ten turns is a fault).
pub const MAX_TOOLFACE_DEG: f64 = 3600.0;

/// A fit input value outside what a stand can produce.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{column} = {value} is beyond the plausible range {range}")]
pub struct Implausible {
    pub column: &'static str,
    pub value: f64,
    pub range: &'static str,
}

/// Checks one fit row (acceleration in g, angles in degrees) against the
/// limits above; the error names the column.
pub fn check_fit_values(
    accel_g: [f64; 3],
    inclination_deg: f64,
    toolface_deg: f64,
) -> Result<(), Implausible> {
    for (column, value) in ["ax", "ay", "az"].into_iter().zip(accel_g) {
        if !value.is_finite() || value.abs() > MAX_FIT_ACCEL_G {
            return Err(Implausible {
                column,
                value,
                range: "±4 g for a static tool",
            });
        }
    }
    if !(0.0..=180.0).contains(&inclination_deg) {
        return Err(Implausible {
            column: "inclination_deg",
            value: inclination_deg,
            range: "[0, 180]",
        });
    }
    if !toolface_deg.is_finite() || toolface_deg.abs() > MAX_TOOLFACE_DEG {
        return Err(Implausible {
            column: "toolface_deg",
            value: toolface_deg,
            range: "±3600°",
        });
    }
    Ok(())
}

/// The stand's positioning accuracy, 1σ in radians, in inclination and in
/// tool face: how far the tool may be from where the encoders say. And
/// the stand's errors that stations share, where its specification states
/// them: a tilt offset common to every station at one commanded
/// inclination (a tumble), and each of the two components of a 1T wobble
/// of the tool-face axis (`w cos(T + ψ)` in inclination).
///
/// The shared errors are in the references of every station they touch,
/// so held-out stations carry them as the fitted ones do and no held-out
/// score sees them; and a fit of the sensor alone, free in inclination,
/// cannot tell them from the sensor's own errors (a tumble's offset is a
/// scale of the band, a wobble a bias and a 2T pattern). Declared, the fit
/// takes them out of the references by the sensor's shape
/// (`core::stand_errors`), and the live sigmas carry what is left of them
/// (`Uncertainty`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandAccuracy {
    pub inclination: f64,
    pub toolface: f64,
    pub shared_offset: f64,
    pub shared_wobble: f64,
}

impl StandAccuracy {
    /// 0.001° in both, unless the user says otherwise.
    pub const DEFAULT_DEG: [f64; 2] = [0.001, 0.001];
    /// Beyond this a stand is not a reference (degrees).
    pub const MAX_DEG: f64 = 1.0;
    pub const EXACT: StandAccuracy = StandAccuracy {
        inclination: 0.0,
        toolface: 0.0,
        shared_offset: 0.0,
        shared_wobble: 0.0,
    };

    /// Degrees as a user gives them, checked: `[inclination, tool face]`
    /// per station, optionally followed by the shared `[offset, wobble]`;
    /// each finite and in 0..MAX_DEG (a stand that is not known to better
    /// than 1° is no reference). The error says which value and why.
    pub fn checked_degrees(values: &[f64]) -> Result<Self, String> {
        if values.len() != 2 && values.len() != 4 {
            return Err(format!(
                "{values:?} is not two values [inclination, tool face] or four [inclination, \
                 tool face, shared offset, shared wobble] (degrees)"
            ));
        }
        const NAMES: [&str; 4] = ["inclination", "tool face", "shared offset", "shared wobble"];
        for (v, name) in values.iter().zip(NAMES) {
            if !(v.is_finite() && (0.0..=Self::MAX_DEG).contains(v)) {
                return Err(format!(
                    "{name} {v} degrees is outside 0..{} degrees (negative, non-finite or implausible)",
                    Self::MAX_DEG
                ));
            }
        }
        // -0 is 0: the file says what the user meant.
        let d: Vec<f64> = values.iter().map(|v| v.abs().to_radians()).collect();
        Ok(Self {
            inclination: d[0],
            toolface: d[1],
            shared_offset: d.get(2).copied().unwrap_or(0.0),
            shared_wobble: d.get(3).copied().unwrap_or(0.0),
        })
    }

    pub fn from_degrees([inclination, toolface]: [f64; 2]) -> Self {
        Self {
            inclination: inclination.to_radians(),
            toolface: toolface.to_radians(),
            shared_offset: 0.0,
            shared_wobble: 0.0,
        }
    }

    /// These, with the shared errors `[offset, wobble]` (degrees, 1σ).
    pub fn with_shared_degrees(self, [offset, wobble]: [f64; 2]) -> Self {
        Self {
            shared_offset: offset.to_radians(),
            shared_wobble: wobble.to_radians(),
            ..self
        }
    }

    /// The per-station accuracy, degrees `[inclination, tool face]`.
    pub fn degrees(&self) -> [f64; 2] {
        [self.inclination.to_degrees(), self.toolface.to_degrees()]
    }

    /// As a user declares it (`checked_degrees` reads it back): two values,
    /// or four where shared errors are declared. Twelve digits: what the
    /// user wrote, not the radians' round trip (0.00030000000000000003).
    pub fn declared_degrees(&self) -> Vec<f64> {
        let mut out = self.degrees().to_vec();
        if self.has_shared_errors() {
            out.extend([
                self.shared_offset.to_degrees(),
                self.shared_wobble.to_degrees(),
            ]);
        }
        out.into_iter()
            .map(|v| format!("{v:.11e}").parse().unwrap_or(v))
            .collect()
    }

    pub fn has_shared_errors(&self) -> bool {
        self.shared_offset > 0.0 || self.shared_wobble > 0.0
    }

    /// The variance (rad², so g² on unit gravity, along inclination) that
    /// the shared errors leave in an inclination corrected by a band's fit to
    /// its references (at inclination I, `sin_sq_i` = sin² I) beyond what the
    /// band's held-out residuals show. A tumble's offset is a scale of the
    /// band, which the band's fit takes whole. A wobble `w cos(T + ψ)` is in
    /// gravity a part linear in G (a bias and a tilt), which the band's fit
    /// takes, and a 2T part radially of `w cos I / 2`, which the held-out
    /// residual shows: `(1 - cos²I/2)² - (cos²I/2)² = sin² I` of the
    /// wobble's variance is unseen. Tool-face harmonics with a 2T on every
    /// axis took that 2T too while they were fitted with each band's
    /// numbers free; fitted with the series across inclination they take
    /// little of it (family (c), real stand, 40 seeds pooled: error over
    /// sigma in dI 0.890-0.952 counting the whole wobble for them,
    /// 0.984-1.043 counting its sin² I share). A wobble component
    /// `w_c cos T + w_s sin T` has one component's variance.
    pub fn shared_variance_taken_in(&self, sin_sq_i: f64) -> f64 {
        self.shared_offset.powi(2) + self.shared_wobble.powi(2) * sin_sq_i
    }

    /// Covariance (g²) of a station mean of `samples` samples about its
    /// reference gravity: the sensor noise of the mean, `σ²/n I`, plus the
    /// references' error carried into gravity, `σ_I² ∂G/∂I ∂G/∂Iᵀ +
    /// σ_T² ∂G/∂T ∂G/∂Tᵀ`, with `∂G/∂I = [cos I cos T, cos I sin T, sin I]`
    /// and `∂G/∂T = sin I [-sin T, cos T, 0]`. Near vertical the tool-face
    /// term vanishes and the inclination term lies in the radial direction.
    pub fn covariance(&self, reference: &Attitude, samples: usize, noise_g: f64) -> Matrix3<f64> {
        let (d_i, along_t) = reference.tangents();
        let d_t = along_t * reference.inclination.sin();
        Matrix3::identity() * (noise_g * noise_g / samples.max(1) as f64)
            + d_i * d_i.transpose() * self.inclination.powi(2)
            + d_t * d_t.transpose() * self.toolface.powi(2)
    }
}

/// `W` with `Wᵀ W = C⁻¹`: the inverse of the Cholesky factor of a
/// covariance, which makes residuals of covariance `C` unit and independent.
pub fn whitening(covariance: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    covariance.cholesky()?.l().try_inverse()
}

/// Fit input: one sample with its stand reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitRow {
    pub accel_g: Vector3<f64>,
    pub reference: Attitude,
}

/// A held-out sample with its truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestRow {
    pub accel_g: Vector3<f64>,
    pub reference: Attitude,
    pub truth: Attitude,
    /// The exact sensor model on this sample, where known (simulation).
    pub floor: Option<Attitude>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Station {
    pub reference: Attitude,
    pub mean_g: Vector3<f64>,
    /// Sample standard deviation per axis within each visit, pooled (0 for
    /// a single sample).
    pub spread_g: Vector3<f64>,
    /// Degrees of freedom of `spread_g` (0 where it is 0).
    pub spread_dof: usize,
    pub count: usize,
    /// How many times the stand came to this reading (`group_stations`).
    pub visits: usize,
}

/// An angle as a whole number of `SAME_ANGLE_DEG`: equal keys are the same
/// stand position.
pub fn angle_key(angle_rad: f64) -> i64 {
    (angle_rad.to_degrees() / SAME_ANGLE_DEG).round() as i64
}

/// Groups rows by reference attitude, in order of first appearance. In a
/// file in station order (most rows follow a row of their own reading),
/// rows of one reading one after another are one visit of the stand, and
/// a reading that comes back after another is the same station visited
/// again, positioned anew: its spread is taken within each visit of two
/// rows or more, since the difference of two positionings is not the
/// sensor's noise (the mean and its covariance are the station's, as
/// before: a stand's error at a reading may repeat). Where fewer than
/// half the rows follow their own reading (shuffled rows) neighbours say
/// nothing of visits and the spread is taken over all of a reading's rows.
pub fn group_stations(rows: &[FitRow]) -> Vec<Station> {
    let keys = row_keys(rows);
    let in_station_order = follow_their_own_reading(&keys);
    let mut index: BTreeMap<(i64, i64), usize> = BTreeMap::new();
    // Per station: its visits' samples, in order.
    let mut visits: Vec<Vec<Vec<Vector3<f64>>>> = Vec::new();
    let mut references = Vec::new();
    let mut previous = None;
    for (row, &k) in rows.iter().zip(&keys) {
        let n = *index.entry(k).or_insert_with(|| {
            visits.push(Vec::new());
            references.push(row.reference);
            visits.len() - 1
        });
        if visits[n].is_empty() || (in_station_order && previous != Some(k)) {
            visits[n].push(Vec::new());
        }
        visits[n]
            .last_mut()
            .expect("a visit was pushed")
            .push(row.accel_g);
        previous = Some(k);
    }
    visits
        .into_iter()
        .zip(references)
        .map(|(visits, reference)| station_of(reference, visits))
        .collect()
}

fn row_keys(rows: &[FitRow]) -> Vec<(i64, i64)> {
    rows.iter()
        .map(|row| {
            (
                angle_key(row.reference.inclination),
                angle_key(row.reference.toolface),
            )
        })
        .collect()
}

/// Whether at least half the rows follow a row of their own reading, so
/// that a reading coming back after another is a visit (`group_stations`).
pub fn in_station_order(rows: &[FitRow]) -> bool {
    follow_their_own_reading(&row_keys(rows))
}

fn follow_their_own_reading(keys: &[(i64, i64)]) -> bool {
    let following = keys.windows(2).filter(|w| w[0] == w[1]).count();
    2 * following >= keys.len()
}

/// A station from its visits' samples (`group_stations`).
fn station_of(reference: Attitude, visits: Vec<Vec<Vector3<f64>>>) -> Station {
    let visit_count = visits.len();
    let count: usize = visits.iter().map(Vec::len).sum();
    let mean_g = visits.iter().flatten().sum::<Vector3<f64>>() / count as f64;
    // Within each visit of two rows or more; a visit of one row has no
    // spread of its own (where all are, the spread is over all of them).
    let (runs, singles): (Vec<_>, Vec<_>) = visits.into_iter().partition(|v| v.len() > 1);
    let spread_from = if runs.is_empty() {
        vec![singles.into_iter().flatten().collect()]
    } else {
        runs
    };
    let mut squares = Vector3::zeros();
    let mut spread_dof = 0;
    for run in spread_from.iter().filter(|r| r.len() > 1) {
        let mean = run.iter().sum::<Vector3<f64>>() / run.len() as f64;
        squares += run
            .iter()
            .map(|s| (s - mean).component_mul(&(s - mean)))
            .sum::<Vector3<f64>>();
        spread_dof += run.len() - 1;
    }
    let spread_g = if spread_dof > 0 {
        squares.map(|v| (v / spread_dof as f64).sqrt())
    } else {
        Vector3::zeros()
    };
    Station {
        reference,
        mean_g,
        spread_g,
        spread_dof,
        count,
        visits: visit_count,
    }
}

/// Pooled within-station noise per sample (g), from every station's
/// spread within its visits, but those `noisy_stations` names; `None`
/// when no station has a spread.
pub fn pooled_noise(stations: &[Station]) -> Option<f64> {
    let noisy = noisy_stations(stations);
    let (mut sum, mut dof) = (0.0, 0usize);
    for (i, s) in stations.iter().enumerate() {
        if noisy.contains(&i) {
            continue;
        }
        sum += s.spread_g.norm_squared() * s.spread_dof as f64;
        dof += 3 * s.spread_dof;
    }
    (dof > 0).then(|| (sum / dof as f64).sqrt())
}

/// A station whose spread (variance per axis) is more than this times the
/// median station's is not pooled into the noise: one zeroed sample in
/// 4,352 took the noise 880 times up, and with it every weight and sigma
/// (hostile pass).
pub const NOISY_STATION_VARIANCE: f64 = 100.0;

/// The stations (indices) that scatter more than `NOISY_STATION_VARIANCE`
/// times the median station.
pub fn noisy_stations(stations: &[Station]) -> Vec<usize> {
    let variance = |s: &Station| s.spread_g.norm_squared() / 3.0;
    let mut spread: Vec<f64> = stations
        .iter()
        .filter(|s| s.spread_dof > 0)
        .map(variance)
        .collect();
    if spread.len() < 3 {
        return Vec::new();
    }
    spread.sort_by(f64::total_cmp);
    let median = spread[spread.len() / 2];
    stations
        .iter()
        .enumerate()
        .filter(|(_, s)| s.spread_dof > 0 && variance(s) > NOISY_STATION_VARIANCE * median)
        .map(|(i, _)| i)
        .collect()
}

/// Stations on one circle about a tool axis.
#[derive(Debug, Clone, PartialEq)]
pub struct RotationSet {
    pub axis: usize,
    pub stations: Vec<usize>,
}

/// Splits sorted values into runs whose neighbours differ by at most `tol`.
fn clusters(mut items: Vec<(f64, usize)>, tol: f64) -> Vec<Vec<usize>> {
    items.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut last = f64::NEG_INFINITY;
    for (v, i) in items {
        match out.last_mut() {
            Some(run) if v - last <= tol => run.push(i),
            _ => out.push(vec![i]),
        }
        last = v;
    }
    out
}

/// How many of `points` are more than `apart` from every one before them.
pub fn distinct_count<'a>(points: impl Iterator<Item = &'a Vector3<f64>>, apart: f64) -> usize {
    let mut distinct: Vec<&Vector3<f64>> = Vec::new();
    for p in points {
        if distinct.iter().all(|d| (*d - p).norm() > apart) {
            distinct.push(p);
        }
    }
    distinct.len()
}

/// Rotation sets about x, y and z, found from the reference gravity.
pub fn rotation_sets(stations: &[Station]) -> Vec<RotationSet> {
    let gravities: Vec<Vector3<f64>> = stations.iter().map(|s| s.reference.gravity()).collect();
    let mut sets = Vec::new();
    for axis in 0..3 {
        let items = gravities
            .iter()
            .enumerate()
            .map(|(i, g)| (g[axis], i))
            .collect();
        for run in clusters(items, 1e-8) {
            // Distinct directions on the circle (the pole may repeat under many tool faces).
            let distinct = distinct_count(run.iter().map(|&i| &gravities[i]), 1e-7);
            let radius = (1.0 - gravities[run[0]][axis].powi(2)).max(0.0).sqrt();
            if distinct >= MIN_ROTATION_SET && radius > 0.01 {
                sets.push(RotationSet {
                    axis,
                    stations: run,
                });
            }
        }
    }
    sets
}

/// Stations of one tumble inclination.
#[derive(Debug, Clone, PartialEq)]
pub struct Tumble {
    pub inclination: f64,
    pub stations: Vec<usize>,
}

/// Inclinations at which the tool went round in tool face.
pub fn tumbles(stations: &[Station]) -> Vec<Tumble> {
    inclination_groups(stations)
        .into_iter()
        .filter(|(_, faces)| *faces >= MIN_TUMBLE_TOOLFACES)
        .map(|(tumble, _)| tumble)
        .collect()
}

/// Inclinations that look meant as tumbles (more tool faces than a
/// rotation set's four) but have fewer than a tumble needs: degrees and
/// their distinct tool faces, for the fit's notes.
pub fn short_tumbles(stations: &[Station]) -> Vec<(f64, usize)> {
    inclination_groups(stations)
        .into_iter()
        .filter(|(_, faces)| (5..MIN_TUMBLE_TOOLFACES).contains(faces))
        .map(|(t, faces)| (t.inclination.to_degrees(), faces))
        .collect()
}

/// Stations by inclination where tool face is a rotation, with the count
/// of distinct tool faces of each.
fn inclination_groups(stations: &[Station]) -> Vec<(Tumble, usize)> {
    let items = stations
        .iter()
        .enumerate()
        .map(|(i, s)| (s.reference.inclination.to_degrees(), i))
        .collect();
    clusters(items, SAME_ANGLE_DEG)
        .into_iter()
        .filter_map(|run| {
            let inclination = stations[run[0]].reference.inclination;
            let deg = inclination.to_degrees();
            if !(MIN_TUMBLE_INCLINATION_DEG..=180.0 - MIN_TUMBLE_INCLINATION_DEG).contains(&deg) {
                return None;
            }
            let mut faces: Vec<i64> = run
                .iter()
                .map(|&i| angle_key(stations[i].reference.toolface))
                .collect();
            faces.sort();
            faces.dedup();
            let tumble = Tumble {
                inclination,
                stations: run,
            };
            Some((tumble, faces.len()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: f64, t: f64) -> FitRow {
        FitRow {
            accel_g: Attitude::from_degrees(i, t).gravity(),
            reference: Attitude::from_degrees(i, t),
        }
    }

    #[test]
    fn a_position_visited_again_keeps_the_sensors_noise() {
        // One reading, visited twice with the stand 17 µg apart (a
        // positioning error), another station between: the spread is the
        // sensor's (±1e-6 within each visit), not the 17 µg between them.
        let at = |dz: f64, noise: f64| FitRow {
            accel_g: Attitude::from_degrees(10.0, 0.0).gravity()
                + Vector3::new(0.0, 0.0, dz + noise),
            reference: Attitude::from_degrees(10.0, 0.0),
        };
        let noisy = |i: f64, n: f64| FitRow {
            accel_g: row(i, 0.0).accel_g + Vector3::new(n, 0.0, 0.0),
            ..row(i, 0.0)
        };
        let mut rows: Vec<FitRow> = [1e-6, -1e-6, 1e-6, -1e-6].map(|n| at(0.0, n)).to_vec();
        rows.extend([1e-6, -1e-6, 1e-6, -1e-6].map(|n| noisy(20.0, n)));
        rows.extend([1e-6, -1e-6, 1e-6, -1e-6].map(|n| at(17e-6, n)));
        let stations = group_stations(&rows);
        assert_eq!(stations.len(), 2);
        let twice = &stations[0];
        assert_eq!((twice.count, twice.spread_dof, twice.visits), (8, 6, 2));
        assert!(in_station_order(&rows));
        let noise = (4.0f64 / 3.0).sqrt() * 1e-6;
        assert!(
            (twice.spread_g.z - noise).abs() < 1e-12,
            "{}",
            twice.spread_g.z
        );
        let gravity = Attitude::from_degrees(10.0, 0.0).gravity();
        assert!((twice.mean_g.z - (gravity.z + 8.5e-6)).abs() < 1e-12);
        // Pooled with the other station's x: the noise of one sample, 1e-6 · √(4/3).
        assert!((pooled_noise(&stations).unwrap() - noise / 3f64.sqrt()).abs() < 1e-12);
        // Out of station order (shuffled: no row follows its own reading)
        // neighbours say nothing of visits: the spread is over every row.
        let mut shuffled = Vec::new();
        for k in 0..4 {
            shuffled.extend([rows[k], rows[4 + k], rows[8 + k]]);
        }
        assert!(!in_station_order(&shuffled));
        let s = &group_stations(&shuffled)[0];
        assert_eq!((s.count, s.spread_dof, s.visits), (8, 7, 1));
        assert!(s.spread_g.z > 5.0 * noise, "{}", s.spread_g.z);
        // An encoder that dithers between two readings within one
        // positioning makes short visits: each still one positioning's.
        let dither: Vec<FitRow> = (0..16)
            .map(|k| {
                let mut r = at(0.0, if k % 2 == 0 { 1e-6 } else { -1e-6 });
                if (k / 2) % 2 == 1 {
                    r.reference.toolface += 1e-4f64.to_radians();
                }
                r
            })
            .collect();
        for s in group_stations(&dither) {
            assert_eq!((s.count, s.spread_dof), (8, 4));
            assert!((s.spread_g.z - 2f64.sqrt() * 1e-6).abs() < 1e-12);
        }
    }

    /// One glitched sample (a zeroed row) leaves its station out of the
    /// pooled noise, which stays that of the others.
    #[test]
    fn a_glitched_station_is_not_pooled_into_the_noise() {
        let mut rows = Vec::new();
        for k in 0..10 {
            let gravity = Attitude::from_degrees(30.0, k as f64 * 36.0).gravity();
            for j in 0..4 {
                let wobble = if j % 2 == 0 { 1e-5 } else { -1e-5 };
                rows.push(FitRow {
                    accel_g: gravity + Vector3::new(wobble, wobble, wobble),
                    reference: Attitude::from_degrees(30.0, k as f64 * 36.0),
                });
            }
        }
        let clean = pooled_noise(&group_stations(&rows)).unwrap();
        rows[5].accel_g = Vector3::new(1e-310, 1e-310, 1e-310);
        let stations = group_stations(&rows);
        assert_eq!(noisy_stations(&stations), vec![1]);
        let glitched = pooled_noise(&stations).unwrap();
        assert!(
            (glitched - clean).abs() < 1e-12 * clean,
            "{glitched:e} against {clean:e}"
        );
    }

    #[test]
    fn finds_stations_sets_and_tumbles_in_shuffled_rows() {
        let mut rows = Vec::new();
        for k in 0..36 {
            rows.push(row(90.0, k as f64 * 10.0));
            rows.push(row(3.006, k as f64 * 10.0));
            rows.push(row(3.006, k as f64 * 10.0));
        }
        for k in 0..=18 {
            rows.push(row(k as f64 * 10.0, 90.0));
            rows.push(row(k as f64 * 10.0, 270.0));
        }
        rows.reverse();
        let stations = group_stations(&rows);
        assert_eq!(stations.len(), 36 * 2 + 19 * 2 - 2); // 90°/90° and 90°/270° are shared
        assert!(stations.iter().filter(|s| s.count == 2).count() >= 36);
        let sets = rotation_sets(&stations);
        assert!(sets.iter().any(|s| s.axis == 0 && s.stations.len() >= 38));
        assert_eq!(sets.iter().filter(|s| s.axis == 2).count(), 2);
        let t = tumbles(&stations);
        let incl: Vec<f64> = t.iter().map(|t| t.inclination.to_degrees()).collect();
        assert_eq!(incl.len(), 2, "{incl:?}");
        assert!((incl[0] - 3.006).abs() < 1e-9 && (incl[1] - 90.0).abs() < 1e-9);
        // Rotation sets' four tool faces per inclination are not short tumbles.
        assert!(short_tumbles(&stations).is_empty());
    }

    #[test]
    fn a_tumble_with_too_few_tool_faces_is_named_not_dropped_silently() {
        let rows: Vec<FitRow> = (0..6).map(|k| row(20.0, k as f64 * 60.0)).collect();
        let stations = group_stations(&rows);
        assert!(tumbles(&stations).is_empty());
        let short = short_tumbles(&stations);
        assert_eq!(short.len(), 1);
        assert!((short[0].0 - 20.0).abs() < 1e-9 && short[0].1 == 6);
    }
}
