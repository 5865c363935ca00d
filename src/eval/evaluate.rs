//! Accuracy against truth (the paper's Tables 3 and 4), per inclination and
//! per stage, beside the noise floor and the 12-parameter linear baseline.

use crate::core::attitude::{Attitude, angle_difference};
use crate::core::balance::BalanceVariant;
use crate::core::calibration::{Calibration, Stage};
use crate::core::stations::TestRow;
use crate::eval::baseline::LinearBaseline;
use std::collections::BTreeMap;

/// The ways of turning a sample into an attitude that are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Method {
    Stage(Stage),
    Balance(BalanceVariant),
    LinearBaseline,
    /// The simulator's exact model form fitted to the same data.
    Exact,
    Floor,
    /// What a live topic carried, before (`false`) or after a refit.
    Live {
        after: bool,
    },
    /// The full pipeline's error over the sigma it publishes (unitless):
    /// RMS 1 where the sigmas are honest.
    Standardized,
    /// The exact sensor model's error over the noise alone: how close to 1
    /// an honest sigma can come on these samples.
    FloorStandardized,
}

impl Method {
    pub fn name(&self) -> String {
        match self {
            Method::Stage(s) => s.name().to_string(),
            Method::Balance(v) => format!("balance:{}", v.name()),
            Method::LinearBaseline => "linear12".into(),
            Method::Exact => "exact".into(),
            Method::Floor => "floor".into(),
            Method::Live { after } => if *after { "live:after" } else { "live:before" }.into(),
            Method::Standardized => "error/sigma".into(),
            Method::FloorStandardized => "floor/sigma".into(),
        }
    }
}

/// Running sums of one error series (radians).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Moments {
    pub n: usize,
    pub sum: f64,
    pub sum_sq: f64,
}

impl Moments {
    pub fn push(&mut self, x: f64) {
        self.n += 1;
        self.sum += x;
        self.sum_sq += x * x;
    }
    pub fn merge(&mut self, other: &Moments) {
        self.n += other.n;
        self.sum += other.sum;
        self.sum_sq += other.sum_sq;
    }
    pub fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }
    pub fn rms(&self) -> f64 {
        (self.sum_sq / self.n.max(1) as f64).sqrt()
    }
    pub fn std(&self) -> f64 {
        let n = self.n as f64;
        if self.n < 2 {
            return 0.0;
        }
        ((self.sum_sq - self.sum * self.sum / n) / (n - 1.0))
            .max(0.0)
            .sqrt()
    }
}

/// dI and dT errors of one method at one inclination.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Cell {
    pub inclination: Moments,
    pub toolface: Moments,
}

/// Errors per inclination (degrees, rounded to 0.001°) and method.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Evaluation {
    pub cells: BTreeMap<(i64, Method), Cell>,
}

fn inclination_key(deg: f64) -> i64 {
    (deg * 1000.0).round() as i64
}

impl Evaluation {
    pub fn add(&mut self, inclination_deg: f64, method: Method, got: Attitude, truth: Attitude) {
        let cell = self
            .cells
            .entry((inclination_key(inclination_deg), method))
            .or_default();
        cell.inclination.push(got.inclination - truth.inclination);
        cell.toolface
            .push(angle_difference(got.toolface, truth.toolface));
    }

    /// The error of `got` over the sigmas published with it.
    pub fn add_standardized(
        &mut self,
        inclination_deg: f64,
        got: Attitude,
        sigmas: (f64, f64),
        truth: Attitude,
    ) {
        self.add_over(inclination_deg, Method::Standardized, got, sigmas, truth);
    }

    /// The error of `got` over `sigmas`, as `method`.
    fn add_over(
        &mut self,
        inclination_deg: f64,
        method: Method,
        got: Attitude,
        sigmas: (f64, f64),
        truth: Attitude,
    ) {
        let cell = self
            .cells
            .entry((inclination_key(inclination_deg), method))
            .or_default();
        cell.inclination
            .push((got.inclination - truth.inclination) / sigmas.0);
        cell.toolface
            .push(angle_difference(got.toolface, truth.toolface) / sigmas.1);
    }

    pub fn merge(&mut self, other: &Evaluation) {
        for (k, c) in &other.cells {
            let e = self.cells.entry(*k).or_default();
            e.inclination.merge(&c.inclination);
            e.toolface.merge(&c.toolface);
        }
    }

    pub fn inclinations_deg(&self) -> Vec<f64> {
        let mut v: Vec<i64> = self.cells.keys().map(|k| k.0).collect();
        v.dedup();
        v.into_iter().map(|k| k as f64 / 1000.0).collect()
    }

    pub fn methods(&self) -> Vec<Method> {
        let mut v: Vec<Method> = self.cells.keys().map(|k| k.1).collect();
        v.sort();
        v.dedup();
        v
    }

    pub fn get(&self, inclination_deg: f64, method: Method) -> Option<&Cell> {
        self.cells.get(&(inclination_key(inclination_deg), method))
    }
}

/// Scores every method on the test rows.
pub fn evaluate(
    cal: &Calibration,
    baseline: Option<&LinearBaseline>,
    rows: &[TestRow],
) -> Evaluation {
    let mut ev = Evaluation::default();
    for row in rows {
        let incl = row.reference.inclination.to_degrees();
        // A stage the calibration lacks is not shown, except the full
        // pipeline: it is scored as a user gets it, whatever bands it used.
        for stage in [Stage::Raw, Stage::EfPf, Stage::Tumble, Stage::Balance] {
            let got = cal.correct(&row.accel_g, stage);
            if got.stage == stage || stage == Stage::Balance {
                ev.add(incl, Method::Stage(stage), got.attitude, row.truth);
            }
        }
        for variant in BalanceVariant::ALL {
            let got = cal.correct_with(&row.accel_g, Stage::Balance, variant);
            ev.add(incl, Method::Balance(variant), got.attitude, row.truth);
            if variant == cal.default_variant() {
                let sigmas = cal.sigmas(&got, cal.noise_g());
                ev.add_standardized(incl, got.attitude, sigmas, row.truth);
            }
        }
        if let Some(b) = baseline {
            ev.add(
                incl,
                Method::LinearBaseline,
                b.apply(&row.accel_g),
                row.truth,
            );
        }
        if let Some(f) = row.floor {
            ev.add(incl, Method::Floor, f, row.truth);
            let noise = cal.noise_g();
            let sigmas = (noise, noise / f.inclination.sin().abs().max(1e-12));
            ev.add_over(incl, Method::FloorStandardized, f, sigmas, row.truth);
        }
    }
    ev
}

/// The methods shown in tables, in pipeline order, that have data.
pub fn shown_methods(ev: &Evaluation) -> Vec<Method> {
    let order = [
        Method::Stage(Stage::Raw),
        Method::Stage(Stage::EfPf),
        Method::Stage(Stage::Tumble),
        Method::Balance(BalanceVariant::ThreePoint),
        Method::Balance(BalanceVariant::AllStations),
        Method::LinearBaseline,
        Method::Exact,
        Method::Live { after: false },
        Method::Live { after: true },
        Method::Floor,
    ];
    let have = ev.methods();
    order.into_iter().filter(|m| have.contains(m)).collect()
}

/// Which error a table shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Angle {
    Inclination,
    Toolface,
}

fn moments(cell: &Cell, angle: Angle) -> &Moments {
    match angle {
        Angle::Inclination => &cell.inclination,
        Angle::Toolface => &cell.toolface,
    }
}

/// Tables 3 and 4: mean ± 1σ in degrees, per inclination and method.
pub fn table_mean_sigma(ev: &Evaluation, angle: Angle) -> (Vec<String>, Vec<Vec<String>>) {
    let methods = shown_methods(ev);
    let mut header = vec!["I (deg)".to_string()];
    header.extend(methods.iter().map(|m| m.name()));
    let rows = ev
        .inclinations_deg()
        .into_iter()
        .map(|i| {
            let mut row = vec![format!("{i:.3}")];
            for m in &methods {
                row.push(match ev.get(i, *m) {
                    Some(c) => {
                        let mo = moments(c, angle);
                        format!(
                            "{:+.5} ± {:.5}",
                            mo.mean().to_degrees(),
                            mo.std().to_degrees()
                        )
                    }
                    None => "-".into(),
                });
            }
            row
        })
        .collect();
    (header, rows)
}

/// RMS error over the floor's RMS, per inclination and method.
pub fn table_ratios(ev: &Evaluation, angle: Angle) -> Option<(Vec<String>, Vec<Vec<String>>)> {
    let methods: Vec<Method> = shown_methods(ev)
        .into_iter()
        .filter(|m| *m != Method::Floor)
        .collect();
    let mut header = vec!["I (deg)".to_string(), "floor (deg)".to_string()];
    header.extend(methods.iter().map(|m| m.name()));
    let mut rows = Vec::new();
    for i in ev.inclinations_deg() {
        let floor = moments(ev.get(i, Method::Floor)?, angle).rms();
        let mut row = vec![format!("{i:.3}"), format!("{:.6}", floor.to_degrees())];
        for m in &methods {
            row.push(match ev.get(i, *m) {
                Some(c) => format!("{:.3}", moments(c, angle).rms() / floor),
                None => "-".into(),
            });
        }
        rows.push(row);
    }
    Some((header, rows))
}

/// RMS of the full pipeline's error over its published sigma per
/// inclination, dI and dT; `None` where it was not scored.
pub fn table_standardized(ev: &Evaluation) -> Option<(Vec<String>, Vec<Vec<String>>)> {
    let header = ["I (deg)", "dI/sigma", "dT/sigma"]
        .map(String::from)
        .to_vec();
    let rows: Vec<Vec<String>> = ev
        .inclinations_deg()
        .into_iter()
        .filter_map(|i| {
            let c = ev.get(i, Method::Standardized)?;
            Some(vec![
                format!("{i:.3}"),
                format!("{:.3}", c.inclination.rms()),
                format!("{:.3}", c.toolface.rms()),
            ])
        })
        .collect();
    (!rows.is_empty()).then_some((header, rows))
}

/// Plain-text rendering of a table, columns aligned.
pub fn render_text(header: &[String], rows: &[Vec<String>]) -> String {
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].chars().count())
                .chain([header[c].chars().count()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |cells: &[String]| {
        cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect::<Vec<_>>()
            .join("  ")
    };
    let mut out = line(header);
    out.push('\n');
    for r in rows {
        out.push_str(&line(r));
        out.push('\n');
    }
    out
}
