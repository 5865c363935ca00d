//! The accuracy bounds the benchmark and the demo check, and the check of
//! an evaluation against them: pure, from the statistics of one run.

use crate::core::calibration::Stage;
use crate::core::fit::DEFAULT_BALANCE_VARIANT;
use crate::eval::evaluate::{Evaluation, Method};

/// RMS over the noise floor that the live demo's full pipeline must reach
/// at every inclination: on an ideal stand (exact references) and a real one.
pub fn stated_bound(ideal_stand: bool) -> f64 {
    if ideal_stand { 1.1 } else { 1.3 }
}

/// The benchmark's bounds, for every seed on its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Full pipeline over the noise floor; `None` where the floor is not
    /// what the data supports (family c's correlated stand).
    pub floor: Option<f64>,
    /// Full pipeline over the exact-form reference, where it is fitted.
    pub exact: Option<f64>,
    /// A stage over the one before, and the full pipeline over the linear fit.
    pub step: f64,
    /// The range of the RMS of the full pipeline's error over its published
    /// sigma, dI and dT.
    pub standardized: (f64, f64),
}

impl Bounds {
    /// Ideal stand: 1.1 × the floor. Real stand: 1.15 × the floor (1.05 ×
    /// the exact form for a stand with correlated errors), and 1.05 × the
    /// exact form. No stage more than 2% worse than the one before. The
    /// error over the published sigma has an RMS within 0.9..1.1.
    pub fn stated(ideal_stand: bool, correlated_stand: bool) -> Self {
        let (floor, exact) = match (ideal_stand, correlated_stand) {
            (true, _) => (Some(1.1), None),
            (false, false) => (Some(1.15), Some(1.05)),
            (false, true) => (None, Some(1.05)),
        };
        Bounds {
            floor,
            exact,
            step: 1.02,
            standardized: (0.9, 1.1),
        }
    }
}

/// The default full pipeline.
pub const FULL: Method = Method::Balance(DEFAULT_BALANCE_VARIANT);

/// The stages in order, each to be compared with the one before.
pub const CHAIN: [Method; 4] = [
    Method::Stage(Stage::Raw),
    Method::Stage(Stage::EfPf),
    Method::Stage(Stage::Tumble),
    FULL,
];

/// One inclination of a check.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckLine {
    pub inclination_deg: f64,
    /// Full pipeline over the floor, dI and dT.
    pub full: (f64, f64),
    /// Full pipeline over the exact-form reference, where fitted.
    pub exact: Option<(f64, f64)>,
    pub bounds: Bounds,
    /// Each stage over the one before (later, earlier, dI, dT).
    pub chain: Vec<(Method, Method, f64, f64)>,
    /// Full pipeline over the 12-parameter linear baseline, where fitted.
    pub linear: Option<(f64, f64)>,
    /// RMS of the full pipeline's error over its published sigma, dI and dT.
    pub standardized: Option<(f64, f64)>,
}

fn both_within((a, b): (f64, f64), bound: f64) -> bool {
    a <= bound && b <= bound
}

impl CheckLine {
    pub fn within(&self) -> bool {
        let b = &self.bounds;
        b.floor.is_none_or(|f| both_within(self.full, f))
            && b.exact
                .is_none_or(|e| self.exact.is_some_and(|x| both_within(x, e)))
            // Raw → EF+PF is not a claim: raw is no calibration.
            && self
                .chain
                .iter()
                .filter(|c| c.1 != Method::Stage(Stage::Raw))
                .all(|c| both_within((c.2, c.3), b.step))
            && self.linear.is_none_or(|l| both_within(l, b.step))
    }

    /// The error over the published sigma within its range. Checked on
    /// many seeds pooled, not per seed: the RMS of 288 samples has a
    /// standard error of 4% even for an exact sigma.
    pub fn honest(&self) -> bool {
        let (low, high) = self.bounds.standardized;
        self.standardized
            .is_none_or(|(di, dt)| [di, dt].iter().all(|z| (low..=high).contains(z)))
    }

    pub fn render(&self) -> String {
        let mut line = format!(
            "  I {:7.3}: full/floor dI {:.3} dT {:.3}",
            self.inclination_deg, self.full.0, self.full.1,
        );
        if let Some((di, dt)) = self.exact {
            line += &format!("; full/exact {di:.3} {dt:.3}");
        }
        line += if self.within() { " ok" } else { " MISSED" };
        for (later, earlier, di, dt) in &self.chain {
            line += &format!("; {}/{} {di:.3} {dt:.3}", later.name(), earlier.name());
        }
        if let Some((di, dt)) = self.linear {
            line += &format!("; full/linear12 {di:.3} {dt:.3}");
        }
        if let Some((di, dt)) = self.standardized {
            line += &format!("; error/sigma {di:.3} {dt:.3}");
        }
        line
    }
}

/// The full pipeline against `bounds` at every inclination with a floor.
pub fn check(total: &Evaluation, bounds: Bounds) -> Vec<CheckLine> {
    let rms = |i: f64, m: Method| {
        total
            .get(i, m)
            .map(|c| (c.inclination.rms(), c.toolface.rms()))
    };
    let ratio = |a: (f64, f64), b: (f64, f64)| (a.0 / b.0, a.1 / b.1);
    let mut lines = Vec::new();
    for i in total.inclinations_deg() {
        let (Some(floor), Some(best)) = (rms(i, Method::Floor), rms(i, FULL)) else {
            continue;
        };
        let chain = CHAIN
            .windows(2)
            .filter_map(|pair| {
                let (a, b) = (rms(i, pair[0])?, rms(i, pair[1])?);
                let (di, dt) = ratio(b, a);
                Some((pair[1], pair[0], di, dt))
            })
            .collect();
        lines.push(CheckLine {
            inclination_deg: i,
            full: ratio(best, floor),
            exact: rms(i, Method::Exact).map(|e| ratio(best, e)),
            bounds,
            chain,
            linear: rms(i, Method::LinearBaseline).map(|l| ratio(best, l)),
            standardized: rms(i, Method::Standardized),
        });
    }
    lines
}

/// The worst of several runs' lines, inclination by inclination: each
/// ratio is the largest any run had (error/sigma: the farthest from 1).
pub fn worst(runs: &[Vec<CheckLine>]) -> Vec<CheckLine> {
    let mut out: Vec<CheckLine> = Vec::new();
    let max2 = |a: (f64, f64), b: (f64, f64)| (a.0.max(b.0), a.1.max(b.1));
    for line in runs.iter().flatten() {
        match out
            .iter_mut()
            .find(|l| l.inclination_deg == line.inclination_deg)
        {
            None => out.push(line.clone()),
            Some(w) => {
                w.full = max2(w.full, line.full);
                w.exact = w.exact.zip(line.exact).map(|(a, b)| max2(a, b));
                w.linear = w.linear.zip(line.linear).map(|(a, b)| max2(a, b));
                // The worst honesty is the farthest from 1, either way.
                let farther = |a: f64, b: f64| {
                    if (b - 1.0).abs() > (a - 1.0).abs() {
                        b
                    } else {
                        a
                    }
                };
                w.standardized = w
                    .standardized
                    .zip(line.standardized)
                    .map(|(a, b)| (farther(a.0, b.0), farther(a.1, b.1)));
                for (c, d) in w.chain.iter_mut().zip(&line.chain) {
                    c.2 = c.2.max(d.2);
                    c.3 = c.3.max(d.3);
                }
            }
        }
    }
    out.sort_by(|a, b| a.inclination_deg.total_cmp(&b.inclination_deg));
    out
}
