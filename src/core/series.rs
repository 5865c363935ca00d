//! Parameters across inclination (paper Fig. 5): each of the nine tumble
//! correction numbers is fitted as a sine/cosine series in I,
//! `a0 + Σ_k (a_k cos kI + b_k sin kI)`, so that any inclination between the
//! test inclinations gets interpolated parameters.
//!
//! The series are fitted to the stations themselves ([`StationSeries`]):
//! each station with a reference, at its own inclination, adds its share of
//! the normal equations, so the plan's rotations (every 10° of inclination)
//! shape the series between the tumbles. The harmonic count is chosen in
//! `fit.rs` by held-out tool-face blocks and bands left out.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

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

/// `Σ_j by_term[j] basis[j]` added to `out`: many series at once, stored
/// term-major so that the outputs add side by side. (A dot product per
/// output does not vectorise: f64 sums keep their order.)
pub fn add_series<const N: usize>(out: &mut [f64; N], by_term: &[[f64; N]], basis: &[f64]) {
    for (row, &b) in by_term.iter().zip(basis) {
        for (o, c) in out.iter_mut().zip(row) {
            *o += c * b;
        }
    }
}

/// Series stored one per row (`rows[q][j]`) as `add_series` takes them.
pub fn term_major<const N: usize, const T: usize>(rows: &[[f64; T]; N]) -> [[f64; N]; T] {
    std::array::from_fn(|j| std::array::from_fn(|q| rows[q][j]))
}

/// The basis of `(N - 1) / 2` harmonics in a fixed-size array.
pub fn basis_array<const N: usize>(cos_i: f64, sin_i: f64) -> [f64; N] {
    let mut out = [0.0; N];
    basis_into(cos_i, sin_i, (N - 1) / 2, &mut out);
    out
}

pub fn basis(inclination: f64, harmonics: usize) -> Vec<f64> {
    let mut out = vec![0.0; 1 + 2 * harmonics];
    basis_into(inclination.cos(), inclination.sin(), harmonics, &mut out);
    out
}

/// Terms of a series of the most harmonics; a series of fewer is a prefix.
pub const MAX_TERMS: usize = 1 + 2 * MAX_HARMONICS;

/// The normal equations of the nine series fitted to stations directly:
/// at a station of inclination I the nine numbers are `Σ_j θ_qj φ_j(I)`, so
/// its share is its 9×9 normal matrix `M` (in the nine numbers) spread over
/// the basis: `N[(q,j),(q',j')] += M[q,q'] φ_j φ_j'`. Kept for the most
/// harmonics; fewer take a sub-block (their basis is a prefix). Sums can be
/// added and subtracted, so leaving a band out is one subtraction.
#[derive(Debug, Clone)]
pub struct StationSeries {
    normal: DMatrix<f64>,
    right: DVector<f64>,
    /// Inclinations seen (half degrees, rounded) with their station counts,
    /// to refuse a series the stations cannot determine.
    inclinations: Vec<(i64, i64)>,
}

impl Default for StationSeries {
    fn default() -> Self {
        Self {
            normal: DMatrix::zeros(9 * MAX_TERMS, 9 * MAX_TERMS),
            right: DVector::zeros(9 * MAX_TERMS),
            inclinations: Vec::new(),
        }
    }
}

impl StationSeries {
    pub fn add_station(
        &mut self,
        inclination: f64,
        normal: &nalgebra::SMatrix<f64, 9, 9>,
        right: &nalgebra::SVector<f64, 9>,
    ) {
        let phi: [f64; MAX_TERMS] = basis_array(inclination.cos(), inclination.sin());
        const ROWS: usize = 9 * MAX_TERMS;
        for (row, x) in self.right.iter_mut().enumerate() {
            *x += right[row / MAX_TERMS] * phi[row % MAX_TERMS];
        }
        // Column by column (column-major), each entry `(M[q, r] φ_j) φ_k`.
        for r in 0..9 {
            if normal.column(r).iter().all(|&m| m == 0.0) {
                continue;
            }
            let scaled: [f64; ROWS] =
                std::array::from_fn(|row| normal[(row / MAX_TERMS, r)] * phi[row % MAX_TERMS]);
            for (k, pk) in phi.iter().enumerate() {
                let start = (r * MAX_TERMS + k) * ROWS;
                let column = &mut self.normal.as_mut_slice()[start..start + ROWS];
                for (x, m) in column.iter_mut().zip(&scaled) {
                    *x += m * pk;
                }
            }
        }
        let key = (inclination.to_degrees() * 2.0).round() as i64;
        self.count(key, 1);
    }

    fn count(&mut self, key: i64, n: i64) {
        match self.inclinations.iter_mut().find(|(k, _)| *k == key) {
            Some((_, count)) => *count += n,
            None => self.inclinations.push((key, n)),
        }
        self.inclinations.retain(|(_, count)| *count > 0);
    }

    /// These sums less `other`'s (a subset of the same stations).
    pub fn without(&self, other: &Self) -> Self {
        let mut out = Self {
            normal: &self.normal - &other.normal,
            right: &self.right - &other.right,
            inclinations: self.inclinations.clone(),
        };
        for &(key, n) in &other.inclinations {
            out.count(key, -n);
        }
        out
    }

    pub fn add(&mut self, other: &Self) {
        self.normal += &other.normal;
        self.right += &other.right;
        for &(key, n) in &other.inclinations {
            self.count(key, n);
        }
    }

    /// Whether `harmonics` has the `2h + 2` distinct inclinations it needs.
    fn determines(&self, harmonics: usize) -> bool {
        harmonics <= MAX_HARMONICS && self.inclinations.len() > 1 + 2 * harmonics
    }

    /// The nine series of `harmonics`, `[a0, a1, b1, ...]` each, with the
    /// prior `relevance` on their harmonic terms (a pruned term is zero);
    /// `None` where fewer than `2h + 2` distinct inclinations (half a
    /// degree apart) hold stations or the system is singular.
    pub fn solve(&self, harmonics: usize, relevance: &Relevance) -> Option<Vec<Vec<f64>>> {
        if !self.determines(harmonics) {
            return None;
        }
        let terms = 1 + 2 * harmonics;
        let free: Vec<usize> = unknowns(harmonics)
            .iter()
            .copied()
            .filter(|&u| relevance.precision[u].is_finite())
            .collect();
        let x = solve_subsystem_with(&self.normal, &self.right, &free, |u| relevance.precision[u])?;
        let mut full = vec![0.0; 9 * MAX_TERMS];
        for (&u, v) in free.iter().zip(x.iter()) {
            full[u] = *v;
        }
        Some(
            (0..9)
                .map(|q| full[q * MAX_TERMS..q * MAX_TERMS + terms].to_vec())
                .collect(),
        )
    }

    /// Each harmonic term's prior precision by the evidence of these
    /// stations (automatic relevance determination: MacKay 1992, Tipping
    /// 2001), for series of `harmonics`. Every cos kI and sin kI term of
    /// each of the nine series has its own zero-mean Gaussian prior; the
    /// constant terms have none. The precisions maximise the marginal
    /// likelihood of the whitened stations, by the fixed point
    /// `α_j = γ_j / μ_j²`, `γ_j = 1 - α_j Σ_jj` (μ and Σ the posterior mean
    /// and covariance; γ_j is how much of term j the data determine), from
    /// `start`'s precisions or else `α_j = 1 / μ_j²` of least squares, for
    /// at most `steps` steps. A term the data determine less than
    /// `PRUNED_GAMMA` of is pruned (held at zero). The likelihood is the one
    /// the stations' stated covariances give, so the shrinkage is only as
    /// honest as they are (`fit` checks it on held-out blocks). `None`
    /// where `harmonics` is 0 or not determined, or least squares is
    /// singular.
    pub fn relevance(
        &self,
        harmonics: usize,
        start: Option<&Relevance>,
        steps: usize,
    ) -> Option<Relevance> {
        if harmonics == 0 || !self.determines(harmonics) {
            return None;
        }
        let unknowns = unknowns(harmonics);
        let harmonic = |u: usize| !u.is_multiple_of(MAX_TERMS);
        // Least squares must be determined: the prior only shrinks terms.
        let least_squares = solve_subsystem(&self.normal, &self.right, &unknowns)?;
        let mut precision = vec![0.0; 9 * MAX_TERMS];
        for (&u, v) in unknowns.iter().zip(least_squares.iter()) {
            if harmonic(u) {
                precision[u] = match start {
                    Some(r) => r.precision[u],
                    None => 1.0 / (v * v).max(f64::MIN_POSITIVE),
                };
            }
        }
        for _ in 0..steps {
            let free: Vec<usize> = unknowns
                .iter()
                .copied()
                .filter(|&u| precision[u].is_finite())
                .collect();
            let (mean, variance) = posterior(&self.normal, &self.right, &free, &precision)?;
            let mut change: f64 = 0.0;
            for (k, &u) in free.iter().enumerate() {
                if !harmonic(u) {
                    continue;
                }
                let gamma = (1.0 - precision[u] * variance[k]).max(0.0);
                if gamma < PRUNED_GAMMA {
                    precision[u] = f64::INFINITY;
                    change = f64::INFINITY;
                    continue;
                }
                let next = gamma / (mean[k] * mean[k]).max(f64::MIN_POSITIVE);
                change = change.max((next / precision[u]).ln().abs());
                precision[u] = next;
            }
            if change < RELEVANCE_TOLERANCE {
                break;
            }
        }
        Some(Relevance { precision })
    }
}

/// The unknowns of series of `harmonics` in the normal matrix's index
/// (`q * MAX_TERMS + j`): a series of fewer harmonics is a prefix.
fn unknowns(harmonics: usize) -> Vec<usize> {
    let terms = 1 + 2 * harmonics;
    (0..9 * terms)
        .map(|n| (n / terms) * MAX_TERMS + n % terms)
        .collect()
}

/// The largest change of a log precision in a step of
/// `StationSeries::relevance` at which it stops.
const RELEVANCE_TOLERANCE: f64 = 1e-3;

/// A term whose data determine less than this of it (`γ`) is pruned: its
/// prior holds it within a thousandth of zero.
const PRUNED_GAMMA: f64 = 1e-3;

/// The prior precision of each unknown of the nine series (indexed as the
/// normal matrix, `q * MAX_TERMS + j`): 0 for none, infinite for a term
/// pruned to zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Relevance {
    precision: Vec<f64>,
}

impl Relevance {
    /// No prior: generalised least squares.
    pub fn none() -> Self {
        Self {
            precision: vec![0.0; 9 * MAX_TERMS],
        }
    }

    /// The unknowns of series of `harmonics` that are not pruned, each
    /// with its precision.
    pub fn free(&self, harmonics: usize) -> Vec<(usize, f64)> {
        unknowns(harmonics)
            .into_iter()
            .filter(|&u| self.precision[u].is_finite())
            .map(|u| (u, self.precision[u]))
            .collect()
    }

    /// No prior at all: least squares.
    pub fn is_least_squares(&self) -> bool {
        self.precision.iter().all(|&p| p == 0.0)
    }

    /// How many harmonic terms of `harmonics` are kept (not pruned), of how many.
    pub fn kept(&self, harmonics: usize) -> (usize, usize) {
        let terms = 1 + 2 * harmonics;
        let harmonic_terms = (0..9).flat_map(|q| (1..terms).map(move |j| q * MAX_TERMS + j));
        let (mut kept, mut all) = (0, 0);
        for u in harmonic_terms {
            all += 1;
            kept += usize::from(self.precision[u].is_finite());
        }
        (kept, all)
    }
}

/// The posterior mean and the diagonal of its covariance over the unknowns
/// `free`, each with the prior `precision`; `None` where singular. `free`
/// is part of a system least squares determines, and a prior only makes it
/// firmer: the Cholesky factor is not judged by its conditioning, which a
/// large precision on one diagonal entry would make look poor.
fn posterior(
    normal: &DMatrix<f64>,
    right: &DVector<f64>,
    free: &[usize],
    precision: &[f64],
) -> Option<(DVector<f64>, Vec<f64>)> {
    let size = free.len();
    let (mut sub, rhs) = subsystem(normal, right, free);
    for (k, &u) in free.iter().enumerate() {
        sub[(k, k)] += precision[u];
    }
    let cholesky = sub.cholesky()?;
    let mean = cholesky.solve(&rhs);
    let variance = inverse_diagonal(cholesky.l_dirty())?;
    debug_assert_eq!(variance.len(), size);
    mean.iter()
        .all(|v| v.is_finite())
        .then_some((mean, variance))
}

/// `diag (L Lᵀ)⁻¹`, the squared norms of the columns of `L⁻¹`, from the
/// lower triangle of `l` (the upper one is not read). Column `c` of `L⁻¹`
/// is zero above row `c`, so it is solved from row `c` down: half the work
/// of a triangular solve of the identity, with the same values. `None`
/// where a pivot is 0.
pub fn inverse_diagonal(l: &DMatrix<f64>) -> Option<Vec<f64>> {
    let n = l.nrows();
    let factor = l.as_slice();
    let mut column: DVector<f64> = DVector::zeros(n);
    (0..n)
        .map(|c| {
            column.fill(0.0);
            column[c] = 1.0;
            for i in c..n {
                // Column-major: the factor's column i is contiguous.
                let below = &factor[i * n + i..(i + 1) * n];
                if below[0] == 0.0 {
                    return None;
                }
                let (done, rest) = column.as_mut_slice().split_at_mut(i + 1);
                let x = done[i] / below[0];
                done[i] = x;
                for (value, l_ki) in rest.iter_mut().zip(&below[1..]) {
                    *value += -x * l_ki;
                }
            }
            Some(column.norm_squared())
        })
        .collect()
}

/// The Cholesky factor of normal equations; `None` where singular or so
/// ill-conditioned (squared ratio of the factor's extreme diagonal under
/// 1e-13) that a solution would be noise.
pub fn conditioned_cholesky(normal: DMatrix<f64>) -> Option<Cholesky<f64, Dyn>> {
    let cholesky = normal.cholesky()?;
    let diagonal = cholesky.l_dirty().diagonal();
    let (low, high) = (diagonal.min(), diagonal.max());
    (low > 0.0 && (low / high).powi(2) > 1e-13).then_some(cholesky)
}

/// The normal equations `normal x = right` restricted to the unknowns
/// `index`, solved by a `conditioned_cholesky`; `None` where that has none,
/// or the solution is not finite.
pub fn solve_subsystem(
    normal: &DMatrix<f64>,
    right: &DVector<f64>,
    index: &[usize],
) -> Option<DVector<f64>> {
    solve_subsystem_with(normal, right, index, |_| 0.0)
}

/// The normal equations restricted to the unknowns `index`.
pub fn subsystem(
    normal: &DMatrix<f64>,
    right: &DVector<f64>,
    index: &[usize],
) -> (DMatrix<f64>, DVector<f64>) {
    let size = index.len();
    (
        DMatrix::from_fn(size, size, |r, c| normal[(index[r], index[c])]),
        DVector::from_fn(size, |r, _| right[index[r]]),
    )
}

/// The Cholesky factor of `normal` with `precision` added to its diagonal:
/// `normal` without it must be a `conditioned_cholesky` (a prior only
/// shrinks what the stations determine, and a large precision would make
/// the pivots look poor); `None` where it is not.
pub fn prior_cholesky(normal: DMatrix<f64>, precision: &[f64]) -> Option<Cholesky<f64, Dyn>> {
    let plain = conditioned_cholesky(normal.clone())?;
    if precision.iter().all(|&p| p == 0.0) {
        return Some(plain);
    }
    let mut with = normal;
    for (k, p) in precision.iter().enumerate() {
        with[(k, k)] += p;
    }
    with.cholesky()
}

/// As `solve_subsystem`, with `prior(u)` added to unknown `u`'s diagonal
/// (`prior_cholesky`).
fn solve_subsystem_with(
    normal: &DMatrix<f64>,
    right: &DVector<f64>,
    index: &[usize],
    prior: impl Fn(usize) -> f64,
) -> Option<DVector<f64>> {
    let (sub, rhs) = subsystem(normal, right, index);
    let precision: Vec<f64> = index.iter().map(|&u| prior(u)).collect();
    let x = prior_cholesky(sub, &precision)?.solve(&rhs);
    x.iter().all(|v| v.is_finite()).then_some(x)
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
    fn inverse_diagonal_is_the_diagonal_of_the_inverse() {
        // A well-mixed symmetric positive definite matrix, not diagonal.
        let n = 7;
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 3 + j * 5) % 11) as f64 - 5.0);
        let normal = &a * a.transpose() + DMatrix::identity(n, n);
        let cholesky = normal.clone().cholesky().unwrap();
        let diagonal = inverse_diagonal(cholesky.l_dirty()).unwrap();
        let inverse = normal.try_inverse().unwrap();
        for (k, value) in diagonal.iter().enumerate() {
            assert!((value - inverse[(k, k)]).abs() < 1e-12 * inverse[(k, k)].abs().max(1.0));
        }
        // A zero pivot is refused, not divided by.
        let mut singular = cholesky.l();
        singular[(3, 3)] = 0.0;
        assert!(inverse_diagonal(&singular).is_none());
    }

    #[test]
    fn basis_recursion_matches_trig_and_station_series_recover_a_series() {
        let b = basis(0.7, 3);
        for k in 1..=3 {
            assert!((b[2 * k - 1] - (k as f64 * 0.7).cos()).abs() < 1e-14);
            assert!((b[2 * k] - (k as f64 * 0.7).sin()).abs() < 1e-14);
        }
        // Each "station" observes the nine numbers directly (identity
        // normal matrix), the numbers being a two-harmonic series in I.
        let truth = |q: usize, i: f64| {
            1e-4 * q as f64 + 3e-5 * i.cos() - 2e-5 * i.sin() + 1e-5 * (2.0 * i).sin()
        };
        let mut sums = StationSeries::default();
        let mut one = StationSeries::default();
        for d in [1.8, 3.006, 4.806, 10.008, 30.006, 59.994, 90.0] {
            let i = f64::to_radians(d);
            let values = nalgebra::SVector::<f64, 9>::from_fn(|q, _| truth(q, i));
            let identity = nalgebra::SMatrix::<f64, 9, 9>::identity();
            sums.add_station(i, &identity, &values);
            if d == 90.0 {
                one.add_station(i, &identity, &values);
            }
        }
        let c = sums.solve(2, &Relevance::none()).unwrap();
        for d in [2.4, 7.0, 45.0, 75.0] {
            let i = f64::to_radians(d);
            for (q, c) in c.iter().enumerate() {
                assert!((evaluate(c, i) - truth(q, i)).abs() < 1e-12);
            }
        }
        // Six inclinations left determine two harmonics (five terms), not three.
        let without = sums.without(&one);
        let none = Relevance::none();
        assert!(without.solve(2, &none).is_some());
        assert!(without.solve(3, &none).is_none());
        assert!(StationSeries::default().solve(0, &none).is_none());
    }

    #[test]
    fn the_evidence_prunes_terms_the_stations_do_not_hold_and_keeps_those_they_do() {
        // Noisy direct observations of nine numbers (1σ 1e-5) at 41
        // inclinations; the truth has four harmonic terms of the 54 that
        // three harmonics give the nine series.
        let sigma = 1e-5;
        let truth = |q: usize, i: f64| match q {
            0 => 2e-4 + 8e-5 * i.cos(),
            4 => -1e-4 + 6e-5 * (2.0 * i).sin(),
            8 => 5e-5 * i.sin() + 4e-5 * (3.0 * i).cos(),
            _ => 1e-5 * q as f64,
        };
        // A seeded normal draw of our own: the core does not use the
        // simulator (tests/layout.rs).
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut normal = move || {
            let (u, v) = (uniform().max(1e-300), uniform());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let mut sums = StationSeries::default();
        let information = nalgebra::SMatrix::<f64, 9, 9>::identity() / (sigma * sigma);
        for k in 0..41 {
            let i = f64::to_radians(4.5 * k as f64);
            let seen = nalgebra::SVector::<f64, 9>::from_fn(|q, _| truth(q, i) + sigma * normal());
            sums.add_station(i, &information, &(information * seen));
        }
        let relevance = sums.relevance(3, None, 200).unwrap();
        let (kept, all) = relevance.kept(3);
        assert_eq!(all, 54);
        // Measured: 17 kept, and 0.65 of the error without the prior.
        assert!((4..=20).contains(&kept), "kept {kept} of {all}");
        // The true terms are among those kept: [a0, a1, b1, a2, b2, a3, b3].
        for (q, j) in [(0, 1), (4, 4), (8, 2), (8, 5)] {
            assert!(
                relevance.precision[q * MAX_TERMS + j].is_finite(),
                "term {j} of {q}"
            );
        }
        let rms_error = |prior: &Relevance| {
            let c = sums.solve(3, prior).unwrap();
            let squares: f64 = (0..90)
                .flat_map(|d| (0..9).map(move |q| (q, f64::to_radians(2.0 * d as f64 + 1.0))))
                .map(|(q, i)| (evaluate(&c[q], i) - truth(q, i)).powi(2))
                .sum();
            (squares / 810.0).sqrt()
        };
        let (with, without) = (rms_error(&relevance), rms_error(&Relevance::none()));
        assert!(with < 0.75 * without, "{with:e} against {without:e}");
    }
}
