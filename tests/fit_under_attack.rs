//! What a hostile pass on the stand-weighted fit broke, kept broken no more:
//! references declared far weaker than they are, and a horizontal tumble
//! on the balance points.

use tiltcal::core::calibration::Stage;
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::core::record::candidate;
use tiltcal::core::stations::StandAccuracy;
use tiltcal::eval::bounds::FULL;
use tiltcal::eval::evaluate::{Evaluation, Method, evaluate};
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment::{fit_rows, simulate_run, test_rows};
use tiltcal::sim::{ErrorModel, Turntable};

/// The band of `cal` at `deg` (as the plan writes it).
fn band_at(
    cal: &tiltcal::core::calibration::Calibration,
    deg: f64,
) -> &tiltcal::core::record::BandRecord {
    cal.record
        .bands
        .iter()
        .find(|b| (b.inclination_deg - deg).abs() < 1e-6)
        .unwrap()
}

/// The paper plan's two rotation sweeps, as a plan's `fit:` lists them.
const ROTATION_SWEEPS: &str = "  - name: rotation about x
    inclinations_deg: {from: 0, to: 180, step: 10}
    toolfaces_deg: [90, 270]
  - name: rotation about y
    inclinations_deg: {from: 0, to: 180, step: 10}
    toolfaces_deg: [0, 180]
";

fn plan(name: &str) -> Plan {
    let path = format!("{}/params/{name}", env!("CARGO_MANIFEST_DIR"));
    Plan::from_yaml(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// `run` fitted with the defaults, and evaluated on its test set with them
/// and without tool-face harmonics.
fn with_and_without_harmonics(
    run: &tiltcal::sim::experiment::SimulatedRun,
) -> (
    tiltcal::core::calibration::Calibration,
    Evaluation,
    Evaluation,
) {
    let rows = fit_rows(&run.fit);
    let cal = fit(&rows, &FitOptions::default()).unwrap();
    let options = FitOptions {
        toolface_harmonics: false,
        ..FitOptions::default()
    };
    let without = fit(&rows, &options).unwrap();
    let test = test_rows(&run.test);
    let (with, without) = (evaluate(&cal, None, &test), evaluate(&without, None, &test));
    (cal, with, without)
}

/// Each test inclination with the full pipeline's RMS over EF+PF's, dI and dT.
fn full_over_efpf(ev: &Evaluation) -> Vec<(f64, f64, f64)> {
    ev.inclinations_deg()
        .into_iter()
        .map(|i| {
            let (full, efpf) = (
                ev.get(i, FULL).unwrap(),
                ev.get(i, Method::Stage(Stage::EfPf)).unwrap(),
            );
            (
                i,
                full.inclination.rms() / efpf.inclination.rms(),
                full.toolface.rms() / efpf.toolface.rms(),
            )
        })
        .collect()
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
        // Held-out blocks cannot weigh the series against a band's own fit
        // along references declared that weak, and the fit says so.
        if declared[0] >= 0.2 {
            assert!(
                cal.record.bands.iter().all(|b| b
                    .notes
                    .iter()
                    .any(|n| n.contains("keeps its own fit over the series"))),
                "{declared:?}: {:?}",
                cal.record
                    .bands
                    .iter()
                    .map(|b| &b.notes)
                    .collect::<Vec<_>>()
            );
        }
        for (i, di, dt) in full_over_efpf(&evaluate(&cal, None, &test)) {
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

/// Rotations about x and y only at 0°, 90° and 180°: held-out tool-face
/// blocks alone chose two harmonics, which fit every station and swung
/// between them, and past the last tumble the full pipeline came to 82
/// times the floor where EF+PF gives 14 (150°, seed 1). The count now also
/// has to predict a band left out, and the full pipeline stays no worse
/// than EF+PF out to 175°.
#[test]
fn sparse_rotations_do_not_let_the_series_swing_past_the_last_tumble() {
    let text = std::fs::read_to_string(format!(
        "{}/params/paper_plan.yaml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let fit_part = &text[..text.find("\ntest:").unwrap()];
    let fit_part = fit_part.replace(
        "inclinations_deg: {from: 0, to: 180, step: 10}",
        "inclinations_deg: [0, 90, 180]",
    );
    let sparse = format!(
        "{fit_part}\ntest:\n  - name: past the last tumble\n    inclinations_deg: [120, 150, 175]\n    toolfaces_deg: {{from: 2.5, to: 357.5, step: 10}}\n"
    );
    let plan = Plan::from_yaml("sparse_rotations.yaml", &sparse).unwrap();
    for seed in [1, 3] {
        let run = simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, seed);
        let cal = fit(&fit_rows(&run.fit), &FitOptions::default()).unwrap();
        for (i, di, dt) in full_over_efpf(&evaluate(&cal, None, &test_rows(&run.test))) {
            assert!(
                di <= 1.0 && dt <= 1.0,
                "seed {seed}, I {i}: full over EF+PF dI {di:.2} dT {dt:.2}"
            );
        }
    }
}

/// Tool-face harmonics fitted to tumbles near vertical (and the horizontal
/// rotation) were kept, as they validated there, and their series in I
/// swung across the 3°-90° gap: 3.8 times the floor at 45° where the same
/// calibration without them gave 1.6 (hostile pass). Across such a gap they
/// are held constant in I now; with them, each test inclination within 2%
/// of without them, or better.
#[test]
fn tool_face_harmonics_are_not_extrapolated_past_the_bands() {
    let path = format!("{}/params/paper_plan.yaml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    let tumbles = text
        .lines()
        .find(|l| l.trim_start().starts_with("inclinations_deg: [1.800"))
        .expect("the paper plan's tumble inclinations")
        .to_string();
    // The fit's tumbles only; the test set stays the paper's.
    let near_vertical = text.replacen(
        &tumbles,
        "    inclinations_deg: [0.5, 1.0, 1.5, 1.8, 2.394, 3.006]",
        1,
    );
    let plan = Plan::from_yaml("near_vertical.yaml", &near_vertical).unwrap();
    let model = ErrorModel {
        independent_stand: true,
        ..ErrorModel::family(tiltcal::sim::Family::C, None)
    };
    // The stand's errors each station's own: where they are shared, a
    // wobble of the tool-face axis is (`a_wobbling_stand_...`).
    let sim = simulate_run(&plan, &model, Turntable::REAL, 4);
    let (cal, with, without) = with_and_without_harmonics(&sim);
    let tumble = cal.record.tumble.as_ref().expect("a tumble series");
    assert!(tumble.periodic.is_some(), "harmonics kept near vertical");
    let tumble = Method::Stage(Stage::Tumble);
    for i in with.inclinations_deg() {
        let (a, b) = (
            with.get(i, tumble).unwrap(),
            without.get(i, tumble).unwrap(),
        );
        let (di, dt) = (
            a.inclination.rms() / b.inclination.rms(),
            a.toolface.rms() / b.toolface.rms(),
        );
        eprintln!("I {i}: with over without dI {di:.3} dT {dt:.3}");
        assert!(di <= 1.02 && dt <= 1.02, "I {i}: dI {di:.3} dT {dt:.3}");
    }
}

/// Near vertical a wobble of the stand's tool-face axis (an inclination
/// error 1T in tool face, family (c)'s stand) is the pattern a sensor's
/// `x cos 2T + y sin 2T` and a bias leave together: the tool-face
/// harmonics take it for the sensor's and correct the sensor for the
/// stand's error. On seed 4's stand (a wobble of 0.00093°), fitted with
/// each band's numbers free, the harmonics on every axis took so much of it
/// that the fit without them (`--no-toolface-harmonics`) was better in dI
/// at the lowest tumble (1.846 against 1.762 times the floor; held off the
/// tool axis 1.549). Fitted with the series across inclination, which
/// cannot follow one band, they no longer do (measured 1.647 on every axis,
/// 1.644 off it, the held-out blocks choosing every axis), and the fit with
/// them is the better one.
#[test]
fn a_wobbling_stand_is_fitted_better_with_the_harmonics_than_without() {
    let run = simulate_run(
        &plan("paper_plan.yaml"),
        &ErrorModel::family(tiltcal::sim::Family::C, None),
        Turntable::REAL,
        4,
    );
    let wobble = run.stand.as_ref().expect("family (c)'s stand").wobble_rad;
    assert!(wobble.to_degrees() > 0.0009, "{wobble}");
    let rows = fit_rows(&run.fit);
    let options = FitOptions {
        stand_accuracy: Turntable::REAL.accuracy(),
        ..FitOptions::default()
    };
    let fitted = |o: FitOptions| fit(&rows, &o).unwrap();
    let chosen = fitted(options.clone());
    let periodic = chosen
        .record
        .tumble
        .as_ref()
        .and_then(|t| t.periodic.as_ref());
    assert!(periodic.is_some(), "harmonics kept");
    let every_axis = fitted(FitOptions {
        toolface_axial: Some(true),
        ..options.clone()
    });
    let without = fitted(FitOptions {
        toolface_harmonics: false,
        ..options
    });
    let test = test_rows(&run.test);
    let di = |cal| {
        let ev = evaluate(cal, None, &test);
        ev.get(1.8, FULL).unwrap().inclination.rms()
            / ev.get(1.8, Method::Floor).unwrap().inclination.rms()
    };
    let (chosen, every_axis, without) = (di(&chosen), di(&every_axis), di(&without));
    eprintln!(
        "dI over the floor at 1.8°: chosen {chosen:.3}, on every axis {every_axis:.3}, \
         without harmonics {without:.3}"
    );
    assert!(
        chosen < without && every_axis < without,
        "chosen {chosen:.3} every axis {every_axis:.3} without {without:.3}"
    );
}

/// A later stage is kept only where it beats, on held-out blocks, the
/// stage the band applies below it. Family (b) seed 7 on a real stand kept
/// balance cells at 59.994° that beat the band's own fit (1.339 against
/// its own) but not the series blend the band applied (1.289), and were
/// 4% worse in dI than that tumble on the test points.
#[test]
fn balance_cells_are_kept_only_where_they_beat_the_tumble_the_band_applies() {
    let plan = plan("paper_plan.yaml");
    let model = ErrorModel::family(tiltcal::sim::Family::B, None);
    for seed in [7, 8] {
        let sim = simulate_run(&plan, &model, Turntable::REAL, seed);
        let cal = fit(&fit_rows(&sim.fit), &FitOptions::default()).unwrap();
        for band in &cal.record.bands {
            let Some(v) = &band.validation else { continue };
            let score = |name: &str| {
                v.scores
                    .iter()
                    .find(|s| s.candidate == name)
                    .map(|s| s.score)
                    .unwrap_or_else(|| panic!("seed {seed}: no {name} score"))
            };
            if v.chosen == Stage::Balance.name() {
                let (balance, tumble) = (score(candidate::BALANCE), score(candidate::TUMBLE));
                assert!(
                    balance < tumble,
                    "seed {seed}, {:.3}°: balance {balance:.3} kept over tumble {tumble:.3}",
                    band.inclination_deg
                );
            }
        }
        let ev = evaluate(&cal, None, &test_rows(&sim.test));
        for i in ev.inclinations_deg() {
            let (full, tumble) = (
                ev.get(i, FULL).unwrap(),
                ev.get(i, Method::Stage(Stage::Tumble)).unwrap(),
            );
            let step = full.inclination.rms() / tumble.inclination.rms();
            assert!(step < 1.02, "seed {seed}, {i}°: full/tumble dI {step:.3}");
        }
    }
}

/// Tumbles whose tool-face references are scrambled (a stand whose
/// tool-face encoder slipped for a tumble): such a band's correction would
/// be no residual correction at all (the horizontal one's stage RMS is
/// over 1 g, which the file once refused).
/// The bands are left out with the reason, naming the entry; the fit
/// completes, its file loads, and the other bands keep their tumble.
#[test]
fn a_tumble_with_scrambled_tool_faces_is_left_out_and_the_fit_completes() {
    let run = simulate_run(
        &plan("paper_plan.yaml"),
        &ErrorModel::default(),
        Turntable::REAL,
        4,
    );
    let mut rows = fit_rows(&run.fit);
    let scrambled = [10.008f64.to_radians(), 90f64.to_radians()];
    let mut k = 0u64;
    for r in rows.iter_mut() {
        if scrambled
            .iter()
            .any(|s| (r.reference.inclination - s).abs() < 1e-3f64.to_radians())
        {
            // The same error for every sample of a station: a station's
            // tool face moved by a multiple of 97°.
            let station = (r.reference.toolface.to_degrees() / 5.0).round() as u64;
            k = k.max(station);
            r.reference.toolface = (r.reference.toolface
                + (station * 97) as f64 * 1f64.to_radians())
            .rem_euclid(std::f64::consts::TAU);
        }
    }
    assert!(k > 10, "the plan has a tumble at 10.008°");
    let cal = fit(&rows, &FitOptions::default()).unwrap();
    for deg in [10.008, 90.0] {
        let bad = band_at(&cal, deg);
        assert!(bad.tumble.is_none(), "{deg}: {:?}", bad.notes);
        assert!(
            bad.notes
                .iter()
                .any(|n| n.contains("tumble left out") && (n.contains("L[") || n.contains("m."))),
            "{deg}: {:?}",
            bad.notes
        );
    }
    assert!(band_at(&cal, 30.006).tumble.is_some());
    // Nothing validated the series the live path gives a band left out: its
    // sigma is the largest EF+PF error of any band, not its neighbours'.
    let widest = cal
        .record
        .bands
        .iter()
        .filter_map(|b| b.validation.as_ref())
        .flat_map(|v| &v.scores)
        .filter(|s| s.candidate == candidate::EFPF)
        .filter_map(|s| s.sigma_g)
        .map(|s| s[0])
        .fold(0.0, f64::max);
    let test = test_rows(&run.test);
    let at = |deg: f64| {
        let row = test
            .iter()
            .find(|r| (r.reference.inclination.to_degrees() - deg).abs() < 1e-3)
            .unwrap();
        let c = cal.correct(&row.accel_g, Stage::Balance);
        let (inclination, _) = cal.sigmas(&c, 0.0);
        inclination * c.gravity_g.norm()
    };
    assert!(
        (at(10.008) - widest).abs() < 1e-3 * widest,
        "{:e} against the widest EF+PF {widest:e}",
        at(10.008)
    );
    assert!(at(30.006) < 0.5 * widest, "{:e}", at(30.006));
    let text = tiltcal::io::calfile::to_yaml(&cal.record);
    let dir = std::env::temp_dir().join(format!("tiltcal_scrambled_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("cal.yaml");
    std::fs::write(&path, text).unwrap();
    let loaded = tiltcal::io::calfile::load(path.to_str().unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
    loaded.unwrap();
}

/// A tumble whose tool faces are off by up to ±2° (a slipping encoder)
/// gives a correction within the file's bounds, and its stations bent the
/// series: at 7° and 20° the full pipeline went from 0.27 and 0.37 of
/// EF+PF's error to 0.39 and 0.87. Its residuals, past any tool-face
/// harmonics, score far beyond the other bands': it is left out, and its
/// neighbours keep what the clean fit gives them.
#[test]
fn a_tumble_with_tool_faces_off_by_degrees_is_left_out_and_spares_its_neighbours() {
    let run = simulate_run(
        &plan("paper_plan.yaml"),
        &ErrorModel::default(),
        Turntable::REAL,
        4,
    );
    let test = test_rows(&run.test);
    let clean = fit(&fit_rows(&run.fit), &FitOptions::default()).unwrap();
    let mut rows = fit_rows(&run.fit);
    for r in rows.iter_mut() {
        if (r.reference.inclination - 10.008f64.to_radians()).abs() < 1e-5 {
            let station = (r.reference.toolface.to_degrees() / 5.0).round() as i64;
            let off_deg = (((station * 7919) % 13) as f64 - 6.0) / 3.0;
            r.reference.toolface += off_deg.to_radians();
        }
    }
    let slipped = fit(&rows, &FitOptions::default()).unwrap();
    let band = band_at(&slipped, 10.008);
    assert!(
        band.tumble.is_none()
            && band
                .notes
                .iter()
                .any(|n| n.contains("tumble left out: on held-out")),
        "{:?}",
        band.notes
    );
    // Nor do its stations score the series' harmonic counts (they gave
    // 22825 for the best).
    let scores = &slipped.record.tumble.as_ref().unwrap().cross_validation;
    let best = scores.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    assert!(best < 2.0, "{scores:?}");
    let (a, b) = (
        full_over_efpf(&evaluate(&clean, None, &test)),
        full_over_efpf(&evaluate(&slipped, None, &test)),
    );
    for ((i, di, dt), (_, di2, dt2)) in a.into_iter().zip(b) {
        eprintln!("{i:7.3}°: clean {di:.3}/{dt:.3}, slipped {di2:.3}/{dt2:.3}");
        if (i - 10.008).abs() > 1.0 {
            assert!(
                di2 < 1.15 * di + 0.02 && dt2 < 1.15 * dt + 0.02,
                "{i}°: clean {di:.3}/{dt:.3}, slipped {di2:.3}/{dt2:.3}"
            );
        }
    }
}

/// A tool-face 2T of 1 mg that only one band sees scores as badly as
/// slipped references there, and far beyond the other bands, before any
/// harmonics; past them it does not: the band is not left out.
#[test]
fn a_strong_tool_face_term_is_not_taken_for_references_that_disagree() {
    let run = simulate_run(
        &plan("paper_plan.yaml"),
        &ErrorModel::default(),
        Turntable::REAL,
        2,
    );
    let mut rows = fit_rows(&run.fit);
    let at = 59.994f64.to_radians();
    for r in rows.iter_mut() {
        if (r.reference.inclination - at).abs() < 1e-5 {
            r.accel_g.x += 1e-3 * (2.0 * r.reference.toolface).cos();
        }
    }
    let cal = fit(&rows, &FitOptions::default()).unwrap();
    let band = band_at(&cal, 59.994);
    assert!(
        band.tumble.is_some() && !band.notes.iter().any(|n| n.contains("tumble left out")),
        "{:?}",
        band.notes
    );
    let worst = band
        .validation
        .as_ref()
        .unwrap()
        .scores
        .iter()
        .find(|s| s.candidate == candidate::EFPF)
        .unwrap()
        .score;
    assert!(
        worst > 100.0,
        "the term scores {worst} before any harmonics"
    );
}

/// With tumbles at 1.8° and 3.006° only, a second-order term is too small
/// there (sin² I ≤ 0.0027) to pin the prior's four numbers: kept as the
/// prior, they came out at 450-1100 µg and dI near vertical went 1.06-1.08
/// times the floor where the fit without harmonics gave 1.01-1.04 (hostile
/// pass). Below `PRIOR_MIN_TILT_DEG` the prior is a candidate like the
/// others, and the harmonics cost nothing near vertical.
#[test]
fn the_second_order_prior_has_no_standing_where_no_band_reaches_its_tilt() {
    let text = format!(
        "\nfit:\n{ROTATION_SWEEPS}  - name: tumbles
    inclinations_deg: [1.8, 3.006]
    toolfaces_deg: {{from: 0, to: 355, step: 5}}
samples_per_station: 8
test:
  - name: near vertical
    inclinations_deg: [1.8, 3.006]
    toolfaces_deg: {{from: 2.5, to: 357.5, step: 10}}
"
    );
    let plan = Plan::from_yaml("near_vertical_tumbles.yaml", &text).unwrap();
    let model = ErrorModel::family(tiltcal::sim::Family::A, None);
    for seed in [0, 2, 3] {
        let sim = simulate_run(&plan, &model, Turntable::REAL, seed);
        let (cal, with, without) = with_and_without_harmonics(&sim);
        let notes = &cal.record.statistics.notes;
        assert!(
            !notes.iter().any(|n| n.contains("second-order prior")),
            "seed {seed}: {notes:?}"
        );
        for i in with.inclinations_deg() {
            let (a, b) = (with.get(i, FULL).unwrap(), without.get(i, FULL).unwrap());
            let di = a.inclination.rms() / b.inclination.rms();
            assert!(di <= 1.02, "seed {seed}, I {i}: dI {di:.3} of without");
        }
    }
}

/// Scrambling the 60° tumble's tool faces (by multiples of 97°, so that
/// some land on 0°, 90°, 180° and 270°) gave some of its stations the
/// references of the rotations about x and y: the plane fit took them into
/// those circles, EF+PF was 0.0057 g off at 30° (0.0001 clean), and the
/// fit failed its self-check at 123° (hostile pass). Stations off a
/// rotation set's plane by more than `OFF_PLANE_G` are left out of it now:
/// the fit completes, the band is left out, and EF+PF is as clean.
#[test]
fn a_scrambled_tumble_does_not_bend_the_rotation_planes() {
    let (clean, mut rows) = paper_seed_4();
    for r in rows.iter_mut() {
        if (r.reference.inclination - 59.994f64.to_radians()).abs() < 1e-3f64.to_radians() {
            let station = (r.reference.toolface.to_degrees() / 5.0).round() as u64;
            r.reference.toolface = (r.reference.toolface
                + (station * 97) as f64 * 1f64.to_radians())
            .rem_euclid(std::f64::consts::TAU);
        }
    }
    let cal = fit(&rows, &FitOptions::default()).unwrap();
    assert!(band_at(&cal, 59.994).tumble.is_none());
    assert_planes_as_clean(&cal, &clean, "off its plane");
}

/// Half a tumble read at another tumble's tilt (the 10° tumble's tool
/// faces below 180° with the 30° tumble's readings): judged against the
/// plane through all its stations, which both halves tilt, the rotation
/// set kept stations of both and EF+PF was 4.6e-3 g off in every band
/// (hostile pass). The plane that holds the most stations through three
/// of them is the right half's: EF+PF within 1.5 times the clean fit's at
/// 30°, and the note counts the half left out.
#[test]
fn half_a_tumble_read_at_another_tilt_does_not_tilt_its_plane() {
    let (clean, mut rows) = paper_seed_4();
    let at = |r: &tiltcal::core::stations::FitRow, deg: f64| {
        (r.reference.inclination.to_degrees() - deg).abs() < 1e-3
    };
    let thirty: Vec<_> = rows.iter().filter(|r| at(r, 30.006)).cloned().collect();
    let mut moved = 0;
    for r in rows.iter_mut().filter(|r| at(r, 10.008)) {
        if r.reference.toolface.to_degrees() < 180.0 {
            let same_face = thirty
                .iter()
                .find(|t| (t.reference.toolface - r.reference.toolface).abs() < 1e-9)
                .expect("the 30° tumble has the same tool faces");
            r.accel_g = same_face.accel_g;
            moved += 1;
        }
    }
    assert!(moved > 100, "{moved} rows moved");
    let cal = fit(&rows, &FitOptions::default()).unwrap();
    assert_planes_as_clean(&cal, &clean, "36 of its 72 stations");
}

/// The paper plan's seed 4 on the real stand, fitted clean, and its rows.
fn paper_seed_4() -> (
    tiltcal::core::calibration::Calibration,
    Vec<tiltcal::core::stations::FitRow>,
) {
    let run = simulate_run(
        &plan("paper_plan.yaml"),
        &ErrorModel::default(),
        Turntable::REAL,
        4,
    );
    let rows = fit_rows(&run.fit);
    (fit(&rows, &FitOptions::default()).unwrap(), rows)
}

/// A note of `cal`'s names the stations left off a plane (`needle`), and
/// EF+PF at 30° is within 1.5 times `clean`'s.
fn assert_planes_as_clean(
    cal: &tiltcal::core::calibration::Calibration,
    clean: &tiltcal::core::calibration::Calibration,
    needle: &str,
) {
    let notes = &cal.record.statistics.notes;
    assert!(notes.iter().any(|n| n.contains(needle)), "{notes:?}");
    let efpf = |c: &tiltcal::core::calibration::Calibration| band_at(c, 30.006).stage_rms.efpf_g;
    assert!(
        efpf(cal) < 1.5 * efpf(clean),
        "EF+PF at 30°: {:e} g against {:e} clean",
        efpf(cal),
        efpf(clean)
    );
}

/// The paper plan with its text changed by `edit`.
fn edited_paper_plan(name: &str, edit: impl Fn(&str) -> String) -> Plan {
    let path = format!("{}/params/paper_plan.yaml", env!("CARGO_MANIFEST_DIR"));
    let text = edit(&std::fs::read_to_string(&path).unwrap());
    Plan::from_yaml(name, &text).unwrap()
}

/// The harmonics are fitted with the series at every station it takes,
/// the plan's rotations included. A tool face declared 0.062° is weaker
/// than EF+PF's direction (1e-3) at the rotations' 90° (no tumble there
/// without the rotation about z) and not at the tumbles' 60°: those
/// rotation stations are left out of the harmonics' fit, not the
/// harmonics (hostile pass: they were all dropped, and dT at 59.994° went
/// 1.068 → 7.174 times the floor).
#[test]
fn rotations_too_weak_to_weigh_the_harmonics_leave_the_harmonics_in() {
    let plan = edited_paper_plan("no_z_rotation.yaml", |text| {
        text.replacen(
            "  - name: rotation about z\n    inclinations_deg: [90]\n    toolfaces_deg: {from: 0, to: 350, step: 10}\n",
            "",
            1,
        )
    });
    assert!(plan.fit.iter().all(|s| s.name != "rotation about z"));
    let run = simulate_run(
        &plan,
        &ErrorModel::family(tiltcal::sim::Family::C, None),
        Turntable::REAL,
        0,
    );
    let options = FitOptions {
        stand_accuracy: StandAccuracy::from_degrees([0.001, 0.062]),
        ..FitOptions::default()
    };
    let cal = fit(&fit_rows(&run.fit), &options).unwrap();
    let notes = &cal.record.statistics.notes;
    assert!(
        cal.record
            .tumble
            .as_ref()
            .is_some_and(|t| t.periodic.is_some()),
        "{notes:?}"
    );
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("tool-face harmonics fitted jointly with the series")),
        "{notes:?}"
    );
    let ev = evaluate(&cal, None, &test_rows(&run.test));
    let (_, dt) = worst_over_floor(&ev);
    // Measured 1.214 (dT at 59.994°).
    assert!(dt < 1.3, "dT {dt:.3} over the floor");
}

/// Worst full pipeline over the floor, dI and dT, over the test inclinations.
fn worst_over_floor(ev: &Evaluation) -> (f64, f64) {
    let mut w: (f64, f64) = (0.0, 0.0);
    for i in ev.inclinations_deg() {
        let (c, f) = (ev.get(i, FULL).unwrap(), ev.get(i, Method::Floor).unwrap());
        w.0 = w.0.max(c.inclination.rms() / f.inclination.rms());
        w.1 = w.1.max(c.toolface.rms() / f.toolface.rms());
    }
    w
}

/// Two stations whose references slipped by 0.1° (a hundred times the
/// stand's accuracy; seed 3, real stand), one of a rotation and one of the
/// 30° tumble. Kept, they made dI 1.03-1.07 times the floor where the clean
/// fit has 1.00-1.04, and nothing said so; now both are named and left
/// out, and the fit is the clean one's to within the two stations.
#[test]
fn stations_whose_references_slipped_are_named_and_left_out() {
    let run = simulate_run(
        &plan("paper_plan.yaml"),
        &ErrorModel::default(),
        Turntable::REAL,
        3,
    );
    let clean = fit_rows(&run.fit);
    let rows = slipped(&clean, &[(39.996, 90.0), (30.006, 45.0)], 0.1);
    let moved = rows.iter().zip(&clean).filter(|(a, b)| a != b).count();
    assert_eq!(moved, 16, "two stations of 8 rows");
    let test = test_rows(&run.test);
    let rms = |cal: &tiltcal::core::calibration::Calibration| {
        let ev = evaluate(cal, None, &test);
        ev.inclinations_deg()
            .into_iter()
            .map(|i| {
                let c = ev.get(i, FULL).unwrap();
                (i, c.inclination.rms(), c.toolface.rms())
            })
            .collect::<Vec<_>>()
    };
    let reference = fit(&clean, &FitOptions::default()).unwrap();
    assert!(
        !reference
            .record
            .statistics
            .notes
            .iter()
            .any(|n| n.contains("slipped")),
        "the clean fit leaves nothing out: {:?}",
        reference.record.statistics.notes
    );
    let checked = fit(&rows, &FitOptions::default()).unwrap();
    let note = &checked.record.statistics.notes[0];
    assert!(
        note.contains("slipped")
            && note.contains("40.096°/90.000°")
            && note.contains("30.106°/45.000°"),
        "{note}"
    );
    assert_eq!(
        checked.record.input_hash,
        tiltcal::core::fit::rows_hash(&rows)
    );
    let unchecked = fit(
        &rows,
        &FitOptions {
            leave_out_slipped: false,
            ..FitOptions::default()
        },
    )
    .unwrap();
    let (clean_rms, checked_rms, unchecked_rms) = (rms(&reference), rms(&checked), rms(&unchecked));
    let mut worst_unchecked = 0.0f64;
    for ((c, k), u) in clean_rms.iter().zip(&checked_rms).zip(&unchecked_rms) {
        assert!(
            k.1 <= 1.01 * c.1 && k.2 <= 1.01 * c.2,
            "I {}: left out, dI {:.3e} dT {:.3e} against clean {:.3e} {:.3e}",
            c.0,
            k.1,
            k.2,
            c.1,
            c.2
        );
        worst_unchecked = worst_unchecked.max(u.1 / c.1).max(u.2 / c.2);
    }
    assert!(
        worst_unchecked > 1.03,
        "kept, the slipped stations should cost over 3% somewhere: {worst_unchecked:.3}"
    );
}

/// The rows of `rows` at each `(inclination, tool face)` (degrees, within
/// 0.01°) moved by `by_deg` in inclination.
fn slipped(
    rows: &[tiltcal::core::stations::FitRow],
    stations: &[(f64, f64)],
    by_deg: f64,
) -> Vec<tiltcal::core::stations::FitRow> {
    let mut out = rows.to_vec();
    for r in &mut out {
        let (i, t) = (
            r.reference.inclination.to_degrees(),
            r.reference.toolface.to_degrees(),
        );
        if stations
            .iter()
            .any(|&(si, st)| (i - si).abs() < 0.01 && (t - st).abs() < 0.01)
        {
            r.reference.inclination += by_deg.to_radians();
        }
    }
    out
}

/// Five stations 10° off (hostile pass): the first fit, bent by them,
/// pushed 30 good stations over the line as well, more than 5% of the
/// stations, and every one was kept (dI 16.8 times the floor at 45°).
/// Left out in rounds, the five go, no good one with them (but the one a
/// slip landed on), and the fit is the clean one's to 2%.
#[test]
fn grossly_slipped_stations_are_left_out_in_rounds_sparing_the_good_ones() {
    let run = simulate_run(
        &plan("paper_plan.yaml"),
        &ErrorModel::default(),
        Turntable::REAL,
        3,
    );
    let clean = fit_rows(&run.fit);
    let five = [
        (90.0, 199.998),
        (90.0, 270.0),
        (10.008, 225.0),
        (59.994, 59.994),
        (10.008, 5.004),
    ];
    let cal = fit(&slipped(&clean, &five, 10.0), &FitOptions::default()).unwrap();
    let note = &cal.record.statistics.notes[0];
    assert!(note.contains("slipped"), "{note}");
    assert_eq!(note.matches(" rows, ").count(), 5, "the five alone: {note}");
    let reference = fit(&clean, &FitOptions::default()).unwrap();
    let test = test_rows(&run.test);
    let (ev, clean_ev) = (
        evaluate(&cal, None, &test),
        evaluate(&reference, None, &test),
    );
    for i in ev.inclinations_deg() {
        let (got, want) = (ev.get(i, FULL).unwrap(), clean_ev.get(i, FULL).unwrap());
        assert!(
            got.inclination.rms() <= 1.02 * want.inclination.rms()
                && got.toolface.rms() <= 1.02 * want.toolface.rms(),
            "I {i}: dI {:.3e} dT {:.3e} against clean {:.3e} {:.3e}",
            got.inclination.rms(),
            got.toolface.rms(),
            want.inclination.rms(),
            want.toolface.rms()
        );
    }
}

/// A plan too short for its sensor on a stand declared exact (family b, 5
/// µg, seed 111, hostile pass): the fit's own misfit left stations 0.002-
/// 0.004° off, over 100 times the median score, where the variance is the
/// noise alone. They were left out (dI 1.235 -> 1.350 of the floor) or a
/// warning blamed the references; none is a slipped station.
#[test]
fn a_fits_own_misfit_is_not_taken_for_slipped_stations() {
    let run = simulate_run(
        &plan("short_plan.yaml"),
        &ErrorModel::family(tiltcal::sim::Family::B, Some(5.0)),
        Turntable::Ideal,
        111,
    );
    let options = FitOptions {
        stand_accuracy: StandAccuracy::EXACT,
        ..FitOptions::default()
    };
    let cal = fit(&fit_rows(&run.fit), &options).unwrap();
    let notes = &cal.record.statistics.notes;
    assert!(
        !notes
            .iter()
            .any(|n| n.contains("slipped") || n.contains("disagree with the calibration")),
        "{notes:?}"
    );
}

/// A band next to the tool axis whose neighbour is far: what it leaves of
/// the series there is mostly a radial scale of `cot I` times a tilt, which
/// the bands' interpolation carried to every inclination up to the next
/// band (hostile pass: family (c) seed 10 with a tumble at 0.594° beside
/// 30.006°, dI at 7.002° 3.85 mdeg against 2.31 for EF+PF). The band keeps
/// the series, and says so.
#[test]
fn a_band_beside_the_axis_keeps_the_series_where_its_neighbour_is_far() {
    let text = format!(
        "samples_per_station: 8\nfit:\n{ROTATION_SWEEPS}  - name: rotation about z
    inclinations_deg: [90]
    toolfaces_deg: {{from: 0, to: 350, step: 10}}
  - name: tumbles
    inclinations_deg: [0.6, 30.006, 89.9, 90, 120, 179, 179.6]
    toolfaces_deg: {{from: 0, to: 355, step: 5}}
test:
  - name: between
    inclinations_deg: [7.002]
    toolfaces_deg: {{from: 7.5, to: 357.5, step: 10}}
"
    );
    let plan = Plan::from_yaml("axis_plan.yaml", &text).unwrap();
    let model = ErrorModel::family(tiltcal::sim::Family::C, None);
    for seed in [1, 10] {
        let run = simulate_run(&plan, &model, Turntable::REAL, seed);
        let options = FitOptions {
            stand_accuracy: Turntable::REAL.declared_accuracy(&model),
            ..FitOptions::default()
        };
        let cal = fit(&fit_rows(&run.fit), &options).unwrap();
        let rms = |stage: Stage| {
            let test = test_rows(&run.test);
            let sum: f64 = test
                .iter()
                .map(|t| {
                    (cal.correct(&t.accel_g, stage).attitude.inclination - t.truth.inclination)
                        .powi(2)
                })
                .sum();
            (sum / test.len() as f64).sqrt()
        };
        let (full, efpf) = (rms(Stage::Balance), rms(Stage::EfPf));
        assert!(
            full < efpf,
            "seed {seed}: dI at 7.002° {full:e} against EF+PF {efpf:e}"
        );
        let first = band_at(&cal, 0.594);
        assert!(
            first.notes.iter().any(|n| n.contains("keeps the series")),
            "seed {seed}: {:?}",
            first.notes
        );
    }
}
