//! Core behaviour checked on simulated data: the live corrector against the
//! offline correction, and the refit gates on a simulated session. (In
//! `tests/`, since the core itself may not import the simulator.)

use nalgebra::Vector3;
use std::sync::Arc;
use tiltcal::core::attitude::STANDARD_GRAVITY;
use tiltcal::core::calibration::{Calibration, Stage, Status};
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::core::live::{HealthLevel, InvalidSample, LiveCorrector, LiveSettings};
use tiltcal::core::recorder::RecordedStation;
use tiltcal::core::refit::{RefitGates, refit};
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment::{fit_rows, journal_stations, simulate_run};
use tiltcal::sim::{ErrorModel, Turntable};

fn paper_plan() -> Plan {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap()
}

fn calibration() -> Arc<Calibration> {
    let plan = paper_plan();
    let run = simulate_run(&plan, &ErrorModel::default(), Turntable::Ideal, 3);
    Arc::new(fit(&fit_rows(&run.fit), &FitOptions::default()).unwrap())
}

#[test]
fn counts_and_flags_what_it_sees() {
    let cal = calibration();
    let mut live = LiveCorrector::new(cal.clone(), LiveSettings::default(), 0.0);
    assert_eq!(live.health(0.0, None).level, HealthLevel::Stale);
    let tilted = [1.0, 1.0, -9.6];
    let out = live.correct(tilted, 0.1).unwrap();
    let offline = cal.correct(&(Vector3::from(tilted) / STANDARD_GRAVITY), Stage::Balance);
    assert_eq!(out.corrected, offline);
    assert_eq!(out.status, Status::Ok);
    assert_eq!(
        live.correct([f64::NAN, 0.0, -9.8], 0.2),
        Err(InvalidSample::NonFinite)
    );
    assert_eq!(live.correct([0.0, 0.0, 0.0], 0.3), Err(InvalidSample::Zero));
    let down = (cal.global.offset
        + cal.global.matrix.try_inverse().unwrap() * Vector3::new(0.0, 0.0, -1.0))
        * STANDARD_GRAVITY;
    assert_eq!(
        live.correct(down.into(), 0.4).unwrap().status,
        Status::NearVertical
    );
    assert_eq!(
        live.correct([3.0, 0.0, -12.0], 0.5).unwrap().status,
        Status::GravityOutOfRange
    );
    let h = live.health(1.0, Some(60.0));
    assert_eq!(h.level, HealthLevel::Warn);
    let get = |k: &str| h.values.iter().find(|v| v.0 == k).unwrap().1.clone();
    assert_eq!(get("samples_corrected"), "3");
    assert_eq!(get("invalid_samples"), "2");
    assert_eq!(get("calibration_id"), cal.id());
    assert_eq!(get("input_rate_hz"), "5.0"); // 5 samples since the report at 0 s
    // A clean window after the bad one: back to OK, the totals stay.
    live.correct(tilted, 1.5).unwrap();
    let h = live.health(2.0, None);
    assert_eq!(h.level, HealthLevel::Ok, "{}", h.message);
    assert!(
        h.values
            .iter()
            .any(|v| v.0 == "invalid_samples" && v.1 == "2")
    );
    assert_eq!(live.health(10.0, None).level, HealthLevel::Stale);
}

fn session(seed: u64) -> Vec<RecordedStation> {
    let plan = paper_plan();
    let run = simulate_run(&plan, &ErrorModel::default(), Turntable::Ideal, seed);
    journal_stations(&run.fit)
}

#[test]
fn gates_pass_a_good_session_and_name_what_fails() {
    let stations = session(1);
    let ok = refit(
        &stations,
        None,
        &RefitGates::default(),
        &FitOptions::default(),
    )
    .unwrap();
    assert!(
        ok.summary.contains("band 1.800°") && ok.summary.contains("tumble"),
        "{}",
        ok.summary
    );
    // Against itself: no worse.
    let again = refit(
        &stations,
        Some(&ok.calibration),
        &RefitGates::default(),
        &FitOptions::default(),
    )
    .unwrap();
    assert!(again.summary.contains("active"));
    // A tight residual limit fails and says by how much.
    let tight = RefitGates {
        max_residual_g: 1e-7,
        ..RefitGates::default()
    };
    let e = refit(&stations, None, &tight, &FitOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("gate residuals failed") && e.contains("×"),
        "{e}"
    );
    // The improvement gate: asked to beat an equal calibration by 1%, it refuses.
    let demanding = RefitGates {
        margin: -0.01,
        ..RefitGates::default()
    };
    let e = refit(
        &stations,
        Some(&ok.calibration),
        &demanding,
        &FitOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("gate improvement failed") && e.contains("+0.0%"),
        "{e}"
    );
    assert!(
        refit(&[], None, &RefitGates::default(), &FitOptions::default())
            .unwrap_err()
            .to_string()
            .contains("no stations")
    );
}

/// A session whose 10° tumble was recorded with tool faces off by up to
/// ±2° (a slipping encoder): the refit is refused by the residuals gate
/// (the series there against those references leaves 3.8e-3 g), and the
/// refusal says why the band was left out, not only by how much.
#[test]
fn a_refit_names_a_band_left_out_for_references_that_disagree() {
    let mut stations = session(4);
    for s in stations.iter_mut() {
        if (s.inclination_deg - 10.008).abs() < 1e-6 {
            let k = (s.toolface_deg / 5.0).round() as i64;
            s.toolface_deg += (((k * 7919) % 13) as f64 - 6.0) / 3.0;
        }
    }
    let e = refit(
        &stations,
        None,
        &RefitGates::default(),
        &FitOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("gate residuals failed: band 10.008")
            && e.contains("references disagree with the sensor"),
        "{e}"
    );
}
