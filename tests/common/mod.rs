//! The harness the ROS integration tests share (`mod common;` in each):
//! scratch directories, the `Proc` guard, the node's start-up, and the
//! seeded calibration with its offline reference.
//!
//! Every test binary uses a subset of it, hence the `dead_code` allowance.

#![allow(dead_code)]

use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{ChildStdin, ChildStdout, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tiltcal::core::attitude::STANDARD_GRAVITY;
use tiltcal::core::fit::{FitOptions, fit};
use tiltcal::io::plan::Plan;
use tiltcal::sim::experiment::{fit_rows, simulate_run};
use tiltcal::sim::{ErrorModel, Turntable};

pub const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// A fresh, empty `<CARGO_TARGET_TMPDIR>/<test binary>/<name>`; the test
/// binary's crate name (`ros`, `ros_fastdds`, ...) keeps the binaries apart.
pub fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(env!("CARGO_CRATE_NAME"))
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub use tiltcal::app::process::Proc;

/// Runs the `tiltcal` command line from the repository root.
pub fn tiltcal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tiltcal"))
        .args(args)
        .current_dir(ROOT)
        .output()
        .expect("tiltcal runs")
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

pub fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The DDS environment of a process: its domain and RMW, localhost only.
pub fn dds_env(cmd: &mut Command, domain: u16, rmw: &str) {
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("RMW_IMPLEMENTATION", rmw)
        .env("RUST_LOG", "warn,rustdds::rtps::writer=error");
}

/// Starts the node binary `bin` (e.g. `env!("CARGO_BIN_EXE_tiltcal_correct")`)
/// with `--ros-args ros_args` and waits for its "ready" line; its stderr goes
/// on to ours.
pub fn start_node(bin: &str, domain: u16, rmw: &str, ros_args: &[&str]) -> Proc {
    start_node_ready(bin, domain, rmw, ros_args).0
}

/// Sends SIGTERM to `node` and asserts that it has exited within a second.
pub fn assert_stops_within_a_second_of_sigterm(node: &mut Proc) {
    let stopped = Instant::now();
    Command::new("kill")
        .args(["-TERM", &node.pid().to_string()])
        .status()
        .unwrap();
    while node.child_mut().try_wait().unwrap().is_none() {
        assert!(
            stopped.elapsed() < Duration::from_secs(1),
            "still running 1 s after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `start_node`, also returning the node's "ready" line.
pub fn start_node_ready(bin: &str, domain: u16, rmw: &str, ros_args: &[&str]) -> (Proc, String) {
    let name = Path::new(bin)
        .file_name()
        .map_or_else(|| bin.to_string(), |n| n.to_string_lossy().into_owned());
    let mut cmd = Command::new(bin);
    cmd.arg("--ros-args").args(ros_args).current_dir(ROOT);
    dds_env(&mut cmd, domain, rmw);
    cmd.stderr(Stdio::piped()).stdout(Stdio::null());
    let mut proc = Proc::spawn(&mut cmd, &name).unwrap_or_else(|e| panic!("{name} starts: {e:?}"));
    let stderr = proc.child_mut().stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            eprintln!("  node| {line}");
            if line.contains("ready:") {
                let _ = tx.send(line);
            }
        }
    });
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(line) => (proc, line),
        Err(_) => {
            let code = proc.stop();
            panic!("{name} reported no ready line within 20 s (exit {code:?})");
        }
    }
}

pub fn plan() -> Plan {
    let path = format!("{ROOT}/params/paper_plan.yaml");
    Plan::from_yaml(&path, &std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// A calibration fitted from a seeded simulation, written to `dir/name`,
/// and the held-out samples of the same run in m/s².
pub fn calibration(dir: &Path, name: &str, seed: u64) -> (PathBuf, Vec<[f64; 3]>) {
    let run = simulate_run(&plan(), &ErrorModel::default(), Turntable::REAL, seed);
    let cal = fit(
        &fit_rows(&run.fit),
        &FitOptions {
            created: "2026-12-12T00:00:00Z".into(),
            ..FitOptions::default()
        },
    )
    .unwrap();
    let path = dir.join(name);
    std::fs::write(&path, tiltcal::io::calfile::to_yaml(&cal.record)).unwrap();
    let samples = run
        .test
        .iter()
        .map(|s| {
            let a = s.accel_g * STANDARD_GRAVITY;
            [a.x, a.y, a.z]
        })
        .collect();
    (path, samples)
}

/// Writes the samples as `ax,ay,az` rows (shortest round-trip floats).
pub fn write_samples(path: &Path, samples: &[[f64; 3]]) {
    let mut text = String::from("ax,ay,az\n");
    for s in samples {
        text.push_str(&format!("{},{},{}\n", s[0], s[1], s[2]));
    }
    std::fs::write(path, text).unwrap();
}

/// `tiltcal correct --calibration cal --input input --output output`, the
/// offline reference: asserts it succeeds and returns the CSV it wrote
/// (header line included; angles in degrees).
pub fn offline_csv(cal: &Path, input: &Path, output: &Path) -> String {
    let status = Command::new(env!("CARGO_BIN_EXE_tiltcal"))
        .args(["correct", "--calibration"])
        .arg(cal)
        .arg("--input")
        .arg(input)
        .arg("--output")
        .arg(output)
        .status()
        .unwrap();
    assert!(status.success());
    std::fs::read_to_string(output).unwrap()
}

/// The venv with cyclonedds and the bag readers: made by the test set-up itself, once.
pub fn python() -> PathBuf {
    static SETUP: std::sync::Once = std::sync::Once::new();
    SETUP.call_once(|| {
        let status = Command::new("bash")
            .arg(format!("{ROOT}/tests/peers/setup_venv.sh"))
            .status()
            .expect("bash runs");
        assert!(
            status.success(),
            "tests/peers/setup_venv.sh failed: the Cyclone DDS peer and the bag readers cannot run"
        );
    });
    Path::new(ROOT).join(".venv/bin/python")
}

/// The Cyclone DDS peer, driven line by line.
pub struct Peer {
    pub proc: Proc,
    pub stdin: ChildStdin,
    pub stdout: BufReader<ChildStdout>,
}

impl Peer {
    pub fn start(domain: u16) -> Peer {
        Self::start_with(&mut Command::new(python()), domain)
    }

    /// The peer run by `cmd` (python, or a wrapper such as `ip netns exec`
    /// that ends in python), with the peer's script and domain appended.
    pub fn start_with(cmd: &mut Command, domain: u16) -> Peer {
        cmd.arg(format!("{ROOT}/tests/peers/cyclone_peer.py"))
            .args(["--domain", &domain.to_string()])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped());
        let mut child = cmd.spawn().expect("peer starts");
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Peer {
            proc: Proc::new(child, "cyclone_peer"),
            stdin,
            stdout,
        }
    }

    pub fn call(&mut self, command: Value) -> Value {
        writeln!(self.stdin, "{command}").unwrap();
        self.stdin.flush().unwrap();
        let mut line = String::new();
        self.stdout.read_line(&mut line).expect("peer answers");
        let reply: Value =
            serde_json::from_str(&line).unwrap_or_else(|e| panic!("peer said {line:?}: {e}"));
        assert_eq!(reply["ok"], json!(true), "peer: {command} -> {reply}");
        reply
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "{}", json!({"cmd": "quit"}));
        let _ = self.stdin.flush();
        let deadline = Instant::now() + Duration::from_secs(3);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.proc.child_mut().try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.proc.stop();
    }
}

/// `-p` arguments for a corrector that loses nothing: reliable input, deep queues.
pub fn reliable_input() -> Vec<&'static str> {
    vec![
        "-p",
        "input_reliable:=true",
        "-p",
        "input_depth:=5000",
        "-p",
        "output_depth:=5000",
    ]
}

/// The full pipeline's RMS over the exact-form reference's (`score_exact`)
/// at each test inclination of `test`: (inclination, dI, dT).
pub fn full_over_exact(
    cal: &tiltcal::core::calibration::Calibration,
    reference: &tiltcal::sim::exact::ExactFit,
    test: &[tiltcal::core::stations::TestRow],
) -> Vec<(f64, f64, f64)> {
    use tiltcal::core::calibration::Stage;
    use tiltcal::eval::evaluate::{Evaluation, Method};
    let mut ev = Evaluation::default();
    tiltcal::app::offline::score_exact(reference, test, &mut ev);
    for row in test {
        let incl = row.reference.inclination.to_degrees();
        let c = cal.correct(&row.accel_g, Stage::Balance);
        ev.add(incl, Method::Stage(Stage::Balance), c.attitude, row.truth);
    }
    ev.inclinations_deg()
        .into_iter()
        .map(|i| {
            let full = ev.get(i, Method::Stage(Stage::Balance)).unwrap();
            let exact = ev.get(i, Method::Exact).unwrap();
            (
                i,
                full.inclination.rms() / exact.inclination.rms(),
                full.toolface.rms() / exact.toolface.rms(),
            )
        })
        .collect()
}
