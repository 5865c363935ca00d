//! A real sensor: imu_tk's public Xsens recording (raw counts at 100 Hz, a
//! tool placed by hand in many orientations), calibrated without a stand.
//! The bounds are imu_tk's own calibration of the same data (its paper's
//! method, at g = 9.81744 m/s²): relative |g| error RMS 1.14e-4, max 2.57e-4.

use nalgebra::Vector3;
use std::path::PathBuf;
use std::process::Command;
use tiltcal::core::intervals::{DetectorSettings, detect};
use tiltcal::core::reference_free::{fit, rms_and_max};

fn recording_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/xsens_acc.mat.gz")
}

/// The recording as times and raw counts (its format: see its README).
fn xsens() -> (Vec<f64>, Vec<Vector3<f64>>) {
    let path = recording_path();
    let out = Command::new("gzip")
        .arg("-dc")
        .arg(&path)
        .output()
        .unwrap_or_else(|e| panic!("gzip -dc {}: {e}", path.display()));
    assert!(out.status.success(), "gzip -dc {}", path.display());
    let text = String::from_utf8(out.stdout).unwrap();
    let mut times = Vec::new();
    let mut samples = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap_or_else(|e| panic!("line {}: {e}", n + 1)))
            .collect();
        assert_eq!(v.len(), 4, "line {}", n + 1);
        times.push(v[0]);
        samples.push(Vector3::new(v[1], v[2], v[3]));
    }
    (times, samples)
}

/// The recording in the recording-CSV layout (time_s,ax,ay,az), for the CLI.
pub fn write_recording_csv(path: &std::path::Path) {
    let (times, samples) = xsens();
    let mut text = String::from("time_s,ax,ay,az\n");
    for (t, a) in times.iter().zip(&samples) {
        text.push_str(&format!("{t},{},{},{}\n", a.x, a.y, a.z));
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn the_xsens_recording_is_calibrated_as_well_as_imu_tk_does() {
    let (times, samples) = xsens();
    assert_eq!(samples.len(), 51_175);
    let found = detect(&times, &samples, &DetectorSettings::default()).unwrap();
    let n = found.intervals.len();
    eprintln!(
        "{n} static intervals (floor {:.3e}, limit {:.3e}, window {} samples)",
        found.floor, found.limit, found.window_samples
    );
    assert!(n >= 36, "found {n} static intervals, imu_tk's detector 38");
    let calibration = fit(&found.intervals).unwrap();
    let (rms, max) = rms_and_max(&calibration.residuals);
    let (held_rms, held_max) = rms_and_max(&calibration.held_out);
    eprintln!(
        "relative |g| error: rms {rms:.3e}, max {max:.3e}; held out: rms {held_rms:.3e}, max {held_max:.3e}; {} orientations",
        calibration.orientations
    );
    assert!(
        rms <= 1.14e-4 && max <= 2.57e-4,
        "rms {rms:.3e}, max {max:.3e}"
    );
    assert!(
        held_rms <= 1.6e-4,
        "leave-one-interval-out rms {held_rms:.3e}"
    );
    // Before the fit (the raw counts scaled by one number) the error is far
    // larger: the bound is not met by doing nothing.
    let raw: Vec<f64> = found
        .intervals
        .iter()
        .map(|i| (i.mean - calibration.zero).norm() * calibration.g_per_unit - 1.0)
        .collect();
    let (raw_rms, _) = rms_and_max(&raw);
    assert!(raw_rms > 10.0 * 1.14e-4, "{raw_rms:.3e}");
}
