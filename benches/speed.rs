//! Speed of the live correction and of a full refit, single thread.
//! A plain harness (no criterion) keeps the build lean: each figure is the
//! median of repeated timed batches, with the spread shown.
//!
//!     cargo bench --bench speed

use std::hint::black_box;
use std::time::Instant;
use tiltcal::core::calibration::Stage;
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment::{every_term_calibration, fit_rows, with_every_term_set};
use tiltcal::sim::{ErrorModel, Family, Turntable};

fn median(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2], v[v.len() - 1])
}

fn main() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    let plan = Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap();
    // Every term of the live path: harmonics and balance cells.
    let (cal, run) = every_term_calibration(&plan, 1);
    let rows = fit_rows(&run.fit);
    // The live path leaves out series terms that are 0: the same
    // calibration with every term set is its worst case.
    let densest = with_every_term_set(&cal);
    let samples: Vec<_> = run.test.iter().map(|s| s.accel_g).collect();
    assert_eq!(
        cal.best_stage(),
        Stage::Balance,
        "the timed calibration must have balance cells"
    );
    assert!(
        cal.tumble.as_ref().is_some_and(|t| t.has_periodic()),
        "the timed calibration must have tool-face harmonics"
    );

    // The live path publishes the sigmas with every sample; without them
    // in the same run, to show what they cost.
    for (stage, sigmas, cal, what) in [
        (Stage::EfPf, true, &cal, ""),
        (Stage::Tumble, true, &cal, ""),
        (Stage::Balance, true, &cal, ""),
        (Stage::Balance, false, &cal, ""),
        (Stage::Balance, true, &densest, ", every series term set"),
    ] {
        let mut per_sample = Vec::new();
        for _ in 0..31 {
            let start = Instant::now();
            let mut acc = 0.0;
            for _ in 0..20 {
                for e in &samples {
                    let c = cal.correct(black_box(e), stage);
                    acc += c.attitude.toolface;
                    if sigmas {
                        let (sigma_i, sigma_t) = cal.sigmas(&c, cal.noise_g());
                        acc += sigma_i + sigma_t;
                    }
                }
            }
            black_box(acc);
            per_sample.push(start.elapsed().as_nanos() as f64 / (20 * samples.len()) as f64);
        }
        let (lo, mid, hi) = median(per_sample);
        println!(
            "correct ({:>7}) {} sigmas{what} per sample: median {mid:.1} ns (min {lo:.1}, max {hi:.1}; 31 batches of {})",
            stage.name(),
            if sigmas { "with" } else { "without" },
            20 * samples.len()
        );
    }

    // Where a stand declares errors its stations share, the fit takes
    // them out of the references first (`core::stand_errors`).
    let shared = FitOptions {
        stand_accuracy: Turntable::REAL.declared_accuracy(&ErrorModel::family(Family::C, None)),
        ..FitOptions::default()
    };
    for (options, what) in [
        (FitOptions::default(), ""),
        (shared, ", the stand's shared errors declared and fitted"),
    ] {
        let mut refit = Vec::new();
        for _ in 0..21 {
            let start = Instant::now();
            black_box(fit(black_box(&rows), &options).unwrap());
            refit.push(start.elapsed().as_secs_f64() * 1e3);
        }
        let (lo, mid, hi) = median(refit);
        println!(
            "full refit of {} rows ({} stations){what}: median {mid:.2} ms (min {lo:.2}, max {hi:.2}; 21 runs)",
            rows.len(),
            cal.record.statistics.stations
        );
    }
}
