//! What the series leaves at a band is shrunk toward the series by how far
//! it stands out of the band fit's own estimation error: where the series
//! already carries the sensor's shape (family a, one harmonic), the
//! residuals are noise and go; where it cannot (family b's load drift in
//! other shapes, on an ideal stand), they stand out and stay.

use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment::{fit_rows, simulate_run};
use tiltcal::sim::{ErrorModel, Family, Turntable};

/// The shrink factor of every band, from the fit's note.
fn factors(family: Family, turntable: Turntable, seed: u64) -> Vec<f64> {
    let path = format!("{}/params/paper_plan.yaml", env!("CARGO_MANIFEST_DIR"));
    let plan = Plan::from_yaml(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
    let model = ErrorModel::family(family, None);
    let run = simulate_run(&plan, &model, turntable, seed);
    let options = FitOptions {
        stand_accuracy: turntable.accuracy(),
        ..FitOptions::default()
    };
    let cal = fit(&fit_rows(&run.fit), &options).unwrap();
    let note = cal
        .record
        .statistics
        .notes
        .iter()
        .find(|n| n.starts_with("band residuals shrunk"))
        .unwrap_or_else(|| panic!("no shrink note in {:?}", cal.record.statistics.notes))
        .clone();
    eprintln!("{note}");
    note.split('×')
        .skip(1)
        .map(|s| s[..4].parse().unwrap())
        .collect()
}

#[test]
fn band_residuals_shrink_where_they_are_noise_and_stay_where_they_are_not() {
    let real = factors(Family::A, Turntable::REAL, 1);
    assert!(real.len() >= 5, "{real:?}");
    assert!(
        real.iter().filter(|f| **f < 0.5).count() >= 3,
        "(a), real stand: {real:?}"
    );
    let b = factors(Family::B, Turntable::Ideal, 1);
    assert!(
        b.iter().filter(|f| **f > 0.9).count() >= 3,
        "(b), ideal stand: {b:?}"
    );
}
