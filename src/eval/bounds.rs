//! The accuracy bounds the benchmark and the demo check, and the check of
//! an evaluation against them: pure, from the pooled statistics.

use crate::core::calibration::Stage;
use crate::core::fit::DEFAULT_BALANCE_VARIANT;
use crate::eval::evaluate::{Evaluation, Method};

/// RMS over the noise floor that the full pipeline must reach at every
/// inclination: on an ideal stand (exact references) and on a real one.
pub fn stated_bound(ideal_stand: bool) -> f64 {
    if ideal_stand { 1.1 } else { 1.3 }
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
    pub bound: f64,
    /// Each stage over the one before (later, earlier, dI, dT).
    pub chain: Vec<(Method, Method, f64, f64)>,
    /// Full pipeline over the 12-parameter linear baseline, where fitted.
    pub linear: Option<(f64, f64)>,
}

impl CheckLine {
    pub fn within(&self) -> bool {
        self.full.0 <= self.bound && self.full.1 <= self.bound
    }

    pub fn render(&self) -> String {
        let mut line = format!(
            "  I {:7.3}: full/floor dI {:.3} dT {:.3} (bound {}) {}",
            self.inclination_deg,
            self.full.0,
            self.full.1,
            self.bound,
            if self.within() { "ok" } else { "MISSED" }
        );
        for (later, earlier, di, dt) in &self.chain {
            line += &format!("; {}/{} {di:.3} {dt:.3}", later.name(), earlier.name());
        }
        if let Some((di, dt)) = self.linear {
            line += &format!("; full/linear12 {di:.3} {dt:.3}");
        }
        line
    }
}

/// The full pipeline against `bound` at every inclination with a floor.
pub fn check(total: &Evaluation, bound: f64) -> Vec<CheckLine> {
    let rms = |i: f64, m: Method| {
        total
            .get(i, m)
            .map(|c| (c.inclination.rms(), c.toolface.rms()))
    };
    let mut lines = Vec::new();
    for i in total.inclinations_deg() {
        let (Some(floor), Some(best)) = (rms(i, Method::Floor), rms(i, FULL)) else {
            continue;
        };
        let chain = CHAIN
            .windows(2)
            .filter_map(|pair| {
                let (a, b) = (rms(i, pair[0])?, rms(i, pair[1])?);
                Some((pair[1], pair[0], b.0 / a.0, b.1 / a.1))
            })
            .collect();
        lines.push(CheckLine {
            inclination_deg: i,
            full: (best.0 / floor.0, best.1 / floor.1),
            bound,
            chain,
            linear: rms(i, Method::LinearBaseline).map(|l| (best.0 / l.0, best.1 / l.1)),
        });
    }
    lines
}
