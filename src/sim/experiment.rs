//! A seeded simulated calibration run: fit set and test set from a plan.

use crate::core::stations::FitRow;
use crate::core::stations::TestRow;
use crate::io::plan::Plan;
use crate::sim::rng::Rng;
use crate::sim::{self, CorrelatedStand, ErrorModel, SensorTruth, SimSample, Turntable};

/// Everything one seed produces.
#[derive(Debug, Clone)]
pub struct SimulatedRun {
    pub sensor: SensorTruth,
    /// Family (c)'s shared stand errors, where they tilted the tool.
    pub stand: Option<CorrelatedStand>,
    pub fit: Vec<SimSample>,
    pub test: Vec<SimSample>,
}

/// One seed's fit and test runs; family (c)'s stand shares its errors
/// unless `model.independent_stand`.
pub fn simulate_run(
    plan: &Plan,
    model: &ErrorModel,
    turntable: Turntable,
    seed: u64,
) -> SimulatedRun {
    let mut rng = Rng::new(seed);
    let sensor = SensorTruth::draw(model, &mut rng);
    // Family (c)'s stand has shared errors; an ideal stand has none.
    let shared = model.family.correlated_stand(turntable.accuracy());
    let mut stand = shared.then(|| CorrelatedStand::draw(&mut rng));
    // Drawn all the same, and met at every station, so that the sensor and
    // the samples' noise stay the seed's: an independent stand is the same
    // run without them.
    if let Some(s) = stand.as_mut() {
        s.applied = !model.independent_stand;
    }
    let fit = sim::simulate_with(
        &sensor,
        turntable,
        stand.as_mut(),
        &plan.fit_stations(),
        plan.samples_per_station,
        &mut rng,
    );
    let test = sim::simulate_with(
        &sensor,
        turntable,
        stand.as_mut(),
        &plan.test_stations(),
        plan.samples_per_station,
        &mut rng,
    );
    SimulatedRun {
        sensor,
        // The stand's shared errors, where they tilted the tool.
        stand: stand.filter(|s| s.applied),
        fit,
        test,
    }
}

/// A calibration that uses every term of the live path, for timing and
/// for continuity checks: strong cross-coupling (7.5 times the default), a
/// 2T that the tool-face harmonics take; they leave the balance cells
/// nothing, so the cells are those of the same data fitted without the
/// harmonics (what the live path costs does not depend on their values).
pub fn every_term_calibration(
    plan: &Plan,
    seed: u64,
) -> (crate::core::calibration::Calibration, SimulatedRun) {
    use crate::core::fit::{FitOptions, fit};
    let model = ErrorModel {
        cross_coupling_ug_per_g2: 150.0,
        ..ErrorModel::default()
    };
    let run = simulate_run(plan, &model, Turntable::Ideal, seed);
    let rows = fit_rows(&run.fit);
    let without = FitOptions {
        toolface_harmonics: false,
        ..FitOptions::default()
    };
    let fitted = |options: &FitOptions| fit(&rows, options).expect("the simulated run fits");
    let mut record = fitted(&FitOptions::default()).record;
    for (band, other) in record.bands.iter_mut().zip(fitted(&without).record.bands) {
        band.quadrants = other.quadrants;
    }
    // The content changed: it takes the id of what it now holds.
    let cal = crate::core::calibration::Calibration::from_record(record.with_id())
        .expect("the combined record is valid");
    (cal, run)
}

/// The test points as the seed's sensor reads them without noise: what a
/// calibration does with them is its own error alone (no floor: the exact
/// sensor model gives the truth).
pub fn noise_free_test_rows(run: &SimulatedRun) -> Vec<TestRow> {
    run.test
        .iter()
        .map(|s| TestRow {
            accel_g: run.sensor.output(&s.truth.gravity()),
            reference: s.reference,
            truth: s.truth,
            floor: None,
        })
        .collect()
}

/// `cal` (a calibration with tool-face harmonics, as
/// `every_term_calibration`'s) with every series at its most harmonics in
/// I and every term set (1e-9 where the fit left one at 0): what the live
/// path costs at worst, since it leaves out terms that are 0.
pub fn with_every_term_set(
    cal: &crate::core::calibration::Calibration,
) -> crate::core::calibration::Calibration {
    use crate::core::{periodic, series};
    let mut record = cal.record.clone();
    let fill = |c: &mut Vec<f64>, terms: usize| {
        c.resize(terms, 0.0);
        for v in c.iter_mut().filter(|v| **v == 0.0) {
            *v = 1e-9;
        }
    };
    let tumble = record
        .tumble
        .as_mut()
        .expect("the calibration has a tumble");
    tumble.harmonics = series::MAX_HARMONICS;
    for c in &mut tumble.coefficients {
        fill(c, series::MAX_TERMS);
    }
    let p = tumble
        .periodic
        .as_mut()
        .expect("the calibration has tool-face harmonics");
    p.harmonics_2t = Some(periodic::MAX_HARMONICS);
    p.harmonics_3t = Some(periodic::MAX_HARMONICS);
    p.tool_axis = true;
    for c in &mut p.coefficients {
        fill(c, periodic::MAX_TERMS);
    }
    crate::core::calibration::Calibration::from_record(record.with_id())
        .expect("the filled record is valid")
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

/// Simulated samples as the recorder would have journaled them, one
/// station per stand position (m/s²); for tests and demos of the recorder.
pub fn journal_stations(samples: &[SimSample]) -> Vec<crate::core::recorder::RecordedStation> {
    let mut stations: Vec<crate::core::recorder::RecordedStation> = Vec::new();
    for s in samples {
        let a = s.accel_g * crate::core::attitude::STANDARD_GRAVITY;
        match stations.last_mut() {
            Some(last) if last.id as usize == s.station => last.samples.push([a.x, a.y, a.z]),
            _ => stations.push(crate::core::recorder::RecordedStation {
                id: s.station as u32,
                inclination_deg: s.reference.inclination.to_degrees(),
                toolface_deg: s.reference.toolface.to_degrees(),
                samples: vec![[a.x, a.y, a.z]],
                spread: [1e-4; 3],
                request: String::new(),
            }),
        }
    }
    stations
}
