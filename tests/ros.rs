//! tiltcal_correct as its own process, driven by a real Eclipse Cyclone DDS
//! peer (the `cyclonedds` Python package) over DDS on 127.0.0.1.
//!
//! Every test takes its own ROS_DOMAIN_ID (110..) so they can run at once,
//! and stops every process it starts, also when it fails (`Proc` on drop).

mod common;

use common::{
    Peer, ROOT, assert_stops_within_a_second_of_sigterm, calibration, dds_env, offline_csv,
    reliable_input, start_node, tmp, write_samples,
};
use serde_json::{Value, json};
use std::io::{BufRead, Write};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use tiltcal::core::attitude::STANDARD_GRAVITY;
use tiltcal::core::calibration::Stage;
use tiltcal::io::calfile;

const NODE: &str = env!("CARGO_BIN_EXE_tiltcal_correct");

fn index_of(a: &Value) -> usize {
    (a["sec"].as_u64().unwrap() * 1_000_000 + a["nanosec"].as_u64().unwrap() / 1000) as usize
}

/// `tiltcal correct` on the same samples: the offline reference, in rad:
/// inclination, tool face and their sigmas.
fn offline(dir: &Path, cal: &Path, samples: &[[f64; 3]]) -> Vec<[f64; 4]> {
    let input = dir.join("raw.csv");
    write_samples(&input, samples);
    offline_csv(cal, &input, &dir.join("offline.csv"))
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [0, 1, 2, 3].map(|i| v[i].to_radians())
        })
        .collect()
}

fn stream(peer: &mut Peer, topic: &str, samples: &[[f64; 3]], rate_hz: f64, start_index: usize) {
    peer.call(json!({"cmd": "publish_imu", "topic": topic, "samples": samples, "rate_hz": rate_hz,
        "frame_id": "imu_link", "reliable": true, "start_index": start_index, "match_timeout_s": 20}));
}

fn collect(peer: &mut Peer, count: usize) -> Vec<Value> {
    let reply = peer.call(json!({"cmd": "collect_attitude", "count": count, "timeout_s": 30}));
    reply["attitudes"].as_array().unwrap().clone()
}

#[test]
fn cyclone_peer_gets_the_offline_values_and_uses_the_services() {
    let dir = tmp("cyclone");
    let (cal_path, samples) = calibration(&dir, "cal.yaml", 11);
    let samples = &samples[..400];
    let cal = calfile::load(cal_path.to_str().unwrap()).unwrap();
    let cal_arg = format!("calibration_file:={}", cal_path.display());
    let mut args = reliable_input();
    args.extend(["-p", &cal_arg]);
    let _node = start_node(NODE, 110, "rmw_cyclonedds_cpp", &args);
    let mut peer = Peer::start(110);
    peer.call(json!({"cmd": "subscribe_attitude", "topic": "/attitude"}));
    stream(&mut peer, "/imu/data_raw", samples, 1000.0, 0);
    let got = collect(&mut peer, samples.len());
    assert_eq!(got.len(), samples.len(), "every sample answered");
    let reference = offline(&dir, &cal_path, samples);
    for a in &got {
        let k = index_of(a);
        let [incl, tf, sigma_i, sigma_t] = reference[k];
        assert!(
            (a["inclination"].as_f64().unwrap() - incl).abs() < 1e-12,
            "sample {k}: {a}"
        );
        assert!(
            (a["toolface"].as_f64().unwrap() - tf).abs() < 1e-12,
            "sample {k}: {a}"
        );
        // The sigmas the node publishes are those `correct` writes: noise
        // and the calibration's held-out error (more than the noise alone).
        for (key, want) in [("inclination_sigma", sigma_i), ("toolface_sigma", sigma_t)] {
            let got = a[key].as_f64().unwrap();
            assert!((got - want).abs() <= 1e-9 * want, "sample {k} {key}: {a}");
        }
        assert_eq!(a["calibration_id"], json!(cal.id()));
        assert_eq!(a["frame_id"], json!("imu_link"));
        assert_eq!(
            a["stage"],
            json!(
                cal.correct(
                    &(nalgebra::Vector3::from(samples[k]) / STANDARD_GRAVITY),
                    Stage::Balance
                )
                .stage as u8
            )
        );
    }
    let reload = peer.call(
        json!({"cmd": "call_trigger", "service": "/tiltcal_correct/reload", "timeout_s": 20}),
    );
    assert_eq!(reload["success"], json!(true), "{reload}");
    assert!(reload["message"].as_str().unwrap().contains(cal.id()));
    let values = peer.call(json!({"cmd": "get_parameters", "node": "/tiltcal_correct",
        "names": ["gravity_tolerance", "calibration_file", "input_reliable"], "timeout_s": 20}));
    assert_eq!(values["values"][0]["double"], json!(0.05), "{values}");
    assert_eq!(
        values["values"][1]["string"],
        json!(cal_path.to_str().unwrap())
    );
    assert_eq!(values["values"][2]["bool"], json!(true));
    let set = peer.call(
        json!({"cmd": "set_parameters", "node": "/tiltcal_correct", "timeout_s": 20, "parameters": [
        {"name": "gravity_tolerance", "type": 3, "double": 0.02},
        {"name": "input_depth", "type": 2, "integer": 3},
        {"name": "near_vertical_deg", "type": 3, "double": 90.0}]}),
    );
    let results = &set["results"];
    assert_eq!(results[0]["successful"], json!(true), "{set}");
    assert_eq!(results[1]["successful"], json!(false));
    assert!(
        results[1]["reason"].as_str().unwrap().contains("read-only"),
        "{set}"
    );
    assert_eq!(results[2]["successful"], json!(false));
    assert!(
        results[2]["reason"].as_str().unwrap().contains("outside"),
        "{set}"
    );
    let values = peer.call(json!({"cmd": "get_parameters", "node": "/tiltcal_correct", "names": ["gravity_tolerance"], "timeout_s": 20}));
    assert_eq!(values["values"][0]["double"], json!(0.02));
}

#[test]
fn command_line_names_reach_the_peer() {
    let dir = tmp("names");
    let (cal_path, samples) = calibration(&dir, "cal.yaml", 12);
    let params = dir.join("params.yaml");
    std::fs::write(
        &params,
        format!(
            "/**:\n  ros__parameters:\n    gravity_tolerance: 0.03\ncorr7:\n  ros__parameters:\n    calibration_file: {}\n    frame_id: rig_frame\n",
            cal_path.display()
        ),
    )
    .unwrap();
    let params_arg = params.to_str().unwrap().to_string();
    let mut args = reliable_input();
    args.extend([
        "--params-file",
        &params_arg,
        "-r",
        "__ns:=/rig7",
        "-r",
        "__node:=corr7",
        "-r",
        "imu/data_raw:=/stand/imu",
        "-r",
        "/diagnostics:=/rig7/diagnostics",
    ]);
    let _node = start_node(NODE, 111, "rmw_cyclonedds_cpp", &args);
    let mut peer = Peer::start(111);
    peer.call(json!({"cmd": "subscribe_attitude", "topic": "/rig7/attitude"}));
    peer.call(json!({"cmd": "subscribe_diagnostics", "topic": "/rig7/diagnostics"}));
    stream(&mut peer, "/stand/imu", &samples[..50], 500.0, 0);
    let got = collect(&mut peer, 50);
    assert_eq!(got.len(), 50);
    assert!(got.iter().all(|a| a["frame_id"] == json!("rig_frame")));
    let reload =
        peer.call(json!({"cmd": "call_trigger", "service": "/rig7/corr7/reload", "timeout_s": 20}));
    assert_eq!(reload["success"], json!(true));
    let values = peer.call(json!({"cmd": "get_parameters", "node": "/rig7/corr7", "names": ["gravity_tolerance", "frame_id"], "timeout_s": 20}));
    assert_eq!(values["values"][0]["double"], json!(0.03), "{values}");
    assert_eq!(values["values"][1]["string"], json!("rig_frame"));
    // /diagnostics is remapped like every other name.
    let diag = peer.call(json!({"cmd": "collect_diagnostics", "topic": "/rig7/diagnostics", "count": 1, "timeout_s": 5}));
    let status = &diag["diagnostics"][0]["status"][0];
    assert!(
        status["name"]
            .as_str()
            .unwrap_or("")
            .contains("/rig7/corr7"),
        "{diag}"
    );
    // A peer on another domain sees nothing of it.
    let mut other = Peer::start(112);
    other.call(json!({"cmd": "subscribe_attitude", "topic": "/rig7/attitude"}));
    let reply = {
        writeln!(other.stdin, "{}", json!({"cmd": "publish_imu", "topic": "/stand/imu", "samples": [[0.0, 0.0, -9.8]], "rate_hz": 10, "reliable": true, "match_timeout_s": 3})).unwrap();
        other.stdin.flush().unwrap();
        let mut line = String::new();
        other.stdout.read_line(&mut line).unwrap();
        serde_json::from_str::<Value>(&line).unwrap()
    };
    assert_eq!(
        reply["ok"],
        json!(false),
        "a node on domain 111 matched a peer on 112: {reply}"
    );
}

#[test]
fn hot_reload_switches_between_two_samples_and_loses_none() {
    switch_mid_stream(113, "reload", false);
}

#[test]
fn a_calibration_file_set_as_a_parameter_is_read_off_the_loop_and_loses_none() {
    switch_mid_stream(116, "param", true);
}

/// A 1 kHz stream, and mid-stream a new calibration: by `~/reload` of the
/// replaced file, or by setting `calibration_file` to the other file. Every
/// sample arrives, corrected wholly by the old or the new calibration.
fn switch_mid_stream(domain: u16, name: &str, by_parameter: bool) {
    let dir = tmp(name);
    let (cal_a, samples) = calibration(&dir, "active.yaml", 13);
    let (cal_b, _) = calibration(&dir, "next.yaml", 14);
    let id_a = calfile::load(cal_a.to_str().unwrap()).unwrap();
    let id_b = calfile::load(cal_b.to_str().unwrap()).unwrap();
    assert_ne!(id_a.id(), id_b.id());
    let cal_arg = format!("calibration_file:={}", cal_a.display());
    let mut args = reliable_input();
    args.extend(["-p", &cal_arg]);
    let _node = start_node(NODE, domain, "rmw_cyclonedds_cpp", &args);
    let mut listener = Peer::start(domain);
    listener.call(json!({"cmd": "subscribe_attitude", "topic": "/attitude"}));
    let n = 3000;
    let burst: Vec<[f64; 3]> = samples.iter().cycle().take(n).copied().collect();
    let swap = {
        let (cal_a, cal_b) = (cal_a.clone(), cal_b.clone());
        std::thread::spawn(move || {
            let mut caller = Peer::start(domain);
            std::thread::sleep(Duration::from_millis(1500));
            if by_parameter {
                let set = caller.call(json!({"cmd": "set_parameters", "node": "/tiltcal_correct", "timeout_s": 20,
                    "parameters": [{"name": "calibration_file", "type": 4, "string": cal_b.to_str().unwrap()}]}));
                return json!({"success": set["results"][0]["successful"], "reply": set});
            }
            // Replace the file atomically, then ask for the reload mid-stream.
            let staged = cal_a.with_extension("staged");
            std::fs::copy(&cal_b, &staged).unwrap();
            std::fs::rename(&staged, &cal_a).unwrap();
            caller.call(json!({"cmd": "call_trigger", "service": "/tiltcal_correct/reload", "timeout_s": 20}))
        })
    };
    let mut publisher = Peer::start(domain);
    stream(&mut publisher, "/imu/data_raw", &burst, 1000.0, 0);
    let reload = swap.join().unwrap();
    assert_eq!(reload["success"], json!(true), "{reload}");
    let mut got = collect(&mut listener, n);
    assert_eq!(got.len(), n, "no sample lost");
    got.sort_by_key(index_of);
    let first_new = got
        .iter()
        .position(|a| a["calibration_id"] == json!(id_b.id()))
        .expect("the new calibration arrived during the stream");
    assert!(first_new > 0 && first_new < n - 1, "switch at {first_new}");
    for (k, a) in got.iter().enumerate() {
        let cal = if k < first_new { &id_a } else { &id_b };
        assert_eq!(a["calibration_id"], json!(cal.id()), "sample {k}");
        let e = nalgebra::Vector3::from(burst[index_of(a)]) / STANDARD_GRAVITY;
        let want = cal.correct(&e, Stage::Balance).attitude;
        assert!(
            (a["inclination"].as_f64().unwrap() - want.inclination).abs() < 1e-12,
            "sample {k} corrected half-way"
        );
    }
}

#[test]
fn invalid_and_shocked_samples() {
    let dir = tmp("invalid");
    let (cal_path, samples) = calibration(&dir, "cal.yaml", 15);
    let cal_arg = format!("calibration_file:={}", cal_path.display());
    let mut args = reliable_input();
    args.extend(["-p", &cal_arg]);
    let _node = start_node(NODE, 114, "rmw_fastrtps_cpp", &args);
    let mut peer = Peer::start(114);
    peer.call(json!({"cmd": "subscribe_attitude", "topic": "/attitude"}));
    peer.call(json!({"cmd": "subscribe_diagnostics"}));
    let nan = f64::NAN;
    // Huge but finite samples overflow the correction: not published either
    // (they came out with NaN angles and status 0).
    let mixed = [
        samples[0],
        [nan, 0.0, -9.8],
        [0.0, 0.0, 0.0],
        [4.0, 0.0, -13.0],
        samples[1],
        [1e200, 0.0, -9.8],
        [1e308, 1e308, 1e308],
        [f64::MAX, 0.0, 0.0],
        samples[2],
    ];
    // JSON has no NaN: the peer takes null as NaN.
    let as_json: Vec<Value> = mixed
        .iter()
        .map(|s| {
            json!(
                s.iter()
                    .map(|v| if v.is_nan() { Value::Null } else { json!(v) })
                    .collect::<Vec<_>>()
            )
        })
        .collect();
    peer.call(json!({"cmd": "publish_imu", "topic": "/imu/data_raw", "samples": as_json, "rate_hz": 100, "reliable": true, "match_timeout_s": 20}));
    let got = collect(&mut peer, 4);
    let indices: Vec<usize> = got.iter().map(index_of).collect();
    assert_eq!(
        indices,
        vec![0, 3, 4, 8],
        "invalid samples are not published"
    );
    assert_eq!(got[1]["status"], json!(2), "shock: gravity out of range");
    // Diagnostics at 1 Hz count what happened.
    let status = status_where(&mut peer, "invalid_samples", "5", 10)
        .expect("a diagnostics message counting 5 invalid samples");
    assert_eq!(
        status["values"]["samples_corrected"],
        json!("4"),
        "{status}"
    );
    assert!(
        status["name"]
            .as_str()
            .unwrap()
            .contains("/tiltcal_correct")
    );
    assert_eq!(
        status["level"],
        json!(1),
        "invalid samples make a warning: {status}"
    );
}

#[test]
fn start_up_errors_name_the_file_and_the_key() {
    let dir = tmp("startup");
    let run = |args: &[&str]| {
        let mut cmd = Command::new(NODE);
        cmd.args(args).current_dir(ROOT);
        dds_env(&mut cmd, 115, "rmw_fastrtps_cpp");
        cmd.output().unwrap()
    };
    let o = run(&[
        "--ros-args",
        "-p",
        "calibration_file:=/nonexistent/cal.yaml",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/cal.yaml"));
    let bad = dir.join("bad.yaml");
    std::fs::write(&bad, "format_version: 1\nid: x\n").unwrap();
    let arg = format!("calibration_file:={}", bad.display());
    let o = run(&["--ros-args", "-p", &arg]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(e.contains("bad.yaml") && e.contains("missing field"), "{e}");
    // trusted_keys set: an unsigned calibration is refused at start, naming the key.
    let keys = dir.join("keys");
    let k = Command::new(env!("CARGO_BIN_EXE_tiltcal"))
        .args(["keygen", "--output-dir", keys.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(k.status.success());
    let (cal, _) = calibration(&dir, "unsigned.yaml", 19);
    let cal_arg = format!("calibration_file:={}", cal.display());
    let trust = format!(
        "trusted_keys:=[{}]",
        keys.join("tiltcal_signing.pub.pem").display()
    );
    let o = run(&["--ros-args", "-p", &cal_arg, "-p", &trust]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("not signed") && e.contains("unsigned.yaml"),
        "{e}"
    );
    let o = run(&["--ros-args", "-p", "no_such_param:=1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no_such_param"));
    let o = run(&["positional"]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&["--ros-args", "-r", "imu/data_raw:=/bad topic//x"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "a malformed remap is a bad command line"
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("/bad topic//x"));
    let o = run(&["--ros-args", "-p", "gravity_tolerance:=abc"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("gravity_tolerance"));
    let o = run(&["--help"]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("calibration_file"));
}

#[test]
fn two_correctors_of_one_name_are_warned_about_in_diagnostics() {
    let dir = tmp("twins");
    let (cal_path, _) = calibration(&dir, "cal.yaml", 17);
    let cal_arg = format!("calibration_file:={}", cal_path.display());
    let _first = start_node(NODE, 117, "rmw_cyclonedds_cpp", &["-p", &cal_arg]);
    let _second = start_node(NODE, 117, "rmw_cyclonedds_cpp", &["-p", &cal_arg]);
    let mut peer = Peer::start(117);
    peer.call(json!({"cmd": "subscribe_diagnostics"}));
    let status = status_where(&mut peer, "duplicate_node_name", "1", 20)
        .expect("a diagnostics message naming the duplicate");
    assert!(status["level"].as_u64().unwrap() >= 1, "{status}");
    assert!(
        status["message"]
            .as_str()
            .unwrap()
            .contains("other node(s) named /tiltcal_correct")
    );
}

/// The first diagnostics status (within `seconds`) whose value `key` is `value`.
fn status_where(peer: &mut Peer, key: &str, value: &str, seconds: u64) -> Option<Value> {
    let deadline = Instant::now() + Duration::from_secs(seconds);
    while Instant::now() < deadline {
        let reply = peer.call(json!({"cmd": "collect_diagnostics", "count": 1, "timeout_s": 2}));
        let found = reply["diagnostics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d["status"][0].clone())
            .find(|st| st["values"][key] == json!(value));
        if found.is_some() {
            return found;
        }
    }
    None
}

/// SIGTERM ends the corrector within a second while a peer floods it as fast
/// as it can publish. (The Python peer does not outrun the node, so the
/// queue still empties now and then; the fair round every 64 samples, with
/// its yield to tokio's signal driver, is for a queue that never does.)
#[test]
fn sigterm_ends_the_corrector_within_a_second_under_a_flood() {
    sigterm_under_load(118, 200_000, 1e7, false);
}

/// ... and while a reliable subscriber of `attitude` holds its one sample
/// and never reads: once the send window is full, every publish waits its
/// 100 ms, and the sample loop still gives way within 20 ms and a publish.
#[test]
fn sigterm_ends_the_corrector_within_a_second_behind_a_stalled_subscriber() {
    sigterm_under_load(119, 60_000, 5000.0, true);
}

/// The load tests, one at a time: on two cores a flood beside the other
/// test measures the machine, not the node (the stalled subscriber's
/// corrector once took over a second to stop, in a run where the flood
/// test ended beside it; alone, 5 runs of 5 stopped within it).
static ONE_LOAD_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn sigterm_under_load(domain: u16, count: usize, rate_hz: f64, stalled_subscriber: bool) {
    let _alone = ONE_LOAD_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tmp(&format!("flooded{domain}"));
    let (cal_path, samples) = calibration(&dir, "cal.yaml", 18);
    let cal_arg = format!("calibration_file:={}", cal_path.display());
    let mut node = start_node(NODE, domain, "rmw_cyclonedds_cpp", &["-p", &cal_arg]);
    let mut listener = Peer::start(domain);
    listener.call(json!({"cmd": "subscribe_attitude", "topic": "/attitude"}));
    if stalled_subscriber {
        listener.call(json!({"cmd": "stall_attitude", "topic": "/attitude"}));
    }
    let flood: Vec<[f64; 3]> = samples.iter().cycle().take(count).copied().collect();
    let feeder = std::thread::spawn(move || {
        let mut peer = Peer::start(domain);
        peer.call(
            json!({"cmd": "publish_imu", "topic": "/imu/data_raw", "samples": flood,
            "rate_hz": rate_hz, "frame_id": "imu_link", "reliable": false, "match_timeout_s": 20}),
        )
    });
    // Stop it once the flood is being corrected (behind a stalled subscriber,
    // once some 8,192 outputs have filled the window).
    let corrected = collect(&mut listener, 500).len();
    assert!(corrected >= 500, "{corrected} of the flood corrected");
    if stalled_subscriber {
        std::thread::sleep(Duration::from_secs(4));
    }
    assert_stops_within_a_second_of_sigterm(&mut node);
    assert!(
        !feeder.is_finished(),
        "the flood ended before the node stopped: nothing was tested"
    );
    feeder.join().unwrap();
}
