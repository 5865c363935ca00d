//! Equiangular balance correction (paper sec. 2.2, eq. 11).
//!
//! Each tumble inclination (band) is split into four tool-face quadrants.
//! A quadrant has a middle point and two points symmetric about it, at
//! `T_n = (n - 0.5)·30°`; with the three residual vectors `dÊ` and the three
//! gravity vectors `G` as columns, the cell's residual matrix is
//! `dS = dÊ · G⁻¹`, and the correction is `G ← G - dS G`.
//!
//! Beyond the paper, so that a tool turning slowly sees no step:
//! * across a quadrant edge the two cells are blended with a smoothstep over
//!   the 30° between the last balance point of one quadrant and the first of
//!   the next, so each cell is used alone at its own three points;
//! * across inclination, the two neighbouring bands' corrections are
//!   interpolated linearly in `1 - cos I`;
//! * towards vertical, below the first band, the quadrant-specific part fades
//!   into the mean of the four cells, since tool face (and so the quadrant)
//!   is undefined at vertical.
//!
//! Two variants: `three_point` (the paper: each cell from its three balance
//! points) and `all_stations` (all four cells of a band fitted together, by
//! least squares, from every station of the band, with the same blending).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The variant the evaluation measured better (see README, Accuracy).
pub const DEFAULT_BALANCE_VARIANT: BalanceVariant = BalanceVariant::AllStations;

/// How far (degrees) a station may be from a balance position and count.
pub const POSITION_TOLERANCE_DEG: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BalanceVariant {
    ThreePoint,
    AllStations,
}

impl BalanceVariant {
    pub const ALL: [BalanceVariant; 2] = [BalanceVariant::ThreePoint, BalanceVariant::AllStations];

    pub fn name(self) -> &'static str {
        match self {
            BalanceVariant::ThreePoint => "three_point",
            BalanceVariant::AllStations => "all_stations",
        }
    }
}

/// The 12 balance tool faces, degrees.
pub fn balance_positions_deg() -> [f64; 12] {
    std::array::from_fn(|n| (n as f64 + 0.5) * 30.0)
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Weights of the four quadrant cells at tool face `toolface_deg`; they sum to 1.
pub fn quadrant_weights(toolface_deg: f64) -> [f64; 4] {
    let (s, c) = toolface_deg.to_radians().sin_cos();
    quadrant_weights_sc(s, c)
}

/// `sin 15°`: the blend zone reaches from an edge to the nearest balance point.
const SIN_BLEND: f64 = 0.258_819_045_102_520_74;

/// The same weights from `(sin T, cos T)`, without trigonometry: the blend
/// across an edge runs on the sine of the angle from that edge, which is
/// monotone over the ±15° zone and reaches ±sin 15° at the balance points.
pub fn quadrant_weights_sc(sin_t: f64, cos_t: f64) -> [f64; 4] {
    let q = quadrant_from_signs(sin_t, cos_t);
    // Sines of the angles from the quadrant's lower and upper edges.
    let (from_lower, from_upper) = match q {
        0 => (sin_t, cos_t),
        1 => (-cos_t, sin_t),
        2 => (-sin_t, -cos_t),
        _ => (cos_t, -sin_t),
    };
    let mut w = [0.0; 4];
    if from_lower < SIN_BLEND {
        let own = smoothstep((from_lower / SIN_BLEND + 1.0) / 2.0);
        w[q] = own;
        w[(q + 3) % 4] = 1.0 - own;
    } else if from_upper < SIN_BLEND {
        let own = smoothstep((from_upper / SIN_BLEND + 1.0) / 2.0);
        w[q] = own;
        w[(q + 1) % 4] = 1.0 - own;
    } else {
        w[q] = 1.0;
    }
    w
}

/// Quadrant of the tool face with `(sin T, cos T)`, from signs alone,
/// consistent with `quadrant_of` (T in [90q, 90q + 90)).
pub fn quadrant_from_signs(sin_t: f64, cos_t: f64) -> usize {
    if cos_t > 0.0 && sin_t >= 0.0 {
        0
    } else if cos_t <= 0.0 && sin_t > 0.0 {
        1
    } else if cos_t < 0.0 && sin_t <= 0.0 {
        2
    } else if cos_t >= 0.0 && sin_t < 0.0 {
        3
    } else {
        0
    }
}

/// The quadrant a tool face falls in, 0..3.
pub fn quadrant_of(toolface_deg: f64) -> usize {
    ((toolface_deg.rem_euclid(360.0) / 90.0) as usize).min(3)
}

/// One station's tumble-stage residual.
#[derive(Debug, Clone, Copy)]
pub struct Residual {
    pub toolface_deg: f64,
    /// Reference gravity.
    pub gravity: Vector3<f64>,
    /// Tumble-corrected minus reference.
    pub residual: Vector3<f64>,
    /// `Wᵀ W` is the inverse of the residual's covariance (sensor noise of
    /// the mean plus the stand's accuracy); the identity weighs all alike.
    pub whiten: Matrix3<f64>,
}

impl Residual {
    /// What is left after `cells`, blended as the live correction blends
    /// them, correct this station: `G - dS G - G_ref`.
    pub fn after(&self, cells: &[Matrix3<f64>; 4]) -> Vector3<f64> {
        self.residual - blend(cells, self.toolface_deg) * (self.gravity + self.residual)
    }
}

/// A band's four cells blended at a tool face as the live correction
/// blends them.
pub fn blend(cells: &[Matrix3<f64>; 4], toolface_deg: f64) -> Matrix3<f64> {
    let w = quadrant_weights(toolface_deg);
    cells.iter().zip(w).map(|(c, w)| c * w).sum()
}

/// Why a band or a quadrant has no balance cell.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CellError {
    #[error("no tumble correction")]
    NoTumble,
    #[error("balance positions missing: {}", .0.join(", "))]
    MissingPositions(Vec<String>),
    #[error("balance positions give a singular gravity matrix")]
    SingularGravity,
    #[error("quadrant {quadrant} has {stations} stations, needs 3")]
    SparseQuadrant { quadrant: usize, stations: usize },
    #[error("stations do not determine the cells (singular)")]
    Undetermined,
    #[error(
        "left out: {stations} stations leave {dof} degrees of freedom, the significance test needs 36 (24 stations)"
    )]
    TooFewStations { stations: usize, dof: usize },
    #[error("not significant: F = {f:.2} < {threshold} (the cells explain no more than noise)")]
    NotSignificant { f: f64, threshold: f64 },
    #[error("not validated: on held-out tool-face blocks the cells do not beat the stage before")]
    NotValidated,
    #[error(
        "left out: an entry of {value:e}, beyond the ±{MAX_CELL_ENTRY} of a residual correction"
    )]
    Implausible { value: f64 },
}

/// The largest entry of a balance cell a calibration file may hold: the
/// cells correct what the tumble leaves, not the sensor.
pub const MAX_CELL_ENTRY: f64 = 0.1;

/// `cell` where every entry is within `MAX_CELL_ENTRY`.
fn plausible(cell: Matrix3<f64>) -> Result<Matrix3<f64>, CellError> {
    match cell.iter().find(|v| v.is_nan() || v.abs() > MAX_CELL_ENTRY) {
        Some(&value) => Err(CellError::Implausible { value }),
        None => Ok(cell),
    }
}

/// Paper eq. 11 for one quadrant: finds its three balance points.
pub fn three_point_cell(
    quadrant: usize,
    residuals: &[Residual],
) -> Result<Matrix3<f64>, CellError> {
    let positions = &balance_positions_deg()[3 * quadrant..3 * quadrant + 3];
    let mut g = Matrix3::zeros();
    let mut de = Matrix3::zeros();
    let mut missing = Vec::new();
    for (col, &p) in positions.iter().enumerate() {
        match residuals.iter().find(|r| {
            crate::core::attitude::angle_difference(r.toolface_deg.to_radians(), p.to_radians())
                .to_degrees()
                .abs()
                <= POSITION_TOLERANCE_DEG
        }) {
            Some(r) => {
                g.set_column(col, &r.gravity);
                de.set_column(col, &r.residual);
            }
            None => missing.push(format!("{p}°")),
        }
    }
    if !missing.is_empty() {
        return Err(CellError::MissingPositions(missing));
    }
    // Three gravity vectors in one plane (a horizontal tool: G_z = 0) give a
    // determinant of rounding size, and an inverse of 1e16: refused. At the
    // lowest tumble inclination (0.5°) it is still about 1e-5.
    if g.determinant().abs() < MIN_GRAVITY_DETERMINANT {
        return Err(CellError::SingularGravity);
    }
    g.try_inverse()
        .map(|g_inv| de * g_inv)
        .ok_or(CellError::SingularGravity)
        .and_then(plausible)
}

/// Below this |det G| the three balance points do not span gravity.
pub const MIN_GRAVITY_DETERMINANT: f64 = 1e-9;

/// All four cells of a band fitted together from every station, with the
/// blending of the live correction in the design.
pub fn all_station_cells(residuals: &[Residual]) -> Result<[Matrix3<f64>; 4], CellError> {
    let mut per_quadrant = [0usize; 4];
    for r in residuals {
        per_quadrant[quadrant_of(r.toolface_deg)] += 1;
    }
    if let Some(q) = per_quadrant.iter().position(|&n| n < 3) {
        return Err(CellError::SparseQuadrant {
            quadrant: q,
            stations: per_quadrant[q],
        });
    }
    // Unknowns: 4 cells × 9 entries; each station gives 3 equations,
    // `Σ_q w_q W (dS_q G)`, whose normal matrix is, quadrant pair by pair,
    // `w_q w_q' (Wᵀ W) ⊗ (G Gᵀ)`: summed so, rather than as the stations'
    // rows (the refit does this per band, variant and fold).
    let mut normal = DMatrix::<f64>::zeros(36, 36);
    let mut right = DVector::<f64>::zeros(36);
    for r in residuals {
        let w = quadrant_weights(r.toolface_deg);
        let gram = r.whiten.transpose() * r.whiten;
        let g = r.gravity;
        // Entry (3k + col, 3k' + col') of the 9×9 block: G[k, k'] g_col g_col'.
        let block = nalgebra::SMatrix::<f64, 9, 9>::from_fn(|a, b| {
            gram[(a / 3, b / 3)] * g[a % 3] * g[b % 3]
        });
        let weighted = gram * r.residual;
        let block_right = nalgebra::SVector::<f64, 9>::from_fn(|a, _| weighted[a / 3] * g[a % 3]);
        for (q, &wq) in w.iter().enumerate().filter(|(_, w)| **w > 0.0) {
            let mut rows = right.fixed_rows_mut::<9>(9 * q);
            rows += block_right * wq;
            for (p, &wp) in w.iter().enumerate().filter(|(_, w)| **w > 0.0) {
                let mut cell = normal.fixed_view_mut::<9, 9>(9 * q, 9 * p);
                cell += block * (wq * wp);
            }
        }
    }
    if !normal.iter().chain(right.iter()).all(|v| v.is_finite()) {
        return Err(CellError::Undetermined);
    }
    // Determined where the normal matrix's Cholesky has no pivot below
    // 1e-12 of its largest diagonal entry (the stations' singular values
    // no lower than about 1e-6 of the largest: a quadrant without x or y
    // in its gravity, a band at vertical, has pivots at round-off).
    let largest = normal.diagonal().max();
    let factor = nalgebra::Cholesky::new(normal).ok_or(CellError::Undetermined)?;
    let smallest = factor
        .l_dirty()
        .diagonal()
        .iter()
        .fold(f64::INFINITY, |m, d| m.min(d * d));
    if smallest <= largest * 1e-12 {
        return Err(CellError::Undetermined);
    }
    let x = factor.solve(&right);
    let cells: [Matrix3<f64>; 4] =
        std::array::from_fn(|q| Matrix3::from_fn(|row, col| x[9 * q + 3 * row + col]));
    for cell in cells {
        plausible(cell)?;
    }
    Ok(cells)
}

/// Balance cells of every band, ready for lookup.
#[derive(Debug, Clone, PartialEq)]
pub struct BalanceTable {
    /// Band inclinations, radians, ascending.
    pub inclinations: Vec<f64>,
    /// Per band: its four cells, or `None` where the band has no balance.
    pub cells: Vec<Option<[Matrix3<f64>; 4]>>,
    /// Per band: the mean of its cells, sin/cos of its inclination, and `1 - cos I`.
    means: Vec<Matrix3<f64>>,
    sin_cos: Vec<(f64, f64)>,
    knots: Vec<f64>,
}

impl BalanceTable {
    pub fn new(inclinations: Vec<f64>, cells: Vec<Option<[Matrix3<f64>; 4]>>) -> Self {
        let means = cells
            .iter()
            .map(|c| {
                c.map(|c| c.iter().sum::<Matrix3<f64>>() / 4.0)
                    .unwrap_or_else(Matrix3::zeros)
            })
            .collect();
        let sin_cos = inclinations.iter().map(|i| i.sin_cos()).collect();
        let knots = inclinations.iter().map(|i| 1.0 - i.cos()).collect();
        Self {
            inclinations,
            cells,
            means,
            sin_cos,
            knots,
        }
    }

    /// The correction to subtract at a first-pass attitude, given as
    /// `1 - cos I₀` and `(sin T₀, cos T₀)` (no trigonometry per sample).
    ///
    /// Each of the two bands around the inclination gives its cells'
    /// correction on its own circle, `ΔS_b(T) G(I_b, T)`, and the two vectors
    /// are interpolated. Interpolating the matrices instead would mix the
    /// z-column and x/y-column parts of a cell, which only balance each other
    /// at the cell's own inclination.
    /// `None` where neither band around the inclination has cells: the
    /// sample is not corrected by this stage, and says so.
    pub fn correction(&self, versine: f64, sin_t: f64, cos_t: f64) -> Option<Vector3<f64>> {
        let n = self.knots.len();
        if n == 0 {
            return None;
        }
        let (lower, upper, t) = match self.knots.iter().position(|&b| b > versine) {
            Some(0) => (0, 0, 0.0),
            None => (n - 1, n - 1, 0.0),
            Some(k) => {
                let (a, b) = (self.knots[k - 1], self.knots[k]);
                (k - 1, k, (versine - a) / (b - a))
            }
        };
        // A first band at vertical has no fade-in: its cells apply from 0.
        let specific = if self.knots[0] > 0.0 {
            (versine / self.knots[0]).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let w = quadrant_weights_sc(sin_t, cos_t);
        let band = |k: usize| -> Vector3<f64> {
            let Some(cells) = &self.cells[k] else {
                return Vector3::zeros();
            };
            let mut ds = self.means[k] * (1.0 - specific);
            for (c, &wq) in cells.iter().zip(&w) {
                if wq != 0.0 {
                    ds += c * (wq * specific);
                }
            }
            let (si, ci) = self.sin_cos[k];
            ds * Vector3::new(si * cos_t, si * sin_t, -ci)
        };
        if self.cells[lower].is_none() && self.cells[upper].is_none() {
            return None;
        }
        Some(if lower == upper {
            band(lower)
        } else {
            band(lower) * (1.0 - t) + band(upper) * t
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::attitude::Attitude;

    /// Where neither band around a sample has cells, the table applies
    /// nothing and says so; a sample beside a band with cells is corrected.
    #[test]
    fn a_table_says_where_it_applies_nothing() {
        let cells = [Matrix3::identity() * 1e-4; 4];
        let table = BalanceTable::new(vec![0.1, 0.5, 1.0], vec![Some(cells), None, None]);
        let at = |i: f64| table.correction(1.0 - i.cos(), 0.3, 0.9_f64.sqrt());
        assert!(at(0.1).is_some_and(|c| c.norm() > 0.0));
        assert!(
            at(0.3).is_some(),
            "between a band with cells and one without"
        );
        assert!(at(0.7).is_none() && at(1.0).is_none() && at(1.5).is_none());
        let empty = BalanceTable::new(vec![0.1], vec![None]);
        assert!(empty.correction(0.01, 0.0, 1.0).is_none());
    }

    #[test]
    fn weights_are_continuous_and_exact_at_balance_points() {
        let mut last = quadrant_weights(0.0);
        let mut t = 0.0;
        while t < 720.0 {
            let w = quadrant_weights(t);
            assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let step: f64 = w.iter().zip(last).map(|(a, b)| (a - b).abs()).sum();
            assert!(step < 0.01, "step {step} at {t}");
            last = w;
            t += 0.05;
        }
        for (n, p) in balance_positions_deg().iter().enumerate() {
            assert_eq!(quadrant_weights(*p)[n / 3], 1.0);
        }
    }

    /// Stations at `inclination_deg` and these tool faces whose residual is
    /// exactly `ds G`.
    fn residuals_of(
        ds: &Matrix3<f64>,
        inclination_deg: f64,
        toolfaces: impl Iterator<Item = f64>,
    ) -> Vec<Residual> {
        toolfaces
            .map(|t| {
                let g = Attitude::from_degrees(inclination_deg, t).gravity();
                Residual {
                    toolface_deg: t,
                    gravity: g,
                    residual: ds * g,
                    whiten: Matrix3::identity(),
                }
            })
            .collect()
    }

    #[test]
    fn three_point_cell_reproduces_its_residuals() {
        let ds = Matrix3::new(1e-5, 2e-5, -1e-5, 3e-5, -2e-5, 1e-5, 5e-6, 1e-6, 2e-6);
        let residuals = residuals_of(&ds, 4.806, (0..72).map(|k| k as f64 * 5.0));
        for q in 0..4 {
            let cell = three_point_cell(q, &residuals).unwrap();
            assert!((cell - ds).norm() < 1e-12);
        }
        let cells = all_station_cells(&residuals).unwrap();
        // At vertical and level the stations' gravity has no x and y, or
        // no z: the cells' columns for them are undetermined, not guessed.
        for inclination in [0.0, 90.0] {
            let flat = residuals_of(&ds, inclination, (0..72).map(|k| k as f64 * 5.0));
            assert_eq!(all_station_cells(&flat), Err(CellError::Undetermined));
        }
        // A horizontal tool: the balance points' gravity vectors lie in one
        // plane, and the cell is refused rather than inverted.
        let level = residuals_of(&ds, 90.0, balance_positions_deg().into_iter());
        assert_eq!(three_point_cell(0, &level), Err(CellError::SingularGravity));
        for c in cells {
            assert!((c - ds).norm() < 1e-10, "{}", (c - ds).norm());
        }
        let sparse: Vec<Residual> = residuals
            .iter()
            .copied()
            .filter(|r| r.toolface_deg < 40.0)
            .collect();
        let err = three_point_cell(0, &sparse).unwrap_err().to_string();
        assert!(err.contains("75°"), "{err}");
        assert!(
            all_station_cells(&sparse)
                .unwrap_err()
                .to_string()
                .contains("quadrant 1")
        );
    }

    /// Cells that would be no residual correction (an entry beyond what a
    /// file may hold) are refused by both variants, not written.
    #[test]
    fn implausible_cells_are_refused() {
        let ds = Matrix3::identity() * 0.2;
        let residuals = residuals_of(&ds, 30.0, (0..72).map(|k| k as f64 * 5.0));
        assert!(matches!(
            three_point_cell(0, &residuals),
            Err(CellError::Implausible { .. })
        ));
        let err = all_station_cells(&residuals).unwrap_err();
        assert!(err.to_string().contains("beyond"), "{err}");
    }
}
