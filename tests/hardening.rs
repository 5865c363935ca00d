//! What a careless or hostile user did to tiltcal, each turned into a test:
//! absurd numbers, non-finite values behind a correct checksum, outputs that
//! are the input. Every command runs bounded in time, so a hang fails the
//! test instead of stalling it.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use tiltcal::app::process::Proc;
use tiltcal::core::recorder::RecordedStation;
use tiltcal::io::journal;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("hardening")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `tiltcal args` for at most `limit`; its exit code (None if it had
/// to be stopped) and its stderr.
fn bounded(args: &[&str], limit: Duration, scratch: &Path) -> (Option<i32>, String) {
    let err = scratch.join(format!("stderr-{}.txt", args.join("_").len()));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tiltcal"));
    cmd.args(args)
        .current_dir(ROOT)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err).unwrap());
    let mut p = Proc::spawn(&mut cmd, "tiltcal").unwrap();
    let code = p.wait_or_stop(limit);
    (code, std::fs::read_to_string(&err).unwrap_or_default())
}

/// `tiltcal fit` of a journal holding `station` alone.
fn fit_journal(d: &Path, station: &RecordedStation) -> (Option<i32>, String) {
    let path = d.join("session-0001.csv");
    std::fs::write(
        &path,
        format!("{}\n{}", journal::HEADER, journal::encode(station)),
    )
    .unwrap();
    let out = d.join("cal.yaml");
    bounded(
        &[
            "fit",
            "--input",
            path.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
        ],
        Duration::from_secs(20),
        d,
    )
}

/// `tiltcal correct` bounded in time, with `extra` options.
fn correct(
    d: &Path,
    cal: &str,
    input: &str,
    output: &str,
    extra: &[&str],
) -> (Option<i32>, String) {
    let mut args = vec![
        "correct",
        "--calibration",
        cal,
        "--input",
        input,
        "--output",
        output,
    ];
    args.extend_from_slice(extra);
    bounded(&args, Duration::from_secs(20), d)
}

fn simulated(name: &str) -> PathBuf {
    let d = dir(name);
    let (code, err) = bounded(
        &[
            "simulate",
            "--seed",
            "3",
            "--output-dir",
            d.to_str().unwrap(),
        ],
        Duration::from_secs(60),
        &d,
    );
    assert_eq!(code, Some(0), "{err}");
    d
}

#[test]
fn a_huge_finite_fit_row_is_refused_at_once_with_its_line_and_column() {
    let d = simulated("huge_row");
    let fit = std::fs::read_to_string(d.join("fit.csv")).unwrap();
    let lines = fit.lines().count();
    for huge in ["1e160", "1e200", "1e250"] {
        let bad = d.join(format!("bad-{huge}.csv"));
        std::fs::write(&bad, format!("{fit}{huge},{huge},{huge},45,45\n")).unwrap();
        let out = d.join("cal.yaml");
        let (code, err) = bounded(
            &[
                "fit",
                "--input",
                bad.to_str().unwrap(),
                "--output",
                out.to_str().unwrap(),
            ],
            Duration::from_secs(20),
            &d,
        );
        assert_eq!(code, Some(1), "{huge}: {err}");
        assert!(
            err.contains(&format!("bad-{huge}.csv:{}: column `ax`", lines + 1))
                && err.contains("beyond the plausible range"),
            "{err}"
        );
        assert!(!out.exists(), "no output is written");
    }
}

#[test]
fn a_journal_row_holding_nan_or_inf_is_refused_with_its_line() {
    let d = dir("nan_journal");
    for bad in [f64::NAN, f64::INFINITY] {
        // A station whose second row holds the value, with a correct check.
        let station = RecordedStation {
            id: 0,
            inclination_deg: 30.0,
            toolface_deg: 15.0,
            samples: vec![[1.0, 2.0, -9.0], [bad, 2.0, -9.0], [1.0, 2.0, -9.0]],
            spread: [1e-4; 3],
            request: String::new(),
        };
        let (code, err) = fit_journal(&d, &station);
        assert_eq!(code, Some(1), "{bad}: {err}");
        assert!(
            err.contains("session-0001.csv:3:") && err.contains("not a finite number"),
            "{err}"
        );
    }
}

#[test]
fn an_implausible_station_in_a_journal_is_refused_by_the_fit_naming_the_row() {
    let d = dir("implausible_journal");
    let station = RecordedStation {
        id: 0,
        inclination_deg: 30.0,
        toolface_deg: 15.0,
        samples: vec![[1e160, 1e160, 1e160]; 8],
        spread: [0.0; 3],
        request: String::new(),
    };
    let (code, err) = fit_journal(&d, &station);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("fit row 0") && err.contains("beyond the plausible range"),
        "{err}"
    );
}

#[test]
fn tiltcal_correct_refuses_a_sample_whose_correction_is_not_finite() {
    let d = simulated("correct_huge");
    let cal = d.join("cal.yaml");
    let (code, err) = bounded(
        &[
            "fit",
            "--input",
            d.join("fit.csv").to_str().unwrap(),
            "--output",
            cal.to_str().unwrap(),
        ],
        Duration::from_secs(60),
        &d,
    );
    assert_eq!(code, Some(0), "{err}");
    for (k, huge) in [
        "1e200,0,-9.8",
        "1e308,1e308,1e308",
        "1.7976931348623157e308,0,0",
    ]
    .iter()
    .enumerate()
    {
        let input = d.join(format!("raw{k}.csv"));
        std::fs::write(&input, format!("ax,ay,az\n0.1,0.2,-9.8\n{huge}\n")).unwrap();
        let out = d.join(format!("out{k}.csv"));
        let (code, err) = correct(
            &d,
            cal.to_str().unwrap(),
            input.to_str().unwrap(),
            out.to_str().unwrap(),
            &[],
        );
        assert_eq!(code, Some(1), "{huge}: {err}");
        assert!(
            err.contains(&format!("raw{k}.csv:3: the correction is not finite")),
            "{err}"
        );
        assert!(!out.exists(), "no output is written");
    }
}

#[test]
fn deep_or_huge_calibrations_and_plans_are_refused_before_parsing() {
    let d = dir("bounded_inputs");
    let raw = d.join("raw.csv");
    std::fs::write(&raw, "ax,ay,az\n0,0,-9.8\n").unwrap();
    let deep = d.join("deep.yaml");
    std::fs::write(
        &deep,
        format!(
            "format_version: {}1{}\n",
            "[".repeat(20_000),
            "]".repeat(20_000)
        ),
    )
    .unwrap();
    let huge = d.join("huge.yaml");
    std::fs::write(&huge, format!("tool_serial: {}\n", "x".repeat(5 << 20))).unwrap();
    for (cal, needle) in [
        (&deep, "nested deeper than the limit of 64"),
        (&huge, "beyond the limit of 4194304 bytes"),
    ] {
        let started = std::time::Instant::now();
        let (code, err) = correct(
            &d,
            cal.to_str().unwrap(),
            raw.to_str().unwrap(),
            d.join("out.csv").to_str().unwrap(),
            &[],
        );
        assert_eq!(code, Some(1), "{err}");
        assert!(
            err.contains(cal.to_str().unwrap()) && err.contains(needle),
            "{err}"
        );
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "{:?}",
            started.elapsed()
        );
    }
    // Plans whose expansion is too large are refused before anything is made.
    let plans = [
        (
            "samples_per_station: 1000000000\nfit:\n  - {name: a, inclinations_deg: [1], toolfaces_deg: [0]}\ntest:\n  - {name: b, inclinations_deg: [1], toolfaces_deg: [0]}\n",
            "samples_per_station",
        ),
        (
            "samples_per_station: 8\nfit:\n  - name: a\n    inclinations_deg: {from: 0, to: 179.9982, step: 0.0018}\n    toolfaces_deg: {from: 0, to: 359.9964, step: 0.0036}\ntest:\n  - {name: b, inclinations_deg: [1], toolfaces_deg: [0]}\n",
            "exceed the limit of 1000000 stations",
        ),
    ];
    for (k, (text, needle)) in plans.iter().enumerate() {
        let plan = d.join(format!("plan{k}.yaml"));
        std::fs::write(&plan, text).unwrap();
        let out = d.join(format!("sim{k}"));
        let (code, err) = bounded(
            &[
                "simulate",
                "--plan",
                plan.to_str().unwrap(),
                "--output-dir",
                out.to_str().unwrap(),
            ],
            Duration::from_secs(20),
            &d,
        );
        assert_eq!(code, Some(1), "{err}");
        assert!(err.contains(needle), "`{needle}` not in {err}");
        assert!(!out.exists(), "no output directory is left behind");
    }
}

#[test]
fn an_output_that_is_an_input_is_refused_and_a_linked_output_keeps_its_link() {
    let d = simulated("outputs");
    let fit = d.join("fit.csv");
    let before = std::fs::read(&fit).unwrap();
    let (code, err) = bounded(
        &[
            "fit",
            "--input",
            fit.to_str().unwrap(),
            "--output",
            fit.to_str().unwrap(),
        ],
        Duration::from_secs(20),
        &d,
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("is the input"), "{err}");
    assert_eq!(
        std::fs::read(&fit).unwrap(),
        before,
        "the input is untouched"
    );
    // The same through a link, and through another spelling of the path.
    let alias = d.join("alias.csv");
    std::os::unix::fs::symlink("fit.csv", &alias).unwrap();
    let dotted = format!("{}/./fit.csv", d.display());
    for out in [alias.to_str().unwrap(), dotted.as_str()] {
        let (code, err) = bounded(
            &["fit", "--input", fit.to_str().unwrap(), "--output", out],
            Duration::from_secs(20),
            &d,
        );
        assert_eq!(code, Some(2), "{out}: {err}");
    }
    assert_eq!(std::fs::read(&fit).unwrap(), before);
    // An output that is a link to a new file: written through, the link kept.
    let link = d.join("cal-link.yaml");
    std::os::unix::fs::symlink("cal-real.yaml", &link).unwrap();
    let (code, err) = bounded(
        &[
            "fit",
            "--input",
            fit.to_str().unwrap(),
            "--output",
            link.to_str().unwrap(),
        ],
        Duration::from_secs(60),
        &d,
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    tiltcal::io::calfile::load(d.join("cal-real.yaml").to_str().unwrap()).unwrap();
    // correct: the output may not be the calibration either.
    let cal = d.join("cal-real.yaml");
    let (code, err) = correct(
        &d,
        cal.to_str().unwrap(),
        d.join("test.csv").to_str().unwrap(),
        link.to_str().unwrap(),
        &[],
    );
    assert_eq!(code, Some(2), "{err}");
}

#[test]
fn signed_calibrations_load_only_with_a_trusted_key_and_an_edit_breaks_the_signature() {
    let d = simulated("signing");
    let keys = d.join("keys");
    let other = d.join("other");
    for k in [&keys, &other] {
        let (code, err) = bounded(
            &["keygen", "--output-dir", k.to_str().unwrap()],
            Duration::from_secs(20),
            &d,
        );
        assert_eq!(code, Some(0), "{err}");
    }
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(keys.join("tiltcal_signing.pem"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o600, "the private key is the owner's alone");
    let (code, _) = bounded(
        &["keygen", "--output-dir", keys.to_str().unwrap()],
        Duration::from_secs(20),
        &d,
    );
    assert_eq!(code, Some(1), "keygen never overwrites a key");
    let signed = d.join("signed.yaml");
    let unsigned = d.join("unsigned.yaml");
    let fit = d.join("fit.csv");
    let private = keys.join("tiltcal_signing.pem");
    for (out, sign) in [(&signed, Some(&private)), (&unsigned, None)] {
        let mut args = vec![
            "fit",
            "--input",
            fit.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
        ];
        if let Some(k) = sign {
            args.extend(["--sign", k.to_str().unwrap()]);
        }
        let (code, err) = bounded(&args, Duration::from_secs(60), &d);
        assert_eq!(code, Some(0), "{err}");
    }
    // An edited copy of the signed file, its id made to match again.
    let mut record: tiltcal::core::record::CalibrationRecord =
        serde_yaml::from_str(&std::fs::read_to_string(&signed).unwrap()).unwrap();
    record.noise_sigma_g *= 2.0;
    let edited = d.join("edited.yaml");
    std::fs::write(&edited, tiltcal::io::calfile::to_yaml(&record.with_id())).unwrap();
    let correct_trusting = |cal: &Path, trusted: &Path| {
        correct(
            &d,
            cal.to_str().unwrap(),
            d.join("test.csv").to_str().unwrap(),
            d.join("out.csv").to_str().unwrap(),
            &["--trusted-key", trusted.to_str().unwrap()],
        )
    };
    let trusted = keys.join("tiltcal_signing.pub.pem");
    let stranger = other.join("tiltcal_signing.pub.pem");
    assert_eq!(correct_trusting(&signed, &trusted).0, Some(0));
    for (cal, key, needle) in [
        (&signed, &stranger, "not one of the trusted keys"),
        (&unsigned, &trusted, "not signed"),
        (&edited, &trusted, "changed after it was signed"),
    ] {
        let (code, err) = correct_trusting(cal, key);
        assert_eq!(code, Some(1), "{err}");
        assert!(
            err.contains(needle) && err.contains(cal.to_str().unwrap()),
            "{err}"
        );
    }
    // Without trusted keys, any file loads, signed or not.
    let (code, err) = correct(
        &d,
        unsigned.to_str().unwrap(),
        d.join("test.csv").to_str().unwrap(),
        d.join("out.csv").to_str().unwrap(),
        &[],
    );
    assert_eq!(code, Some(0), "{err}");
}
