//! The whole demo path as processes over DDS on 127.0.0.1, and the stand
//! sequence: bad plans refused before anything moves, an interrupted
//! sequence resumed from the journal, a stand that stops answering.
//! The demo picks its own free domain (60..99); the rest use 135..139.

mod common;

use common::{Proc, ROOT, dds_env, start_node, tmp};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use tiltcal::io::journal;

const TILTCAL: &str = env!("CARGO_BIN_EXE_tiltcal");
const SIM: &str = env!("CARGO_BIN_EXE_tiltcal_sim");
const TUMBLE: &str = env!("CARGO_BIN_EXE_tiltcal_tumble");
const RMW: &str = "rmw_fastrtps_cpp";

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn the_demo_calibrates_over_ros_and_the_live_attitude_meets_the_bound() {
    let dir = tmp("demo");
    let out = Command::new(TILTCAL)
        .args([
            "demo",
            "--plan",
            "params/short_plan.yaml",
            "--turntable",
            "ideal",
            "--check",
            "--stride",
            "1",
            "--output-dir",
        ])
        .arg(&dir)
        .current_dir(ROOT)
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .unwrap();
    let (text, err) = (String::from_utf8_lossy(&out.stdout), stderr(&out));
    assert!(out.status.success(), "demo failed:\n{err}\n{text}");
    for step in [
        "1/5",
        "2/5",
        "3/5",
        "4/5 waiting for the running corrector to hot-reload",
        "5/5",
        "every process it started is stopped",
    ] {
        assert!(err.contains(step), "missing `{step}` in\n{err}");
    }
    for table in [
        "dI: mean ± 1σ",
        "dT: RMS over the noise floor",
        "live:before",
        "live:after",
        "floor",
    ] {
        assert!(text.contains(table), "missing `{table}` in\n{text}");
    }
    assert!(dir.join("report.html").exists() && dir.join("calibration.yaml").exists());
    // The calibration in use was fitted from the session, with every stage.
    let cal = tiltcal::io::calfile::load(dir.join("calibration.yaml").to_str().unwrap()).unwrap();
    assert!(cal.best_stage() >= tiltcal::core::calibration::Stage::Tumble);
    assert_eq!(
        cal.record.bands.len(),
        4,
        "three tumbles and the horizontal rotation"
    );
    // The journal's rows are means; the live sigmas need one raw sample's
    // noise, from the journal's spread: the simulated sensor's 10 µg.
    let noise = cal.record.noise_sigma_g;
    assert!(
        (0.8e-5..1.25e-5).contains(&noise),
        "noise_sigma_g {noise:e} g, the sensor's per-sample noise is 1e-5 g"
    );
}

#[test]
fn a_demo_refuses_a_domain_that_is_in_use() {
    let _sim = start_node(SIM, 135, RMW, &[]);
    let out = Command::new(TILTCAL)
        .args(["demo", "--plan", "params/short_plan.yaml", "--output-dir"])
        .arg(tmp("busy"))
        .current_dir(ROOT)
        .env("ROS_DOMAIN_ID", "135")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("ROS_DOMAIN_ID=135 is in use"),
        "{}",
        stderr(&out)
    );
}

fn sequence(domain: u16, args: &[&str]) -> Command {
    let mut cmd = Command::new(TILTCAL);
    cmd.arg("sequence").args(args).current_dir(ROOT);
    dds_env(&mut cmd, domain, RMW);
    cmd
}

#[test]
fn bad_plans_are_refused_before_anything_moves() {
    let dir = tmp("badplan");
    let plan = std::fs::read_to_string(format!("{ROOT}/params/short_plan.yaml")).unwrap();
    let cases = [
        (
            plan.replace(
                "samples_per_station: 4",
                "samples_per_station: 4\nspeed: fast",
            ),
            vec!["unknown field `speed`", "line"],
        ),
        (
            plan.replace("inclinations_deg: [90]", "inclinations_deg: []"),
            vec!["rotation about z", "empty list"],
        ),
    ];
    for (k, (text, needles)) in cases.iter().enumerate() {
        let path = dir.join(format!("plan{k}.yaml"));
        std::fs::write(&path, text).unwrap();
        let o = sequence(136, &["--plan", path.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(!o.status.success());
        for n in needles {
            assert!(stderr(&o).contains(n), "`{n}` not in {}", stderr(&o));
        }
    }
    let o = sequence(
        136,
        &[
            "--plan",
            "params/short_plan.yaml",
            "--max-inclination-deg",
            "60",
        ],
    )
    .output()
    .unwrap();
    let e = stderr(&o);
    assert!(!o.status.success());
    assert!(
        e.contains("refused before anything moved")
            && e.contains("outside the stand's range")
            && e.contains("rotation about x"),
        "{e}"
    );
}

fn journal_stations(dir: &Path) -> Vec<tiltcal::core::recorder::RecordedStation> {
    let n = *journal::sessions(dir).last().expect("a session");
    journal::parse(
        "journal",
        &std::fs::read_to_string(journal::session_path(dir, n)).unwrap(),
    )
    .unwrap()
    .stations
}

/// Stations in the journal's last session as it is being written (0
/// while it cannot be read whole).
fn recorded_so_far(dir: &Path) -> usize {
    journal::read_newest(dir).map_or(0, |j| j.stations.len())
}

fn stack(domain: u16, dir: &Path) -> (Proc, Proc) {
    let sim = start_node(
        SIM,
        domain,
        RMW,
        &[
            "-p",
            "rate_hz:=200.0",
            "-p",
            "reliable:=true",
            "-p",
            "slew_rate_deg_s:=3000.0",
            "-p",
            "settle_time_s:=0.02",
        ],
    );
    let journal = format!("journal_dir:={}", dir.join("sessions").display());
    let cal = format!("calibration_file:={}", dir.join("cal.yaml").display());
    let tumble = start_node(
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
        ],
    );
    (sim, tumble)
}

#[test]
fn an_interrupted_sequence_resumes_and_a_silent_stand_stops_it() {
    let dir = tmp("resume");
    let (sim, _tumble) = stack(137, &dir);
    let args = [
        "--plan",
        "params/short_plan.yaml",
        "--settle",
        "0.02",
        "--duration",
        "0.1",
        "--no-refit",
        "--move-timeout",
        "10",
    ];
    let journal_arg = dir.join("sessions");
    let mut first = sequence(137, &args);
    first
        .args(["--journal", journal_arg.to_str().unwrap()])
        .stderr(Stdio::null());
    let mut first = Proc::spawn(&mut first, "tiltcal sequence")
        .unwrap_or_else(|e| panic!("tiltcal sequence starts: {e:?}"));
    std::thread::sleep(Duration::from_secs(4));
    first.stop();
    // A station under way when the sequence stopped still completes in the recorder.
    std::thread::sleep(Duration::from_secs(1));
    let recorded = journal_stations(&journal_arg).len();
    assert!(
        recorded > 0 && recorded < 76,
        "{recorded} stations before the interruption"
    );
    let o = sequence(137, &args)
        .args(["--journal", journal_arg.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // Plan positions found in the journal are skipped (a position the plan
    // repeats counts each time).
    let plan = tiltcal::io::plan::Plan::from_yaml(
        "p",
        &std::fs::read_to_string(format!("{ROOT}/params/short_plan.yaml")).unwrap(),
    )
    .unwrap();
    let before = journal_stations(&journal_arg);
    let (_, in_journal, _) =
        tiltcal::ros::sequence::to_record(&plan.fit_stations(), &before[..recorded]);
    assert!(in_journal >= recorded);
    assert!(
        stderr(&o).contains(&format!(
            "{in_journal} stations already in the journal, skipped"
        )),
        "{}",
        stderr(&o)
    );
    let stations = journal_stations(&journal_arg);
    assert_eq!(
        stations.len(),
        72,
        "every distinct position of the plan once"
    );
    // Now the stand goes silent mid-sequence.
    let o = {
        let mut cmd = sequence(137, &args);
        let mut child = Proc::spawn(cmd.stderr(Stdio::piped()), "tiltcal sequence")
            .unwrap_or_else(|e| panic!("tiltcal sequence starts: {e:?}"));
        // The stand goes silent once the sequence has recorded a few
        // stations more (a fixed wait recorded too few on a loaded machine).
        let deadline = Instant::now() + Duration::from_secs(60);
        while recorded_so_far(&journal_arg) < 78 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(100));
        }
        drop(sim);
        let code = child.wait_or_stop(Duration::from_secs(30));
        let mut err = String::new();
        std::io::Read::read_to_string(child.child_mut().stderr.as_mut().unwrap(), &mut err)
            .unwrap();
        (code, err)
    };
    assert!(
        o.0.is_some_and(|c| c != 0),
        "the sequence went on without a stand: {:?}",
        o.0
    );
    assert!(
        o.1.contains("the stand stopped answering") && o.1.contains("journal"),
        "{}",
        o.1
    );
    assert!(
        journal_stations(&journal_arg).len() > 76,
        "what was recorded stays"
    );
}

/// A plan's stand accuracy reaches the recorder's refits: `tiltcal sequence`
/// sets the recorder's parameter where it is not set, and a parameter the
/// recorder was given wins over the plan (and is said to).
#[test]
fn a_plans_stand_accuracy_reaches_the_recorder_unless_its_parameter_is_set() {
    let dir = tmp("plan_stand");
    let (_sim, tumble) = stack(138, &dir);
    let tiny = "samples_per_station: 2\nfit:\n  - name: two\n    inclinations_deg: [10]\n    toolfaces_deg: [0, 90]\ntest:\n  - name: one\n    inclinations_deg: [10]\n    toolfaces_deg: [45]\n";
    let run = |name: &str, stand: &str| {
        let plan = dir.join(name);
        std::fs::write(&plan, format!("{tiny}stand_accuracy_deg: {stand}\n")).unwrap();
        let args = [
            "--plan",
            plan.to_str().unwrap(),
            "--settle",
            "0.02",
            "--duration",
            "0.1",
        ];
        let o = sequence(138, &args)
            .args(["--no-refit", "--move-timeout", "10"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let first = run("p1.yaml", "[0.002, 0.0005]");
    assert!(
        first.contains("stand_accuracy_deg set to the plan's [0.002, 0.0005]"),
        "{first}"
    );
    // Now set: a plan that says otherwise does not change it.
    let second = run("p2.yaml", "[0.003, 0.003]");
    assert!(
        second.contains(
            "[0.002, 0.0005] (given at its start or set before) wins over the plan's [0.003, 0.003]"
        ),
        "{second}"
    );
    drop(tumble);
    // A recorder given the parameter at start keeps it against the plan.
    let given = start_node(
        TUMBLE,
        138,
        RMW,
        &[
            "-p",
            &format!("journal_dir:={}", dir.join("sessions2").display()),
            "-p",
            "stand_accuracy_deg:=[0.004, 0.001]",
        ],
    );
    let third = run("p3.yaml", "[0.002, 0.0005]");
    assert!(
        third.contains("[0.004, 0.001] (given at its start or set before) wins"),
        "{third}"
    );
    drop(given);
}
