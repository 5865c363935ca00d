//! A seeded simulated calibration run: fit set and test set from a plan.

use crate::evaluate::TestRow;
use crate::plan::Plan;
use crate::rng::Rng;
use crate::sim::{self, ErrorModel, SensorTruth, SimSample, Turntable};
use crate::stations::FitRow;

/// Everything one seed produces.
#[derive(Debug, Clone)]
pub struct SimulatedRun {
    pub sensor: SensorTruth,
    pub fit: Vec<SimSample>,
    pub test: Vec<SimSample>,
}

pub fn simulate_run(
    plan: &Plan,
    model: &ErrorModel,
    turntable: Turntable,
    seed: u64,
) -> SimulatedRun {
    let mut rng = Rng::new(seed);
    let sensor = SensorTruth::draw(model, &mut rng);
    let fit = sim::simulate(
        &sensor,
        turntable,
        &plan.fit_stations(),
        plan.samples_per_station,
        &mut rng,
    );
    let test = sim::simulate(
        &sensor,
        turntable,
        &plan.test_stations(),
        plan.samples_per_station,
        &mut rng,
    );
    SimulatedRun { sensor, fit, test }
}

pub fn fit_rows(samples: &[SimSample]) -> Vec<FitRow> {
    samples
        .iter()
        .map(|s| FitRow {
            accel_g: s.accel_g,
            reference: s.reference,
        })
        .collect()
}

pub fn test_rows(samples: &[SimSample]) -> Vec<TestRow> {
    samples
        .iter()
        .map(|s| TestRow {
            accel_g: s.accel_g,
            reference: s.reference,
            truth: s.truth,
            floor: Some(s.floor),
        })
        .collect()
}
