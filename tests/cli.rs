//! The `tiltcal` command line end to end on files, good input and bad.

mod common;

use common::{ROOT, s, stderr, tiltcal, tmp};
use std::path::{Path, PathBuf};
use std::process::Output;
use tiltcal::core::calibration::Stage;
use tiltcal::io::calfile;
use tiltcal::io::csvio;

/// Simulates and fits once per test that needs a calibration.
fn calibrated(name: &str) -> PathBuf {
    calibrated_with(name, &[])
}

/// As `calibrated`, with more arguments to `simulate`.
fn calibrated_with(name: &str, simulate: &[&str]) -> PathBuf {
    let d = common::tmp(name);
    let mut args = vec!["simulate", "--seed", "5", "--output-dir", s(&d)];
    args.extend_from_slice(simulate);
    let o = tiltcal(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = tiltcal(&[
        "fit",
        "--input",
        s(&d.join("fit.csv")),
        "--output",
        s(&d.join("cal.yaml")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    d
}

/// Without `--stage` the full pipeline is what the calibration has at each
/// row, said as a count per stage; only a stage asked for and not reached
/// is a warning.
#[test]
fn correct_warns_only_of_a_stage_asked_for() {
    let d = calibrated("stages_said");
    let (cal_path, test_path, out_path) =
        (d.join("cal.yaml"), d.join("test.csv"), d.join("out.csv"));
    let run = |stage: Option<&str>| {
        let mut args = vec![
            "correct",
            "--calibration",
            s(&cal_path),
            "--input",
            s(&test_path),
            "--output",
            s(&out_path),
        ];
        args.extend(stage.iter().flat_map(|n| ["--stage", *n]));
        let o = tiltcal(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let default = run(None);
    assert!(!default.contains("warning"), "{default}");
    let asked = run(Some("balance"));
    let cal = calfile::load(s(&d.join("cal.yaml"))).unwrap();
    let rows = std::fs::read_to_string(d.join("test.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    let input =
        csvio::read_accel_rows("test.csv", std::fs::File::open(d.join("test.csv")).unwrap())
            .unwrap();
    let short = input
        .iter()
        .filter(|e| cal.correct(e, Stage::Balance).stage < Stage::Balance)
        .count();
    assert!(
        short > 0,
        "the simulated calibration has balance at every row"
    );
    assert!(
        default.contains("the full pipeline by the calibration's stages")
            && asked.contains(&format!("warning: {short} of {rows} rows")),
        "{default}\n{asked}"
    );
}

#[test]
fn fit_then_correct_matches_the_library_row_for_row() {
    let d = calibrated("contract");
    let cal = calfile::load(s(&d.join("cal.yaml"))).unwrap();
    for (stage, name) in [
        (Stage::Raw, "raw"),
        (Stage::EfPf, "efpf"),
        (Stage::Tumble, "tumble"),
        (Stage::Balance, "balance"),
    ] {
        let out = d.join(format!("out_{name}.csv"));
        let o = tiltcal(&[
            "correct",
            "--calibration",
            s(&d.join("cal.yaml")),
            "--input",
            s(&d.join("test.csv")),
            "--output",
            s(&out),
            "--stage",
            name,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let input =
            csvio::read_accel_rows("test.csv", std::fs::File::open(d.join("test.csv")).unwrap())
                .unwrap();
        let text = std::fs::read_to_string(&out).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let (ci, ct) = (
            header.iter().position(|h| *h == "inclination_deg").unwrap(),
            header.iter().position(|h| *h == "toolface_deg").unwrap(),
        );
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), input.len());
        for (row, e) in rows.iter().zip(&input) {
            let want = cal.correct(e, stage);
            assert_eq!(row[ci], want.attitude.inclination.to_degrees());
            assert_eq!(row[ct], want.attitude.toolface.to_degrees());
            assert!((0.0..360.0).contains(&row[ct]));
        }
    }
    let o = tiltcal(&[
        "evaluate",
        "--calibration",
        s(&d.join("cal.yaml")),
        "--input",
        s(&d.join("test.csv")),
        "--fit",
        s(&d.join("fit.csv")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    for want in [
        "dI: mean ± 1σ",
        "dT: RMS over the noise floor",
        "linear12",
        "balance:all_stations",
        "59.994",
    ] {
        assert!(text.contains(want), "missing {want} in\n{text}");
    }
    let report = d.join("report.html");
    let o = tiltcal(&[
        "report",
        "--calibration",
        s(&d.join("cal.yaml")),
        "--input",
        s(&d.join("test.csv")),
        "--output",
        s(&report),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(report).unwrap();
    assert!(html.contains("<svg") && html.contains("dT at I = 1.800°"));
}

#[test]
fn fit_accepts_rows_in_any_order_with_extra_columns() {
    let d = calibrated("order");
    let text = std::fs::read_to_string(d.join("fit.csv")).unwrap();
    // The stand's declaration stays first; rows and columns move.
    let (comments, rest): (Vec<&str>, Vec<&str>) = text.lines().partition(|l| l.starts_with('#'));
    let mut lines = rest;
    let header = lines.remove(0);
    lines.reverse();
    let shuffled: String = comments
        .iter()
        .map(|c| c.to_string())
        .chain(std::iter::once(format!("note,{header}")))
        .chain(lines.iter().map(|l| format!("x,{l}")))
        .map(|l| l + "\n")
        .collect();
    std::fs::write(d.join("shuffled.csv"), shuffled).unwrap();
    let o = tiltcal(&[
        "fit",
        "--input",
        s(&d.join("shuffled.csv")),
        "--output",
        s(&d.join("cal2.yaml")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = calfile::load(s(&d.join("cal.yaml"))).unwrap();
    let b = calfile::load(s(&d.join("cal2.yaml"))).unwrap();
    assert_eq!(a.record.bands.len(), b.record.bands.len());
    let sample = nalgebra::Vector3::new(0.02, -0.03, -0.999);
    let (x, y) = (
        a.correct(&sample, Stage::Balance),
        b.correct(&sample, Stage::Balance),
    );
    // The same calibration to a nanoradian: the series' evidence prior is
    // a fixed point stopped after at most 50 steps, so the rounding of
    // sums taken in another order moves it a little (measured 7e-12 rad in
    // inclination and 1.1e-10 in tool face here; before the prior, 1e-12
    // held).
    assert!((x.attitude.inclination - y.attitude.inclination).abs() < 1e-9);
    assert!((x.attitude.toolface - y.attitude.toolface).abs() < 1e-9);
}

fn assert_refused(o: &Output, needles: &[&str], output: &Path) {
    assert!(!o.status.success(), "should fail");
    let e = stderr(o);
    for n in needles {
        assert!(e.contains(n), "`{n}` not in: {e}");
    }
    assert!(
        !output.exists(),
        "partial output left at {}",
        output.display()
    );
    let leftovers: Vec<_> = std::fs::read_dir(output.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn bad_csv_is_refused_with_file_line_and_column_and_no_output() {
    let d = calibrated("bad_csv");
    let cal = d.join("cal.yaml");
    let cases: [(&str, &str, Vec<&str>); 4] = [
        (
            "missing.csv",
            "ax,ay\n1,2\n",
            vec!["missing.csv", "missing column `az`"],
        ),
        (
            "text.csv",
            "ax,ay,az\n0,0,-9.8\n0,zero,-9.8\n",
            vec!["text.csv:3", "`ay`", "not a number"],
        ),
        (
            "nan.csv",
            "ax,ay,az\n0,0,inf\n",
            vec!["nan.csv:2", "`az`", "not finite"],
        ),
        ("empty.csv", "ax,ay,az\n", vec!["empty.csv", "no data rows"]),
    ];
    for (name, text, needles) in cases {
        let input = d.join(name);
        std::fs::write(&input, text).unwrap();
        let out = d.join(format!("{name}.out"));
        let o = tiltcal(&[
            "correct",
            "--calibration",
            s(&cal),
            "--input",
            s(&input),
            "--output",
            s(&out),
        ]);
        assert_refused(&o, &needles, &out);
        let out = d.join(format!("{name}.yaml"));
        let o = tiltcal(&["fit", "--input", s(&input), "--output", s(&out)]);
        assert!(!o.status.success() && !out.exists(), "fit accepted {name}");
    }
}

#[test]
fn bad_calibration_files_name_the_key() {
    let d = calibrated("bad_cal");
    let good = std::fs::read_to_string(d.join("cal.yaml")).unwrap();
    let input = d.join("test.csv");
    let line_of = |key: &str| {
        good.lines()
            .find(|l| l.starts_with(key))
            .unwrap()
            .to_string()
    };
    let (id_line, version_line) = (line_of("id:"), line_of("format_version:"));
    // The first band's validation edited, the id made to match.
    let validation = |edit: &dyn Fn(&mut tiltcal::core::record::ValidationRecord)| {
        let mut f: tiltcal::core::record::CalibrationRecord = serde_yaml::from_str(&good).unwrap();
        edit(f.bands[0].validation.as_mut().unwrap());
        calfile::to_yaml(&f.with_id())
    };
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            good.replacen(&version_line, "format_version: 99", 1),
            vec!["format_version", "version 99"],
        ),
        (
            {
                // A stand accuracy no stand has, with the id recomputed.
                let mut f: tiltcal::core::record::CalibrationRecord =
                    serde_yaml::from_str(&good).unwrap();
                f.stand_accuracy_deg = Some(vec![2.0, 0.001]);
                calfile::to_yaml(&f.with_id())
            },
            vec!["stand_accuracy_deg", "0..1 degrees"],
        ),
        (
            {
                let mut f: tiltcal::core::record::CalibrationRecord =
                    serde_yaml::from_str(&good).unwrap();
                f.stand_accuracy_deg = None;
                calfile::to_yaml(&f.with_id())
            },
            vec!["stand_accuracy_deg", "is missing"],
        ),
        (
            validation(&|v| v.folds = 13),
            vec!["bands[0].validation.folds", "13"],
        ),
        (
            validation(&|v| v.scores[0].candidate = "bogus".into()),
            vec!["bands[0].validation.scores[0]", "bogus"],
        ),
        (
            validation(&|v| v.folds = 0),
            vec!["bands[0].validation.folds", "scores are given"],
        ),
        (
            validation(&|v| {
                let chosen = v.chosen.clone();
                v.scores.retain(|s| !s.candidate.starts_with(&chosen));
            }),
            vec!["bands[0].validation.scores", "no score of the chosen"],
        ),
        (
            validation(&|v| v.scores[1].sigma_g = Some([2.5, 0.0])),
            vec!["bands[0].validation.scores[1]", "sigma_g"],
        ),
        (
            {
                let mut f: tiltcal::core::record::CalibrationRecord =
                    serde_yaml::from_str(&good).unwrap();
                for q in &mut f.bands[0].quadrants {
                    q.all_stations.matrix = None;
                }
                f.bands[0].validation.as_mut().unwrap().chosen = "balance".into();
                calfile::to_yaml(&f.with_id())
            },
            vec!["bands[0].validation.chosen", "no all-station cells"],
        ),
        (
            good.replacen("noise_sigma_g:", "noise_sigma:", 1),
            vec!["noise_sigma"],
        ),
        (
            good.replacen(&id_line, "id: 0123456789abcdef", 1),
            vec!["`id`", "does not match"],
        ),
        (
            {
                // A non-finite number, with the id recomputed so only the number is wrong.
                let mut f: tiltcal::core::record::CalibrationRecord =
                    serde_yaml::from_str(&good).unwrap();
                f.global.offset_g[1] = f64::NAN;
                calfile::to_yaml(&f.with_id())
            },
            vec!["global.offset_g", "not a finite number"],
        ),
        (
            {
                let mut f: tiltcal::core::record::CalibrationRecord =
                    serde_yaml::from_str(&good).unwrap();
                f.global.matrix[2] = f.global.matrix[1];
                calfile::to_yaml(&f.with_id())
            },
            vec!["global.matrix", "singular"],
        ),
    ];
    for (k, (text, needles)) in cases.into_iter().enumerate() {
        let path = d.join(format!("bad{k}.yaml"));
        std::fs::write(&path, text).unwrap();
        let out = d.join(format!("bad{k}.csv"));
        let o = tiltcal(&[
            "correct",
            "--calibration",
            s(&path),
            "--input",
            s(&input),
            "--output",
            s(&out),
        ]);
        let mut all = needles.clone();
        let p = path.to_string_lossy().into_owned();
        all.push(&p);
        assert_refused(&o, &all, &out);
    }
}

#[test]
fn a_band_that_cannot_support_a_stage_says_so() {
    let d = calibrated("sparse");
    // Keep only tool faces below 150° at 10.008°: two quadrants.
    let text = std::fs::read_to_string(d.join("fit.csv")).unwrap();
    let mut out = String::new();
    for (n, line) in text.lines().enumerate() {
        let cols: Vec<&str> = line.split(',').collect();
        let keep = n == 0 || !(cols[3] == "10.008" && cols[4].parse::<f64>().unwrap() > 150.0);
        if keep {
            out.push_str(line);
            out.push('\n');
        }
    }
    std::fs::write(d.join("sparse.csv"), out).unwrap();
    let cal = d.join("sparse.yaml");
    let o = tiltcal(&[
        "fit",
        "--input",
        s(&d.join("sparse.csv")),
        "--output",
        s(&cal),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("10.008") && e.contains("tumble left out") && e.contains("2 quadrants"),
        "{e}"
    );
    let c = calfile::load(s(&cal)).unwrap();
    let band = c
        .record
        .bands
        .iter()
        .find(|b| (b.inclination_deg - 10.008).abs() < 1e-9)
        .unwrap();
    assert!(band.tumble.is_none());
    assert!(band.notes.iter().any(|n| n.contains("needs at least 3")));
}

#[test]
fn help_lists_every_command() {
    let o = tiltcal(&["--help"]);
    let text = String::from_utf8_lossy(&o.stdout);
    // Each command has its own line in the list: "  name  description".
    for c in [
        "fit",
        "correct",
        "simulate",
        "evaluate",
        "report",
        "demo",
        "sequence",
        "benchmark",
    ] {
        assert!(
            text.lines()
                .any(|l| l.trim_start().starts_with(&format!("{c} "))),
            "{c} missing from the command list of --help:\n{text}"
        );
    }
}

#[test]
fn the_example_calibration_in_params_loads() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/example_calibration.yaml"
    );
    let cal = calfile::load(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cal.best_stage(), Stage::Balance.min(cal.best_stage()));
    assert!(cal.record.bands.len() >= 6, "fitted from the paper's plan");
}

#[test]
fn a_benchmark_of_no_seeds_is_refused_and_another_fit_set_is_warned_about() {
    let o = tiltcal(&["benchmark", "--seeds", "0", "--check"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--seeds"), "{}", stderr(&o));
    let d = calibrated("other_fit_set");
    let other = d.join("other");
    let o = tiltcal(&[
        "simulate",
        "--plan",
        "params/short_plan.yaml",
        "--seed",
        "9",
        "--output-dir",
        s(&other),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let evaluate = |fit: &Path| {
        tiltcal(&[
            "evaluate",
            "--calibration",
            s(&d.join("cal.yaml")),
            "--input",
            s(&d.join("test.csv")),
            "--fit",
            s(fit),
        ])
    };
    let o = evaluate(&other.join("fit.csv"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("input_hash differs"), "{}", stderr(&o));
    let o = evaluate(&d.join("fit.csv"));
    assert!(
        o.status.success() && !stderr(&o).contains("input_hash"),
        "{}",
        stderr(&o)
    );
}

/// The benchmark's ratios with the test noise averaged out (each seed's
/// calibration scored on noise-free copies of its test points) leave out
/// only the noise's cross term with the calibration's own error: on one
/// seed they are a few percent from the measured ones, and not the same.
#[test]
fn the_benchmark_gives_its_ratios_with_the_test_noise_averaged_out() {
    let o = tiltcal(&["benchmark", "--seeds", "1", "--family", "b"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let numbers = |text: &str, after: &str| -> Vec<f64> {
        let rest = &text[text
            .find(after)
            .unwrap_or_else(|| panic!("{after} in {text}"))
            + after.len()..];
        rest.split([' ', ',', ';'])
            .filter(|w| !w.is_empty() && *w != "dI" && *w != "dT")
            .take(2)
            .map(|w| w.parse().unwrap_or_else(|_| panic!("{w} in {text}")))
            .collect()
    };
    let mut lines = 0;
    let mut moved = 0.0;
    for line in out
        .lines()
        .filter(|l| l.starts_with("  I ") && l.contains("full/exact"))
    {
        let (measured, expected) = line
            .split_once("test noise averaged out:")
            .unwrap_or_else(|| panic!("no expected ratios: {line}"));
        for what in ["full/floor ", "full/exact "] {
            let (m, x) = (numbers(measured, what), numbers(expected, what));
            for (m, x) in m.iter().zip(&x) {
                assert!(
                    (m - x).abs() < 0.05 && *x >= 0.95,
                    "{what}{m} against {x}: {line}"
                );
                moved += (m - x).abs();
            }
        }
        lines += 1;
    }
    assert_eq!(
        lines, 11,
        "one line per test inclination of the paper plan:\n{out}"
    );
    assert!(
        moved > 0.01,
        "the expected ratios are the measured ones:\n{out}"
    );
    assert!(out.contains("with the test noise averaged out"), "{out}");
}

/// A recorder name that is no ROS name is refused by the flag, before any
/// DDS is set up.
#[test]
fn a_bad_recorder_name_is_refused_with_its_flag() {
    let plan = format!("{ROOT}/params/short_plan.yaml");
    let o = tiltcal(&["sequence", "--plan", &plan, "--recorder", "/9bad"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--recorder") && stderr(&o).contains("not a ROS name"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn an_implausible_stand_accuracy_is_refused_with_its_flag() {
    let d = calibrated("stand_accuracy");
    for bad in [
        "-0.001,0.001",
        "NaN,0.001",
        "2,0.001",
        "0.001",
        "0.001,0.001,0",
        "0.001,0.001,0.0003,-0.0004",
        "0.001,0.001,0.0003,0.0004,0",
    ] {
        let flag = format!("--stand-accuracy-deg={bad}");
        let o = tiltcal(&[
            "fit",
            "--input",
            s(&d.join("fit.csv")),
            "--output",
            s(&d.join("never.yaml")),
            &flag,
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("--stand-accuracy-deg"),
            "{}",
            stderr(&o)
        );
        assert!(!d.join("never.yaml").exists());
    }
    let o = tiltcal(&[
        "fit",
        "--input",
        s(&d.join("fit.csv")),
        "--output",
        s(&d.join("exact.yaml")),
        "--stand-accuracy-deg",
        "0,0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cal = calfile::load(s(&d.join("exact.yaml"))).unwrap();
    assert_eq!(cal.record.stand_accuracy_deg, Some(vec![0.0, 0.0]));
    assert!(cal.record.bands.iter().any(|b| b.validation.is_some()));
}

/// `simulate` declares its stand in the fit CSV (0 for an ideal turntable,
/// the plan's statement for a real one); `fit` uses the declaration unless
/// the flag says otherwise, and refuses a bad one naming its line.
#[test]
fn the_stand_accuracy_travels_with_the_rows_and_the_flag_wins() {
    let d = tmp("declared");
    let plan = d.join("plan.yaml");
    let paper = std::fs::read_to_string(format!("{ROOT}/params/short_plan.yaml")).unwrap();
    std::fs::write(
        &plan,
        format!("{paper}\nstand_accuracy_deg: [0.002, 0.0005]\n"),
    )
    .unwrap();
    let fit_to = |turntable: &str, flag: Option<&str>, name: &str| {
        let out = d.join(turntable);
        let place = ["--plan", s(&plan), "--output-dir", s(&out)];
        let o = tiltcal(
            &[
                &["simulate", "--turntable", turntable, "--seed", "3"],
                &place[..],
            ]
            .concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let (cal, input) = (out.join(name), out.join("fit.csv"));
        let mut args = vec!["fit", "--input", s(&input), "--output", s(&cal)];
        args.extend(flag.iter().flat_map(|f| ["--stand-accuracy-deg", f]));
        let o = tiltcal(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        (
            calfile::load(s(&cal)).unwrap().record.stand_accuracy_deg,
            stderr(&o),
        )
    };
    let (ideal, said) = fit_to("ideal", None, "cal.yaml");
    assert_eq!(ideal, Some(vec![0.0, 0.0]));
    assert!(said.contains("the file's declaration"), "{said}");
    let (real, said) = fit_to("real", None, "cal.yaml");
    assert_eq!(real, Some(vec![0.002, 0.0005]));
    assert!(!said.contains("shared stand errors"), "{said}");
    let (flagged, said) = fit_to("real", Some("0.003,0.003"), "flag.yaml");
    assert_eq!(flagged, Some(vec![0.003, 0.003]));
    assert!(said.contains("--stand-accuracy-deg"), "{said}");
    // Shared errors declared by the flag are kept and said.
    let (shared, said) = fit_to("real", Some("0.001,0.001,0.0003,0.0004"), "shared.yaml");
    assert_eq!(shared, Some(vec![0.001, 0.001, 0.0003, 0.0004]));
    assert!(said.contains("shared stand errors declared"), "{said}");
    // Format 5 for the shared errors, 4 without them; 6 where the
    // harmonics say which axes carry them, whatever the stand; 7 where
    // stations past the last band were held out; 8 where the shared
    // errors were fitted.
    let version = |name: &str, otherwise: u32| {
        let record = calfile::load(s(&d.join(name))).unwrap().record;
        let axes = record.tumble.as_ref().and_then(|t| t.periodic.as_ref());
        let expected = if record.shared_errors_fitted.is_some() {
            8
        } else if record.beyond_last_band.is_some() {
            7
        } else if axes.is_some_and(|p| p.has_tool_axis_choice()) {
            6
        } else {
            otherwise
        };
        (record.format_version, expected)
    };
    let (written, expected) = version("real/shared.yaml", 5);
    assert_eq!(written, expected, "shared errors are format 5 or later");
    let fitted = calfile::load(s(&d.join("real/shared.yaml")))
        .unwrap()
        .record;
    assert!(fitted.shared_errors_fitted.is_some(), "declared, so fitted");
    assert!(said.contains("stand's shared errors fitted at"), "{said}");
    let (written, expected) = version("real/cal.yaml", 4);
    assert_eq!(written, expected, "without them a file stays format 4");
    let csv = std::fs::read_to_string(d.join("real/fit.csv")).unwrap();
    std::fs::write(d.join("bad.csv"), csv.replacen("0.002, 0.0005", "-1, 0", 1)).unwrap();
    let (bad, never) = (d.join("bad.csv"), d.join("never.yaml"));
    let o = tiltcal(&["fit", "--input", s(&bad), "--output", s(&never)]);
    assert_ne!(o.status.code(), Some(0));
    assert!(
        stderr(&o).contains("bad.csv:1") && stderr(&o).contains("stand_accuracy_deg"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("never.yaml").exists());
    // Family (c)'s simulated stand states its shared errors' spread where
    // the plan says nothing of the stand.
    let out = d.join("family_c");
    let short = format!("{ROOT}/params/short_plan.yaml");
    let o = tiltcal(&[
        "simulate",
        "--family",
        "c",
        "--turntable",
        "real",
        "--seed",
        "3",
        "--plan",
        &short,
        "--output-dir",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("fit.csv")).unwrap();
    let declared = csv
        .lines()
        .find(|l| l.contains("stand_accuracy_deg"))
        .unwrap();
    assert_eq!(declared.split(',').count(), 4, "{declared}");
    // A flag of two values replaces that whole, and says it drops them.
    let (input, cal) = (out.join("fit.csv"), out.join("cal.yaml"));
    let flag = "--stand-accuracy-deg=0.001,0.001";
    let o = tiltcal(&["fit", "--input", s(&input), "--output", s(&cal), flag]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("replaces the declaration whole"),
        "{}",
        stderr(&o)
    );
}

/// `fit --no-toolface-harmonics` leaves the harmonics out, says so, and
/// the fit of the same file without the flag keeps them.
#[test]
fn fit_without_toolface_harmonics_leaves_them_out() {
    let d = calibrated_with("no_harmonics", &["--family", "c", "--turntable", "ideal"]);
    let fit_csv = d.join("fit.csv");
    let with = calfile::load(s(&d.join("cal.yaml"))).unwrap();
    let tumble = with.record.tumble.as_ref().expect("a tumble series");
    assert!(tumble.periodic.is_some(), "the default fit keeps harmonics");
    let out = d.join("cal_without.yaml");
    let o = tiltcal(&[
        "fit",
        "--input",
        s(&fit_csv),
        "--output",
        s(&out),
        "--no-toolface-harmonics",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let without = calfile::load(s(&out)).unwrap();
    assert!(without.record.tumble.as_ref().unwrap().periodic.is_none());
    assert!(
        without
            .record
            .statistics
            .notes
            .iter()
            .any(|n| n.contains("--no-toolface-harmonics")),
        "{:?}",
        without.record.statistics.notes
    );
}

/// Family (c)'s sensor on an independent stand: the same seed's sensor, the
/// stand's shared errors gone from the truth and from what the rows declare,
/// and the benchmark judging it by the floor and the exact form (its
/// reference without the shared errors); refused for the other families,
/// whose stands share none.
#[test]
fn family_c_on_an_independent_stand_keeps_its_sensor_and_drops_the_shared_errors() {
    let d = tmp("independent_stand");
    let plan = format!("{ROOT}/params/short_plan.yaml");
    let simulate = |name: &str, extra: &[&str]| {
        let out = d.join(name);
        let mut args = vec!["simulate", "--family", "c", "--seed", "4", "--plan", &plan];
        args.extend_from_slice(&["--output-dir", s(&out)]);
        args.extend_from_slice(extra);
        let o = tiltcal(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let read = |f: &str| std::fs::read_to_string(out.join(f)).unwrap();
        (read("fit.csv"), read("test.csv"), read("truth.yaml"))
    };
    let (shared_fit, shared_test, shared_truth) = simulate("shared", &[]);
    let (own_fit, own_test, own_truth) = simulate("own", &["--independent-stand"]);
    let declared = |fit: &str| fit.lines().next().unwrap().to_string();
    assert_eq!(declared(&shared_fit).split(',').count(), 4, "{shared_fit}");
    assert_eq!(declared(&own_fit), "# stand_accuracy_deg: 0.001, 0.001");
    assert!(shared_truth.contains("wobble_deg") && !own_truth.contains("wobble_deg"));
    assert!(own_truth.contains("--independent-stand"), "{own_truth}");
    // The same sensor, references and noise: only the stand's tilt differs.
    let sensor = |truth: &str| {
        truth[truth.find("\nsensor:").unwrap()..]
            .lines()
            .take_while(|l| !l.starts_with("stand"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(sensor(&shared_truth), sensor(&own_truth));
    let columns = |text: &str, from: usize| -> Vec<Vec<f64>> {
        text.lines()
            .filter(|l| !l.starts_with('#'))
            .skip(1)
            .map(|l| {
                l.split(',')
                    .skip(from)
                    .map(|v| v.parse().unwrap())
                    .collect()
            })
            .collect()
    };
    assert_eq!(
        columns(&shared_fit, 3),
        columns(&own_fit, 3),
        "fit references"
    );
    let (a, b) = (columns(&shared_test, 0), columns(&own_test, 0));
    assert_eq!(a.len(), b.len());
    let mut tilted = 0;
    for (x, y) in a.iter().zip(&b) {
        // floor - truth is the sample's noise in inclination (degrees).
        let noise = |r: &[f64]| r[7] - r[5];
        assert!((noise(x) - noise(y)).abs() < 1e-6, "{x:?} {y:?}");
        tilted += usize::from(x[5] != y[5]);
    }
    assert!(
        tilted * 2 > a.len(),
        "the shared errors tilt the tool: {tilted}"
    );

    // evaluate fits the exact form the flag asks for, and says which; a
    // calibration that declares no shared errors makes it ask for the flag.
    let own = d.join("own");
    let (cal, fit_csv, test_csv) = (
        own.join("cal.yaml"),
        own.join("fit.csv"),
        own.join("test.csv"),
    );
    let o = tiltcal(&["fit", "--input", s(&fit_csv), "--output", s(&cal)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let evaluate = |extra: &[&str]| {
        let args = [
            "evaluate",
            "--calibration",
            s(&cal),
            "--input",
            s(&test_csv),
            "--fit",
            s(&fit_csv),
            "--family",
            "c",
        ];
        let o = tiltcal(&[&args[..], extra].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let said = evaluate(&[]);
    assert!(
        said.contains("with the stand's shared errors") && said.contains("give that flag here too"),
        "{said}"
    );
    let said = evaluate(&["--independent-stand"]);
    assert!(
        !said.contains("shared errors") && !said.contains("warning"),
        "{said}"
    );

    let benchmark = |extra: &[&str]| {
        let args = [
            "benchmark",
            "--seeds",
            "1",
            "--plan",
            &plan,
            "--family",
            "c",
        ];
        let o = tiltcal(&[&args[..], extra].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    assert!(benchmark(&[]).contains("bounds: floor -, exact 1.05"));
    let out = benchmark(&["--independent-stand"]);
    assert!(
        out.contains("real turntable (its errors independent)")
            && out.contains("bounds: floor 1.15, exact 1.05"),
        "{out}"
    );

    let never_dir = d.join("never");
    let never = ["--output-dir", s(&never_dir)];
    for (command, place) in [("simulate", &never[..]), ("benchmark", &[])] {
        let flags = ["--family", "a", "--independent-stand"];
        let o = tiltcal(&[&[command][..], &flags, place].concat());
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("--independent-stand is for --family c"));
        assert!(!never_dir.exists());
    }
}
