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
    /// The ratios with the test set's noise averaged out, where noise-free
    /// copies of the test points were scored (`add_expected`).
    pub expected: Option<Expected>,
}

/// The full pipeline's ratios to the floor and to the exact form as the
/// test noise leaves them on average. On one seed's 288 samples the
/// measured ratio also holds the cross term of the noise with the
/// calibration's own error, `2 mean(n s)`, which moves it by a few percent
/// either way; its expectation is 0. From the RMS `s` of the error on
/// noise-free copies of the test points (the calibration's error alone)
/// and the floor's RMS `f`: `√(1 + s²/f²)` and `√((f² + s²)/(f² + s_e²))`.
/// Needs the simulator's truth: a benchmark's diagnostic, not a bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Expected {
    pub full: (f64, f64),
    pub exact: Option<(f64, f64)>,
}

impl Expected {
    /// From the floor's RMS and the noise-free RMS of the full pipeline and
    /// of the exact form, each (dI, dT).
    pub fn from_rms(floor: (f64, f64), full: (f64, f64), exact: Option<(f64, f64)>) -> Self {
        let over = |f: f64, s: f64, s_e: f64| ((f * f + s * s) / (f * f + s_e * s_e)).sqrt();
        Expected {
            full: (over(floor.0, full.0, 0.0), over(floor.1, full.1, 0.0)),
            exact: exact.map(|e| (over(floor.0, full.0, e.0), over(floor.1, full.1, e.1))),
        }
    }
}

fn both_within((a, b): (f64, f64), bound: f64) -> bool {
    a <= bound && b <= bound
}

/// A missed bound with its ratios: "full/exact dI 1.072 dT 1.078 (bound
/// 1.05)". A ratio over its bound by less than the rounding gets a fourth
/// digit, so that it does not read as the bound itself.
fn missed_text(what: &str, (di, dt): (f64, f64), bound: f64) -> String {
    let shown = |r: f64| {
        if r > bound && format!("{r:.3}").parse::<f64>().is_ok_and(|s| s <= bound) {
            format!("{r:.4}")
        } else {
            format!("{r:.3}")
        }
    };
    format!("{what} dI {} dT {} (bound {bound})", shown(di), shown(dt))
}

impl CheckLine {
    pub fn within(&self) -> bool {
        self.missed().is_empty()
    }

    /// The error over the published sigma within its range. Checked on
    /// many seeds pooled, not per seed: the RMS of 288 samples has a
    /// standard error of 4% even for an exact sigma.
    pub fn honest(&self) -> bool {
        let (low, high) = self.bounds.standardized;
        self.standardized
            .is_none_or(|(di, dt)| [di, dt].iter().all(|z| (low..=high).contains(z)))
    }

    /// The bounds this line misses, each with its ratios: "full/exact dI
    /// 1.072 dT 1.078 (1.05)". Empty where it is within all.
    pub fn missed(&self) -> Vec<String> {
        let b = &self.bounds;
        let mut missed = Vec::new();
        if let Some(f) = b.floor.filter(|&f| !both_within(self.full, f)) {
            missed.push(missed_text("full/floor", self.full, f));
        }
        if let Some(e) = b.exact {
            match self.exact {
                Some(x) if both_within(x, e) => {}
                Some(x) => missed.push(missed_text("full/exact", x, e)),
                None => missed.push("full/exact not fitted".into()),
            }
        }
        for (later, earlier, di, dt) in &self.chain {
            if *earlier != Method::Stage(Stage::Raw) && !both_within((*di, *dt), b.step) {
                let what = format!("{}/{}", later.name(), earlier.name());
                missed.push(missed_text(&what, (*di, *dt), b.step));
            }
        }
        if let Some(l) = self.linear.filter(|&l| !both_within(l, b.step)) {
            missed.push(missed_text("full/linear12", l, b.step));
        }
        missed
    }

    /// The floor and exact-form bounds this line's expected ratios miss
    /// (empty where none were scored).
    pub fn missed_expected(&self) -> Vec<String> {
        let (b, Some(x)) = (&self.bounds, self.expected) else {
            return Vec::new();
        };
        let mut missed = Vec::new();
        if let Some(f) = b.floor.filter(|&f| !both_within(x.full, f)) {
            missed.push(missed_text("full/floor", x.full, f));
        }
        if let (Some(e), Some(r)) = (b.exact, x.exact)
            && !both_within(r, e)
        {
            missed.push(missed_text("full/exact", r, e));
        }
        missed
    }

    pub fn render(&self) -> String {
        let mut line = format!(
            "  I {:7.3}: full/floor dI {:.3} dT {:.3}",
            self.inclination_deg, self.full.0, self.full.1,
        );
        if let Some((di, dt)) = self.exact {
            line += &format!("; full/exact {di:.3} {dt:.3}");
        }
        // Which bounds are missed, by name: the mark sits after the exact
        // form's ratios but may be a stage step's or the linear fit's.
        let missed: Vec<String> = self
            .missed()
            .iter()
            .filter_map(|m| m.split(' ').next().map(str::to_string))
            .collect();
        if missed.is_empty() {
            line += " ok";
        } else {
            line += &format!(" MISSED ({})", missed.join(", "));
        }
        for (later, earlier, di, dt) in &self.chain {
            line += &format!("; {}/{} {di:.3} {dt:.3}", later.name(), earlier.name());
        }
        if let Some((di, dt)) = self.linear {
            line += &format!("; full/linear12 {di:.3} {dt:.3}");
        }
        if let Some((di, dt)) = self.standardized {
            line += &format!("; error/sigma {di:.3} {dt:.3}");
        }
        if let Some(x) = self.expected {
            line += &format!(
                "; test noise averaged out: full/floor dI {:.3} dT {:.3}",
                x.full.0, x.full.1
            );
            if let Some((di, dt)) = x.exact {
                line += &format!(", full/exact dI {di:.3} dT {dt:.3}");
            }
        }
        line
    }
}

/// RMS of `method`'s dI and dT at `inclination_deg`, where scored.
fn rms_of(ev: &Evaluation, inclination_deg: f64, method: Method) -> Option<(f64, f64)> {
    ev.get(inclination_deg, method)
        .map(|c| (c.inclination.rms(), c.toolface.rms()))
}

/// The full pipeline against `bounds` at every inclination with a floor.
pub fn check(total: &Evaluation, bounds: Bounds) -> Vec<CheckLine> {
    let rms = |i: f64, m: Method| rms_of(total, i, m);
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
            expected: None,
        });
    }
    lines
}

/// Fills each line's expected ratios from `clean`, the same calibration
/// and exact form scored on noise-free copies of the test points of
/// `noisy`.
pub fn add_expected(lines: &mut [CheckLine], noisy: &Evaluation, clean: &Evaluation) {
    for line in lines {
        let i = line.inclination_deg;
        if let (Some(floor), Some(full)) = (rms_of(noisy, i, Method::Floor), rms_of(clean, i, FULL))
        {
            line.expected = Some(Expected::from_rms(
                floor,
                full,
                rms_of(clean, i, Method::Exact),
            ));
        }
    }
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
                w.expected = w.expected.zip(line.expected).map(|(a, b)| Expected {
                    full: max2(a.full, b.full),
                    exact: a.exact.zip(b.exact).map(|(x, y)| max2(x, y)),
                });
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

#[cfg(test)]
mod tests {
    use super::*;

    fn line(full: (f64, f64), exact: Option<(f64, f64)>) -> CheckLine {
        CheckLine {
            inclination_deg: 59.994,
            full,
            exact,
            bounds: Bounds::stated(false, false),
            chain: vec![
                (
                    Method::Stage(Stage::EfPf),
                    Method::Stage(Stage::Raw),
                    0.01,
                    0.01,
                ),
                (
                    Method::Stage(Stage::Tumble),
                    Method::Stage(Stage::EfPf),
                    1.03,
                    0.9,
                ),
            ],
            linear: Some((0.8, 0.8)),
            standardized: None,
            expected: None,
        }
    }

    /// Each bound missed is named with its ratios; raw → EF+PF is none.
    #[test]
    fn a_line_names_the_bounds_it_misses() {
        let mut within = line((1.1, 1.1), Some((1.04, 1.0)));
        within.chain.truncate(1);
        within.chain[0].2 = 50.0;
        assert!(within.within() && within.missed().is_empty());
        let missed = line((1.16, 1.0), Some((1.0, 1.06))).missed();
        assert_eq!(missed.len(), 3, "{missed:?}");
        assert!(missed[0].starts_with("full/floor dI 1.160"), "{missed:?}");
        assert!(missed[1].starts_with("full/exact dI 1.000 dT 1.060 (bound 1.05)"));
        assert!(missed[2].starts_with("tumble/efpf dI 1.030"), "{missed:?}");
        assert_eq!(line((1.0, 1.0), None).missed()[0], "full/exact not fitted");
        let rendered = line((1.16, 1.0), Some((1.0, 1.06))).render();
        assert!(
            rendered.contains(" MISSED (full/floor, full/exact, tumble/efpf);"),
            "{rendered}"
        );
    }

    /// With no error of its own the pipeline is expected at the floor and
    /// at the exact form's ratio to it; an error the size of the floor
    /// (s = f) takes √2; the exact form's own error counts against it.
    #[test]
    fn expected_ratios_add_the_errors_to_the_floor_in_quadrature() {
        let x = Expected::from_rms((2.0, 1.0), (0.0, 1.0), Some((0.0, 1.0)));
        assert_eq!(x.full, (1.0, 2f64.sqrt()));
        assert_eq!(x.exact, Some((1.0, 1.0)));
        let x = Expected::from_rms((3.0, 1.0), (4.0, 0.0), Some((0.0, 1.0)));
        assert!((x.full.0 - 5.0 / 3.0).abs() < 1e-12);
        assert!((x.exact.unwrap().1 - 0.5f64.sqrt()).abs() < 1e-12);
        let mut l = line((1.0, 1.0), Some((1.0, 1.0)));
        assert!(l.missed_expected().is_empty(), "none scored");
        l.expected = Some(Expected {
            full: (1.1, 1.0),
            exact: Some((1.06, 1.0)),
        });
        assert_eq!(
            l.missed_expected(),
            ["full/exact dI 1.060 dT 1.000 (bound 1.05)"]
        );
        assert!(l.render().contains(
            "test noise averaged out: full/floor dI 1.100 dT 1.000, full/exact dI 1.060 dT 1.000"
        ));
        // Over the bound by less than the rounding: a fourth digit.
        l.expected = Some(Expected {
            full: (1.0, 1.0),
            exact: Some((1.0504, 1.0)),
        });
        assert_eq!(
            l.missed_expected(),
            ["full/exact dI 1.0504 dT 1.000 (bound 1.05)"]
        );
    }
}
