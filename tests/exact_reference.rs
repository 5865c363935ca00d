//! The achievable reference itself: fitted in the simulator's exact form to
//! the same fit data, with exact references it must reach the noise floor.

use tiltcal::app::offline::score_exact;
use tiltcal::core::stations::StandAccuracy;
use tiltcal::eval::evaluate::{Evaluation, Method};
use tiltcal::io::plan::Plan;
use tiltcal::sim::{ErrorModel, Family, Turntable, exact, experiment};

fn ratios(family: Family, seed: u64) -> Vec<(f64, f64, f64)> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    let plan = Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap();
    let model = ErrorModel::family(family, None);
    let run = experiment::simulate_run(&plan, &model, Turntable::Ideal, seed);
    let rows = experiment::fit_rows(&run.fit);
    let fit = exact::fit(family, &rows, StandAccuracy::EXACT).unwrap();
    assert!(
        (0.9..1.1).contains(&fit.whitened_rms),
        "family {family:?}: whitened rms {} after {} iterations",
        fit.whitened_rms,
        fit.iterations
    );
    let test = experiment::test_rows(&run.test);
    let mut ev = Evaluation::default();
    score_exact(&fit, &test, &mut ev);
    for row in &test {
        let incl = row.reference.inclination.to_degrees();
        ev.add(incl, Method::Floor, row.floor.unwrap(), row.truth);
    }
    ev.inclinations_deg()
        .into_iter()
        .map(|i| {
            let e = ev.get(i, Method::Exact).unwrap();
            let f = ev.get(i, Method::Floor).unwrap();
            (
                i,
                e.inclination.rms() / f.inclination.rms(),
                e.toolface.rms() / f.toolface.rms(),
            )
        })
        .collect()
}

#[test]
fn with_exact_references_the_exact_form_comes_within_2_percent_of_the_floor() {
    for family in Family::ALL {
        for (i, di, dt) in ratios(family, 5) {
            assert!(
                di <= 1.02 && dt <= 1.02,
                "family {family:?} at {i}°: {di:.3} {dt:.3}"
            );
        }
    }
}
