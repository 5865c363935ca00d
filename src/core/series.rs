//! Parameters across inclination (paper Fig. 5): each of the nine tumble
//! correction numbers is fitted as a sine/cosine series in I,
//! `a0 + Σ_k (a_k cos kI + b_k sin kI)`, so that any inclination between the
//! test inclinations gets interpolated parameters.
//!
//! The number of harmonics is chosen by leave-one-inclination-out
//! cross-validation over the interior inclinations (what predicts an unseen
//! inclination between the others best), capped so that at least one degree
//! of freedom remains.

use nalgebra::{DMatrix, DVector};

/// Most harmonics a series may have (the live path sizes its buffer by it).
pub const MAX_HARMONICS: usize = 3;

/// `[1, cos I, sin I, cos 2I, sin 2I, ...]` without calling trig for k > 1.
pub fn basis_into(cos_i: f64, sin_i: f64, harmonics: usize, out: &mut [f64]) {
    out[0] = 1.0;
    let (mut c, mut s) = (1.0, 0.0);
    for k in 0..harmonics {
        let next_c = c * cos_i - s * sin_i;
        let next_s = s * cos_i + c * sin_i;
        c = next_c;
        s = next_s;
        out[1 + 2 * k] = c;
        out[2 + 2 * k] = s;
    }
}

pub fn basis(inclination: f64, harmonics: usize) -> Vec<f64> {
    let mut out = vec![0.0; 1 + 2 * harmonics];
    basis_into(inclination.cos(), inclination.sin(), harmonics, &mut out);
    out
}

/// Weighted least squares of one series; `None` if the system is singular.
pub fn fit(
    inclinations: &[f64],
    values: &[f64],
    weights: &[f64],
    harmonics: usize,
) -> Option<Vec<f64>> {
    let n = 1 + 2 * harmonics;
    if inclinations.len() < n {
        return None;
    }
    let a = DMatrix::from_fn(inclinations.len(), n, |r, c| {
        weights[r].sqrt() * basis(inclinations[r], harmonics)[c]
    });
    let b = DVector::from_iterator(
        values.len(),
        values.iter().zip(weights).map(|(v, w)| v * w.sqrt()),
    );
    let svd = crate::core::efpf::svd(a)?;
    let max = svd.singular_values.max();
    if svd.singular_values.min() <= max * 1e-13 {
        return None;
    }
    svd.solve(&b, 0.0).ok().map(|x| x.iter().copied().collect())
}

pub fn evaluate(coefficients: &[f64], inclination: f64) -> f64 {
    let h = (coefficients.len() - 1) / 2;
    basis(inclination, h)
        .iter()
        .zip(coefficients)
        .map(|(b, c)| b * c)
        .sum()
}

/// Linear interpolation of `values` over ascending `knots`, held constant
/// beyond the ends; zeros when there are no knots.
pub fn piecewise_linear<const N: usize>(knots: &[f64], values: &[[f64; N]], x: f64) -> [f64; N] {
    match knots.iter().position(|&k| k > x) {
        _ if knots.is_empty() => [0.0; N],
        Some(0) => values[0],
        None => values[knots.len() - 1],
        Some(k) => {
            let t = (x - knots[k - 1]) / (knots[k] - knots[k - 1]);
            std::array::from_fn(|q| values[k - 1][q] * (1.0 - t) + values[k][q] * t)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_recursion_matches_trig_and_fit_interpolates() {
        let b = basis(0.7, 3);
        for k in 1..=3 {
            assert!((b[2 * k - 1] - (k as f64 * 0.7).cos()).abs() < 1e-14);
            assert!((b[2 * k] - (k as f64 * 0.7).sin()).abs() < 1e-14);
        }
        let truth = |i: f64| 1e-4 + 3e-5 * i.cos() - 2e-5 * i.sin() + 1e-5 * (2.0 * i).sin();
        let incl: Vec<f64> = [1.8, 3.006, 4.806, 10.008, 30.006, 59.994, 90.0]
            .iter()
            .map(|d: &f64| d.to_radians())
            .collect();
        let vals: Vec<f64> = incl.iter().map(|&i| truth(i)).collect();
        let w = vec![1.0; incl.len()];
        let c = fit(&incl, &vals, &w, 2).unwrap();
        for d in [2.4, 7.0, 45.0, 75.0] {
            let i = f64::to_radians(d);
            assert!((evaluate(&c, i) - truth(i)).abs() < 1e-15);
        }
    }
}
