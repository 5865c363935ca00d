//! The launch scripts start the stack, it answers a Cyclone DDS peer, and a
//! SIGTERM to the script stops every node it started. Domains 138 and 139.

mod common;

use common::{Peer, Proc, ROOT, calibration, tmp};
use serde_json::json;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn bin_dir() -> String {
    Path::new(env!("CARGO_BIN_EXE_tiltcal_correct"))
        .parent()
        .unwrap()
        .display()
        .to_string()
}

/// Starts a script and waits for its "all running" line.
fn launch(script: &str, domain: u16, args: &[&str]) -> Proc {
    let mut cmd = Command::new("bash");
    cmd.arg(format!("{ROOT}/launch_scripts/{script}"))
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("RMW_IMPLEMENTATION")
        .env("BIN_DIR", bin_dir())
        .stdout(Stdio::piped());
    let mut proc =
        Proc::spawn(&mut cmd, script).unwrap_or_else(|e| panic!("{script} starts: {e:?}"));
    let stdout = proc.child_mut().stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            eprintln!("  {line}");
            if line.contains("all running") {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(60))
        .expect("the script reports all running");
    proc
}

fn pids(file: &Path) -> Vec<u32> {
    std::fs::read_to_string(file)
        .unwrap()
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect()
}

fn alive(pid: u32) -> bool {
    Command::new("kill")
        .args(["-0", &pid.to_string()])
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success()
}

fn stop_and_check(mut script: Proc, pid_file: &Path) {
    let nodes = pids(pid_file);
    assert!(nodes.iter().all(|&p| alive(p)));
    let _ = Command::new("kill")
        .args(["-TERM", &script.pid().to_string()])
        .status();
    let code = script.wait_or_stop(Duration::from_secs(15));
    assert_eq!(code, Some(0), "the script exits cleanly on SIGTERM");
    let deadline = Instant::now() + Duration::from_secs(10);
    while nodes.iter().any(|&p| alive(p)) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(
        nodes.iter().all(|&p| !alive(p)),
        "nodes left running: {nodes:?}"
    );
}

#[test]
fn sim_stack_runs_answers_and_stops() {
    let work = tmp("sim_stack");
    let script = launch("sim_stack.sh", 138, &["--work-dir", work.to_str().unwrap()]);
    let mut peer = Peer::start(138);
    peer.call(json!({"cmd": "subscribe_attitude", "topic": "/attitude"}));
    let got = peer.call(json!({"cmd": "collect_attitude", "count": 20, "timeout_s": 20}));
    assert!(got["attitudes"].as_array().unwrap().len() >= 20, "{got}");
    drop(peer);
    stop_and_check(script, &work.join("pids"));
}

#[test]
fn stand_stack_uses_the_stands_topics_and_stops() {
    let work = tmp("stand_stack");
    let (cal, samples) = calibration(&work, "cal.yaml", 31);
    let journal = work.join("sessions");
    let script = launch(
        "stand_stack.sh",
        139,
        &[
            "--imu",
            "/stand/imu",
            "--calibration",
            cal.to_str().unwrap(),
            "--journal",
            journal.to_str().unwrap(),
        ],
    );
    let log = std::fs::read_to_string(work.join("tiltcal_correct.log")).unwrap();
    assert!(log.contains("/stand/imu -> /attitude"), "{log}");
    let mut peer = Peer::start(139);
    peer.call(json!({"cmd": "subscribe_attitude", "topic": "/attitude"}));
    peer.call(json!({"cmd": "publish_imu", "topic": "/stand/imu", "samples": &samples[..20], "rate_hz": 100,
        "reliable": false, "match_timeout_s": 20}));
    let got = peer.call(json!({"cmd": "collect_attitude", "count": 15, "timeout_s": 10}));
    assert!(
        got["attitudes"].as_array().unwrap().len() >= 15,
        "best effort, but on loopback: {got}"
    );
    drop(peer);
    stop_and_check(script, &work.join("pids"));
}

#[test]
fn bad_arguments_and_the_ros2_launch_files() {
    let o = Command::new("bash")
        .arg(format!("{ROOT}/launch_scripts/stand_stack.sh"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--imu and --calibration are required"));
    // No ROS 2 here to run them: they must at least be valid Python.
    for f in ["tiltcal_sim.launch.py", "tiltcal_stand.launch.py"] {
        let o = Command::new("python3")
            .args(["-m", "py_compile", &format!("{ROOT}/launch_scripts/{f}")])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{f}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
