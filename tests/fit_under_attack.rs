//! What a hostile pass on the stand-weighted fit broke, kept broken no more:
//! references declared far weaker than they are, and a horizontal tumble
//! on the balance points.

use tiltcal::core::calibration::Stage;
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::core::stations::StandAccuracy;
use tiltcal::eval::bounds::FULL;
use tiltcal::eval::evaluate::{Method, evaluate};
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment::{fit_rows, simulate_run, test_rows};
use tiltcal::sim::{ErrorModel, Turntable};

fn plan(name: &str) -> Plan {
    let path = format!("{}/params/{name}", env!("CARGO_MANIFEST_DIR"));
    Plan::from_yaml(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// Declaring the stand 1° (or 0.2°) off in one angle used to make the fit
/// fail its own plausibility check, or give 20 to 140 times the floor where
/// EF+PF gives 2 to 8: a tumble fitted to references that cannot tell a
/// tilt moved the tilt. Now EF+PF's direction holds where the references
/// are declared weaker than it.
#[test]
fn references_declared_weak_cannot_make_the_fit_much_worse_than_efpf() {
    let run = simulate_run(
        &plan("paper_plan.yaml"),
        &ErrorModel::default(),
        Turntable::REAL,
        1,
    );
    let rows = fit_rows(&run.fit);
    let test = test_rows(&run.test);
    for declared in [[1.0, 0.0], [0.2, 0.0], [0.0, 1.0], [1.0, 1.0]] {
        let options = FitOptions {
            stand_accuracy: StandAccuracy::from_degrees(declared),
            ..FitOptions::default()
        };
        let cal = fit(&rows, &options).unwrap_or_else(|e| panic!("{declared:?}: {e}"));
        let ev = evaluate(&cal, None, &test);
        for i in ev.inclinations_deg() {
            let (full, efpf) = (
                ev.get(i, FULL).unwrap(),
                ev.get(i, Method::Stage(Stage::EfPf)).unwrap(),
            );
            let di = full.inclination.rms() / efpf.inclination.rms();
            let dt = full.toolface.rms() / efpf.toolface.rms();
            assert!(
                di <= 2.5 && dt <= 2.5,
                "declared {declared:?}, I {i}: full over EF+PF dI {di:.2} dT {dt:.2}"
            );
        }
    }
}

/// A horizontal tumble (the z rotation) on the balance points made the
/// three-point cells invert a gravity matrix of determinant 1e-17, and the
/// fit refuse its own stage RMS of 8e7 g.
#[test]
fn a_horizontal_tumble_on_the_balance_points_fits() {
    let text = std::fs::read_to_string(format!(
        "{}/params/short_plan.yaml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .replace(
        "toolfaces_deg: {from: 0, to: 330, step: 30}",
        "toolfaces_deg: {from: 15, to: 345, step: 30}",
    );
    let plan = Plan::from_yaml("balance_points.yaml", &text).unwrap();
    for turntable in [Turntable::Ideal, Turntable::REAL] {
        let run = simulate_run(&plan, &ErrorModel::default(), turntable, 1);
        let cal = fit(&fit_rows(&run.fit), &FitOptions::default())
            .unwrap_or_else(|e| panic!("{turntable:?}: {e}"));
        let level = cal
            .record
            .bands
            .iter()
            .find(|b| (b.inclination_deg - 90.0).abs() < 0.01)
            .expect("the horizontal band");
        assert!(
            level
                .quadrants
                .iter()
                .all(|q| q.three_point.matrix.is_none())
        );
    }
}
