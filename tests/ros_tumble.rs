//! tiltcal_tumble as its own process, with tiltcal_sim and tiltcal_correct
//! beside it, driven by a Cyclone DDS peer over DDS on 127.0.0.1: recording,
//! refit and pick-up; kill -9 of the recorder and of a calibration write.
//! Domains 130..139.

mod common;

use common::{Peer, Proc, calibration, start_node, tmp};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tiltcal::core::attitude::STANDARD_GRAVITY;
use tiltcal::core::calibration::{Calibration, Stage};
use tiltcal::io::calfile;
use tiltcal::io::journal;
use tiltcal::sim::rng::Rng;

const SIM: &str = env!("CARGO_BIN_EXE_tiltcal_sim");
const TUMBLE: &str = env!("CARGO_BIN_EXE_tiltcal_tumble");
const CORRECT: &str = env!("CARGO_BIN_EXE_tiltcal_correct");
const RMW: &str = "rmw_cyclonedds_cpp";

/// A short plan with every stage: the EF+PF rotations every 30° and
/// tumbles at three inclinations on the 12 balance positions.
fn short_plan() -> Vec<(f64, f64)> {
    let mut stations = Vec::new();
    for i in (0..=180).step_by(30) {
        for t in [90.0, 270.0, 0.0, 180.0] {
            stations.push((i as f64, t));
        }
    }
    for t in (0..360).step_by(30) {
        stations.push((90.0, t as f64));
    }
    for i in [3.006, 10.008, 30.006] {
        for n in 0..12 {
            stations.push((i, 15.0 + 30.0 * n as f64));
        }
    }
    stations
}

fn start_sim(domain: u16, seed: u64) -> Proc {
    let seed = format!("seed:={seed}");
    start_node(
        SIM,
        domain,
        RMW,
        &[
            "-p",
            &seed,
            "-p",
            "rate_hz:=200.0",
            "-p",
            "reliable:=true",
            "-p",
            "turntable:=ideal",
            "-p",
            "slew_rate_deg_s:=3000.0",
            "-p",
            "settle_time_s:=0.02",
        ],
    )
}

fn start_tumble(domain: u16, dir: &Path, cal: &Path) -> Proc {
    let journal = format!("journal_dir:={}", dir.join("sessions").display());
    let cal = format!("calibration_file:={}", cal.display());
    start_node(
        TUMBLE,
        domain,
        RMW,
        &[
            "-p",
            &journal,
            "-p",
            &cal,
            "-p",
            "input_reliable:=true",
            "-p",
            "input_depth:=1000",
            "-p",
            "max_residual_g:=0.001",
        ],
    )
}

/// A station of 0.4 s of data in 4 averages: bins of 100 ms, so that a
/// scheduling hiccup of a loaded CI machine does not read as a gap (50 ms
/// bins still did once, with the whole suite running).
fn record(peer: &mut Peer, inclination_deg: f64, toolface_deg: f64, timeout_s: f64) -> Value {
    peer.call(json!({"cmd": "call_record_station", "inclination": inclination_deg.to_radians(),
        "toolface": toolface_deg.to_radians(), "settle_time": 0.02, "duration": 0.4, "sample_count": 4, "timeout_s": timeout_s}))
}

/// Moves the stand and records there; returns the reply of the recorder.
fn station(peer: &mut Peer, inclination_deg: f64, toolface_deg: f64) -> Value {
    let moved = peer.call(
        json!({"cmd": "call_move_to", "inclination": inclination_deg.to_radians(),
        "toolface": toolface_deg.to_radians(), "timeout_s": 20}),
    );
    assert_eq!(moved["success"], json!(true), "{moved}");
    record(peer, inclination_deg, toolface_deg, 20.0)
}

fn stamp(v: &Value) -> (u64, u64) {
    (v["sec"].as_u64().unwrap(), v["nanosec"].as_u64().unwrap())
}

#[test]
fn record_refit_and_the_running_corrector_picks_it_up() {
    let dir = tmp("chain");
    let (cal_path, _) = calibration(&dir, "cal.yaml", 21);
    let old = calfile::load(cal_path.to_str().unwrap()).unwrap();
    let _sim = start_sim(130, 5);
    let _tumble = start_tumble(130, &dir, &cal_path);
    let cal_arg = format!("calibration_file:={}", cal_path.display());
    let _correct = start_node(
        CORRECT,
        130,
        RMW,
        &[
            "-p",
            &cal_arg,
            "-p",
            "input_reliable:=true",
            "-p",
            "input_depth:=2000",
            "-p",
            "output_depth:=2000",
        ],
    );
    let mut peer = Peer::start(130);
    for (i, t) in short_plan() {
        let r = station(&mut peer, i, t);
        assert_eq!(r["success"], json!(true), "station at {i}°/{t}°: {r}");
        assert_eq!(r["count"], json!(4));
    }
    // Watch the corrector while the refit happens.
    let mut watcher = Peer::start(130);
    watcher.call(json!({"cmd": "subscribe_attitude", "topic": "/attitude"}));
    watcher.call(json!({"cmd": "subscribe_imu", "topic": "/imu/data_raw"}));
    std::thread::sleep(Duration::from_millis(1000));
    let asked = Instant::now();
    let refit = peer.call(json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/refit", "timeout_s": 60, "resend_s": 60}));
    let answered = asked.elapsed();
    assert_eq!(refit["success"], json!(true), "{refit}");
    let message = refit["message"].as_str().unwrap();
    let new_id = message
        .strip_prefix("calibration ")
        .unwrap()
        .split(':')
        .next()
        .unwrap()
        .to_string();
    assert_ne!(new_id, old.id());
    assert!(
        message.contains("band 3.006°") && message.contains("report"),
        "{message}"
    );
    eprintln!("refit answered after {answered:?}: {message}");
    std::thread::sleep(Duration::from_millis(2000));
    let attitudes =
        watcher.call(json!({"cmd": "collect_attitude", "count": 0, "timeout_s": 0}))["attitudes"]
            .as_array()
            .unwrap()
            .clone();
    let raws = watcher.call(json!({"cmd": "collect_imu", "count": 0, "timeout_s": 0}))["samples"]
        .as_array()
        .unwrap()
        .clone();
    assert!(attitudes.len() > 400, "{} attitudes", attitudes.len());
    // The new calibration arrives within 1 s of the reply.
    let t_reply = refit["t_reply"].as_f64().unwrap();
    let first_new = attitudes
        .iter()
        .find(|a| a["calibration_id"] == json!(new_id))
        .expect("the corrector switched");
    let delay = first_new["t"].as_f64().unwrap() - t_reply;
    assert!(delay < 1.0, "switched {delay:.3} s after the refit reply");
    // Every raw sample in the window has its attitude, corrected by one calibration wholly.
    let new = calfile::load(dir.join("cal.yaml").to_str().unwrap()).unwrap();
    assert_eq!(new.id(), new_id);
    let kept = calfile::load(
        dir.join("history")
            .join(format!("{}.yaml", old.id()))
            .to_str()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(
        kept.id(),
        old.id(),
        "the replaced calibration is kept in history/"
    );
    assert!(dir.join("cal.report.html").exists());
    let by_stamp: BTreeMap<(u64, u64), &Value> = attitudes.iter().map(|a| (stamp(a), a)).collect();
    let (lo, hi) = (
        *by_stamp.keys().next().unwrap(),
        *by_stamp.keys().last().unwrap(),
    );
    let mut seen_new = false;
    let mut checked = 0;
    for raw in raws.iter().filter(|r| (lo..=hi).contains(&stamp(r))) {
        let a = by_stamp
            .get(&stamp(raw))
            .unwrap_or_else(|| panic!("sample {:?} lost", stamp(raw)));
        let is_new = a["calibration_id"] == json!(new_id);
        assert!(is_new || a["calibration_id"] == json!(old.id()));
        assert!(!seen_new || is_new, "old calibration after the new one");
        seen_new |= is_new;
        let cal: &Calibration = if is_new { &new } else { &old };
        let acc: Vec<f64> = raw["accel"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let want = cal.correct(
            &(nalgebra::Vector3::new(acc[0], acc[1], acc[2]) / STANDARD_GRAVITY),
            Stage::Balance,
        );
        assert!(
            (a["inclination"].as_f64().unwrap() - want.attitude.inclination).abs() < 1e-12,
            "half-way at {:?}",
            stamp(raw)
        );
        checked += 1;
    }
    assert!(seen_new && checked > 400, "checked {checked}");
}

#[test]
fn bad_requests_are_refused_with_the_reason() {
    let dir = tmp("bad");
    let (cal_path, _) = calibration(&dir, "cal.yaml", 22);
    let tumble = start_tumble(133, &dir, &cal_path);
    // A second recorder on the same journal is refused, naming the holder.
    let second = std::process::Command::new(TUMBLE)
        .args([
            "--ros-args",
            "-p",
            &format!("journal_dir:={}", dir.join("sessions").display()),
        ])
        .env("ROS_DOMAIN_ID", "133")
        .output()
        .unwrap();
    assert_eq!(second.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&second.stderr)
            .contains(&format!("in use by process {}", tumble.pid())),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    let mut peer = Peer::start(133);
    let refit = peer.call(json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/refit", "timeout_s": 20, "resend_s": 20}));
    assert_eq!(refit["success"], json!(false));
    assert!(
        refit["message"].as_str().unwrap().contains("no stations"),
        "{refit}"
    );
    for (incl, tf, settle, why) in [
        (f64::NAN, 0.0, 0.0, "not a finite"),
        (3.5, 0.0, 0.0, "outside [0, 180°]"),
        (0.1, 0.0, -1.0, "negative"),
    ] {
        let reply = peer.call(json!({"cmd": "call_record_station", "inclination": if incl.is_nan() { Value::Null } else { json!(incl) },
            "toolface": tf, "settle_time": settle, "timeout_s": 20}));
        assert_eq!(reply["success"], json!(false));
        assert!(reply["message"].as_str().unwrap().contains(why), "{reply}");
    }
    // No simulator: no data arriving.
    let reply = record(&mut peer, 10.0, 0.0, 20.0);
    assert_eq!(reply["success"], json!(false));
    assert!(
        reply["message"]
            .as_str()
            .unwrap()
            .contains("no data arriving"),
        "{reply}"
    );
    // Samples that stop mid-station: the simulator is stopped while recording.
    let sim = start_sim(133, 3);
    let stopper = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(400));
        drop(sim);
    });
    let reply = peer.call(
        json!({"cmd": "call_record_station", "inclination": 0.1, "toolface": 0.0,
        "settle_time": 0.05, "duration": 3.0, "sample_count": 3, "timeout_s": 20}),
    );
    stopper.join().unwrap();
    assert_eq!(reply["success"], json!(false));
    assert!(
        reply["message"]
            .as_str()
            .unwrap()
            .contains("stopped arriving"),
        "{reply}"
    );
    // A second request while one records is refused.
    let _sim = start_sim(133, 3);
    let mut second = Peer::start(133);
    let long = std::thread::spawn(move || {
        let r = peer.call(
            json!({"cmd": "call_record_station", "inclination": 0.1, "toolface": 0.0,
            "settle_time": 0.05, "duration": 1.5, "sample_count": 3, "timeout_s": 20}),
        );
        (peer, r)
    });
    std::thread::sleep(Duration::from_millis(600));
    let busy = record(&mut second, 0.2, 0.0, 20.0);
    assert_eq!(busy["success"], json!(false));
    assert!(
        busy["message"]
            .as_str()
            .unwrap()
            .contains("another station"),
        "{busy}"
    );
    let (_, first) = long.join().unwrap();
    assert_eq!(first["success"], json!(true), "{first}");
}

/// The recorder's session journal, read as a user would, without the node.
fn journal_stations(dir: &Path) -> Vec<tiltcal::core::recorder::RecordedStation> {
    let sessions = dir.join("sessions");
    let n = *journal::sessions(&sessions).last().expect("a session");
    let path = journal::session_path(&sessions, n);
    journal::parse("journal", &std::fs::read_to_string(path).unwrap())
        .unwrap()
        .stations
}

#[test]
fn kill_9_of_the_recorder_loses_no_acknowledged_station() {
    let dir = tmp("kill");
    let (cal_path, _) = calibration(&dir, "cal.yaml", 23);
    let _sim = start_sim(131, 7);
    let mut rng = Rng::new(99);
    let mut acked: Vec<(u32, f64, f64)> = Vec::new();
    let mut unacked: Vec<(f64, f64)> = Vec::new();
    let mut kills = 0;
    let mut peer = Peer::start(131);
    let mut k = 0usize;
    while kills < 20 || acked.len() < 30 {
        assert!(
            kills < 60,
            "only {} stations acknowledged in {kills} rounds",
            acked.len()
        );
        let mut tumble = start_tumble(131, &dir, &cal_path);
        std::thread::sleep(Duration::from_millis(300));
        let before_kill = 1 + (rng.uniform01() * 3.0) as usize;
        for _ in 0..before_kill {
            let (i, t) = (1.0 + (k % 50) as f64, (k * 7 % 360) as f64);
            k += 1;
            let r = record(&mut peer, i, t, 3.0);
            match r["success"].as_bool() {
                Some(true) => acked.push((r["station_id"].as_u64().unwrap() as u32, i, t)),
                _ => unacked.push((i, t)),
            }
        }
        // One more request, killed at a random point of its recording.
        let (i, t) = (1.0 + (k % 50) as f64, (k * 7 % 360) as f64);
        k += 1;
        unacked.push((i, t));
        let request = json!({"cmd": "call_record_station", "inclination": f64::to_radians(i), "toolface": f64::to_radians(t),
            "settle_time": 0.02, "duration": 0.1, "sample_count": 4, "timeout_s": 1.5});
        std::io::Write::write_all(&mut peer.stdin, format!("{request}\n").as_bytes()).unwrap();
        std::io::Write::flush(&mut peer.stdin).unwrap();
        std::thread::sleep(Duration::from_millis((rng.uniform01() * 200.0) as u64));
        tumble.kill9().expect("killed");
        kills += 1;
        let mut line = String::new();
        std::io::BufRead::read_line(&mut peer.stdout, &mut line).unwrap();
        let late: Value = serde_json::from_str(&line).unwrap();
        if late["ok"] == json!(true) && late["success"] == json!(true) {
            acked.push((late["station_id"].as_u64().unwrap() as u32, i, t));
            unacked.pop();
        }
        let stations = journal_stations(&dir);
        let found: Vec<(u32, f64, f64)> = stations
            .iter()
            .map(|s| (s.id, s.inclination_deg, s.toolface_deg))
            .collect();
        for a in &acked {
            assert!(
                found
                    .iter()
                    .any(|f| f.0 == a.0 && (f.1 - a.1).abs() < 1e-9 && (f.2 - a.2).abs() < 1e-9),
                "after kill {kills}: acknowledged station {a:?} missing from the journal"
            );
        }
        for f in &found {
            let was_acked = acked.iter().any(|a| a.0 == f.0);
            let was_requested = unacked
                .iter()
                .any(|u| (u.0 - f.1).abs() < 1e-9 && (u.1 - f.2).abs() < 1e-9);
            assert!(
                was_acked || was_requested,
                "after kill {kills}: station {f:?} was never requested (acked {acked:?}, unacked {unacked:?})"
            );
        }
        for s in &stations {
            assert_eq!(s.samples.len(), 4, "a partial station was read as data");
        }
    }
    eprintln!(
        "{kills} kills, {} acknowledged stations, all in the journal",
        acked.len()
    );
}

#[test]
fn kill_9_during_the_calibration_write_leaves_a_whole_file() {
    let dir = tmp("killwrite");
    let (cal_path, _) = calibration(&dir, "cal.yaml", 24);
    // A session journal made offline from a simulated run of the short plan.
    let run = tiltcal::sim::experiment::simulate_run(
        &common::plan(),
        &tiltcal::sim::ErrorModel::default(),
        tiltcal::sim::Turntable::Ideal,
        8,
    );
    let stations = tiltcal::sim::experiment::journal_stations(&run.fit);
    let text: String = std::iter::once(format!("{}\n", journal::HEADER))
        .chain(stations.iter().map(journal::encode))
        .collect();
    std::fs::create_dir_all(dir.join("sessions")).unwrap();
    std::fs::write(journal::session_path(&dir.join("sessions"), 1), text).unwrap();
    let mut ids = vec![
        calfile::load(cal_path.to_str().unwrap())
            .unwrap()
            .id()
            .to_string(),
    ];
    let mut peer = Peer::start(132);
    let mut rng = Rng::new(5);
    // One undisturbed refit tells how long one takes.
    let tumble = start_tumble(132, &dir, &cal_path);
    let t0 = Instant::now();
    let r = peer.call(json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/refit", "timeout_s": 60, "resend_s": 60}));
    let took = t0.elapsed();
    assert_eq!(r["success"], json!(true), "{r}");
    ids.push(
        calfile::load(cal_path.to_str().unwrap())
            .unwrap()
            .id()
            .to_string(),
    );
    drop(tumble);
    for round in 0..20 {
        let mut tumble = start_tumble(132, &dir, &cal_path);
        std::thread::sleep(Duration::from_millis(300));
        let request = json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/refit", "timeout_s": 3, "resend_s": 3});
        std::io::Write::write_all(&mut peer.stdin, format!("{request}\n").as_bytes()).unwrap();
        std::io::Write::flush(&mut peer.stdin).unwrap();
        let delay = took.mul_f64(1.2 * rng.uniform01());
        std::thread::sleep(delay);
        tumble.kill9().expect("killed");
        let mut line = String::new();
        std::io::BufRead::read_line(&mut peer.stdout, &mut line).unwrap();
        let cal = calfile::load(cal_path.to_str().unwrap())
            .unwrap_or_else(|e| panic!("round {round}: the calibration on disk is not whole: {e}"));
        if !ids.contains(&cal.id().to_string()) {
            ids.push(cal.id().to_string());
        }
        let leftovers: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.to_string_lossy().contains(".tmp"))
            .collect();
        // A killed writer may leave its temporary file; never a half calibration.
        for l in leftovers {
            std::fs::remove_file(l).unwrap();
        }
    }
    eprintln!("20 kills during refits; calibrations seen: {ids:?}");
    // A calibration directory that cannot be written: the refit fails with the
    // path and the OS error, and the calibration in place stays as it was.
    let before = std::fs::read(&cal_path).unwrap();
    // A fresh client: RustDDS readers take a reliable writer's history on
    // matching, so the old client's unanswered refit would start again here.
    drop(peer);
    let mut peer = Peer::start(132);
    let _tumble = start_tumble(132, &dir, &cal_path);
    let set = peer.call(json!({"cmd": "set_parameters", "node": "/tiltcal_tumble", "timeout_s": 20,
        "parameters": [{"name": "calibration_file", "type": 4, "string": "/proc/tiltcal/cal.yaml"}]}));
    assert_eq!(set["results"][0]["successful"], json!(true), "{set}");
    let r = peer.call(json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/refit", "timeout_s": 60, "resend_s": 60}));
    assert_eq!(r["success"], json!(false), "{r}");
    let m = r["message"].as_str().unwrap();
    // The report is written first (then the calibration), so its path is
    // the one that fails.
    assert!(
        m.contains("not installed") && m.contains("/proc/tiltcal/cal.") && m.contains("os error"),
        "{m}"
    );
    assert_eq!(std::fs::read(&cal_path).unwrap(), before);
}

#[test]
fn an_absurd_journal_refuses_the_refit_at_once_and_sigterm_ends_the_node() {
    let dir = tmp("absurd");
    let (cal_path, _) = calibration(&dir, "cal.yaml", 23);
    // A station of huge but finite values, with a correct check: the fit
    // used to loop forever on it, and every later refit said "running".
    let sessions = dir.join("sessions");
    std::fs::create_dir_all(&sessions).unwrap();
    let station = tiltcal::core::recorder::RecordedStation {
        id: 0,
        inclination_deg: 30.0,
        toolface_deg: 15.0,
        samples: vec![[1e160; 3]; 8],
        spread: [0.0; 3],
        request: String::new(),
    };
    std::fs::write(
        journal::session_path(&sessions, 1),
        format!("{}\n{}", journal::HEADER, journal::encode(&station)),
    )
    .unwrap();
    let mut tumble = start_tumble(134, &dir, &cal_path);
    let mut peer = Peer::start(134);
    for attempt in 0..2 {
        let asked = Instant::now();
        let refit = peer.call(json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/refit", "timeout_s": 20, "resend_s": 20}));
        let message = refit["message"].as_str().unwrap_or("");
        assert_eq!(refit["success"], json!(false), "{refit}");
        assert!(
            message.contains("beyond the plausible range") && !message.contains("running"),
            "attempt {attempt}: {refit}"
        );
        assert!(
            asked.elapsed() < Duration::from_secs(15),
            "{:?}",
            asked.elapsed()
        );
    }
    // SIGTERM ends it within a second.
    common::assert_stops_within_a_second_of_sigterm(&mut tumble);
}

#[test]
fn requests_replayed_after_a_kill_are_answered_from_the_log_not_run_again() {
    let dir = tmp("replayed");
    let (cal_path, _) = calibration(&dir, "cal.yaml", 24);
    let sessions = dir.join("sessions");
    let mut peer = Peer::start(135);
    // No stand yet: the station fails with "no data arriving".
    let mut tumble = start_tumble(135, &dir, &cal_path);
    let reply = record(&mut peer, 40.0, 10.0, 30.0);
    assert_eq!(reply["success"], json!(false), "{reply}");
    // Three clears, each followed by a kill -9 and a restart: the same
    // client's reliable history reaches every new recorder (RustDDS readers
    // take it on matching); before the request log, sessions went 2 → 13.
    // The same request is resent every 2 s (same sequence number, so the
    // same key): on a loaded machine the first send may go to the killed
    // recorder, which the peer still counts as matched until its lease ends.
    for round in 0..3 {
        let clear = peer.call(json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/clear", "timeout_s": 20, "resend_s": 2}));
        assert_eq!(clear["success"], json!(true), "round {round}: {clear}");
        tumble.kill9().expect("killed");
        tumble = start_tumble(135, &dir, &cal_path);
        // Time for the history to arrive and be answered.
        std::thread::sleep(Duration::from_secs(2));
    }
    assert_eq!(journal::sessions(&sessions), vec![1, 2, 3, 4]);
    // With a stand now, the replayed station request is still not recorded.
    let _sim = start_sim(135, 9);
    std::thread::sleep(Duration::from_secs(3));
    for n in journal::sessions(&sessions) {
        let text = std::fs::read_to_string(journal::session_path(&sessions, n)).unwrap();
        let recovered = journal::parse("s", &text).unwrap();
        assert!(
            recovered.stations.is_empty(),
            "session {n}: {:?}",
            recovered.stations
        );
    }
    drop(tumble);
}

#[test]
fn kill_9_at_random_moments_leaves_exactly_what_was_journaled() {
    use tiltcal::io::requests::{Logged, RequestLog, Service};
    let dir = tmp("random_kills");
    let (cal_path, _) = calibration(&dir, "cal.yaml", 25);
    let initial = calfile::load(cal_path.to_str().unwrap())
        .unwrap()
        .id()
        .to_string();
    let sessions = dir.join("sessions");
    let _sim = start_sim(137, 10);
    let mut peer = Peer::start(137);
    let mut tumble = start_tumble(137, &dir, &cal_path);
    // A session that passes the refit gates, recorded without kills.
    for (i, t) in short_plan() {
        let r = station(&mut peer, i, t);
        assert_eq!(r["success"], json!(true), "{r}");
    }
    let mut rng = Rng::new(77);
    for round in 0..20 {
        let pick = rng.uniform01();
        let (what, request) = if pick < 0.5 {
            let (i, t) = (30.006, 15.0 + 30.0 * (round % 12) as f64);
            (
                "record",
                json!({"cmd": "call_record_station", "inclination": f64::to_radians(i), "toolface": f64::to_radians(t),
                "settle_time": 0.02, "duration": 0.2, "timeout_s": 3}),
            )
        } else if pick < 0.75 {
            (
                "clear",
                json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/clear", "timeout_s": 3, "resend_s": 3}),
            )
        } else {
            (
                "refit",
                json!({"cmd": "call_trigger", "service": "/tiltcal_tumble/refit", "timeout_s": 3, "resend_s": 3}),
            )
        };
        std::io::Write::write_all(&mut peer.stdin, format!("{request}\n").as_bytes()).unwrap();
        std::io::Write::flush(&mut peer.stdin).unwrap();
        std::thread::sleep(Duration::from_millis((rng.uniform01() * 600.0) as u64));
        tumble.kill9().expect("killed");
        let mut line = String::new();
        std::io::BufRead::read_line(&mut peer.stdout, &mut line).unwrap();
        tumble = start_tumble(137, &dir, &cal_path);
        // The client's history reaches the new recorder and is answered.
        std::thread::sleep(Duration::from_millis(1500));
        let log = RequestLog::read(&sessions).unwrap();
        let done = |service: Service| {
            log.values().filter_map(move |l| match l {
                Logged::Done(s, o) if *s == service && o.success => Some(o.clone()),
                _ => None,
            })
        };
        // Sessions: the first and one per successful clear, no more.
        let clears = done(Service::Clear).count() as u32;
        let expected: Vec<u32> = (1..=1 + clears).collect();
        assert_eq!(
            journal::sessions(&sessions),
            expected,
            "round {round} ({what})"
        );
        // Stations: each recorded once, for a request the log knows as
        // recorded or under way, never for one that failed or is unknown.
        let mut keys = std::collections::BTreeSet::new();
        for n in journal::sessions(&sessions) {
            let text = std::fs::read_to_string(journal::session_path(&sessions, n)).unwrap();
            for s in journal::parse("s", &text).unwrap().stations {
                if s.request.is_empty() {
                    continue;
                }
                assert!(
                    keys.insert(s.request.clone()),
                    "round {round}: a request recorded twice"
                );
                match log.get(&s.request) {
                    Some(Logged::Done(Service::RecordStation, o)) => {
                        assert!(o.success, "round {round}: {o:?}")
                    }
                    Some(Logged::Interrupted(Service::RecordStation)) => {}
                    other => panic!(
                        "round {round}: station of request {} logged as {other:?}",
                        s.request
                    ),
                }
            }
        }
        // Every station the log says was recorded is on disk.
        for (key, l) in &log {
            if let Logged::Done(Service::RecordStation, o) = l
                && o.success
            {
                assert!(
                    keys.contains(key),
                    "round {round}: logged station {key} missing"
                );
            }
        }
        // The calibration: the first, or one a logged refit installed.
        let cal = calfile::load(cal_path.to_str().unwrap())
            .unwrap_or_else(|e| panic!("round {round}: not whole: {e}"));
        let id = cal.id().to_string();
        assert!(
            id == initial
                || done(Service::Refit).any(|o| o.message.contains(&format!("calibration {id}:"))),
            "round {round} ({what}): calibration {id} installed by no logged refit"
        );
        for leftover in std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()) {
            let name = leftover.file_name().to_string_lossy().into_owned();
            if name.contains(".tmp") {
                std::fs::remove_file(leftover.path()).unwrap();
            }
        }
    }
    drop(tumble);
}
