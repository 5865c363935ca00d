//! Seeded simulations calibrated back to their truth: each stage within its
//! bound, and the stage before it shown to fail that same bound.

use tiltcal::core::attitude::Attitude;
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

/// The fit and test rows of `seed` of `family` on the real stand.
fn real_stand_rows(
    plan: &Plan,
    family: tiltcal::sim::Family,
    seed: u64,
) -> (
    Vec<tiltcal::core::stations::FitRow>,
    Vec<tiltcal::core::stations::TestRow>,
) {
    let sim = simulate_run(
        plan,
        &ErrorModel::family(family, None),
        Turntable::REAL,
        seed,
    );
    (fit_rows(&sim.fit), test_rows(&sim.test))
}

fn without_harmonics(options: FitOptions) -> FitOptions {
    FitOptions {
        toolface_harmonics: false,
        ..options
    }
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
fn tool_face_harmonics_and_balance_remove_the_2t_that_a_linear_tumble_leaves() {
    // Strong cross-coupling (7.5 times family (a)'s): a 2T harmonic at high
    // inclination that no linear correction takes.
    let model = ErrorModel {
        cross_coupling_ug_per_g2: 150.0,
        ..ErrorModel::default()
    };
    let plan = plan();
    let high = |i: f64| i > 25.0;
    let (mut full, mut without) = (Evaluation::default(), Evaluation::default());
    for seed in 0..2 {
        let sim = simulate_run(&plan, &model, Turntable::Ideal, seed);
        let rows = fit_rows(&sim.fit);
        let cal = fit(&rows, &FitOptions::default()).unwrap();
        let tumble = cal.record.tumble.as_ref().expect("a tumble series");
        assert!(tumble.periodic.is_some(), "seed {seed}: harmonics kept");
        full.merge(&evaluate(&cal, None, &test_rows(&sim.test)));
        // Fitted without tool-face harmonics: the linear tumble alone.
        let linear = fit(&rows, &without_harmonics(FitOptions::default())).unwrap();
        without.merge(&evaluate(&linear, None, &test_rows(&sim.test)));
    }
    let linear = worst(&without, Method::Stage(Stage::Tumble), high);
    let tumble = worst(&full, Method::Stage(Stage::Tumble), high);
    let balance = worst(&full, Method::Balance(BalanceVariant::AllStations), high);
    eprintln!("linear tumble {linear:?} with harmonics {tumble:?} balance {balance:?}");
    assert!(linear.0.max(linear.1) > 1.5, "linear tumble {linear:?}");
    // Fitted jointly with the bands' corrections, and the bands and the
    // series fitted again without them, the harmonics take the 2T whole
    // (fitted after the bands instead: 1.60/2.23, and 1.125/1.071 after
    // the cells; README: tool-face harmonics).
    assert!(
        tumble.0 < 1.1 && tumble.1 < 1.1,
        "harmonics {tumble:?} against {linear:?}"
    );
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

#[test]
fn tool_face_harmonics_hold_on_a_real_stand_where_its_errors_bend_the_band_fits() {
    // Family (c)'s 2T and 3T terms (up to 10 µg at any tilt) on a real
    // stand with independent positioning errors (no shared errors: those
    // are the exact-form reference's to judge). Near vertical the stand's
    // error is radial, five times the noise of a station mean, and the
    // band fits take part of x cos 2T + y sin 2T into their biases;
    // harmonics fitted after them kept a third of it (dI 1.12-1.23 times
    // the floor on 8 seeds, README), fitted jointly with the bands' corrections
    // 1.02-1.06 (since 2026-12-18 they are fitted with the series instead).
    let plan = plan();
    let model = ErrorModel {
        independent_stand: true,
        ..ErrorModel::family(tiltcal::sim::Family::C, None)
    };
    let (mut full, mut without) = (Evaluation::default(), Evaluation::default());
    for seed in 0..3 {
        let run = simulate_run(&plan, &model, Turntable::REAL, seed);
        let (fit_set, test_set) = (run.fit, run.test);
        let options = FitOptions {
            stand_accuracy: Turntable::REAL.accuracy(),
            ..FitOptions::default()
        };
        let rows = fit_rows(&fit_set);
        let cal = fit(&rows, &options).unwrap();
        full.merge(&evaluate(&cal, None, &test_rows(&test_set)));
        let linear = fit(&rows, &without_harmonics(options)).unwrap();
        without.merge(&evaluate(&linear, None, &test_rows(&test_set)));
    }
    let near_vertical = |i: f64| i < 11.0;
    let full = worst(
        &full,
        Method::Balance(BalanceVariant::AllStations),
        near_vertical,
    );
    let linear = worst(&without, Method::Stage(Stage::Tumble), near_vertical);
    eprintln!("with harmonics {full:?}, without {linear:?}");
    assert!(full.0 < 1.08 && full.1 < 1.08, "with harmonics {full:?}");
    assert!(linear.0 > 1.08, "without harmonics {linear:?}");
}

/// Families (a) and (b) have no tool-face harmonics near vertical: their 2T
/// is cross-coupling, `K sin² I sin 2T / 2`. A free series in I, fitted to a
/// real stand's references, carries their noise into a 2T near vertical;
/// the vanishing envelope (the nT series times sinⁿ I) has none there, and
/// held-out blocks choose it. Seeds where the free envelope alone misses
/// (measured: dI below 11° 1.009, 1.005 and 1.009 with the choice, 1.044,
/// 1.070 and 1.062 free; 11 of 80 seeds of (a) and (b) show it so).
#[test]
fn near_vertical_a_smooth_sensor_gets_harmonics_that_vanish_at_vertical() {
    use tiltcal::core::periodic::Envelope;
    let plan = plan();
    let below_11 = |i: f64| i < 11.0;
    for (family, seed) in [
        (tiltcal::sim::Family::A, 17),
        (tiltcal::sim::Family::A, 39),
        (tiltcal::sim::Family::B, 19),
    ] {
        let (rows, test) = real_stand_rows(&plan, family, seed);
        let cal = fit(&rows, &FitOptions::default()).unwrap();
        let chosen = cal.record.tumble.as_ref().and_then(|t| t.periodic.as_ref());
        assert_eq!(chosen.map(|p| p.envelope), Some(Envelope::Vanishing));
        let free_only = FitOptions {
            toolface_envelope: Some(Envelope::Free),
            ..FitOptions::default()
        };
        let free = fit(&rows, &free_only).unwrap();
        let full = Method::Stage(Stage::Balance);
        let (with, _) = worst(&evaluate(&cal, None, &test), full, below_11);
        let (without, _) = worst(&evaluate(&free, None, &test), full, below_11);
        assert!(
            with < 1.03,
            "{family:?} seed {seed}: dI {with:.3} below 11°"
        );
        assert!(
            without > 1.03,
            "{family:?} seed {seed}: free envelope {without:.3}"
        );
    }
}

/// RMS over the test rows at `inclination_deg` of the full pipeline's error
/// less the exact sensor's (the floor's) on the same sample, `along` each
/// pair: what the calibration adds to the noise, radians.
fn added_error(
    cal: &tiltcal::core::calibration::Calibration,
    test: &[tiltcal::core::stations::TestRow],
    inclination_deg: f64,
    along: impl Fn(&Attitude, &Attitude) -> f64,
) -> f64 {
    let added: Vec<f64> = test
        .iter()
        .filter(|r| (r.reference.inclination.to_degrees() - inclination_deg).abs() < 1e-3)
        .map(|r| {
            let got = cal.correct(&r.accel_g, Stage::Balance).attitude;
            along(&got, &r.floor.expect("simulated"))
        })
        .collect();
    (added.iter().map(|e| e * e).sum::<f64>() / added.len() as f64).sqrt()
}

/// `added_error` in dI.
fn added_inclination_error(
    cal: &tiltcal::core::calibration::Calibration,
    test: &[tiltcal::core::stations::TestRow],
    inclination_deg: f64,
) -> f64 {
    added_error(cal, test, inclination_deg, |got, floor| {
        got.inclination - floor.inclination
    })
}

/// `added_error` in tool face, times sin I (radians of arc).
fn added_toolface_error(
    cal: &tiltcal::core::calibration::Calibration,
    test: &[tiltcal::core::stations::TestRow],
    inclination_deg: f64,
) -> f64 {
    use std::f64::consts::{PI, TAU};
    added_error(cal, test, inclination_deg, |got, floor| {
        let d = (got.toolface - floor.toolface + PI).rem_euclid(TAU) - PI;
        d * floor.inclination.sin()
    })
}

/// Families (a) and (b) put their 2T and 3T on the transverse axes (`K a_x
/// a_y`, `a_x³`), none on the tool axis (the fit holds z at zero, and says
/// so). Fitted on z as well, the
/// harmonics take the references' inclination error there for a 2T: 1.6-
/// 3.2 µrad of dI at 59.994° on these seeds of (a), real stand, 1.8-2.7
/// times what the fit adds where it leaves the tool axis out when held-out
/// blocks say so (over seeds 0-39 the choice adds at most what forcing z
/// adds on 36, median 0.81 of it). Family (c)'s
/// rotating part has them on z too, and keeps them.
#[test]
fn tool_face_harmonics_stay_off_the_tool_axis_where_held_out_blocks_say_so() {
    let plan = plan();
    let model = ErrorModel::family(tiltcal::sim::Family::A, None);
    for seed in [2, 7, 39] {
        let sim = simulate_run(&plan, &model, Turntable::REAL, seed);
        let rows = fit_rows(&sim.fit);
        let test = test_rows(&sim.test);
        let cal = fit(&rows, &FitOptions::default()).unwrap();
        let every_axis = FitOptions {
            toolface_axial: Some(true),
            ..FitOptions::default()
        };
        let on_z = fit(&rows, &every_axis).unwrap();
        let periodic = cal.record.tumble.as_ref().and_then(|t| t.periodic.as_ref());
        let periodic = periodic.expect("harmonics kept");
        assert!(!periodic.tool_axis, "seed {seed}");
        let (chosen, forced) = (
            added_inclination_error(&cal, &test, 59.994) * 1e6,
            added_inclination_error(&on_z, &test, 59.994) * 1e6,
        );
        // Measured: 0.59, 1.21 and 1.71 µrad chosen, 0.37-0.55 of forced.
        assert!(chosen < 2.3, "seed {seed}: {chosen:.2} µrad chosen");
        assert!(
            chosen < 0.7 * forced,
            "seed {seed}: {chosen:.2} µrad chosen, {forced:.2} on every axis"
        );
    }
    let c = ErrorModel::family(tiltcal::sim::Family::C, None);
    let sim = simulate_run(&plan, &c, Turntable::Ideal, 1);
    let cal = fit(&fit_rows(&sim.fit), &FitOptions::default()).unwrap();
    let periodic = cal.record.tumble.as_ref().and_then(|t| t.periodic.as_ref());
    let z = &periodic.expect("harmonics kept").coefficients[8..];
    assert!(
        z.iter().flatten().any(|c| c.abs() > 1e-6),
        "family (c) keeps its tool-axis harmonics: {z:?}"
    );
}

/// On these seeds of (a), real stand, no harmonics score better on the
/// held-out blocks than any candidate, the second-order prior included,
/// but not by 2 standard errors: the prior is kept, and the tool face at
/// 59.994° carries 0.49-0.64 times what the fit without harmonics adds
/// (README, the second-order prior).
#[test]
fn the_second_order_prior_stands_where_the_blocks_cannot_tell() {
    let plan = plan();
    let model = ErrorModel::family(tiltcal::sim::Family::A, None);
    for seed in [3, 15, 16] {
        let sim = simulate_run(&plan, &model, Turntable::REAL, seed);
        let rows = fit_rows(&sim.fit);
        let test = test_rows(&sim.test);
        let cal = fit(&rows, &FitOptions::default()).unwrap();
        let notes = &cal.record.statistics.notes;
        assert!(
            notes
                .iter()
                .any(|n| n.contains("second-order prior") && n.contains("is kept")),
            "seed {seed}: {notes:?}"
        );
        let none = fit(&rows, &without_harmonics(FitOptions::default())).unwrap();
        let (with, without) = (
            added_toolface_error(&cal, &test, 59.994),
            added_toolface_error(&none, &test, 59.994),
        );
        assert!(
            with < 0.7 * without,
            "seed {seed}: {:.2} µrad with the prior, {:.2} without harmonics",
            with * 1e6,
            without * 1e6
        );
    }
}

/// Worst ratio of the full pipeline's RMS error to the exact-form
/// reference's over inclinations, dI and dT.
fn worst_over_exact(
    cal: &tiltcal::core::calibration::Calibration,
    family: tiltcal::sim::Family,
    rows: &[tiltcal::core::stations::FitRow],
    test: &[tiltcal::core::stations::TestRow],
) -> f64 {
    let mut ev = evaluate(cal, None, test);
    let exact = tiltcal::sim::exact::fit(family, rows, cal.stand_accuracy()).unwrap();
    tiltcal::app::offline::score_exact(&exact, test, &mut ev);
    let mut w: f64 = 0.0;
    for i in ev.inclinations_deg() {
        let (Some(c), Some(e)) = (
            ev.get(i, Method::Stage(Stage::Balance)),
            ev.get(i, Method::Exact),
        ) else {
            continue;
        };
        w = w
            .max(c.inclination.rms() / e.inclination.rms())
            .max(c.toolface.rms() / e.toolface.rms());
    }
    w
}

/// The series across inclination with a prior on each harmonic term set by
/// the stations' evidence (`StationSeries::relevance`): on these seeds, real
/// stand, within 1.05 times the exact-form reference at every test
/// inclination; the same series by least squares alone misses that bound
/// (measured: (b) 16 1.107 → 1.019, (b) 23 1.102 → 1.035, (a) 19 1.074 →
/// 1.017; 19 of 80 seeds of (a) and (b), 0-39 each, show it so).
#[test]
fn the_series_evidence_prior_brings_the_pipeline_within_the_exact_bound() {
    use tiltcal::sim::Family;
    within_exact_where_the_alternative_misses(
        &[(Family::B, 16), (Family::B, 23), (Family::A, 19)],
        |n| n.contains("the stations' evidence keeps"),
        &FitOptions {
            series_relevance: false,
            ..FitOptions::default()
        },
        "without the prior",
    );
}

/// On each of `seeds` (real stand), the fit with the defaults has a note
/// that is `note` and is within 1.05 times the exact-form reference at
/// every test inclination, and the fit with `alternative` misses that bound.
fn within_exact_where_the_alternative_misses(
    seeds: &[(tiltcal::sim::Family, u64)],
    note: impl Fn(&str) -> bool,
    alternative: &FitOptions,
    what: &str,
) {
    let plan = plan();
    for &(family, seed) in seeds {
        let (rows, test) = real_stand_rows(&plan, family, seed);
        let with = fit(&rows, &FitOptions::default()).unwrap();
        let without = fit(&rows, alternative).unwrap();
        let notes = &with.record.statistics.notes;
        assert!(
            notes.iter().any(|n| note(n)),
            "{family:?} seed {seed}: {notes:?}"
        );
        let (with, without) = (
            worst_over_exact(&with, family, &rows, &test),
            worst_over_exact(&without, family, &rows, &test),
        );
        assert!(with <= 1.05, "{family:?} seed {seed}: {with:.3} over exact");
        assert!(
            without > 1.05,
            "{family:?} seed {seed}: {without:.3} over exact {what}"
        );
    }
}

/// The tool-face harmonics are fitted jointly with the series across
/// inclination (`periodic::PeriodicSums`), at every station the series
/// takes, rotations included. With each band's nine numbers free instead,
/// the bands traded their bias and tool-axis tilt for the harmonics' 1T in
/// |g|, band by band, and left a 1T in dI: on (a) seeds 0 and 28 and (b)
/// 18, real stand, the worst over the exact form was 1.075, 1.077 and
/// 1.085 (at 59.994°), and 1.040, 1.013 and 1.047 fitted jointly. On these
/// seeds it is 1.017, 1.010 and 1.015, and without harmonics 1.161, 1.137
/// and 1.176 (measured, the series' count as `fit::most_harmonics` takes
/// it; 55 of 80 seeds of (a) and (b), 0-39 each, show it so).
#[test]
fn harmonics_fitted_with_the_series_come_within_the_exact_bound() {
    use tiltcal::sim::Family;
    within_exact_where_the_alternative_misses(
        &[(Family::A, 8), (Family::A, 24), (Family::B, 9)],
        |n| n.starts_with("tool-face harmonics fitted jointly with the series"),
        &without_harmonics(FitOptions::default()),
        "without harmonics",
    );
}

/// A stand declared ten times worse than it is (0.01° on the simulated
/// 0.001°) weights the references as noise, and the evidence would shrink
/// series terms the stations hold: in a hostile pass, unchecked, (b) seed
/// 6 went to 1.70 times the floor in dI at 19.998° against 1.02 by least
/// squares. The prior is scored on held-out tool-face blocks (estimated
/// again without each) and refused there: the series is least squares',
/// and the pipeline stays near the floor up to 30° (measured 1.001-1.042).
#[test]
fn the_evidence_prior_gives_way_where_its_held_out_blocks_score_worse() {
    use tiltcal::core::stations::StandAccuracy;
    let plan = plan();
    let (rows, test) = real_stand_rows(&plan, tiltcal::sim::Family::B, 6);
    let pessimistic = FitOptions {
        stand_accuracy: StandAccuracy::from_degrees([0.01, 0.01]),
        ..FitOptions::default()
    };
    let cal = fit(&rows, &pessimistic).unwrap();
    let notes = &cal.record.statistics.notes;
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("tumble series by least squares: the evidence prior")),
        "{notes:?}"
    );
    let least_squares = fit(
        &rows,
        &FitOptions {
            series_relevance: false,
            ..pessimistic
        },
    )
    .unwrap();
    assert_eq!(
        cal.record.tumble.as_ref().map(|t| &t.coefficients),
        least_squares
            .record
            .tumble
            .as_ref()
            .map(|t| &t.coefficients)
    );
    let ev = evaluate(&cal, None, &test);
    let (di, dt) = worst(&ev, Method::Stage(Stage::Balance), |i| i < 31.0);
    assert!(di < 1.06 && dt < 1.06, "dI {di:.3} dT {dt:.3} up to 30°");
}
