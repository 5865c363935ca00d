//! The live correction has no step at band or quadrant edges, a defined
//! result at vertical, and survives its own file format unchanged.

use tiltcal::core::attitude::{Attitude, angle_difference};
use tiltcal::core::calibration::{Stage, Status};
use tiltcal::io::calfile;
use tiltcal::io::plan::Plan;
use tiltcal::sim::SensorTruth;
use tiltcal::sim::experiment::every_term_calibration;
use tiltcal::sim::rng::Rng;

fn setup() -> (tiltcal::core::calibration::Calibration, SensorTruth) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    let plan = Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap();
    // Harmonics, and balance cells in every band to blend.
    let (cal, run) = every_term_calibration(&plan, 4);
    (cal, run.sensor)
}

/// Largest change of the error between neighbouring attitudes along a path
/// of noiseless samples; a step would show as one large change.
fn largest_step(path: &[Attitude]) -> (f64, f64) {
    let (cal, sensor) = setup();
    assert_eq!(cal.best_stage(), Stage::Balance);
    let errors: Vec<(f64, f64)> = path
        .iter()
        .map(|a| {
            let got = cal
                .correct(&sensor.output(&a.gravity()), Stage::Balance)
                .attitude;
            let s = a.inclination.sin();
            (
                got.inclination - a.inclination,
                angle_difference(got.toolface, a.toolface) * s,
            )
        })
        .collect();
    errors.windows(2).fold((0.0, 0.0), |m, w| {
        (
            m.0.max((w[1].0 - w[0].0).abs()),
            m.1.max((w[1].1 - w[0].1).abs()),
        )
    })
}

const NOISE: f64 = 1e-5; // g, the simulated sensor's σ

#[test]
fn turning_across_quadrant_edges_makes_no_step() {
    for incl in [1.8, 2.4, 7.0, 45.0, 59.994] {
        let path: Vec<Attitude> = (0..36_000)
            .map(|k| Attitude::from_degrees(incl, k as f64 * 0.01))
            .collect();
        let (di, dt) = largest_step(&path);
        // Steps of 0.01° in tool face: the error may drift, never jump.
        assert!(
            di < 0.02 * NOISE && dt < 0.02 * NOISE,
            "at {incl}°: dI step {di:e}, sin I·dT step {dt:e}"
        );
    }
}

#[test]
fn tilting_across_band_edges_makes_no_step() {
    for tf in [0.0, 44.0, 90.0, 200.0] {
        let path: Vec<Attitude> = (1..9_000)
            .map(|k| Attitude::from_degrees(k as f64 * 0.01, tf))
            .collect();
        let (di, dt) = largest_step(&path);
        assert!(
            di < 0.02 * NOISE && dt < 0.02 * NOISE,
            "at T {tf}°: dI step {di:e}, dT step {dt:e}"
        );
    }
}

#[test]
fn vertical_is_defined_and_flagged() {
    let (cal, sensor) = setup();
    for g in [
        sensor.output(&Attitude::from_degrees(0.0, 0.0).gravity()),
        // A sample whose first pass is exactly on the axis.
        cal.global.offset
            + cal.global.matrix.try_inverse().unwrap() * nalgebra::Vector3::new(0.0, 0.0, -1.0),
    ] {
        let c = cal.correct(&g, Stage::Balance);
        assert!(c.attitude.inclination.is_finite() && c.attitude.toolface.is_finite());
        assert!(c.attitude.inclination < 0.01_f64.to_radians());
        assert!((0.0..std::f64::consts::TAU).contains(&c.attitude.toolface));
        assert_eq!(c.status(0.5_f64.to_radians(), 0.05), Status::NearVertical);
    }
    let shock = cal.correct(&nalgebra::Vector3::new(0.3, 0.0, -1.5), Stage::Balance);
    assert_eq!(
        shock.status(0.5_f64.to_radians(), 0.05),
        Status::GravityOutOfRange
    );
    let tilted = cal.correct(
        &sensor.output(&Attitude::from_degrees(10.0, 10.0).gravity()),
        Stage::Balance,
    );
    assert_eq!(tilted.status(0.5_f64.to_radians(), 0.05), Status::Ok);
}

#[test]
fn the_file_round_trip_changes_nothing() {
    let (cal, _) = setup();
    let text = calfile::to_yaml(&cal.record);
    let back = calfile::from_yaml("mem.yaml", &text).unwrap();
    assert_eq!(back.id(), cal.id());
    assert_eq!(calfile::to_yaml(&back.record), text);
    let mut rng = Rng::new(2);
    for _ in 0..1000 {
        let e = nalgebra::Vector3::new(rng.symmetric(1.0), rng.symmetric(1.0), rng.symmetric(1.0));
        for stage in Stage::ALL {
            assert_eq!(cal.correct(&e, stage), back.correct(&e, stage));
        }
    }
}

#[test]
fn a_format_1_file_still_loads_and_its_id_still_guards_it() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/format1_calibration.yaml"
    );
    let cal = calfile::load(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cal.record.format_version, 1);
    assert_eq!(cal.id(), "c55027cd008e0ccb");
    // Its id is format 1's (serde_yaml text), so an edit is still refused.
    let text = std::fs::read_to_string(path).unwrap();
    let edited = text.replacen("rows: 4352", "rows: 4353", 1);
    assert_ne!(edited, text);
    let e = calfile::from_yaml(path, &edited).unwrap_err().to_string();
    assert!(e.contains("key `id`"), "{e}");
}

#[test]
fn the_id_hashes_the_content_not_the_text() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/example_calibration.yaml"
    );
    let cal = calfile::load(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        cal.record.format_version,
        tiltcal::core::record::FORMAT_VERSION
    );
    // Another writer's layout of the same content (JSON is YAML, keys in
    // another order, numbers as JSON writes them) carries the same id.
    let mut tree: serde_json::Value = serde_json::to_value(&cal.record).unwrap();
    let map = tree.as_object_mut().unwrap();
    let mut entries: Vec<_> = std::mem::take(map).into_iter().collect();
    entries.reverse();
    map.extend(entries);
    let json = serde_json::to_string_pretty(&tree).unwrap();
    let back = calfile::from_yaml("json.yaml", &json).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back.id(), cal.id());
}

#[test]
fn a_format_3_file_still_loads_with_the_default_stand_accuracy() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/format3_calibration.yaml"
    );
    let cal = calfile::load(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cal.record.format_version, 3);
    assert_eq!(cal.id(), "ad977d1005f1ebf7");
    assert!(cal.record.bands.iter().all(|b| b.validation.is_none()));
    assert_eq!(cal.stand_accuracy().degrees(), [0.001, 0.001]);
}

/// A format-4 file written before the candidates' `sigma_g` was kept still
/// loads with its id, and its live sigmas are the noise alone.
#[test]
fn a_format_4_file_without_sigmas_still_loads_and_publishes_the_noise() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/format4_without_sigmas.yaml"
    );
    let cal = calfile::load(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cal.record.format_version, 4);
    assert!(cal.record.bands.iter().all(|b| {
        b.validation
            .as_ref()
            .is_some_and(|v| v.scores.iter().all(|s| s.sigma_g.is_none()))
    }));
    let e = nalgebra::Vector3::new(0.3, 0.2, -0.93).normalize();
    let c = cal.correct(&e, tiltcal::core::calibration::Stage::Balance);
    assert_eq!(cal.sigmas(&c, cal.noise_g()), c.sigmas(cal.noise_g()));
}
