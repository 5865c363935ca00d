//! Accuracy against truth (the paper's Tables 3 and 4), per inclination and
//! per stage, beside the noise floor and the 12-parameter linear baseline.

use crate::attitude::{Attitude, angle_difference};
use crate::balance::BalanceVariant;
use crate::calibration::{Calibration, Stage};
use crate::fit::LinearBaseline;
use nalgebra::Vector3;
use std::collections::BTreeMap;

/// A held-out sample with its truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestRow {
    pub accel_g: Vector3<f64>,
    pub reference: Attitude,
    pub truth: Attitude,
    /// The exact sensor model on this sample, where known (simulation).
    pub floor: Option<Attitude>,
}

/// The ways of turning a sample into an attitude that are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Method {
    Stage(Stage),
    Balance(BalanceVariant),
    LinearBaseline,
    Floor,
}

impl Method {
    pub fn name(&self) -> String {
        match self {
            Method::Stage(s) => s.name().to_string(),
            Method::Balance(v) => format!("balance:{}", v.name()),
            Method::LinearBaseline => "linear12".into(),
            Method::Floor => "floor".into(),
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
        ((self.sum_sq - self.sum * self.sum / n) / (n - 1.0)).max(0.0).sqrt()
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
        cell.toolface.push(angle_difference(got.toolface, truth.toolface));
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
pub fn evaluate(cal: &Calibration, baseline: Option<&LinearBaseline>, rows: &[TestRow]) -> Evaluation {
    let mut ev = Evaluation::default();
    for row in rows {
        let incl = row.reference.inclination.to_degrees();
        for stage in [Stage::Raw, Stage::EfPf, Stage::Tumble, Stage::Balance] {
            let got = cal.correct(&row.accel_g, stage);
            if got.stage == stage {
                ev.add(incl, Method::Stage(stage), got.attitude, row.truth);
            }
        }
        for variant in BalanceVariant::ALL {
            let got = cal.correct_with(&row.accel_g, Stage::Balance, variant);
            if got.stage == Stage::Balance {
                ev.add(incl, Method::Balance(variant), got.attitude, row.truth);
            }
        }
        if let Some(b) = baseline {
            ev.add(incl, Method::LinearBaseline, b.apply(&row.accel_g), row.truth);
        }
        if let Some(f) = row.floor {
            ev.add(incl, Method::Floor, f, row.truth);
        }
    }
    ev
}
