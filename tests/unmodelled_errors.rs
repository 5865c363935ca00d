//! Sensor errors none of the simulator's families has, found by an
//! independent simulator: the fit must take them where its data shows
//! them, and the stage or choice before must fail the same bound.
//!
//! The sensor here is written out in the test: a linear triad (scale,
//! bias, misalignment) plus one term of another form, on a real stand
//! (whole 0.018° counts read back, 0.001° 1σ positioning in inclination
//! and tool face per station), 8 samples a station of 10 µg noise. It is
//! scored on noise-free samples at the true test attitudes, so that what
//! is measured is the calibration's own error.

use nalgebra::{Matrix3, Vector3};
use tiltcal::core::attitude::Attitude;
use tiltcal::core::calibration::{Calibration, Stage};
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::core::stations::FitRow;
use tiltcal::io::plan::Plan;
use tiltcal::sim::rng::Rng;

fn paper_plan() -> Plan {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/params/paper_plan.yaml");
    Plan::from_yaml(path, &std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A linear triad of the paper's size, and `extra(g)` (g) on top.
struct Sensor {
    matrix: Matrix3<f64>,
    bias: Vector3<f64>,
    extra: fn(&Vector3<f64>) -> Vector3<f64>,
}

impl Sensor {
    fn new(rng: &mut Rng, extra: fn(&Vector3<f64>) -> Vector3<f64>) -> Self {
        let matrix = Matrix3::from_fn(|r, c| {
            if r == c {
                1.0 + rng.symmetric(2e-3)
            } else {
                rng.symmetric(5e-3)
            }
        });
        let bias = Vector3::from_fn(|_, _| rng.symmetric(5e-4));
        Self {
            matrix,
            bias,
            extra,
        }
    }

    fn read(&self, g: &Vector3<f64>) -> Vector3<f64> {
        self.matrix * g + self.bias + (self.extra)(g)
    }
}

const COUNT_DEG: f64 = 0.018;
const STAND_DEG: f64 = 0.001;
const NOISE_G: f64 = 1e-5;
const SAMPLES: usize = 8;

/// The plan's fit stations on the real stand: each commanded angle read
/// back in whole counts, the tool where the stand put it.
fn fit_rows(sensor: &Sensor, rng: &mut Rng) -> Vec<FitRow> {
    let counts = |deg: f64| (deg / COUNT_DEG).round() * COUNT_DEG;
    let mut rows = Vec::new();
    for commanded in paper_plan().fit_stations() {
        let reference = Attitude::from_degrees(
            counts(commanded.inclination.to_degrees()),
            counts(commanded.toolface.to_degrees()),
        );
        let truth = Attitude::from_degrees(
            reference.inclination.to_degrees() + STAND_DEG * rng.normal(),
            reference.toolface.to_degrees() + STAND_DEG * rng.normal(),
        );
        let clean = sensor.read(&truth.gravity());
        for _ in 0..SAMPLES {
            let noise = Vector3::from_fn(|_, _| NOISE_G * rng.normal());
            rows.push(FitRow {
                accel_g: clean + noise,
                reference,
            });
        }
    }
    rows
}

/// At the plan's test attitudes of `inclination_deg`, noise-free: the
/// mean and the RMS of dI (radians) after `stage`.
fn inclination_error(
    cal: &Calibration,
    sensor: &Sensor,
    inclination_deg: f64,
    stage: Stage,
) -> (f64, f64) {
    let errors: Vec<f64> = paper_plan()
        .test_stations()
        .into_iter()
        .filter(|a| (a.inclination.to_degrees() - inclination_deg).abs() < 1e-6)
        .map(|truth| {
            let corrected = cal.correct(&sensor.read(&truth.gravity()), stage);
            corrected.attitude.inclination - truth.inclination
        })
        .collect();
    assert!(errors.len() >= 36, "{} test points", errors.len());
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    (mean, rms)
}

/// A scale of the tool-axis sensor that changes with its load as sin² 2I
/// (35 ppm at 45°): five harmonics in I, more than the series across
/// inclination has, so the series cannot take it. Each tumble's
/// references, though, all lean one way against the series: the band's
/// mean tilt over it is one number, which its held-out blocks take.
#[test]
fn a_band_whose_references_lean_one_way_takes_its_mean_tilt() {
    fn load_scale(g: &Vector3<f64>) -> Vector3<f64> {
        let inclination = (-g.z).clamp(-1.0, 1.0).acos();
        Vector3::new(0.0, 0.0, 35e-6 * (2.0 * inclination).sin().powi(2) * g.z)
    }
    let mut worst_before: f64 = 0.0;
    let mut worst_after: f64 = 0.0;
    for seed in [3, 11] {
        let mut rng = Rng::new(seed);
        let sensor = Sensor::new(&mut rng, load_scale);
        let cal = fit(&fit_rows(&sensor, &mut rng), &FitOptions::default()).unwrap();
        for band in [30.006, 59.994] {
            let (efpf, _) = inclination_error(&cal, &sensor, band, Stage::EfPf);
            let (full, _) = inclination_error(&cal, &sensor, band, Stage::Balance);
            eprintln!(
                "seed {seed}, {band}°: mean dI {:.2} µrad after EF+PF, {:.2} after the fit",
                efpf * 1e6,
                full * 1e6
            );
            worst_before = worst_before.max(efpf.abs());
            worst_after = worst_after.max(full.abs());
        }
    }
    // 17.5 µrad a station's reference, 2.1 µrad the mean of a tumble's 72.
    assert!(
        worst_before > 8e-6,
        "EF+PF leaves too little to correct: {worst_before:e}"
    );
    assert!(
        worst_after < 0.6 * worst_before,
        "the bands' mean tilt not taken: {worst_after:e} of {worst_before:e} rad"
    );
}

/// A product of the transverse accelerations on the tool-axis sensor
/// (`K_po a_x a_y` of IEEE Std 1293's full model, 25 µg/g²): a 2T of the
/// tool axis, second-order like the transverse axes' 2T. The second-order
/// prior takes the tool axis too where the held-out blocks find it; held
/// off the tool axis, the same fit leaves it in dI at 59.994°.
#[test]
fn a_second_order_2t_on_the_tool_axis_is_taken() {
    fn cross_product(g: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, 25e-6 * g.x * g.y)
    }
    for seed in [5, 17, 23, 31] {
        let mut rng = Rng::new(seed);
        let sensor = Sensor::new(&mut rng, cross_product);
        let rows = fit_rows(&sensor, &mut rng);
        let cal = fit(&rows, &FitOptions::default()).unwrap();
        let off_axis = FitOptions {
            toolface_axial: Some(false),
            ..FitOptions::default()
        };
        let held_off = fit(&rows, &off_axis).unwrap();
        let (_, with) = inclination_error(&cal, &sensor, 59.994, Stage::Balance);
        let (_, without) = inclination_error(&held_off, &sensor, 59.994, Stage::Balance);
        eprintln!(
            "seed {seed}: dI RMS at 59.994° {:.2} µrad, {:.2} held off the tool axis",
            with * 1e6,
            without * 1e6
        );
        // The term is 8 µrad of 2T in dI there, 5.7 RMS.
        assert!(without > 3e-6, "seed {seed}: {without:e} rad held off");
        assert!(
            with < 0.75 * without,
            "seed {seed}: {with:e} rad against {without:e} held off the tool axis"
        );
    }
}
