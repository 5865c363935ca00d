//! The achievable reference itself: fitted in the simulator's exact form to
//! the same fit data, with exact references it must reach the noise floor;
//! and the full pipeline against it on the real stand, on seeds whose
//! misses led to a change of the fit.

mod common;

use tiltcal::app::offline::score_exact;
use tiltcal::core::fit::{FitOptions, fit};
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

/// Why a stand's wobble must be declared to be taken out (`core::stand_errors`),
/// and what alone tells it from the sensor: a 1T wobble of the tool-face axis
/// (`w cos(T + ψ)` of tilt) reads, to first order in `w`, exactly as a
/// sensor error that is a function of gravity: a constant cross-axis term
/// (`x += -(w/2) cos ψ g_z`, `y += (w/2) sin ψ g_z`, `z += w (cos ψ g_x - sin ψ
/// g_y)`) plus a transverse 2T whose size follows cos I, `(w/2) cos I
/// [cos(2T + ψ), sin(2T + ψ)]`. Both are in the span of a linear
/// correction and of harmonics whose size may change with inclination as
/// cos I does, so only a sensor's shape (tool-face terms of constant size
/// or vanishing at vertical) tells the stand from the sensor, and at
/// vertical, where a function of gravity has no 2T and the wobble still
/// tilts the tool.
#[test]
fn a_stand_wobble_reads_as_a_sensor_error_whose_2t_follows_cos_i() {
    use tiltcal::core::attitude::Attitude;
    use tiltcal::sim::rng::Rng;
    use tiltcal::sim::{CorrelatedStand, SensorTruth, simulate_with};
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    let plan = Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap();
    let (w, psi) = (CorrelatedStand::MAX_WOBBLE_DEG.to_radians(), 0.7_f64);
    let mut stand = CorrelatedStand {
        tumble_offset_half_width_rad: 0.0,
        wobble_rad: w,
        wobble_phase: psi,
        offsets: Default::default(),
        applied: true,
    };
    let stations = plan.fit_stations();
    let samples = simulate_with(
        &SensorTruth::ideal(0.0),
        Turntable::Ideal,
        Some(&mut stand),
        &stations,
        1,
        &mut Rng::new(1),
    );
    let (cp, sp) = (psi.cos(), psi.sin());
    let (mut away, mut vertical) = (0.0_f64, Vec::new());
    for s in &samples {
        let g = s.reference.gravity();
        let cos_i = -g.z;
        let two_t = 2.0 * s.reference.toolface + psi;
        let sensor_error = nalgebra::Vector3::new(
            -0.5 * w * cp * g.z + 0.5 * w * cos_i * two_t.cos(),
            0.5 * w * sp * g.z + 0.5 * w * cos_i * two_t.sin(),
            w * (cp * g.x - sp * g.y),
        );
        let apart = (s.accel_g - (g + sensor_error)).norm();
        let i = s.reference.inclination.to_degrees();
        if (0.5..179.5).contains(&i) {
            away = away.max(apart);
        } else {
            vertical.push(
                (s.accel_g - Attitude::from_degrees(i, 0.0).gravity())
                    .xy()
                    .norm(),
            );
        }
    }
    // 1e-9 g: w² is 3e-10; a station mean's noise on the paper plan is 3.5e-6.
    assert!(
        away < 1e-9,
        "off vertical the two readings part by {away:e} g"
    );
    // At vertical the wobble tilts the tool by w |cos(T + ψ)| whatever a
    // sensor error of gravity makes there (the plan's 0° stations).
    assert!(!vertical.is_empty());
    assert!(
        vertical.iter().any(|v| *v > 0.5 * w),
        "at vertical: {vertical:?}"
    );
}

/// Family `family` on the real stand: the full pipeline's RMS over the
/// exact form's (fitted to the same data with the same references) at each
/// test inclination, dI and dT, and the fit's notes; `series_relevance`
/// off fits the series across inclination by least squares alone.
fn real_full_over_exact(
    family: Family,
    seed: u64,
    series_relevance: bool,
) -> (Vec<(f64, f64, f64)>, Vec<String>) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    let plan = Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap();
    let model = ErrorModel::family(family, None);
    let run = experiment::simulate_run(&plan, &model, Turntable::REAL, seed);
    let rows = experiment::fit_rows(&run.fit);
    let options = FitOptions {
        stand_accuracy: Turntable::REAL.declared_accuracy(&model),
        series_relevance,
        ..FitOptions::default()
    };
    let cal = fit(&rows, &options).unwrap();
    let reference = exact::fit(family, &rows, options.stand_accuracy).unwrap();
    let test = experiment::test_rows(&run.test);
    let ratios = common::full_over_exact(&cal, &reference, &test);
    (ratios, cal.record.statistics.notes.clone())
}

fn worst(ratios: &[(f64, f64, f64)]) -> (f64, f64) {
    ratios
        .iter()
        .map(|&(i, di, dt)| (i, di.max(dt)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
}

/// Least squares chose 2 harmonics in I for family (b) seed 58, whose
/// sensor needs 3: between the tumbles at 30° and 60° the series could not
/// follow it. The most harmonics with the evidence prior, tried against
/// that count by the same held-out criterion, take over and bring every
/// test inclination within the bound of the exact form (1.05), which the
/// series by least squares alone misses.
#[test]
fn the_most_harmonics_with_the_evidence_prior_take_over_a_count_short_of_the_sensor() {
    let (ratios, notes) = real_full_over_exact(Family::B, 58, true);
    assert!(
        notes.iter().any(
            |n| n.starts_with("tumble series: 3 harmonics with the evidence prior")
                && n.contains("taken over 2")
        ),
        "{notes:#?}"
    );
    let (at, ratio) = worst(&ratios);
    assert!(ratio <= 1.05, "{at}°: {ratio:.3} times the exact form");
    let (at, ratio) = worst(&real_full_over_exact(Family::B, 58, false).0);
    assert!(ratio > 1.05, "least squares alone: {at}° {ratio:.3}");
}

/// A band's own fit takes no weight its held-out blocks find within 4
/// standard errors (`fit::OWN_FIT_Z2`): family (a) seed 24 found a weight
/// of 0.80 at 10.008°, 3.4 standard errors out, and with any weight past 1
/// standard error taken it was 1.149 times the exact form at 19.998°; the
/// series alone keeps every test inclination within the bound.
#[test]
fn a_bands_own_fit_takes_no_weight_within_four_standard_errors() {
    let (ratios, _) = real_full_over_exact(Family::A, 24, true);
    let (at, ratio) = worst(&ratios);
    assert!(ratio <= 1.05, "{at}°: {ratio:.3} times the exact form");
}
