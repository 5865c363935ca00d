//! A real sensor: imu_tk's public Xsens recording (raw counts at 100 Hz, a
//! tool placed by hand in many orientations), calibrated without a stand.
//! The bounds are imu_tk's own calibration of the same data (its paper's
//! method, at g = 9.81744 m/s²): relative |g| error RMS 1.14e-4, max 2.57e-4.

mod common;

use common::{s, tiltcal};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tiltcal::core::calibration::Stage;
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

fn write_recording(path: &Path, times: &[f64], samples: &[Vector3<f64>]) {
    let mut text = String::from("time_s,ax,ay,az\n");
    for (t, a) in times.iter().zip(samples) {
        text.push_str(&format!("{t},{},{},{}\n", a.x, a.y, a.z));
    }
    std::fs::write(path, text).unwrap();
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// `fit --reference-free`, `check` and `correct` on the real recording, as
/// a service crew would run them.
#[test]
fn the_command_line_fits_checks_and_corrects_the_real_recording() {
    let d = common::tmp("xsens_cli");
    let (times, samples) = xsens();
    let rec = d.join("xsens.csv");
    write_recording(&rec, &times, &samples);
    let cal = d.join("cal.yaml");
    let o = tiltcal(&[
        "fit",
        "--reference-free",
        "--input",
        s(&rec),
        "--output",
        s(&cal),
        "--gravity-mps2",
        "9.81744",
        "--input-unit",
        "counts",
    ]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("38 static intervals") && err.contains("misalignment"),
        "{err}"
    );
    let loaded = tiltcal::io::calfile::load(s(&cal)).unwrap();
    assert!(loaded.is_reference_free());
    assert_eq!(loaded.best_stage(), Stage::EfPf);
    assert_eq!(loaded.input_unit(), "counts");
    assert!(loaded.record.statistics.notes[0].contains("misalignment to the tool axes"));
    // The check passes at the recording's gravity, with a report.
    let report = d.join("check.html");
    let o = tiltcal(&[
        "check",
        "--calibration",
        s(&cal),
        "--input",
        s(&rec),
        "--gravity-mps2",
        "9.81744",
        "--report",
        s(&report),
    ]);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", text(&o.stderr));
    assert!(out.contains("PASS: 38 of 38"), "{out}");
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(html.contains("<svg") && html.contains("PASS"), "report");
    // At standard gravity every interval is 1.1e-3 off: within 0.002, not 0.0005.
    let o = tiltcal(&[
        "check",
        "--calibration",
        s(&cal),
        "--input",
        s(&rec),
        "--tolerance",
        "0.0005",
        "--gravity-mps2",
        "9.80665",
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o.stdout));
    assert!(
        text(&o.stdout).contains("FAIL: 0 of 38"),
        "{}",
        text(&o.stdout)
    );
    // `correct` applies it as the efpf stage by default, in m/s² at 9.81744.
    let out = d.join("out.csv");
    let o = tiltcal(&[
        "correct",
        "--calibration",
        s(&cal),
        "--input",
        s(&rec),
        "--output",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("warning") && text(&o.stderr).contains("efpf"));
    let rows = std::fs::read_to_string(&out).unwrap();
    assert_eq!(rows.lines().count(), 51_176);
    let stages: Vec<&str> = rows
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap())
        .collect();
    assert!(stages.iter().all(|s| *s == "1"), "stage column");
}

/// Recordings that cannot be calibrated are refused naming the file and
/// why, and nothing is written.
#[test]
fn recordings_without_enough_rest_or_orientations_are_refused() {
    let d = common::tmp("xsens_bad");
    let (times, samples) = xsens();
    let cal = d.join("cal.yaml");
    let fit = |rec: &Path| {
        tiltcal(&[
            "fit",
            "--reference-free",
            "--input",
            s(rec),
            "--output",
            s(&cal),
        ])
    };
    // Only the first 50 s: the tool rests in one orientation (it moves at 55 s).
    let first = times.iter().take_while(|&&t| t < 50.0).count();
    let one = d.join("one.csv");
    write_recording(&one, &times[..first], &samples[..first]);
    let o = fit(&one);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("one.csv")
            && err.contains("needs at least 12")
            && err.contains("has 1 distinct"),
        "{err}"
    );
    assert!(!cal.exists());
    // Always moving: a sine on every axis, no rest at all.
    let moving: Vec<Vector3<f64>> = times
        .iter()
        .map(|t| Vector3::new((t * 3.0).sin(), (t * 2.1).cos(), (t * 1.3).sin()) * 4000.0)
        .collect();
    let (t_short, m_short) = (&times[..6000], &moving[..6000]);
    let restless = d.join("restless.csv");
    write_recording(&restless, t_short, m_short);
    let o = fit(&restless);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("restless.csv"), "{err}");
    assert!(!cal.exists());
    // Time that goes back names the line and the column.
    let mut back = times[..500].to_vec();
    back[300] = back[299];
    let bad = d.join("back.csv");
    write_recording(&bad, &back, &samples[..500]);
    let o = fit(&bad);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("back.csv:302") && err.contains("time_s"),
        "{err}"
    );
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

/// What a hostile or careless user tried: each refused with exit 1 or 2 in
/// bounded time, nothing panics, and a device stays a device.
#[test]
fn absurd_settings_devices_and_units_are_refused_or_handled() {
    let d = common::tmp("xsens_hostile");
    let (times, samples) = xsens();
    let rec = d.join("xsens.csv");
    write_recording(&rec, &times, &samples);
    let cal = d.join("cal.yaml");
    let fit = |extra: &[&str]| {
        let mut args = vec![
            "fit",
            "--reference-free",
            "--input",
            s(&rec),
            "--output",
            s(&cal),
        ];
        args.extend_from_slice(extra);
        tiltcal(&args)
    };
    let code = |o: &Output| (o.status.code(), text(&o.stderr));
    // Absurd detector settings: a bad command line (2), not a panic.
    for bad in [
        ["--window-s", "1e17"],
        ["--threshold", "0"],
        ["--min-interval-s", "NaN"],
    ] {
        let (c, err) = code(&fit(&bad));
        assert_eq!(c, Some(2), "{bad:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(fit(&["--gravity-mps2", "9.81744"]).status.success());
    // A report onto a device is written into it, never replacing it.
    let o = tiltcal(&[
        "check",
        "--calibration",
        s(&cal),
        "--input",
        s(&rec),
        "--report",
        "/dev/null",
    ]);
    assert!(
        o.status.code() == Some(0) || o.status.code() == Some(3),
        "{}",
        text(&o.stderr)
    );
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    // Endless input (a device, a binary file) and key files are bounded.
    let o = tiltcal(&["check", "--calibration", s(&cal), "--input", "/dev/zero"]);
    let (c, err) = code(&o);
    assert_eq!(c, Some(1), "{err}");
    assert!(err.contains("a line longer than the limit"), "{err}");
    let o = tiltcal(&[
        "check",
        "--calibration",
        s(&cal),
        "--input",
        s(&rec),
        "--trusted-key",
        "/dev/zero",
    ]);
    let (c, err) = code(&o);
    assert!(c == Some(1) && err.contains("not a key file"), "{err}");
    // Time in nanoseconds read as seconds is refused, not 869 intervals.
    let ns: Vec<f64> = times.iter().map(|t| t * 1e9).collect();
    let rec_ns = d.join("ns.csv");
    write_recording(&rec_ns, &ns[..5000], &samples[..5000]);
    let o = tiltcal(&[
        "fit",
        "--reference-free",
        "--input",
        s(&rec_ns),
        "--output",
        s(&d.join("ns.yaml")),
    ]);
    let (c, err) = code(&o);
    assert!(
        c == Some(1) && err.contains("is time_s in seconds"),
        "{err}"
    );
    // A stand calibration (m/s²) on counts: a unit error, not a failed check.
    let stand = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/example_calibration.yaml"
    );
    let o = tiltcal(&["check", "--calibration", stand, "--input", s(&rec)]);
    let (c, err) = code(&o);
    assert!(
        c == Some(1) && err.contains("takes samples in m/s^2"),
        "{err}"
    );
}

/// The second hostile pass: outputs inside the input, one-sided tilts, an
/// overflowing glitch, and `correct` in another unit.
#[test]
fn outputs_inside_inputs_narrow_tilts_and_wrong_units_are_refused() {
    let d = common::tmp("xsens_second");
    let (times, samples) = xsens();
    let rec = d.join("xsens.csv");
    write_recording(&rec, &times, &samples);
    let cal = d.join("cal.yaml");
    let fit = |input: &Path| {
        tiltcal(&[
            "fit",
            "--reference-free",
            "--input",
            s(input),
            "--output",
            s(&cal),
            "--gravity-mps2",
            "9.81744",
        ])
    };
    // A glitch whose square overflows is named, not a NaN in the table.
    let mut glitched = samples.clone();
    glitched[20_000] = Vector3::repeat(1e200);
    let bad = d.join("glitch.csv");
    write_recording(&bad, &times, &glitched);
    let o = fit(&bad);
    assert!(
        o.status.code() == Some(1) && text(&o.stderr).contains("sample 20000"),
        "{}",
        text(&o.stderr)
    );
    // Tilts to one side only: the ellipsoid is not determined, refused.
    let (mut t, mut a) = (Vec::new(), Vec::new());
    // Two rings, at 30° and 60°, with a few counts of bias per station.
    let mut lcg = 12345u64;
    let mut jitter = || {
        lcg = lcg
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (lcg >> 40) as f64 / (1u64 << 24) as f64 * 6.0 - 3.0
    };
    for k in 0..24 {
        let incl = if k % 2 == 0 { 30f64 } else { 60f64 }.to_radians();
        let face = k as f64 * 15f64.to_radians();
        let g = Vector3::new(incl.sin() * face.cos(), incl.sin() * face.sin(), incl.cos()) * 4000.0;
        let bias = Vector3::new(jitter(), jitter(), jitter());
        for i in 0..300 {
            t.push((k * 400 + i) as f64 * 0.01);
            a.push(g + bias + Vector3::new(jitter(), jitter(), jitter()));
        }
    }
    let narrow = d.join("narrow.csv");
    write_recording(&narrow, &t, &a);
    let o = fit(&narrow);
    let err = text(&o.stderr);
    assert!(
        o.status.code() == Some(1) && err.contains("turn the tool through all directions"),
        "{err}"
    );
    assert!(fit(&rec).status.success());
    // `correct` of counts with a stand calibration (m/s²): a unit error, no output.
    let stand = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/example_calibration.yaml"
    );
    let out = d.join("out.csv");
    let o = tiltcal(&[
        "correct",
        "--calibration",
        stand,
        "--input",
        s(&rec),
        "--output",
        s(&out),
    ]);
    let err = text(&o.stderr);
    assert!(
        o.status.code() == Some(1) && err.contains("takes samples in m/s^2"),
        "{err}"
    );
    assert!(!out.exists());
    // A stale temporary file of a killed run is removed by the next one.
    let stale = d.join(".out.csv.tmp4000000000");
    std::fs::write(&stale, "partial").unwrap();
    let o = tiltcal(&[
        "correct",
        "--calibration",
        s(&cal),
        "--input",
        s(&rec),
        "--output",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(!stale.exists());
    // `check` defaults to the calibration's own gravity.
    let o = tiltcal(&["check", "--calibration", s(&cal), "--input", s(&rec)]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stdout));
}
