//! EF (ellipsoid fit) and PF (plane fit): the reference-free global
//! calibration `Ĝ = M (E - o)`.
//!
//! EF: static outputs lie on the ellipsoid `(E - o)ᵀ A (E - o) = 1`; the
//! algebraic fit `Eᵀ A E + pᵀ E = 1` is linear, `o = -A⁻¹ p / 2`, and the
//! symmetric square root of A is the shape (scale and non-orthogonality).
//! PF: the symmetric root leaves a rotation free. Turning the tool about one
//! of its axes moves the corrected vector on a circle whose plane normal is
//! that axis; the rotation that maps the fitted normals onto the tool axes
//! (Wahba's problem, solved by SVD) is the misalignment.

use crate::core::stations::{RotationSet, Station};
use nalgebra::{DMatrix, DVector, Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Iterations an eigen or singular value decomposition may take: far more
/// than any well-posed 3×3 or 9-column problem needs, and a bound where a
/// matrix of non-finite numbers would otherwise never converge.
pub const MAX_DECOMPOSITION_ITERATIONS: usize = 1000;

/// A symmetric eigendecomposition that gives up instead of looping.
pub fn eigen(m: Matrix3<f64>) -> Option<SymmetricEigen<f64, nalgebra::U3>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    SymmetricEigen::try_new(m, f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)
}

/// A singular value decomposition that gives up instead of looping.
pub fn svd<R, C>(m: nalgebra::OMatrix<f64, R, C>) -> Option<nalgebra::SVD<f64, R, C>>
where
    R: nalgebra::Dim + nalgebra::DimMin<C>,
    C: nalgebra::Dim,
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<R, C>
        + nalgebra::allocator::Allocator<C>
        + nalgebra::allocator::Allocator<R>
        + nalgebra::allocator::Allocator<nalgebra::DimMinimum<R, C>>
        + nalgebra::allocator::Allocator<nalgebra::DimMinimum<R, C>, C>
        + nalgebra::allocator::Allocator<R, nalgebra::DimMinimum<R, C>>
        + nalgebra::allocator::Allocator<nalgebra::DimDiff<nalgebra::DimMinimum<R, C>, nalgebra::U1>>,
    nalgebra::DimMinimum<R, C>: nalgebra::DimSub<nalgebra::U1>,
{
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    // nalgebra's own `svd` uses five epsilons: the same, so results do not move.
    m.try_svd(true, true, 5.0 * f64::EPSILON, MAX_DECOMPOSITION_ITERATIONS)
}

#[derive(Debug, Error, PartialEq)]
pub enum EfPfError {
    #[error("ellipsoid fit: {0}")]
    Ellipsoid(String),
    #[error("plane fit: {0}")]
    Plane(String),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EllipsoidReport {
    pub stations: usize,
    /// RMS of `|M_sym (E - o)| - 1`, g.
    pub radius_rms_g: f64,
    /// Condition number of the fit's design matrix.
    pub condition: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneReport {
    pub axis: char,
    /// Value of the reference gravity's component along the axis.
    pub level: f64,
    pub stations: usize,
    /// Fitted normal in the EF-corrected frame.
    pub normal: [f64; 3],
    /// RMS distance of the points from the plane, g.
    pub rms_g: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Global {
    pub matrix: Matrix3<f64>,
    pub offset: Vector3<f64>,
}

impl Global {
    pub fn identity() -> Self {
        Self {
            matrix: Matrix3::identity(),
            offset: Vector3::zeros(),
        }
    }

    pub fn apply(&self, e: &Vector3<f64>) -> Vector3<f64> {
        self.matrix * (e - self.offset)
    }
}

/// Returns the symmetric shape `M_sym` and the centre `o`.
pub fn ellipsoid_fit(
    points: &[Vector3<f64>],
) -> Result<(Matrix3<f64>, Vector3<f64>, EllipsoidReport), EfPfError> {
    if points.len() < 9 {
        return Err(EfPfError::Ellipsoid(format!(
            "needs at least 9 stations in different directions, has {}",
            points.len()
        )));
    }
    let rows = points.len();
    let design = DMatrix::from_fn(rows, 9, |r, c| {
        let p = &points[r];
        match c {
            0 => p.x * p.x,
            1 => p.y * p.y,
            2 => p.z * p.z,
            3 => 2.0 * p.x * p.y,
            4 => 2.0 * p.x * p.z,
            5 => 2.0 * p.y * p.z,
            6 => p.x,
            7 => p.y,
            _ => p.z,
        }
    });
    let svd = svd(design.clone())
        .ok_or_else(|| EfPfError::Ellipsoid("the decomposition did not converge".into()))?;
    let (max, min) = (svd.singular_values.max(), svd.singular_values.min());
    let condition = max / min;
    if !condition.is_finite() || condition > 1e12 {
        return Err(EfPfError::Ellipsoid(format!(
            "the stations do not span an ellipsoid (condition {condition:.3e}): add rotations about more than one axis"
        )));
    }
    let x = svd
        .solve(&DVector::from_element(rows, 1.0), 0.0)
        .map_err(|e| EfPfError::Ellipsoid(e.to_string()))?;
    let a = Matrix3::new(x[0], x[3], x[4], x[3], x[1], x[5], x[4], x[5], x[2]);
    let p = Vector3::new(x[6], x[7], x[8]);
    let a_inv = a
        .try_inverse()
        .ok_or_else(|| EfPfError::Ellipsoid("singular shape matrix".into()))?;
    let offset = -0.5 * a_inv * p;
    let scale = 1.0 + offset.dot(&(a * offset));
    let shape = a / scale;
    let eig = eigen(shape)
        .ok_or_else(|| EfPfError::Ellipsoid("the shape's eigenvalues did not converge".into()))?;
    if eig.eigenvalues.iter().any(|&l| l <= 0.0 || !l.is_finite()) {
        return Err(EfPfError::Ellipsoid(
            "fitted quadric is not an ellipsoid (not positive definite)".into(),
        ));
    }
    let root = eig.eigenvectors
        * Matrix3::from_diagonal(&eig.eigenvalues.map(f64::sqrt))
        * eig.eigenvectors.transpose();
    let radius_rms_g = (points
        .iter()
        .map(|e| ((root * (e - offset)).norm() - 1.0).powi(2))
        .sum::<f64>()
        / rows as f64)
        .sqrt();
    Ok((
        root,
        offset,
        EllipsoidReport {
            stations: rows,
            radius_rms_g,
            condition,
        },
    ))
}

/// A station of a rotation set whose reading lies further than this (g, a
/// degree and more: beyond any stand accuracy a fit takes) off the set's
/// plane is not on that circle: its reference put it there, as a slipped
/// tool-face encoder does for stations of another tumble.
pub const OFF_PLANE_G: f64 = 0.02;

/// The plane through points: their centroid, the normal (the scatter's
/// smallest eigenvector) and the in-plane spread (its middle eigenvalue).
struct Plane {
    centroid: Vector3<f64>,
    normal: Vector3<f64>,
    spread: f64,
}

fn plane_of(pts: &[Vector3<f64>]) -> Result<Plane, EfPfError> {
    let centroid = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let scatter: Matrix3<f64> = pts
        .iter()
        .map(|p| (p - centroid) * (p - centroid).transpose())
        .sum();
    let eig = eigen(scatter)
        .ok_or_else(|| EfPfError::Plane("the scatter's eigenvalues did not converge".into()))?;
    let mut order = [0, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    Ok(Plane {
        centroid,
        normal: eig.eigenvectors.column(order[0]).into(),
        spread: eig.eigenvalues[order[1]],
    })
}

/// The stations of a rotation set about `axis` that the plane through
/// three of them holding the most within `OFF_PLANE_G` holds, where that
/// leaves some out and keeps `MIN_ROTATION_SET` distinct directions;
/// `None` where every station is on it or too few would be. The triples
/// span a third of the circle each (in order of angle about the axis), so
/// that one lies within any half the set has right.
fn most_coplanar(pts: &[Vector3<f64>], axis: usize) -> Option<Vec<Vector3<f64>>> {
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut around: Vec<usize> = (0..pts.len()).collect();
    around.sort_by(|&a, &b| {
        pts[a][v]
            .atan2(pts[a][u])
            .total_cmp(&pts[b][v].atan2(pts[b][u]))
    });
    let n = around.len();
    let on = |normal: &Vector3<f64>, origin: &Vector3<f64>, p: &Vector3<f64>| {
        (p - origin).dot(normal).abs() <= OFF_PLANE_G
    };
    let best = (0..n)
        .filter_map(|i| {
            let (a, b, c) = (
                pts[around[i]],
                pts[around[(i + n / 6) % n]],
                pts[around[(i + n / 3) % n]],
            );
            let normal = (b - a).cross(&(c - a)).try_normalize(1e-9)?;
            Some((pts.iter().filter(|p| on(&normal, &a, p)).count(), normal, a))
        })
        .max_by_key(|c| c.0)?;
    if best.0 == n {
        return None;
    }
    let kept: Vec<Vector3<f64>> = pts
        .iter()
        .copied()
        .filter(|p| on(&best.1, &best.2, p))
        .collect();
    let distinct = crate::core::stations::distinct_count(kept.iter(), OFF_PLANE_G);
    (distinct >= crate::core::stations::MIN_ROTATION_SET).then_some(kept)
}

/// Fits the plane of each rotation set and returns the misalignment rotation.
pub fn plane_fit(
    corrected: &[Vector3<f64>],
    sets: &[RotationSet],
    levels: &[f64],
) -> Result<(Matrix3<f64>, Vec<PlaneReport>), EfPfError> {
    let mut b = Matrix3::zeros();
    let mut reports = Vec::new();
    let mut axes_seen = [false; 3];
    for (set, &level) in sets.iter().zip(levels) {
        let mut pts: Vec<Vector3<f64>> = set.stations.iter().map(|&i| corrected[i]).collect();
        let mut plane = plane_of(&pts)?;
        // Stations whose references put them on the circle but whose
        // readings lie off its plane by more than any stand error (a
        // slipped encoder) are not on it: the plane is fitted again to the
        // most stations any plane through three of them holds.
        if let Some(inliers) = most_coplanar(&pts, set.axis) {
            pts = inliers;
            plane = plane_of(&pts)?;
        }
        let (centroid, mut normal) = (plane.centroid, plane.normal);
        if normal[set.axis] < 0.0 {
            normal = -normal;
        }
        // Weight: the normal's information grows with points and in-plane spread.
        let weight = plane.spread;
        let mut axis = Vector3::zeros();
        axis[set.axis] = 1.0;
        b += weight * axis * normal.transpose();
        axes_seen[set.axis] = true;
        let rms_g = (pts
            .iter()
            .map(|p| (p - centroid).dot(&normal).powi(2))
            .sum::<f64>()
            / pts.len() as f64)
            .sqrt();
        reports.push(PlaneReport {
            axis: ['x', 'y', 'z'][set.axis],
            level,
            stations: pts.len(),
            normal: [normal.x, normal.y, normal.z],
            rms_g,
        });
    }
    let seen = axes_seen.iter().filter(|&&s| s).count();
    if seen < 2 {
        return Err(EfPfError::Plane(format!(
            "needs rotation sets about at least two tool axes, found {seen} ({}): add a sweep of inclination at tool face 90/270 (about x) or 0/180 (about y)",
            ["x", "y", "z"]
                .iter()
                .zip(axes_seen)
                .filter(|(_, s)| *s)
                .map(|(a, _)| *a)
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let svd = svd(b).ok_or_else(|| EfPfError::Plane("the alignment did not converge".into()))?;
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (u * v_t).determinant().signum();
    let rotation = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    Ok((rotation, reports))
}

/// EF then PF on station means.
pub fn fit_global(
    stations: &[Station],
    sets: &[RotationSet],
) -> Result<(Global, EllipsoidReport, Vec<PlaneReport>), EfPfError> {
    let points: Vec<Vector3<f64>> = stations.iter().map(|s| s.mean_g).collect();
    let (shape, offset, ef) = ellipsoid_fit(&points)?;
    let corrected: Vec<Vector3<f64>> = points.iter().map(|p| shape * (p - offset)).collect();
    let levels: Vec<f64> = sets
        .iter()
        .map(|s| stations[s.stations[0]].reference.gravity()[s.axis])
        .collect();
    let (rotation, planes) = plane_fit(&corrected, sets, &levels)?;
    Ok((
        Global {
            matrix: rotation * shape,
            offset,
        },
        ef,
        planes,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decompositions_of_non_finite_matrices_give_up_instead_of_looping() {
        let mut m = Matrix3::identity();
        m[(1, 2)] = f64::NAN;
        assert!(eigen(m).is_none());
        assert!(svd(m).is_none());
        assert!(svd(DMatrix::from_element(5, 3, f64::INFINITY)).is_none());
        let ok = eigen(Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 3.0))).unwrap();
        assert!((ok.eigenvalues.sum() - 6.0).abs() < 1e-12);
    }
}
