//! The sigmas published with each corrected sample carry the calibration's
//! own error as its held-out validation measured it, not the noise alone.

use std::collections::BTreeMap;
use tiltcal::core::attitude::angle_difference;
use tiltcal::core::calibration::{Calibration, Stage};
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment::{fit_rows, simulate_run, test_rows};
use tiltcal::sim::{ErrorModel, Family, Turntable};

fn paper_plan_path() -> String {
    format!("{}/params/paper_plan.yaml", env!("CARGO_MANIFEST_DIR"))
}

fn paper_plan() -> Plan {
    let path = paper_plan_path();
    Plan::from_yaml(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// Sums of squared error over sigma per band inclination (key: mdeg), dI
/// and dT: with the calibration's error (`[0]`) and with the noise alone
/// (`[1]`), and the samples summed.
type Sums = BTreeMap<i64, ([[f64; 2]; 2], f64)>;

fn add_seed(model: &ErrorModel, options: &FitOptions, seed: u64, out: &mut Sums) {
    add_seed_as(model, options, seed, |cal| vec![(cal, &mut *out)]);
}

/// As `add_seed`, with the sums of each calibration `as_used` makes of the
/// fitted one.
fn add_seed_as<'a>(
    model: &ErrorModel,
    options: &FitOptions,
    seed: u64,
    as_used: impl FnOnce(Calibration) -> Vec<(Calibration, &'a mut Sums)>,
) {
    let plan = paper_plan();
    let run = simulate_run(&plan, model, Turntable::REAL, seed);
    let fitted = fit(&fit_rows(&run.fit), options).unwrap();
    for (cal, out) in as_used(fitted) {
        for row in test_rows(&run.test) {
            let key = (row.reference.inclination.to_degrees() * 1000.0).round() as i64;
            let (sums, n) = out.entry(key).or_default();
            let got = cal.correct(&row.accel_g, Stage::Balance);
            let error = [
                got.attitude.inclination - row.truth.inclination,
                angle_difference(got.attitude.toolface, row.truth.toolface),
            ];
            let with = cal.sigmas(&got, cal.noise_g());
            let without = got.sigmas(cal.noise_g());
            for (k, (s_with, s_without)) in [(with.0, without.0), (with.1, without.1)]
                .into_iter()
                .enumerate()
            {
                sums[0][k] += (error[k] / s_with).powi(2);
                sums[1][k] += (error[k] / s_without).powi(2);
            }
            *n += 1.0;
        }
    }
}

/// Test inclination (degrees), RMS of error over sigma with the
/// calibration's error and with the noise alone, over `seeds` pooled.
fn standardized(
    model: &ErrorModel,
    options: &FitOptions,
    seeds: std::ops::RangeInclusive<u64>,
) -> Vec<(f64, [f64; 2], [f64; 2])> {
    let mut sums = Sums::new();
    for seed in seeds {
        add_seed(model, options, seed, &mut sums);
    }
    rms_lines(sums)
}

fn rms_lines(sums: Sums) -> Vec<(f64, [f64; 2], [f64; 2])> {
    sums.into_iter()
        .filter(|(_, (_, n))| *n > 0.0)
        .map(|(band, (s, n))| {
            let rms = |s: [f64; 2]| s.map(|v| (v / n).sqrt());
            (band as f64 / 1000.0, rms(s[0]), rms(s[1]))
        })
        .collect()
}

/// At every test inclination (the bands and between them), the RMS of
/// error over the published sigma lies within 0.9..1.1. Three seeds
/// pooled: 288 samples of one seed put a standard error of 4% on the RMS of
/// even an exact sigma. (On the paper plan the full pipeline now comes so
/// near the floor that the noise alone is about as honest here; that the
/// calibration's own error is published where it is large is
/// `each_stage_publishes_its_own_error`.)
#[test]
fn published_sigmas_are_honest_at_every_test_inclination() {
    let lines = standardized(&ErrorModel::default(), &FitOptions::default(), 1..=3);
    for (band, with, without) in &lines {
        eprintln!("{band:7.3}°: error/sigma {with:.3?}, noise alone {without:.3?}");
    }
    assert!(lines.len() >= 11, "test inclinations: {lines:?}");
    for (band, with, _) in &lines {
        for z in with {
            assert!((0.9..=1.1).contains(z), "{band}°: error/sigma {with:?}");
        }
    }
}

/// The paper plan sends the stand back to 16 positions it read before
/// (its rotations at 10°, 30°, 60° and 90° read what the tumbles and the
/// rotation about z read, at tool faces 0°, 90°, 180° and 270°), each
/// positioned anew. The noise the sigmas are made of is the sensor's per
/// sample, taken within each visit: pooled over every row of a reading it
/// would hold the difference of two positionings, 8-15% over the
/// sensor's 5 µg (and the live sigmas with it: error over sigma 0.86-0.90
/// up to 7° at 5 µg, 40 seeds, `tiltcal benchmark --noise-ug 5`).
#[test]
fn a_position_visited_again_does_not_inflate_the_noise() {
    let model = ErrorModel::family(Family::A, Some(5.0));
    let plan = paper_plan();
    for seed in 1..=3 {
        let run = simulate_run(&plan, &model, Turntable::REAL, seed);
        let rows = fit_rows(&run.fit);
        let cal = fit(&rows, &FitOptions::default()).unwrap();
        let noise = cal.noise_g() / 5e-6;
        // Every row of a reading as one sample set, visits or not.
        let mut by_reading: BTreeMap<(i64, i64), Vec<[f64; 3]>> = BTreeMap::new();
        for r in &rows {
            let key = |a: f64| (a.to_degrees() * 1e6).round() as i64;
            by_reading
                .entry((key(r.reference.inclination), key(r.reference.toolface)))
                .or_default()
                .push(r.accel_g.into());
        }
        let revisited = by_reading.values().filter(|v| v.len() > 8).count();
        let (mut squares, mut dof) = (0.0, 0);
        for samples in by_reading.values() {
            let n = samples.len() as f64;
            for k in 0..3 {
                let mean = samples.iter().map(|s| s[k]).sum::<f64>() / n;
                squares += samples.iter().map(|s| (s[k] - mean).powi(2)).sum::<f64>();
            }
            dof += 3 * (samples.len() - 1);
        }
        let over_every_row = (squares / dof as f64).sqrt() / 5e-6;
        eprintln!(
            "seed {seed}: {revisited} readings visited twice; noise {noise:.3} of the sensor's, \
             {over_every_row:.3} pooled over every row of a reading"
        );
        assert_eq!(revisited, 16);
        let notes = &cal.record.statistics.notes;
        assert!(
            notes
                .iter()
                .any(|n| n.starts_with("16 stations read again after the stand had moved away")),
            "{notes:?}"
        );
        assert!((0.97..1.03).contains(&noise), "seed {seed}: noise {noise}");
        assert!(over_every_row > 1.05, "seed {seed}: {over_every_row}");
    }
}

/// A stand's shared errors (a tilt offset common to the stations at one
/// commanded inclination, a wobble of the tool-face axis) are in every
/// reference, so no held-out score sees them. Declared with the stand's
/// accuracy, the fit takes them out of the references
/// (`core::stand_errors`) and the inclination sigmas carry what is left of
/// them: honest at every test inclination. Not declared, the calibration
/// takes them in, and its errors are above its sigmas by over 10%.
#[test]
fn declared_shared_stand_errors_make_the_inclination_sigmas_honest() {
    let model = ErrorModel::family(Family::C, None);
    let declared = FitOptions {
        stand_accuracy: Turntable::REAL.declared_accuracy(&model),
        ..FitOptions::default()
    };
    let undeclared = FitOptions {
        stand_accuracy: Turntable::REAL.accuracy(),
        ..FitOptions::default()
    };
    assert!(declared.stand_accuracy.has_shared_errors());
    let (mut with, mut without) = (Sums::new(), Sums::new());
    // The shared errors are drawn once per seed: twenty seeds pooled, so
    // that the RMS is over stands as well as samples.
    for seed in 1..=20 {
        add_seed_as(&model, &declared, seed, |cal| {
            let fitted = cal.record.shared_errors_fitted.as_ref();
            assert!(fitted.is_some(), "declared, so fitted");
            vec![(cal, &mut with)]
        });
        add_seed(&model, &undeclared, seed, &mut without);
    }
    let (with, without) = (rms_lines(with), rms_lines(without));
    assert!(with.len() >= 11, "test inclinations: {with:?}");
    for ((band, w, _), (_, wo, _)) in with.iter().zip(&without) {
        eprintln!("{band:7.3}°: error/sigma declared {w:.3?}, undeclared {wo:.3?}");
    }
    for (band, w, _) in &with {
        for z in w {
            assert!((0.9..=1.1).contains(z), "{band}°: error/sigma {w:?}");
        }
    }
    let undeclared_worst = without.iter().map(|l| l.1[0]).fold(0.0, f64::max);
    assert!(undeclared_worst > 1.1, "undeclared: {without:?}");
}

/// The declared shared errors widen the inclination sigma of the stages
/// fitted to a band's references by what those take in and their held-out
/// residuals do not show: what is left of them after the fit took them out
/// of the references, the offset's variance and the wobble's sin² I share
/// (`StandAccuracy::shared_variance_taken_in`), each narrower than
/// declared. EF+PF
/// (which takes no reference's angle) and every tool-face sigma stay
/// (but for the debiasing of the radial component).
#[test]
fn shared_stand_errors_widen_the_reference_fitted_stages_alone() {
    let plan = paper_plan();
    let run = simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, 2);
    let options = FitOptions {
        stand_accuracy: Turntable::REAL
            .accuracy()
            .with_shared_degrees([0.0003, 0.0004]),
        ..FitOptions::default()
    };
    let declared = fit(&fit_rows(&run.fit), &options).unwrap();
    let fitted = declared.record.shared_errors_fitted.clone().unwrap();
    let (offset, wobble) = (
        fitted.offset_sigma_at(30.006).unwrap(),
        fitted.wobble_sigma_deg.to_radians(),
    );
    assert!(offset < 0.0003f64.to_radians() && wobble < 0.0004f64.to_radians());
    assert!(offset > 0.0 && wobble > 0.0);
    let mut record = declared.record.clone();
    record.stand_accuracy_deg.as_mut().unwrap().truncate(2);
    record.shared_errors_fitted = None;
    let undeclared = Calibration::from_record(record).unwrap();
    let wobble_share = 30.006f64.to_radians().sin().powi(2);
    let shared = offset.powi(2) + wobble.powi(2) * wobble_share;
    let row = test_rows(&run.test)
        .into_iter()
        .find(|r| (r.reference.inclination.to_degrees() - 30.006).abs() < 1e-3)
        .unwrap();
    for stage in [Stage::Raw, Stage::EfPf, Stage::Tumble, Stage::Balance] {
        let c = declared.correct(&row.accel_g, stage);
        let (with, without) = (declared.sigmas(&c, 1e-5), undeclared.sigmas(&c, 1e-5));
        let added = (with.0.powi(2) - without.0.powi(2)) * c.gravity_g.norm_squared();
        let expected = if stage >= Stage::Tumble { shared } else { 0.0 };
        // (The sample's own inclination sits a little off the band's.)
        assert!(
            (added - expected).abs() < 1e-3 * shared,
            "{stage:?}: {added:e} against {expected:e}"
        );
        // Tool face only through what the inclination's errors add to the
        // radial component's length, a part in 1e8 at 30°.
        assert!((with.1 / without.1 - 1.0).abs() < 1e-6, "{stage:?}");
    }
}

/// Each stage publishes its own held-out error: EF+PF's, much larger at
/// 30°, is not hidden behind the full pipeline's; a stage above the one a
/// band chose publishes the chosen one's, since that is what it applies.
#[test]
fn each_stage_publishes_its_own_error() {
    let plan = paper_plan();
    let run = simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, 1);
    let cal = fit(&fit_rows(&run.fit), &FitOptions::default()).unwrap();
    let band = cal
        .record
        .bands
        .iter()
        .find(|b| (b.inclination_deg - 30.006).abs() < 1e-6)
        .unwrap();
    let chosen = band.validation.as_ref().unwrap().chosen.clone();
    assert_eq!(chosen, "tumble", "seed 1 keeps no cells at 30°");
    let row = test_rows(&run.test)
        .into_iter()
        .find(|r| (r.reference.inclination.to_degrees() - 30.006).abs() < 1e-3)
        .unwrap();
    let sigmas = |stage| {
        let c = cal.correct(&row.accel_g, stage);
        cal.sigmas(&c, cal.noise_g())
    };
    let (efpf, tumble, full) = (
        sigmas(Stage::EfPf),
        sigmas(Stage::Tumble),
        sigmas(Stage::Balance),
    );
    assert!(efpf.0 > 2.0 * tumble.0, "{efpf:?} against {tumble:?}");
    assert_eq!(tumble, full);
}

/// Past the last band (the paper plan's 90°) the live path extrapolates
/// the series; the plan's rotations have stations there, and the fit
/// holds them out by tool-face blocks as it does a band's: the sigma there
/// is what they measured. Five seeds pooled, error over sigma within
/// 0.9..1.1 from 95° to 150° (within 0.85..1.15 at each); the rule for a
/// calibration without those stations (the largest EF+PF error of any
/// band, over the 15° past the last one) is several times too wide there.
/// At vertical the tool-face sigma is half a turn at most.
#[test]
fn past_the_last_band_the_sigma_is_what_its_stations_held_out() {
    let text = std::fs::read_to_string(paper_plan_path()).unwrap();
    let fit_part = &text[..text.find("\ntest:").unwrap()];
    let beyond = format!(
        "{fit_part}\ntest:\n  - name: beyond\n    inclinations_deg: [95, 105, 120, 150]\n    toolfaces_deg: {{from: 5, to: 355, step: 10}}\n"
    );
    let plan = Plan::from_yaml("beyond.yaml", &beyond).unwrap();
    // Per test inclination (mdeg): squares of error over sigma, dI and dT,
    // measured and by the rule without the stations; and samples.
    let mut sums: BTreeMap<i64, ([[f64; 2]; 2], f64)> = BTreeMap::new();
    for seed in 1..=5 {
        let run = simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, seed);
        let cal = fit(&fit_rows(&run.fit), &FitOptions::default()).unwrap();
        let measured = cal.record.beyond_last_band.as_ref().unwrap();
        assert_eq!(measured.from_deg, 90.0);
        assert_eq!(measured.scores[0].stations, 36, "{measured:?}");
        let mut record = cal.record.clone();
        record.beyond_last_band = None;
        let unmeasured = Calibration::from_record(record).unwrap();
        for row in test_rows(&run.test) {
            let got = cal.correct(&row.accel_g, Stage::Balance);
            let error = [
                got.attitude.inclination - row.truth.inclination,
                angle_difference(got.attitude.toolface, row.truth.toolface),
            ];
            let key = (row.reference.inclination.to_degrees() * 1000.0).round() as i64;
            let e = sums.entry(key).or_default();
            for (j, c) in [&cal, &unmeasured].into_iter().enumerate() {
                let (si, st) = c.sigmas(&got, c.noise_g());
                e.0[j][0] += (error[0] / si).powi(2);
                e.0[j][1] += (error[1] / st).powi(2);
            }
            e.1 += 1.0;
        }
        let vertical = cal.correct(&nalgebra::Vector3::new(0.0, 0.0, -1.0), Stage::Raw);
        let (_, toolface) = cal.sigmas(&vertical, cal.noise_g());
        assert!(toolface <= std::f64::consts::PI, "{toolface}");
    }
    let mut pooled = [[0.0; 2]; 2];
    let mut samples = 0.0;
    for (key, (s, n)) in &sums {
        let z = s.map(|s| s.map(|v| (v / n).sqrt()));
        eprintln!(
            "I {:.3}: error/sigma {:.3?}, by the rule without the stations {:.3?}",
            *key as f64 / 1000.0,
            z[0],
            z[1]
        );
        assert!(
            z[0].iter().all(|z| (0.85..=1.15).contains(z)),
            "I {key} mdeg: {z:?}"
        );
        for j in 0..2 {
            for k in 0..2 {
                pooled[j][k] += s[j][k];
            }
        }
        samples += n;
    }
    let pooled = pooled.map(|s| s.map(|v| (v / samples).sqrt()));
    eprintln!("pooled: {pooled:.3?}");
    assert!(
        pooled[0].iter().all(|z| (0.9..=1.1).contains(z)),
        "{pooled:?}"
    );
    assert!(pooled[1][0] < 0.5, "{pooled:?}");
}

/// The harmonic count across inclination is the one whose series best
/// predicts tool-face blocks of every station it was not fitted to, scored
/// against their references: a score of about 1 says the series predicts to
/// the stated errors, too few harmonics score far worse, and the band
/// interpolation is scored by leaving each interior band out.
#[test]
fn the_harmonic_count_is_chosen_on_held_out_stations() {
    let plan = paper_plan();
    let run = simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, 1);
    let cal = fit(&fit_rows(&run.fit), &FitOptions::default()).unwrap();
    let tumble = cal.record.tumble.as_ref().unwrap();
    let scores = &tumble.cross_validation;
    eprintln!("harmonics {}, scores {scores:?}", tumble.harmonics);
    assert!(scores.len() >= 3, "{scores:?}");
    let best = scores.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    // Least squares' best, unless the most harmonics with the evidence
    // prior took over (the notes say so).
    let taken_over = cal
        .record
        .statistics
        .notes
        .iter()
        .any(|n| n.contains("harmonics with the evidence prior") && n.contains("taken over"));
    let expected = if taken_over { 3 } else { best.0 };
    assert_eq!(
        tumble.harmonics, expected,
        "{:?}",
        cal.record.statistics.notes
    );
    assert!(best.1 < 1.2, "{scores:?}");
    assert!(scores[0].1 > 3.0 * best.1, "{scores:?}");
    let notes = &cal.record.statistics.notes;
    let interpolation = notes
        .iter()
        .find(|n| n.starts_with("band interpolation"))
        .unwrap_or_else(|| panic!("{notes:?}"));
    // Every interior band predicted from the others within 1.2 of the stated errors.
    let each: Vec<f64> = interpolation
        .split(": ")
        .nth(1)
        .unwrap()
        .split(", ")
        .map(|b| b.split(' ').nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(
        each.len() >= 4 && each.iter().all(|s| *s < 1.2),
        "{interpolation}"
    );
}

/// Within a few noise sigmas of vertical the measured radial component
/// is lengthened by the errors across it; taken as it is, the tool-face
/// sigma came out too small (error over sigma about 1.5 one noise sigma
/// from vertical). Debiased, it stays honest down to there; at vertical
/// itself, where tool face has no truth, it is at most the RMS of a
/// uniform angle.
#[test]
fn a_noise_sigma_from_vertical_the_toolface_sigma_is_still_honest() {
    use tiltcal::core::attitude::Attitude;
    use tiltcal::core::calibration::UNDEFINED_TOOLFACE_SIGMA;
    use tiltcal::core::record::CalibrationRecord;
    use tiltcal::sim::rng::Rng;
    let noise = 1e-5;
    let cal = Calibration::from_record(CalibrationRecord::identity("now", noise)).unwrap();
    let mut rng = Rng::new(7);
    for radial_in_sigmas in [1.0, 2.0, 3.0, 5.0, 30.0] {
        let radial = radial_in_sigmas * noise;
        let truth = nalgebra::Vector3::new(radial, 0.0, -(1.0 - radial * radial).sqrt());
        let truth_toolface = Attitude::from_gravity(&truth).toolface;
        let (mut published, mut measured_as_is) = (0.0, 0.0);
        let samples = 20_000;
        for _ in 0..samples {
            let sample = truth + nalgebra::Vector3::from_fn(|_, _| noise * rng.normal());
            let got = cal.correct(&sample, Stage::Raw);
            let error = angle_difference(got.attitude.toolface, truth_toolface);
            let (_, sigma) = got.sigmas(noise);
            assert!(sigma <= UNDEFINED_TOOLFACE_SIGMA, "{sigma}");
            let as_is = noise / got.gravity_g.xy().norm();
            published += (error / sigma).powi(2);
            measured_as_is += (error / as_is).powi(2);
        }
        let published = (published / f64::from(samples)).sqrt();
        let measured_as_is = (measured_as_is / f64::from(samples)).sqrt();
        eprintln!("{radial_in_sigmas} σ: {published:.3} (as measured {measured_as_is:.3})");
        assert!(
            (0.88..=1.12).contains(&published),
            "{radial_in_sigmas}: {published}"
        );
        if radial_in_sigmas == 1.0 {
            assert!(measured_as_is > 1.3, "{measured_as_is}");
        }
    }
}

/// A measurement past the last band holds where its stations were: past
/// the last of them the sigma rises over 15° to the conservative bound
/// (never below what was measured), and one whose stations start more
/// than 15° past the last band is not used at all; nor is one below the
/// last band's own error. (The paper plan's
/// reach from 92° to 180°; here they are said to end at 110°.)
#[test]
fn a_measurement_past_the_last_band_holds_only_where_its_stations_were() {
    let plan = paper_plan();
    let run = simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, 3);
    let cal = fit(&fit_rows(&run.fit), &FitOptions::default()).unwrap();
    let as_recorded = |edit: &dyn Fn(&mut tiltcal::core::record::BeyondRecord)| {
        let mut record = cal.record.clone();
        if let Some(b) = record.beyond_last_band.as_mut() {
            edit(b);
        } else {
            panic!("the paper plan measures past its last band");
        }
        Calibration::from_record(record).unwrap()
    };
    let unmeasured = {
        let mut record = cal.record.clone();
        record.beyond_last_band = None;
        Calibration::from_record(record).unwrap()
    };
    let near = as_recorded(&|b| b.inclinations_deg = [92.0, 110.0]);
    let late = as_recorded(&|b| b.inclinations_deg = [110.0, 180.0]);
    let sigma_at = |c: &Calibration, degrees: f64| {
        let i = degrees.to_radians();
        let g = nalgebra::Vector3::new(i.sin() * 0.6, i.sin() * 0.8, -i.cos());
        let at = tiltcal::core::calibration::Corrected {
            gravity_g: g,
            attitude: tiltcal::core::attitude::Attitude::from_gravity(&g),
            band: 0,
            quadrant: 0,
            stage: Stage::Balance,
            versine: 1.0 - i.cos(),
        };
        c.sigmas(&at, c.noise_g())
    };
    let close = |a: (f64, f64), b: (f64, f64)| {
        (a.0 - b.0).abs() <= 1e-9 * b.0 && (a.1 - b.1).abs() <= 1e-9 * b.1
    };
    for degrees in [95.0, 105.0, 110.0] {
        assert!(close(sigma_at(&near, degrees), sigma_at(&cal, degrees)));
    }
    for degrees in [126.0, 150.0] {
        let (measured, bound) = (sigma_at(&cal, degrees), sigma_at(&unmeasured, degrees));
        let want = (measured.0.max(bound.0), measured.1.max(bound.1));
        let got = sigma_at(&near, degrees);
        assert!(close(got, want), "{degrees}: {got:?} against {want:?}");
        assert!(
            got.0 > 2.0 * measured.0,
            "{degrees}: {got:?} against {measured:?}"
        );
    }
    for degrees in [95.0, 120.0, 150.0] {
        assert!(close(
            sigma_at(&late, degrees),
            sigma_at(&unmeasured, degrees)
        ));
    }
    // Stations that held out nothing beyond the stated errors leave the
    // last band's own error, not the noise alone.
    let nothing = as_recorded(&|b| {
        for s in &mut b.scores {
            s.sigma_g = Some([0.0, 0.0]);
        }
    });
    let (at_band, past) = (sigma_at(&nothing, 90.0), sigma_at(&nothing, 130.0));
    assert!(
        (past.0 - at_band.0).abs() <= 1e-9 * at_band.0,
        "{past:?} against {at_band:?}"
    );
    let radial = 130f64.to_radians().sin();
    assert!(
        (past.1 * radial - at_band.1).abs() <= 1e-9 * at_band.1,
        "{past:?} against {at_band:?}"
    );
    // (That band's own error is not 0 along tool face on this seed.)
    assert!(at_band.1 > nothing.noise_g() * 1.01, "{at_band:?}");
}

/// Stations past the last band in one rotation plane (two tool-face
/// blocks) say nothing of the tool faces between: the file keeps no
/// measurement, and the fit says why.
#[test]
fn stations_past_the_last_band_in_one_plane_are_not_kept_as_a_measurement() {
    let plan = paper_plan();
    let run = simulate_run(&plan, &ErrorModel::default(), Turntable::REAL, 2);
    let rows: Vec<_> = fit_rows(&run.fit)
        .into_iter()
        .filter(|r| {
            let past = r.reference.inclination.to_degrees() > 91.0;
            let toolface = r.reference.toolface.to_degrees().rem_euclid(180.0);
            !past || (1.0..=179.0).contains(&toolface)
        })
        .collect();
    let cal = fit(&rows, &FitOptions::default()).unwrap();
    assert!(cal.record.beyond_last_band.is_none());
    let notes = cal.record.statistics.notes.join("\n");
    assert!(
        notes.contains("2 tool-face blocks, fewer than the 3 needed"),
        "{notes}"
    );
}
