//! The baseline a user would fit without this method, to compare against.

use crate::core::attitude::Attitude;
use crate::core::stations::{self, FitRow};
use nalgebra::{Matrix3, Vector3};

/// The obvious alternative a user would fit: `G_ref ≈ W E + c` by least
/// squares over every station, 12 parameters, with the stand's references.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearBaseline {
    pub matrix: Matrix3<f64>,
    pub offset: Vector3<f64>,
}

impl LinearBaseline {
    pub fn fit(rows: &[FitRow]) -> Option<Self> {
        let stations = stations::group_stations(rows);
        if stations.len() < 4 {
            return None;
        }
        let a = nalgebra::DMatrix::from_fn(stations.len(), 4, |r, c| {
            if c < 3 { stations[r].mean_g[c] } else { 1.0 }
        });
        let svd = crate::core::efpf::svd(a)?;
        let mut w = Matrix3::zeros();
        let mut offset = Vector3::zeros();
        for axis in 0..3 {
            let b = nalgebra::DVector::from_iterator(
                stations.len(),
                stations.iter().map(|s| s.reference.gravity()[axis]),
            );
            let x = svd.solve(&b, 1e-14).ok()?;
            for c in 0..3 {
                w[(axis, c)] = x[c];
            }
            offset[axis] = x[3];
        }
        Some(Self { matrix: w, offset })
    }

    pub fn apply(&self, e: &Vector3<f64>) -> Attitude {
        Attitude::from_gravity(&(self.matrix * e + self.offset))
    }
}
