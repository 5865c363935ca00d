//! tiltcal_correct as its own process, driven by a real eProsima Fast DDS
//! peer (tests/peers/fastdds/peer.cpp, Debian's Fast DDS 2.9) over DDS on
//! 127.0.0.1, with the node in the rmw_fastrtps_cpp mode (the `Enhanced`
//! service mapping).
//!
//! The peer is built by tests/peers/fastdds/build.sh into
//! target/fastdds-peer/ (needs `apt-get install -y libfastrtps-dev
//! fastddsgen g++`); a failed build fails the test. ROS_DOMAIN_ID 120..124
//! belong to these tests; every process started is stopped by PID
//! (`Proc` on drop), also when the test fails.

mod common;

use common::{
    Proc, ROOT, calibration, offline_csv, reliable_input, start_node_ready, tmp, write_samples,
};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tiltcal::core::attitude::STANDARD_GRAVITY;
use tiltcal::core::calibration::Stage;
use tiltcal::io::calfile;

const RMW: &str = "rmw_fastrtps_cpp";

/// The Fast DDS peer binary, built (or found up to date) once.
fn peer_bin() -> PathBuf {
    static BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BIN.get_or_init(|| {
        let started = Instant::now();
        let out = Command::new("bash")
            .arg(format!("{ROOT}/tests/peers/fastdds/build.sh"))
            .stderr(Stdio::inherit())
            .output()
            .expect("bash runs");
        assert!(
            out.status.success(),
            "tests/peers/fastdds/build.sh failed ({}): the Fast DDS peer cannot run \
             (apt-get install -y libfastrtps-dev fastddsgen g++)",
            out.status
        );
        let path = String::from_utf8_lossy(&out.stdout)
            .lines()
            .last()
            .expect("build.sh prints the binary's path")
            .trim()
            .to_string();
        eprintln!(
            "fastdds peer: {path} ({:.1} s)",
            started.elapsed().as_secs_f64()
        );
        PathBuf::from(path)
    })
    .clone()
}

/// Starts the node in the rmw_fastrtps mode and checks that its "ready"
/// line names the `Enhanced` service mapping.
fn start_node(domain: u16, ros_args: &[&str]) -> Proc {
    let (proc, line) =
        start_node_ready(env!("CARGO_BIN_EXE_tiltcal_correct"), domain, RMW, ros_args);
    assert!(
        line.contains("Enhanced"),
        "not the rmw_fastrtps mapping: {line}"
    );
    proc
}

/// One peer subcommand: its `key=value` / `key value` stdout lines. The peer
/// bounds every wait itself; the guard only stops it should it hang anyway.
fn peer(args: &[&str]) -> BTreeMap<String, String> {
    let started = Instant::now();
    let mut child = Command::new(peer_bin())
        .args(args)
        // Fast DDS would contact a discovery server named here: stay on loopback.
        .env_remove("ROS_DISCOVERY_SERVER")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the Fast DDS peer starts");
    let stdout = child.stdout.take().unwrap();
    let stderr = child.stderr.take().unwrap();
    let log = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            eprintln!("  peer| {line}");
        }
    });
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let lines: Vec<String> = BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
            .collect();
        let _ = tx.send(lines);
    });
    let mut proc = Proc::new(child, format!("peer {}", args[0]));
    let lines = rx
        .recv_timeout(Duration::from_secs(60))
        .unwrap_or_else(|_| {
            proc.stop();
            panic!("peer {args:?} still running after 60 s")
        });
    let code = proc.wait_or_stop(Duration::from_secs(10));
    let _ = log.join();
    eprintln!(
        "peer {}: exit {code:?} after {:.2} s: {lines:?}",
        args[0],
        started.elapsed().as_secs_f64()
    );
    assert_eq!(code, Some(0), "peer {args:?} failed; stdout {lines:?}");
    lines
        .iter()
        .map(|l| match l.split_once('=') {
            Some((k, v)) => (k.to_string(), v.to_string()),
            None => {
                let (k, v) = l.split_once(' ').unwrap_or((l, ""));
                (k.to_string(), v.to_string())
            }
        })
        .collect()
}

/// One row of `tiltcal correct`: angles in rad (it writes degrees).
struct Reference {
    inclination: f64,
    toolface: f64,
    gravity: f64,
    band: u8,
    quadrant: u8,
    stage: u8,
}

/// `tiltcal correct` on the same samples: the offline reference.
fn offline(cal: &Path, input: &Path, output: &Path) -> Vec<Reference> {
    let text = offline_csv(cal, input, output);
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "inclination_deg,toolface_deg,inclination_sigma_deg,toolface_sigma_deg,gravity_mps2,band,quadrant,stage"
        )
    );
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let f = |i: usize| v[i].parse::<f64>().unwrap();
            let u = |i: usize| v[i].parse::<u8>().unwrap();
            Reference {
                inclination: f(0).to_radians(),
                toolface: f(1).to_radians(),
                gravity: f(4),
                band: u(5),
                quadrant: u(6),
                stage: u(7),
            }
        })
        .collect()
}

/// A row of the peer's attitudes.csv.
struct Received {
    index: usize,
    inclination: f64,
    toolface: f64,
    gravity: f64,
    band: u8,
    quadrant: u8,
    stage: u8,
    status: u8,
    calibration_id: String,
}

fn read_attitudes(path: &Path) -> Vec<Received> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("index,inclination,toolface,gravity,band,quadrant,stage,status,calibration_id")
    );
    lines
        .map(|l| {
            let v: Vec<&str> = l.splitn(9, ',').collect();
            assert_eq!(v.len(), 9, "{l}");
            Received {
                index: v[0].parse().unwrap(),
                inclination: v[1].parse().unwrap(),
                toolface: v[2].parse().unwrap(),
                gravity: v[3].parse().unwrap(),
                band: v[4].parse().unwrap(),
                quadrant: v[5].parse().unwrap(),
                stage: v[6].parse().unwrap(),
                status: v[7].parse().unwrap(),
                calibration_id: v[8].to_string(),
            }
        })
        .collect()
}

#[test]
fn fastdds_peer_gets_the_offline_values_and_uses_the_services() {
    let started = Instant::now();
    // Build (or check) the peer before anything runs: a failed build fails here.
    let _ = peer_bin();
    let domain: u16 = 120;
    let d = domain.to_string();
    let dir = tmp("stream");
    let (cal_path, samples) = calibration(&dir, "cal.yaml", 21);
    let samples = &samples[..300];
    let cal = calfile::load(cal_path.to_str().unwrap()).unwrap();
    let input = dir.join("samples.csv");
    write_samples(&input, samples);
    let reference = offline(&cal_path, &input, &dir.join("offline.csv"));
    assert_eq!(reference.len(), samples.len());

    let cal_arg = format!("calibration_file:={}", cal_path.display());
    let mut args = vec!["-p", &cal_arg];
    args.extend(reliable_input());
    let _node = start_node(domain, &args);

    // Pub/sub: one attitude per sample, equal to the offline correction.
    let output = dir.join("attitudes.csv");
    let out = peer(&[
        "stream",
        "--domain",
        &d,
        "--input",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
        "--rate",
        "1000",
        "--timeout",
        "30",
    ]);
    assert_eq!(
        out.get("received").map(String::as_str),
        Some("300"),
        "{out:?}"
    );
    let got = read_attitudes(&output);
    assert_eq!(got.len(), samples.len(), "every sample answered");
    for (k, a) in got.iter().enumerate() {
        assert_eq!(a.index, k, "one attitude per sample, in stamp order");
        let r = &reference[k];
        assert!(
            (a.inclination - r.inclination).abs() < 1e-12,
            "sample {k}: inclination {} rad, offline {} rad",
            a.inclination,
            r.inclination
        );
        assert!(
            (a.toolface - r.toolface).abs() < 1e-12,
            "sample {k}: tool face {} rad, offline {} rad",
            a.toolface,
            r.toolface
        );
        assert!(
            (a.gravity - r.gravity).abs() < 1e-9,
            "sample {k}: |g| {} vs {}",
            a.gravity,
            r.gravity
        );
        assert_eq!(
            (a.band, a.quadrant, a.stage),
            (r.band, r.quadrant, r.stage),
            "sample {k}"
        );
        let corrected = cal.correct(
            &(nalgebra::Vector3::from(samples[k]) / STANDARD_GRAVITY),
            Stage::Balance,
        );
        assert_eq!(
            a.status,
            corrected.status(0.5f64.to_radians(), 0.05) as u8,
            "sample {k}: status"
        );
        assert_eq!(a.calibration_id, cal.id(), "sample {k}");
    }

    // Services under the rmw_fastrtps mapping.
    let reload = peer(&[
        "trigger",
        "--domain",
        &d,
        "--service",
        "/tiltcal_correct/reload",
        "--timeout",
        "20",
    ]);
    assert_eq!(reload["success"], "true", "{reload:?}");
    assert!(reload["message"].contains(cal.id()), "{reload:?}");

    let get = |name: &str| {
        peer(&[
            "get-param",
            "--domain",
            &d,
            "--node",
            "/tiltcal_correct",
            "--name",
            name,
        ])
    };
    let set = |name: &str, kind: &str, value: &str| {
        peer(&[
            "set-param",
            "--domain",
            &d,
            "--node",
            "/tiltcal_correct",
            "--name",
            name,
            kind,
            value,
        ])
    };
    let v = get("gravity_tolerance");
    assert_eq!(v["type"], "3", "a double: {v:?}");
    assert_eq!(v["value"].parse::<f64>().unwrap(), 0.05, "{v:?}");

    let s = set("gravity_tolerance", "--double", "0.02");
    assert_eq!(s["successful"], "true", "{s:?}");
    let v = get("gravity_tolerance");
    assert_eq!(v["type"], "3", "{v:?}");
    assert_eq!(v["value"].parse::<f64>().unwrap(), 0.02, "{v:?}");

    let s = set("input_depth", "--int", "3");
    assert_eq!(s["successful"], "false", "input_depth is read-only: {s:?}");
    assert!(s["reason"].contains("read-only"), "{s:?}");
    let v = get("input_depth");
    assert_eq!(
        (v["type"].as_str(), v["value"].as_str()),
        ("2", "5000"),
        "{v:?}"
    );

    eprintln!(
        "fastdds test: {:.1} s in all",
        started.elapsed().as_secs_f64()
    );
}
