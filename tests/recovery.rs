//! Seeded simulations calibrated back to their truth: each stage within its
//! bound, and the stage before it shown to fail that same bound.

use tiltcal::core::balance::BalanceVariant;
use tiltcal::core::calibration::Stage;
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::eval::baseline::LinearBaseline;
use tiltcal::eval::evaluate::{Evaluation, Method, evaluate};
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment::{fit_rows, simulate_run, test_rows};
use tiltcal::sim::{ErrorModel, Turntable};

fn plan() -> Plan {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap()
}

fn run(model: &ErrorModel, turntable: Turntable, seeds: std::ops::Range<u64>) -> Evaluation {
    let plan = plan();
    let mut total = Evaluation::default();
    for seed in seeds {
        let sim = simulate_run(&plan, model, turntable, seed);
        let rows = fit_rows(&sim.fit);
        let cal = fit(&rows, &FitOptions::default()).unwrap();
        let baseline = LinearBaseline::fit(&rows);
        total.merge(&evaluate(&cal, baseline.as_ref(), &test_rows(&sim.test)));
    }
    total
}

/// Worst ratio of RMS error to the noise floor over inclinations, dI and dT.
fn worst(ev: &Evaluation, method: Method, inclinations: impl Fn(f64) -> bool) -> (f64, f64) {
    let mut w: (f64, f64) = (0.0, 0.0);
    for i in ev
        .inclinations_deg()
        .into_iter()
        .filter(|&i| inclinations(i))
    {
        let floor = ev.get(i, Method::Floor).unwrap();
        let c = ev
            .get(i, method)
            .unwrap_or_else(|| panic!("{} missing at {i}", method.name()));
        w.0 = w.0.max(c.inclination.rms() / floor.inclination.rms());
        w.1 = w.1.max(c.toolface.rms() / floor.toolface.rms());
    }
    w
}

fn all(_: f64) -> bool {
    true
}

#[test]
fn efpf_recovers_a_linear_sensor_that_raw_output_fails() {
    // Only the linear errors of Table 1: EF+PF's own model.
    let model = ErrorModel {
        second_order_ug_per_g2: 0.0,
        cross_coupling_ug_per_g2: 0.0,
        load_bias_drift_ug: 0.0,
        load_scale_drift_ppm: 0.0,
        ..ErrorModel::default()
    };
    let ev = run(&model, Turntable::Ideal, 0..2);
    let efpf = worst(&ev, Method::Stage(Stage::EfPf), all);
    let raw = worst(&ev, Method::Stage(Stage::Raw), all);
    assert!(efpf.0 < 1.1 && efpf.1 < 1.1, "EF+PF {efpf:?}");
    assert!(raw.0 > 1.1 && raw.1 > 1.1, "raw {raw:?}");
}

#[test]
fn tumble_recovers_load_drift_that_efpf_and_the_linear_baseline_fail() {
    let ev = run(&ErrorModel::default(), Turntable::Ideal, 0..3);
    let tumble = worst(&ev, Method::Stage(Stage::Tumble), all);
    assert!(tumble.0 < 1.1 && tumble.1 < 1.1, "tumble {tumble:?}");
    let efpf = worst(&ev, Method::Stage(Stage::EfPf), all);
    assert!(efpf.0 > 1.1 && efpf.1 > 1.1, "EF+PF {efpf:?}");
    let linear = worst(&ev, Method::LinearBaseline, all);
    assert!(linear.0 > 1.1 && linear.1 > 1.1, "linear {linear:?}");
    let full = worst(&ev, Method::Balance(BalanceVariant::AllStations), all);
    assert!(full.0 < 1.1 && full.1 < 1.1, "full {full:?}");
}

#[test]
fn balance_removes_tool_face_harmonics_that_the_tumble_stage_leaves() {
    // Strong cross-coupling: a 2T harmonic at high inclination.
    let model = ErrorModel {
        cross_coupling_ug_per_g2: 150.0,
        ..ErrorModel::default()
    };
    let ev = run(&model, Turntable::Ideal, 0..2);
    let high = |i: f64| i > 25.0;
    let tumble = worst(&ev, Method::Stage(Stage::Tumble), high);
    let balance = worst(&ev, Method::Balance(BalanceVariant::AllStations), high);
    let three = worst(&ev, Method::Balance(BalanceVariant::ThreePoint), high);
    eprintln!("tumble {tumble:?} balance {balance:?} three-point {three:?}");
    assert!(tumble.0.max(tumble.1) > 1.1, "tumble {tumble:?}");
    assert!(balance.0 < 1.1 && balance.1 < 1.1, "balance {balance:?}");
}

#[test]
fn real_turntable_stays_within_its_bound() {
    let ev = run(&ErrorModel::default(), Turntable::REAL, 0..2);
    let full = worst(&ev, Method::Balance(BalanceVariant::AllStations), all);
    assert!(full.0 < 1.3 && full.1 < 1.3, "full {full:?}");
    let efpf = worst(&ev, Method::Stage(Stage::EfPf), all);
    assert!(efpf.0 > 1.3 && efpf.1 > 1.3, "EF+PF {efpf:?}");
}
