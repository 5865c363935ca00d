//! rosbag2 bags (MCAP) in and out, checked by readers and a writer we did not
//! write: Foxglove's mcap_ros2 and rosbags (from the venv of
//! tests/peers/setup_venv.sh), driven by tests/peers/bags.py.

mod common;

use common::{ROOT, python, s, stderr, tiltcal};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;
use tiltcal::app::bags::{SIMULATED_PERIOD_NS, SIMULATED_START_NS};
use tiltcal::core::live::{LiveCorrector, LiveSettings};
use tiltcal::io::messages::{Header, Imu, Time, Vector3, corrected_messages};
use tiltcal::io::{calfile, csvio};

fn bags_py(args: &[&str]) -> String {
    let out = Command::new(python())
        .arg(format!("{ROOT}/tests/peers/bags.py"))
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "bags.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A message as bags.py prints it: floats as the hex of their bits.
fn plain(v: Value) -> Value {
    match v {
        Value::Number(n) if n.is_f64() => {
            Value::String(format!("f:{}", hex(&n.as_f64().unwrap().to_le_bytes())))
        }
        Value::Array(items) => Value::Array(items.into_iter().map(plain).collect()),
        Value::Object(map) => Value::Object(map.into_iter().map(|(k, v)| (k, plain(v))).collect()),
        other => other,
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// `tiltcal fit --input INPUT --output OUTPUT`, which must succeed.
fn fit(input: &str, output: &Path) {
    let o = tiltcal(&["fit", "--input", input, "--output", s(output)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn simulated(name: &str) -> PathBuf {
    let d = common::tmp(name);
    let o = tiltcal(&["simulate", "--seed", "3", "--output-dir", s(&d), "--bag"]);
    assert!(o.status.success(), "{}", stderr(&o));
    fit(s(&d.join("fit.csv")), &d.join("cal.yaml"));
    d
}

/// What `correct --keep-input` means to write, per topic, in order: the
/// input Imu messages and what tiltcal_correct publishes for each.
fn expected(d: &Path) -> Vec<(String, u64, Value)> {
    let cal = calfile::load(s(&d.join("cal.yaml"))).unwrap();
    let id = cal.id().to_string();
    let mut live = LiveCorrector::new(Arc::new(cal), LiveSettings::default(), 0.0);
    let file = std::fs::File::open(d.join("test.csv")).unwrap();
    let rows = csvio::read_accel_lines("test.csv", file).unwrap();
    let mut out = Vec::new();
    for (k, (_, a)) in rows.iter().enumerate() {
        let t = SIMULATED_START_NS + k as u64 * SIMULATED_PERIOD_NS;
        let imu = Imu {
            header: Header {
                stamp: Time::from_nanos(t as i64),
                frame_id: "imu".into(),
            },
            linear_acceleration: Vector3 {
                x: a.x,
                y: a.y,
                z: a.z,
            },
            ..Default::default()
        };
        let result = live.correct([a.x, a.y, a.z], t as f64 * 1e-9).unwrap();
        let (attitude, corrected) = corrected_messages(imu.clone(), &result, &id, "");
        out.push(("/imu/data_raw".to_string(), t, json(&imu)));
        out.push(("/attitude".to_string(), t, json(&attitude)));
        out.push(("/imu/data_corrected".to_string(), t, json(&corrected)));
    }
    out
}

fn json<T: serde::Serialize>(message: &T) -> Value {
    plain(serde_json::to_value(message).unwrap())
}

#[test]
fn bags_tiltcal_writes_are_decoded_message_for_message_by_two_independent_readers() {
    let d = simulated("bags_readers");
    let out_bag = d.join("corrected");
    let o = tiltcal(&[
        "correct",
        "--calibration",
        s(&d.join("cal.yaml")),
        "--input",
        s(&d.join("test_bag")),
        "--output",
        s(&out_bag),
        "--keep-input",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = expected(&d);
    let dump = bags_py(&["dump", s(&out_bag)]);
    for reader in ["mcap_ros2", "rosbags"] {
        let mut got: Vec<(String, u64, Value)> = dump
            .lines()
            .map(|l| serde_json::from_str::<Value>(l).unwrap())
            .filter(|v| v["reader"] == reader)
            .map(|v| {
                (
                    v["topic"].as_str().unwrap().to_string(),
                    v["log_time"].as_u64().unwrap(),
                    v["msg"].clone(),
                )
            })
            .collect();
        let mut want = want.clone();
        // Per topic, in log-time order (readers may group by channel).
        got.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
        want.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
        assert_eq!(got.len(), want.len(), "{reader}: message count");
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(g, w, "{reader}: {} at {}", w.0, w.1);
        }
    }
}

#[test]
fn a_bag_written_by_mcap_ros2_fits_to_the_calibration_of_its_rows() {
    let d = simulated("bags_writer");
    let stem = d.join("written");
    bags_py(&["write", s(&d.join("fit.csv")), s(&stem)]);
    let (from_bag, from_csv) = (d.join("from_bag.yaml"), d.join("from_csv.yaml"));
    fit(&format!("{}.mcap", s(&stem)), &from_bag);
    fit(&format!("{}.csv", s(&stem)), &from_csv);
    let strip = |p: &Path| -> String {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .filter(|l| {
                !["id:", "created:", "input_hash:"]
                    .iter()
                    .any(|k| l.starts_with(k))
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(strip(&from_bag), strip(&from_csv));
}

/// Bad bags: each a clear error naming the file (and the topic and message
/// where there is one), a non-zero exit, and no output.
#[test]
fn bad_bags_are_refused_naming_file_topic_and_message() {
    let d = simulated("bags_bad");
    let cal = d.join("cal.yaml");
    let out = d.join("out.yaml");
    let fit_bag = d.join("fit_bag");
    let refused = |o: &Output, needles: &[&str]| {
        let e = stderr(o);
        assert_eq!(o.status.code(), Some(1), "{e}");
        for n in needles {
            assert!(e.contains(n), "`{n}` not in: {e}");
        }
        assert!(!out.exists(), "no output after: {e}");
    };
    let fit_with = |args: &[&str]| {
        let mut all = vec!["fit", "--output", s(&out)];
        all.extend_from_slice(args);
        tiltcal(&all)
    };
    let one_message = |name: &str, schema: &str, payload: &[u8]| {
        let path = d.join(name);
        let mut w = tiltcal::io::bag::BagWriter::create(&path).unwrap();
        let imu = ("sensor_msgs/msg/Imu", "ros2msg", schema.as_bytes());
        w.write_raw("/imu/data_raw", imu, "cdr", (1, 1), payload)
            .unwrap();
        w.finish().unwrap();
        path
    };
    // No such topic; a topic of another type.
    let o = fit_with(&["--input", s(&fit_bag), "--imu-topic", "/nope"]);
    refused(&o, &["fit_bag", "no topic /nope", "/imu/data_raw"]);
    let o = fit_with(&[
        "--input",
        s(&fit_bag),
        "--imu-topic",
        "/turntable/reference",
    ]);
    let other_type = "of type tiltcal_msgs/msg/StandReference";
    refused(&o, &["topic /turntable/reference", other_type]);
    // A schema that does not match (an Imu with other fields), and a payload
    // that cannot be decoded, which names its message.
    let wrong = one_message("wrong_schema", "float64 x\nfloat64 y\n", &[0, 1, 0, 0]);
    let o = fit_with(&["--reference-free", "--input", s(&wrong)]);
    refused(
        &o,
        &["wrong_schema", "topic /imu/data_raw", "does not match"],
    );
    let imu_schema = tiltcal::io::bag::IMU_TYPE.schema();
    let short = one_message("short_payload", &imu_schema, &[0, 1, 0, 0, 1]);
    let o = fit_with(&["--reference-free", "--input", s(&short)]);
    refused(&o, &["short_payload", "topic /imu/data_raw, message 0"]);
    // Truncated, corrupt and unknown compression.
    let bytes = std::fs::read(fit_bag.join("fit_bag_0.mcap")).unwrap();
    let mut corrupt = bytes.clone();
    let middle = corrupt.len() / 3;
    for b in &mut corrupt[middle..middle + 64] {
        *b ^= 0x5a;
    }
    let damaged = [
        (
            "truncated.mcap",
            bytes[..bytes.len() / 2].to_vec(),
            "corrupt, truncated or unreadable",
        ),
        ("corrupt.mcap", corrupt, "corrupt, truncated or unreadable"),
        (
            "unknown.mcap",
            replace_all(&bytes, b"zstd", b"zzzz"),
            "zzzz",
        ),
    ];
    for (name, content, reason) in &damaged {
        let path = d.join(name);
        std::fs::write(&path, content).unwrap();
        refused(&fit_with(&["--input", s(&path)]), &[name, reason]);
    }
    let truncated = d.join("truncated.mcap");
    // `correct` into a bag leaves nothing behind when the input is bad.
    let out_bag = d.join("out_bag");
    let o = tiltcal(&[
        "correct",
        "--calibration",
        s(&cal),
        "--input",
        s(&truncated),
        "--output",
        s(&out_bag),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(!out_bag.exists());
    let leftovers: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".partial-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

fn replace_all(bytes: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    let mut out = bytes.to_vec();
    let mut i = 0;
    while i + from.len() <= out.len() {
        if &out[i..i + from.len()] == from {
            out[i..i + from.len()].copy_from_slice(to);
            i += from.len();
        } else {
            i += 1;
        }
    }
    out
}

/// What a hostile or careless user tried on bags: topic collisions, stale
/// partial bags of killed runs, equal log times, outputs in odd places, and
/// simulate into a directory that has bags.
#[test]
fn careless_bag_use_is_refused_and_killed_runs_leave_nothing() {
    let d = simulated("bags_careless");
    let cal = d.join("cal.yaml");
    let correct = |input: &Path, output: &Path, extra: &[&str]| {
        let mut args = vec![
            "correct",
            "--calibration",
            s(&cal),
            "--input",
            s(input),
            "--output",
            s(output),
        ];
        args.extend_from_slice(extra);
        tiltcal(&args)
    };
    // --keep-input of a bag that has an output topic would mix the two.
    let first = d.join("first");
    assert!(correct(&d.join("test_bag"), &first, &[]).status.success());
    let o = correct(
        &first,
        &d.join("again"),
        &["--imu-topic", "/imu/data_corrected", "--keep-input"],
    );
    let e = stderr(&o);
    assert!(
        o.status.code() == Some(1) && e.contains("--keep-input would mix"),
        "{e}"
    );
    assert!(!d.join("again").exists());
    // A stale partial bag of a killed run (a PID that is not running) is
    // removed by the next run to the same output.
    let stale = d.join(".out.partial-4000000000");
    std::fs::create_dir_all(&stale).unwrap();
    assert!(
        correct(&d.join("test_bag"), &d.join("out"), &[])
            .status
            .success()
    );
    assert!(!stale.exists());
    // Outputs named .mcap or inside the input are refused (2).
    for output in [d.join("x.mcap"), d.join("test_bag").join("inner")] {
        let o = correct(&d.join("test_bag"), &output, &[]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(!output.exists());
    }
    // Two Imu messages at one log time are named, not merged.
    let twice = d.join("twice");
    let mut w = tiltcal::io::bag::BagWriter::create(&twice).unwrap();
    let imu = Imu::default();
    for t in [1, 2, 2, 3] {
        w.write("/imu/data_raw", &tiltcal::io::bag::IMU_TYPE, (t, t), &imu)
            .unwrap();
    }
    w.finish().unwrap();
    let o = tiltcal(&["check", "--calibration", s(&cal), "--input", s(&twice)]);
    let e = stderr(&o);
    assert!(
        o.status.code() == Some(1) && e.contains("message 2") && e.contains("does not increase"),
        "{e}"
    );
    // Nothing is written inside an input bag: its recording stays whole.
    let mcap = d.join("fit_bag").join("fit_bag_0.mcap");
    let kept = std::fs::read(&mcap).unwrap();
    let o = tiltcal(&[
        "fit",
        "--input",
        s(&d.join("fit_bag")),
        "--output",
        s(&mcap),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read(&mcap).unwrap(), kept);
    // A metadata.yaml nested without end is refused before parsing.
    let deep = d.join("deep");
    std::fs::create_dir_all(&deep).unwrap();
    std::fs::write(deep.join("metadata.yaml"), "[".repeat(100_000)).unwrap();
    let o = tiltcal(&["check", "--calibration", s(&cal), "--input", s(&deep)]);
    let e = stderr(&o);
    assert!(
        o.status.code() == Some(1) && e.contains("nested deeper"),
        "{e}"
    );
    // simulate --bag into a directory with bags changes nothing.
    let before = std::fs::read(d.join("fit.csv")).unwrap();
    let o = tiltcal(&["simulate", "--seed", "9", "--output-dir", s(&d), "--bag"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read(d.join("fit.csv")).unwrap(), before);
}

/// A bag's stand references carry no accuracy: `simulate --bag` says what
/// to give `fit` for the bag, and with it the bag's calibration declares
/// what the CSV's does.
#[test]
fn simulate_says_what_stand_accuracy_a_bag_needs() {
    let d = common::tmp("bag_stand");
    let plan = format!("{ROOT}/params/short_plan.yaml");
    let args = ["simulate", "--family", "c", "--seed", "2", "--plan", &plan];
    let o = tiltcal(&[&args[..], &["--output-dir", s(&d), "--bag"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let said = stderr(&o);
    let flag = said
        .split("--stand-accuracy-deg ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .unwrap_or_else(|| panic!("no flag in: {said}"));
    assert_eq!(flag.split(',').count(), 4, "{said}");
    fit(s(&d.join("fit.csv")), &d.join("cal.yaml"));
    let from_bag = d.join("bag.yaml");
    let bag = d.join("fit_bag");
    let o = tiltcal(&[
        "fit",
        "--input",
        s(&bag),
        "--output",
        s(&from_bag),
        "--stand-accuracy-deg",
        flag,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let declared = |p: &Path| calfile::load(s(p)).unwrap().record.stand_accuracy_deg;
    assert_eq!(declared(&from_bag), declared(&d.join("cal.yaml")));
}
