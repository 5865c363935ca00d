//! The stand's shared errors, fitted where declared (`core::stand_errors`):
//! recovered from stations whose sensor has tool-face terms of the shapes a
//! sensor has, not invented where the stand has none, and, on family (c)'s
//! stand, what brings the calibration near vertical back to the floor.

mod common;

use nalgebra::{Matrix3, Vector3};
use tiltcal::core::attitude::Attitude;
use tiltcal::core::calibration::Stage;
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::core::stand_errors::{self, SharedPrior, SharedStation};
use tiltcal::core::stations::{self, StandAccuracy};
use tiltcal::eval::evaluate::{Evaluation, Method};
use tiltcal::io::plan::Plan;
use tiltcal::sim::rng::Rng;
use tiltcal::sim::{CorrelatedStand, ErrorModel, Family, Turntable, exact, experiment};

fn paper_plan() -> Plan {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Fit options with family (c)'s shared stand errors declared, as
/// `benchmark` declares them.
fn declared_options() -> FitOptions {
    FitOptions {
        stand_accuracy: Turntable::REAL.declared_accuracy(&ErrorModel::family(Family::C, None)),
        ..FitOptions::default()
    }
}

/// Family (c) on the real stand, paper plan, one seed.
fn family_c_run(seed: u64) -> experiment::SimulatedRun {
    let model = ErrorModel::family(Family::C, None);
    experiment::simulate_run(&paper_plan(), &model, Turntable::REAL, seed)
}

/// A sensor's tool-face terms of both shapes the fit allows: a 2T and a
/// 3T of constant size (a rotating part) and a 2T times sin² I (cross-
/// coupling), different on each axis, 5-10 µg; and a linear error.
fn sensor_error(g: &Vector3<f64>) -> Vector3<f64> {
    let radial = g.x.hypot(g.y);
    let periodic = if radial < 1e-3 {
        Vector3::zeros()
    } else {
        let (c, s) = (g.x / radial, g.y / radial);
        let (c2, s2) = (c * c - s * s, 2.0 * s * c);
        let (c3, s3) = (c2 * c - s2 * s, s2 * c + c2 * s);
        let sin_sq = radial * radial;
        Vector3::new(
            8e-6 * c2 - 5e-6 * s3 + 10e-6 * sin_sq * s2,
            -6e-6 * s2 + 4e-6 * c3 - 7e-6 * sin_sq * c2,
            5e-6 * c2 + 3e-6 * sin_sq * s2,
        )
    };
    let linear = Matrix3::new(
        2e-4, 1e-4, -3e-4, //
        -2e-4, -1e-4, 2e-4, //
        1e-4, 3e-4, 1e-4,
    );
    periodic + linear * g + Vector3::new(2e-3, -1e-3, 3e-3)
}

struct Synthetic {
    references: Vec<Attitude>,
    corrected: Vec<Vector3<f64>>,
    whiten: Vec<Matrix3<f64>>,
    /// The drawn offsets, by commanded inclination.
    offsets: std::collections::BTreeMap<i64, f64>,
}

/// The paper plan's fit stations read by `sensor_error`'s sensor on a stand
/// with the given shared errors and the real stand's positioning error,
/// each station a mean of 8 samples of 10 µg noise.
fn synthetic(wobble: [f64; 2], offset_half_width: f64, seed: u64) -> (Synthetic, StandAccuracy) {
    let mut rng = Rng::new(seed);
    let stand = Turntable::REAL.accuracy();
    let noise = 1e-5 / 8f64.sqrt();
    let mut out = Synthetic {
        references: Vec::new(),
        corrected: Vec::new(),
        whiten: Vec::new(),
        offsets: Default::default(),
    };
    for reference in paper_plan().fit_stations() {
        let key = stations::angle_key(reference.inclination);
        let offset = *out
            .offsets
            .entry(key)
            .or_insert_with(|| rng.symmetric(offset_half_width));
        let (s, c) = reference.toolface.sin_cos();
        let tilt = offset + wobble[0] * c - wobble[1] * s + stand.inclination * rng.normal();
        let true_gravity = Attitude {
            inclination: reference.inclination + tilt,
            toolface: reference.toolface + stand.toolface * rng.normal(),
        }
        .gravity();
        let read = true_gravity
            + Vector3::from_fn(|_, _| noise * rng.normal())
            + sensor_error(&true_gravity);
        // What the correction must undo is the sensor's error: EF+PF's
        // output stands in as the reading itself.
        out.corrected.push(read);
        out.whiten
            .push(stations::whitening(&(stand.covariance(&reference, 8, 1e-5))).unwrap());
        out.references.push(reference);
    }
    (out, stand)
}

fn shared_stations(s: &Synthetic) -> impl Iterator<Item = SharedStation<'_>> {
    (0..s.references.len()).map(|i| SharedStation {
        reference: &s.references[i],
        corrected: &s.corrected[i],
        whiten: &s.whiten[i],
    })
}

fn fitted(s: &Synthetic, prior: SharedPrior) -> stand_errors::SharedFit {
    stand_errors::fit(shared_stations(s), prior).expect("fitted")
}

/// RMS of the fitted offsets less the drawn ones, rad, over the tumbles
/// (the commanded inclinations of 20 stations or more; a rotation's few
/// stations hold their offset hardly better than the declared spread).
fn tumble_offset_error(s: &Synthetic, f: &stand_errors::SharedFit) -> f64 {
    let mut stations = std::collections::BTreeMap::<i64, usize>::new();
    for r in &s.references {
        *stations
            .entry(stations::angle_key(r.inclination))
            .or_default() += 1;
    }
    let tumbles: Vec<i64> = stations
        .into_iter()
        .filter(|&(_, n)| n >= 20)
        .map(|(key, _)| key)
        .collect();
    let squares: f64 = tumbles
        .iter()
        .map(|key| (f.offsets[key].0 - s.offsets[key]).powi(2))
        .sum();
    (squares / tumbles.len() as f64).sqrt()
}

fn prior() -> SharedPrior {
    let (offset, wobble) = CorrelatedStand::spread();
    SharedPrior { offset, wobble }
}

#[test]
fn a_wobble_and_offsets_are_recovered_beside_a_sensors_own_tool_face_terms() {
    let w = CorrelatedStand::MAX_WOBBLE_DEG.to_radians();
    let truth = [0.8 * w, -0.5 * w];
    for seed in 1..=3 {
        let (s, _) = synthetic(
            truth,
            CorrelatedStand::TUMBLE_OFFSET_HALF_WIDTH_DEG.to_radians(),
            seed,
        );
        let f = fitted(&s, prior());
        for (k, (fitted, truth)) in f.wobble.iter().zip(truth).enumerate() {
            let off = (fitted - truth) / f.wobble_sigma;
            assert!(
                off.abs() < 3.0,
                "seed {seed}: component {k} off by {off:.2}σ: {f:?}"
            );
        }
        // Far better than the declared spread: the plan holds the wobble.
        assert!(f.wobble_sigma < 0.5 * prior().wobble, "{}", f.wobble_sigma);
    }
}

#[test]
fn a_sensors_tool_face_terms_are_not_read_as_a_wobble_where_the_stand_has_none() {
    for seed in 4..=6 {
        let (s, _) = synthetic([0.0; 2], 0.0, seed);
        let f = fitted(&s, prior());
        for k in 0..2 {
            let off = f.wobble[k] / f.wobble_sigma;
            assert!(
                off.abs() < 3.0,
                "seed {seed}: component {k} at {off:.2}σ: {f:?}"
            );
        }
        for (key, (offset, sigma)) in &f.offsets {
            assert!(
                (offset / sigma).abs() < 4.0,
                "seed {seed}, offset {key}: {offset:e} ± {sigma:e}"
            );
        }
    }
}

/// The sensor's series in I take as many harmonics as the stations need
/// (the fewest the most do not beat by more than chance, without the
/// offsets): a sensor that does not drift with inclination needs fewer
/// than the most, and the fewer the series has, the more of a smooth run
/// of offsets is told from the sensor, so they come out nearer the drawn
/// ones than with the most (summed over the seeds 1.73e-5 rad against
/// 1.92e-5; by least squares beside the offsets, before the series took
/// the evidence prior, which prunes much of what the most have in excess,
/// 2.02e-5 against 2.60e-5). A sensor whose error drifts in the third
/// harmonic of I (15 µg, which BIC took for chance: hostile pass, where at
/// 40 µg the offsets then took the drift, 1.3-1.4 times the floor) keeps
/// the most, also under a loose declaration of the offsets (0.1°).
#[test]
fn the_sensors_series_takes_the_harmonics_its_stations_need() {
    let half_width = CorrelatedStand::TUMBLE_OFFSET_HALF_WIDTH_DEG.to_radians();
    let (mut chosen, mut most) = (0.0, 0.0);
    for seed in 11..=18 {
        let (s, _) = synthetic([0.0; 2], half_width, seed);
        let f = fitted(&s, prior());
        assert!(f.harmonics < 3, "seed {seed}: {} harmonics", f.harmonics);
        let at_most = stand_errors::fit_with_harmonics(shared_stations(&s), prior(), 3).unwrap();
        chosen += tumble_offset_error(&s, &f);
        most += tumble_offset_error(&s, &at_most);
    }
    eprintln!(
        "tumbles' offsets off by {chosen:e} with the harmonics chosen, {most:e} with the most"
    );
    assert!(
        chosen < 0.95 * most,
        "tumbles' offsets off by {chosen:e} with the harmonics chosen, {most:e} with the most"
    );
    let loose = SharedPrior {
        offset: 0.1f64.to_radians(),
        ..prior()
    };
    for seed in 15..=16 {
        let (mut s, _) = synthetic([0.0; 2], half_width, seed);
        for (g, r) in s.corrected.iter_mut().zip(&s.references) {
            let i = r.inclination;
            *g += Vector3::new(15e-6 * (3.0 * i).cos(), 0.0, 15e-6 * (3.0 * i).sin());
        }
        for p in [prior(), loose] {
            assert_eq!(fitted(&s, p).harmonics, 3, "seed {seed}, {p:?}");
        }
        // A stand declared twice as bad as it is: the stations scatter a
        // quarter of their declared variance, and the test, in units of
        // that scatter, still sees the drift (hostile pass: unscaled, its
        // excess fell from 127 to 49 at 0.003° declared of 0.001°).
        for w in &mut s.whiten {
            *w *= 0.5;
        }
        let f = fitted(&s, prior());
        assert!(f.whitened_rms < 0.6, "{}", f.whitened_rms);
        assert_eq!(
            f.harmonics, 3,
            "seed {seed}, the stand declared twice as bad"
        );
    }
}

#[test]
fn nothing_declared_nothing_fitted() {
    let (s, _) = synthetic([1e-5, 0.0], 0.0, 7);
    let stations = shared_stations(&s);
    let none = SharedPrior {
        offset: 0.0,
        wobble: 0.0,
    };
    assert!(stand_errors::fit(stations, none).is_none());
    let nan = SharedPrior {
        offset: f64::NAN,
        wobble: 1e-5,
    };
    assert!(stand_errors::fit(shared_stations(&s), nan).is_none());
}

/// dI over the floor, full pipeline, at each test inclination.
fn full_over_floor(
    cal: &tiltcal::core::calibration::Calibration,
    run: &experiment::SimulatedRun,
) -> Vec<(f64, f64)> {
    let mut ev = Evaluation::default();
    for row in experiment::test_rows(&run.test) {
        let incl = row.reference.inclination.to_degrees();
        let c = cal.correct(&row.accel_g, Stage::Balance);
        ev.add(incl, Method::Stage(Stage::Balance), c.attitude, row.truth);
        ev.add(incl, Method::Floor, row.floor.unwrap(), row.truth);
    }
    ev.inclinations_deg()
        .into_iter()
        .map(|i| {
            let full = ev.get(i, Method::Stage(Stage::Balance)).unwrap();
            let floor = ev.get(i, Method::Floor).unwrap();
            (i, full.inclination.rms() / floor.inclination.rms())
        })
        .collect()
}

/// Family (c)'s stand on seed 4 (wobble 0.0009°): declared, its shared
/// errors are fitted and the inclination near vertical comes within 1.1 of
/// the floor; taken as read (declared or not, the fit before this), the
/// same data miss that by far at every test inclination up to 10°.
#[test]
fn family_c_near_vertical_reaches_the_floor_once_the_stands_shared_errors_are_fitted() {
    let run = family_c_run(4);
    let rows = experiment::fit_rows(&run.fit);
    let declared = declared_options();
    let read_as_is = FitOptions {
        stand_accuracy: Turntable::REAL.accuracy(),
        ..FitOptions::default()
    };
    let with = full_over_floor(&fit(&rows, &declared).unwrap(), &run);
    let without = full_over_floor(&fit(&rows, &read_as_is).unwrap(), &run);
    for ((i, w), (_, wo)) in with.iter().zip(&without) {
        eprintln!("{i:7.3}°: dI over the floor {w:.3} fitted, {wo:.3} as read");
        if *i <= 10.5 {
            assert!(*w <= 1.1, "{i}°: {w:.3} with the shared errors fitted");
            assert!(*wo > 1.3, "{i}°: {wo:.3} as read");
        }
    }
}

/// A file's fitted shared errors load only as the fit writes them: of
/// format 8, where the stand declares them, none fitted that was not
/// declared, and none left wider than declared. Each refusal names its key.
#[test]
fn a_file_holds_fitted_shared_errors_only_as_declared() {
    use tiltcal::core::calibration::Calibration;
    let run = family_c_run(1);
    let options = declared_options();
    let cal = fit(&experiment::fit_rows(&run.fit), &options).unwrap();
    let good = cal.record.clone();
    let fitted = good
        .shared_errors_fitted
        .clone()
        .expect("declared, so fitted");
    assert_eq!(good.format_version, 8);
    assert!(!fitted.offsets.is_empty() && fitted.wobble_sigma_deg > 0.0);
    assert!(Calibration::from_record(good.clone()).is_ok());
    let refused = |edit: &dyn Fn(&mut tiltcal::core::record::CalibrationRecord), key: &str| {
        let mut r = good.clone();
        edit(&mut r);
        let err = Calibration::from_record(r)
            .err()
            .unwrap_or_else(|| panic!("{key}: accepted"));
        assert!(
            err.key.starts_with(key),
            "{key}: refused as {} ({})",
            err.key,
            err.reason
        );
    };
    refused(&|r| r.format_version = 7, "shared_errors_fitted");
    refused(
        &|r| r.stand_accuracy_deg.as_mut().unwrap().truncate(2),
        "shared_errors_fitted",
    );
    refused(
        &|r| r.stand_accuracy_deg.as_mut().unwrap()[2] = 0.0,
        "shared_errors_fitted.offsets",
    );
    refused(
        &|r| r.stand_accuracy_deg.as_mut().unwrap()[3] = 0.0,
        "shared_errors_fitted.wobble_deg",
    );
    refused(
        &|r| r.shared_errors_fitted.as_mut().unwrap().wobble_sigma_deg = 1.0,
        "shared_errors_fitted.wobble_sigma_deg",
    );
    refused(
        &|r| r.shared_errors_fitted.as_mut().unwrap().offsets[1].sigma_deg = 0.1,
        "shared_errors_fitted.offsets[1].sigma_deg",
    );
    refused(
        &|r| r.shared_errors_fitted.as_mut().unwrap().offsets[0].offset_deg = f64::NAN,
        "shared_errors_fitted",
    );
    refused(
        &|r| {
            let o = &mut r.shared_errors_fitted.as_mut().unwrap().offsets;
            o.swap(0, 1);
        },
        "shared_errors_fitted.offsets[1].inclination_deg",
    );
}

/// A loose declaration costs little where the stand has no shared errors:
/// of the offsets only what no smooth change of the sensor makes is fitted
/// (hostile pass: 0.1° declared took a sensor's smooth error into the
/// references, 128 times the floor; 0.5° and more failed the fit's own
/// file check). What it costs is the estimate's own error: a wobble
/// declared where there is none is fitted to within its 1σ after the fit
/// (about 0.00015° on the paper plan), up to 9% here at 45°.
#[test]
fn a_loose_declaration_of_shared_errors_does_not_take_in_the_sensors_error() {
    let plan = paper_plan();
    let run = experiment::simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, 1);
    let rows = experiment::fit_rows(&run.fit);
    let with = |shared: [f64; 2]| {
        let options = FitOptions {
            stand_accuracy: Turntable::REAL.accuracy().with_shared_degrees(shared),
            ..FitOptions::default()
        };
        full_over_floor(&fit(&rows, &options).unwrap(), &run)
    };
    let read_as_is = full_over_floor(&fit(&rows, &FitOptions::default()).unwrap(), &run);
    for shared in [[0.1, 0.0], [1.0, 1.0]] {
        for ((i, w), (_, plain)) in with(shared).iter().zip(&read_as_is) {
            assert!(
                *w <= 1.15 * plain,
                "declared {shared:?}, {i}°: {w:.3} against {plain:.3} undeclared"
            );
        }
    }
}

/// A sensor whose drift with inclination the fit's series cannot follow
/// (a fifth harmonic in I, 30 µg) would put it into the shared errors:
/// the stations then do not fit the model, and the fit says so and takes
/// the references as read.
#[test]
fn shared_errors_are_not_used_where_the_stations_do_not_fit_their_model() {
    let plan = paper_plan();
    let run = experiment::simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, 2);
    let declared = declared_options();
    let rows = experiment::fit_rows(&run.fit);
    let fitted = fit(&rows, &declared).unwrap();
    assert!(
        fitted.record.shared_errors_fitted.is_some(),
        "a fitting sensor"
    );
    let drifting: Vec<_> = rows
        .iter()
        .map(|r| {
            let mut r = *r;
            let i = r.reference.inclination;
            r.accel_g += Vector3::new(30e-6 * (5.0 * i).cos(), -30e-6 * (5.0 * i).sin(), 0.0);
            r
        })
        .collect();
    let cal = fit(&drifting, &declared).unwrap();
    assert!(cal.record.shared_errors_fitted.is_none());
    let notes = cal.record.statistics.notes.join("\n");
    assert!(notes.contains("shared errors not used"), "{notes}");
}

/// The line that reports the shared errors says what was not fitted
/// rather than printing it as found (hostile pass: a wobble of 0° "at
/// phase 0.0°" where none was declared; offsets "largest 0.000000°" where
/// a plan of five commanded inclinations let none be told from the sensor).
#[test]
fn the_shared_errors_line_says_what_was_not_fitted() {
    use tiltcal::core::record::{OffsetRecord, SharedErrorsRecord};
    let offset = |offset_deg: f64| OffsetRecord {
        inclination_deg: 10.0,
        offset_deg,
        sigma_deg: 0.000289,
    };
    let record = |wobble_sigma_deg: f64, offsets: Vec<OffsetRecord>| SharedErrorsRecord {
        stations: 100,
        wobble_deg: [0.0, 0.0],
        wobble_sigma_deg,
        offsets,
    };
    let no_wobble = record(0.0, vec![offset(0.0002)]).summary();
    assert!(no_wobble.contains("no wobble fitted"), "{no_wobble}");
    assert!(no_wobble.contains("largest 0.000200°"), "{no_wobble}");
    let none_told = record(0.0001, vec![offset(0.0), offset(0.0)]).summary();
    assert!(none_told.contains("at phase"), "{none_told}");
    assert!(
        none_told.contains("2 offsets, none told from the sensor"),
        "{none_told}"
    );
    let no_offsets = record(0.0001, vec![]).summary();
    assert!(no_offsets.contains("no offsets fitted"), "{no_offsets}");
}

/// The fit's note on the shared errors says what was declared as declared:
/// with the wobble alone declared, no offset was left out of the choice
/// of harmonics, and the offsets' spread reads 0°, not 0.000000°.
#[test]
fn the_fits_note_on_a_wobble_alone_says_so() {
    let run = family_c_run(1);
    let options = FitOptions {
        stand_accuracy: Turntable::REAL
            .accuracy()
            .with_shared_degrees([0.0, 0.000408248]),
        ..FitOptions::default()
    };
    let cal = fit(&experiment::fit_rows(&run.fit), &options).unwrap();
    let notes = cal.record.statistics.notes.join("\n");
    let note = notes
        .lines()
        .find(|l| l.contains("stand's shared errors fitted"))
        .unwrap_or_else(|| panic!("no shared-errors note: {notes}"));
    assert!(note.contains("no offsets fitted"), "{note}");
    assert!(!note.contains("without the offsets"), "{note}");
    assert!(
        note.contains("declared 1σ 0° an offset, 0.000408248°"),
        "{note}"
    );
}

/// Family (c) on the real stand, its shared errors declared: the full
/// pipeline's RMS over the exact form's (fitted to the same data), dI and
/// dT, at each test inclination; and the fit's notes.
fn full_over_exact(seed: u64) -> (Vec<(f64, f64, f64)>, Vec<String>) {
    let run = family_c_run(seed);
    let rows = experiment::fit_rows(&run.fit);
    let options = declared_options();
    let cal = fit(&rows, &options).unwrap();
    let reference = exact::fit(Family::C, &rows, options.stand_accuracy).unwrap();
    let test = experiment::test_rows(&run.test);
    let ratios = common::full_over_exact(&cal, &reference, &test);
    (ratios, cal.record.statistics.notes.clone())
}

/// Where the stand's tilt offsets are fitted, what is left of a band's
/// offset is common to all of its stations and so to each of its held-out
/// blocks, which would score the band's own fit taking it as if it were
/// the sensor's: the bands take the series across inclination, which
/// cannot take it. Family (c) seed 25: with the band's own fit the
/// inclination at 59.994° was 1.19 times the exact form.
#[test]
fn with_the_stands_offsets_fitted_the_bands_take_the_series() {
    let (ratios, notes) = full_over_exact(25);
    assert!(
        notes.iter().any(|n| n.starts_with("bands take the series")),
        "{notes:#?}"
    );
    for (i, di, _) in ratios {
        assert!(di <= 1.1, "{i}°: dI {di:.3} times the exact form");
    }
}

/// The sensor's series beside the shared errors under the evidence prior
/// of the stations: the harmonic terms it does not need no longer take a
/// share of the stand's errors. Family (c) seed 28 comes within the
/// bound of the exact form (1.05) at every inclination, where by least
/// squares it missed it at 10.008° and 19.998° (dI 1.071, 1.082).
#[test]
fn beside_the_shared_errors_the_series_keeps_the_terms_the_stations_need() {
    let (ratios, _) = full_over_exact(28);
    for (i, di, dt) in ratios {
        assert!(
            di <= 1.05 && dt <= 1.05,
            "{i}°: dI {di:.3} dT {dt:.3} times the exact form"
        );
    }
}

/// A declaration far wider than what the stations show is fitted as
/// declared, and the notes say so (hostile pass: 1° declared, offsets found
/// within 0.0009°, a published inclination sigma of 0.136°); the
/// simulator's own spread, declared, says nothing of the kind.
#[test]
fn a_declaration_far_wider_than_the_stations_show_is_noted() {
    let run = family_c_run(1);
    let rows = experiment::fit_rows(&run.fit);
    let wide = FitOptions {
        stand_accuracy: Turntable::REAL.accuracy().with_shared_degrees([1.0, 1.0]),
        ..FitOptions::default()
    };
    let noted = |options: &FitOptions| {
        let cal = fit(&rows, options).unwrap();
        cal.record
            .statistics
            .notes
            .iter()
            .any(|n| n.contains("declared over 100 times wider than the stations show"))
    };
    assert!(noted(&wide), "1° declared, not noted");
    assert!(!noted(&declared_options()), "the simulator's spread noted");
}
