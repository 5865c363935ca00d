//! Live correction over DDS on 127.0.0.1: tiltcal_correct (release) fed by a
//! peer on the same stack (ros2-client on RustDDS) at 1 kHz and 10 kHz, and a
//! bare relay (subscribe, copy the header, publish; no correction) for the
//! transport's own figures. Reliable input: every sample must come back.
//! Bounded: each run stops after its duration, every process is stopped.
//!
//!     cargo bench --bench latency                 # 30 s per run, 4 runs
//!     cargo bench --bench latency -- --seconds 5  # a quick look
//!     cargo bench --bench latency -- --only beside  # or latency, refit
//!     cargo bench --bench latency -- --only soak --minutes 10
//!         # 1 kHz then 10 kHz for the minutes given each, a reload every 10 s,
//!         # RSS of the node at 1, 5 and 10 minutes (outside `--only`: not run)
//!
//! The same binary is the relay when started with `relay` (it starts itself).

use futures::StreamExt;
use ros2_client::{MessageTypeName, Node, NodeOptions, Publisher, Subscription};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tiltcal::app::process::Proc;
use tiltcal::ros::args::RosEnv;
use tiltcal::ros::dds;
use tiltcal::ros::msgs::*;

const DOMAIN: u16 = 140;
/// History depth of every reader and writer: 100 ms at 10 kHz.
const DEPTH: usize = 1000;

fn env() -> RosEnv {
    RosEnv {
        domain_id: DOMAIN,
        localhost_only: true,
        rmw: tiltcal::ros::args::Rmw::FastRtps,
    }
}

fn wall_nanos() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64
}

fn topic(node: &mut Node, name: &str, pkg: &str, ty: &str) -> ros2_client::dds::rustdds::Topic {
    node.create_topic(
        &dds::name(name).unwrap(),
        MessageTypeName::new(pkg, ty),
        &dds::qos(true, DEPTH, false),
    )
    .unwrap()
}

/// A participant and node (no spinner) with the two topics of the bench.
fn bench_node(
    name: &str,
) -> (
    ros2_client::Context,
    Node,
    ros2_client::dds::rustdds::Topic,
    ros2_client::dds::rustdds::Topic,
) {
    let context = dds::context(&env()).unwrap();
    let mut node = context
        .new_node(
            ros2_client::NodeName::new("/", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    let imu_t = topic(&mut node, "/imu/data_raw", "sensor_msgs", "Imu");
    let att_t = topic(&mut node, "/attitude", "tiltcal_msgs", "Attitude");
    (context, node, imu_t, att_t)
}

/// The bare relay: what the transport alone costs.
fn relay() {
    let (_context, mut node, imu_t, att_t) = bench_node("tiltcal_relay");
    let sub: Subscription<Imu> = node
        .create_subscription(&imu_t, Some(dds::qos(true, DEPTH, false)))
        .unwrap();
    let publisher: Publisher<Attitude> = node
        .create_publisher(&att_t, Some(dds::qos(true, DEPTH, false)))
        .unwrap();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    eprintln!("relay: ready");
    rt.block_on(async {
        let mut stream = Box::pin(sub.async_stream());
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).unwrap();
        loop {
            tokio::select! {
                Some(Ok((imu, _))) = stream.next() => {
                    let _ = publisher.publish(Attitude { header: imu.header, ..Default::default() });
                }
                _ = term.recv() => break,
            }
        }
    });
}

/// CPU seconds (user + system) and RSS (KiB) of a process, from /proc.
fn usage(pid: u32) -> (f64, u64) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    let cpu = (ticks(11) + ticks(12)) / 100.0; // utime, stime after the state field
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let rss = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    (cpu, rss)
}

struct RunResult {
    sent: usize,
    received: usize,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    cpu_share: f64,
    rss_mib: f64,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Feeds the process under test at `rate_hz` for `seconds` and times every reply.
fn run(pid: u32, samples: &[[f64; 3]], rate_hz: f64, seconds: f64) -> RunResult {
    let (_context, mut node, imu_t, att_t) = bench_node("tiltcal_feeder");
    let publisher: Publisher<Imu> = node
        .create_publisher(&imu_t, Some(dds::qos(true, DEPTH, false)))
        .unwrap();
    let sub: Subscription<Attitude> = node
        .create_subscription(&att_t, Some(dds::qos(true, DEPTH, false)))
        .unwrap();
    let imu = |k: usize, stamp: i64| Imu {
        header: Header {
            stamp: Time::from_nanos(stamp),
            frame_id: "imu".into(),
        },
        linear_acceleration: {
            let s = samples[k % samples.len()];
            Vector3 {
                x: s[0],
                y: s[1],
                z: s[2],
            }
        },
        ..Default::default()
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut stream = Box::pin(sub.async_stream());
        // Warm up until the path is matched both ways: a reply comes back.
        let warm = Instant::now();
        let mut warmed = false;
        while warm.elapsed() < Duration::from_secs(20) && !warmed {
            let _ = publisher.publish(imu(0, 1));
            if let Ok(Some(_)) =
                tokio::time::timeout(Duration::from_millis(50), stream.next()).await
            {
                warmed = true;
            }
        }
        assert!(
            warmed,
            "no reply within 20 s: the process under test did not match"
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
        while let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(50), stream.next()).await
        {
        }
        let (cpu0, _) = usage(pid);
        let t0 = Instant::now();
        let start_wall = wall_nanos();
        let total = (rate_hz * seconds) as usize;
        let done = Arc::new(AtomicBool::new(false));
        let sender = {
            let done = done.clone();
            let samples = samples.to_vec();
            let publisher = publisher;
            std::thread::spawn(move || {
                let period = Duration::from_secs_f64(1.0 / rate_hz);
                let start = Instant::now();
                for k in 0..total {
                    let due = start + period * k as u32;
                    while Instant::now() < due {
                        let left = due - Instant::now();
                        if left > Duration::from_micros(200) {
                            std::thread::sleep(left - Duration::from_micros(150));
                        } else {
                            std::hint::spin_loop();
                        }
                    }
                    let s = samples[k % samples.len()];
                    let msg = Imu {
                        header: Header {
                            stamp: Time::from_nanos(wall_nanos()),
                            frame_id: "imu".into(),
                        },
                        linear_acceleration: Vector3 {
                            x: s[0],
                            y: s[1],
                            z: s[2],
                        },
                        ..Default::default()
                    };
                    while publisher.publish(msg.clone()).is_err() {
                        std::thread::sleep(Duration::from_micros(50));
                    }
                }
                done.store(true, Ordering::SeqCst);
                // Handed back, not dropped: a DataWriter dropped right after
                // its last write can take its unsent samples with it (the
                // last 1-3 of a round went missing so, from relay and node).
                publisher
            })
        };
        let mut latencies = Vec::with_capacity(total);
        let deadline = Duration::from_secs_f64(seconds + 10.0);
        while latencies.len() < total && t0.elapsed() < deadline {
            match tokio::time::timeout(Duration::from_millis(200), stream.next()).await {
                Ok(Some(Ok((a, _)))) => {
                    let sent =
                        a.header.stamp.sec as i64 * 1_000_000_000 + a.header.stamp.nanosec as i64;
                    if sent >= start_wall {
                        latencies.push((wall_nanos() - sent) as f64 / 1000.0);
                    }
                }
                _ if done.load(Ordering::SeqCst) && t0.elapsed().as_secs_f64() > seconds + 3.0 => {
                    break;
                }
                _ => {}
            }
        }
        let _publisher_kept_until_the_replies_are_in = sender.join().unwrap();
        let elapsed = t0.elapsed().as_secs_f64();
        let (cpu1, rss) = usage(pid);
        latencies.sort_by(f64::total_cmp);
        RunResult {
            sent: total,
            received: latencies.len(),
            p50_us: percentile(&latencies, 0.5),
            p99_us: percentile(&latencies, 0.99),
            max_us: latencies.last().copied().unwrap_or(f64::NAN),
            cpu_share: (cpu1 - cpu0) / elapsed,
            rss_mib: rss as f64 / 1024.0,
        }
    })
}

fn start(cmd: &mut Command) -> Proc {
    cmd.env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("RMW_IMPLEMENTATION")
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let p = Proc::spawn(cmd, "node").expect("start");
    std::thread::sleep(Duration::from_millis(500));
    p
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("relay") {
        relay();
        return;
    }
    let seconds: f64 = args
        .iter()
        .position(|a| a == "--seconds")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(30.0);
    // `--only latency|beside|refit` runs one part.
    let only = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
        .cloned();
    let part = |name: &str| only.as_deref().is_none_or(|o| o == name);
    let root = env!("CARGO_MANIFEST_DIR");
    let cal = format!("{root}/params/example_calibration.yaml");
    let samples: Vec<[f64; 3]> = (0..360)
        .map(|k| {
            let g = tiltcal::core::attitude::Attitude::from_degrees(3.0 + (k % 7) as f64, k as f64)
                .gravity()
                * 9.80665;
            [g.x, g.y, g.z]
        })
        .collect();
    if only.as_deref() == Some("soak") {
        let minutes: f64 = args
            .iter()
            .position(|a| a == "--minutes")
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse().ok())
            .unwrap_or(10.0);
        for rate in [1000.0, 10_000.0] {
            soak(&cal, &samples, rate, minutes);
        }
        return;
    }
    if part("beside") {
        recording_beside(&cal, &samples, seconds);
    }
    if part("refit") {
        refit_timing();
    }
    if !part("latency") {
        return;
    }
    println!(
        "DDS on 127.0.0.1, domain {DOMAIN}, reliable both ways, {seconds} s per process and rate, in 3 alternating rounds"
    );
    println!(
        "{:<16} {:>7} {:>8} {:>8} {:>9} {:>9} {:>9} {:>6} {:>8}",
        "process", "rate", "sent", "lost", "p50 µs", "p99 µs", "max µs", "CPU", "RSS MiB"
    );
    let mut p99: std::collections::HashMap<(&str, u32), Vec<f64>> =
        std::collections::HashMap::new();
    let mut rss_node: f64 = 0.0;
    // Rounds alternate relay and node so that both see the same machine; the
    // medians over rounds are compared (the machine is noisy).
    let rounds = 3;
    let per_run = seconds / rounds as f64;
    for rate in [1000.0, 10_000.0] {
        for round in 0..rounds {
            for which in ["relay", "tiltcal_correct"] {
                let proc = if which == "relay" {
                    start(Command::new(std::env::current_exe().unwrap()).arg("relay"))
                } else {
                    start_corrector(&cal)
                };
                let r = run(proc.pid(), &samples, rate, per_run);
                println!(
                    "{:<16} {:>5.0}Hz {:>8} {:>8} {:>9.0} {:>9.0} {:>9.0} {:>5.1}% {:>8.1}  (round {})",
                    which,
                    rate,
                    r.sent,
                    r.sent - r.received,
                    r.p50_us,
                    r.p99_us,
                    r.max_us,
                    100.0 * r.cpu_share,
                    r.rss_mib,
                    round + 1
                );
                p99.entry((which, rate as u32)).or_default().push(r.p99_us);
                if which == "tiltcal_correct" {
                    rss_node = rss_node.max(r.rss_mib);
                }
                drop(proc);
                std::thread::sleep(Duration::from_secs(1));
            }
        }
    }
    let median = |v: &Vec<f64>| {
        let mut v = v.clone();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for rate in [1000u32, 10_000] {
        let (node, relay) = (
            median(&p99[&("tiltcal_correct", rate)]),
            median(&p99[&("relay", rate)]),
        );
        println!(
            "median p99 over {rounds} rounds at {rate} Hz: tiltcal_correct {node:.0} µs, relay {relay:.0} µs, ratio {:.2} (target <= 1.2)",
            node / relay
        );
    }
    println!("largest RSS of tiltcal_correct: {rss_node:.1} MiB (target < 30)");
}

/// The corrector at 1 kHz alone and with tiltcal_tumble recording stations
/// beside it on the same IMU topic: what recording costs the corrector.
fn recording_beside(cal: &str, samples: &[[f64; 3]], seconds: f64) {
    let dir = std::env::temp_dir().join(format!("tiltcal-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let correct = || start_corrector(cal);
    let alone = {
        let proc = correct();
        run(proc.pid(), samples, 1000.0, seconds)
    };
    std::thread::sleep(Duration::from_secs(1));
    let proc = correct();
    let _tumble = start(Command::new(env!("CARGO_BIN_EXE_tiltcal_tumble")).args([
        "--ros-args".to_string(),
        "-p".into(),
        format!("journal_dir:={}", dir.join("sessions").display()),
        "-p".into(),
        format!("calibration_file:={}", dir.join("cal.yaml").display()),
        "-p".into(),
        "input_reliable:=true".into(),
        "-p".into(),
        format!("input_depth:={DEPTH}"),
        // The feeder's samples sweep attitudes; this is about load, not stations.
        "-p".into(),
        "static_spread_mps2:=100.0".into(),
    ]));
    let stop = Arc::new(AtomicBool::new(false));
    let recorder = {
        let stop = stop.clone();
        on_local_runtime(move || async move {
            let mut client =
                tiltcal::ros::client::RosClient::new(&env(), "tiltcal_bench_recorder").unwrap();
            let record = client
                .service::<RecordStationRequest, RecordStationResponse>(
                    "/tiltcal_tumble/record_station",
                    RECORD_STATION,
                )
                .unwrap();
            let mut n = 0;
            while !stop.load(Ordering::SeqCst) {
                let req = RecordStationRequest {
                    inclination: 0.1,
                    toolface: n as f64 * 0.1,
                    settle_time: 0.01,
                    sample_count: 8,
                    duration: 0.5,
                };
                if let Ok(r) = record
                    .call(&client.node, req, Duration::from_secs(10))
                    .await
                    && r.success
                {
                    n += 1;
                }
            }
            n
        })
    };
    std::thread::sleep(Duration::from_secs(2));
    let beside = run(proc.pid(), samples, 1000.0, seconds);
    stop.store(true, Ordering::SeqCst);
    let stations = recorder.join().unwrap();
    println!(
        "recording beside the corrector at 1 kHz ({stations} stations recorded meanwhile): p50 {:.0} µs (alone {:.0}), p99 {:.0} µs (alone {:.0}); added p50 {:+.0} µs, p99 {:+.0} µs (one sample period: 1000 µs); lost {}",
        beside.p50_us,
        alone.p50_us,
        beside.p99_us,
        alone.p99_us,
        beside.p50_us - alone.p50_us,
        beside.p99_us - alone.p99_us,
        beside.sent - beside.received
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A refit of the paper-sized plan, timed from a client: request to reply.
fn refit_timing() {
    let dir = std::env::temp_dir().join(format!("tiltcal-refit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("sessions")).unwrap();
    let path = format!("{}/params/paper_plan.yaml", env!("CARGO_MANIFEST_DIR"));
    let plan = tiltcal::io::plan::Plan::from_yaml(&path, &std::fs::read_to_string(&path).unwrap())
        .unwrap();
    let run = tiltcal::sim::experiment::simulate_run(
        &plan,
        &tiltcal::sim::ErrorModel::default(),
        tiltcal::sim::Turntable::REAL,
        1,
    );
    let stations = tiltcal::sim::experiment::journal_stations(&run.fit);
    let text: String = std::iter::once(format!("{}\n", tiltcal::io::journal::HEADER))
        .chain(stations.iter().map(tiltcal::io::journal::encode))
        .collect();
    std::fs::write(
        tiltcal::io::journal::session_path(&dir.join("sessions"), 1),
        text,
    )
    .unwrap();
    let _tumble = start(Command::new(env!("CARGO_BIN_EXE_tiltcal_tumble")).args([
        "--ros-args".to_string(),
        "-p".into(),
        format!("journal_dir:={}", dir.join("sessions").display()),
        "-p".into(),
        format!("calibration_file:={}", dir.join("cal.yaml").display()),
        "-p".into(),
        "improvement_margin:=10.0".into(),
    ]));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let local = tokio::task::LocalSet::new();
    let times = local.block_on(&rt, async {
        let mut client =
            tiltcal::ros::client::RosClient::new(&env(), "tiltcal_bench_refit").unwrap();
        let refit = client
            .service::<TriggerRequest, TriggerResponse>("/tiltcal_tumble/refit", TRIGGER)
            .unwrap();
        // The first call also waits for discovery; it is not timed.
        let first = refit
            .call(
                &client.node,
                TriggerRequest::default(),
                Duration::from_secs(60),
            )
            .await
            .unwrap();
        assert!(first.success, "{}", first.message);
        let mut times = Vec::new();
        for _ in 0..7 {
            let t0 = Instant::now();
            let r = refit
                .call(
                    &client.node,
                    TriggerRequest::default(),
                    Duration::from_secs(60),
                )
                .await
                .unwrap();
            assert!(r.success, "{}", r.message);
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        times
    });
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    println!(
        "refit of the paper plan ({} stations, {} rows) from a client: median {:.0} ms, max {:.0} ms over {} calls (target <= 200 ms)",
        stations.len(),
        run.fit.len(),
        sorted[sorted.len() / 2],
        sorted[sorted.len() - 1],
        sorted.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A thread running `make()`'s future on a runtime of its own (a client's
/// streams are not `Send`, so the future is made inside the thread).
fn on_local_runtime<T, F>(make: impl FnOnce() -> F + Send + 'static) -> std::thread::JoinHandle<T>
where
    T: Send + 'static,
    F: std::future::Future<Output = T>,
{
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        tokio::task::LocalSet::new().block_on(&rt, make())
    })
}

/// tiltcal_correct (release) with reliable input and deep queues.
fn start_corrector(cal: &str) -> Proc {
    start(Command::new(env!("CARGO_BIN_EXE_tiltcal_correct")).args([
        "--ros-args",
        "-p",
        &format!("calibration_file:={cal}"),
        "-p",
        "input_reliable:=true",
        "-p",
        &format!("input_depth:={DEPTH}"),
        "-p",
        &format!("output_depth:={DEPTH}"),
        "--log-level",
        "warn",
    ]))
}

/// RSS of a process, KiB, from /proc (0 once it is gone).
fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches(" kB").trim().parse().ok())
        .unwrap_or(0)
}

/// The node fed at `rate_hz` for `minutes`, reliable input, a `~/reload`
/// every 10 s from a client of its own, and its RSS read at 1, 5 and 10
/// minutes (or at the end, if shorter). Bounded by the duration.
fn soak(cal: &str, samples: &[[f64; 3]], rate_hz: f64, minutes: f64) {
    let proc = start_corrector(cal);
    let pid = proc.pid();
    let seconds = minutes * 60.0;
    let stop = Arc::new(AtomicBool::new(false));
    let sampler = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let started = Instant::now();
            let mut readings = Vec::new();
            for at in [60.0, 300.0, 600.0].into_iter().filter(|&t| t <= seconds) {
                while started.elapsed().as_secs_f64() < at && !stop.load(Ordering::SeqCst) {
                    std::thread::sleep(Duration::from_millis(200));
                }
                readings.push((at, rss_kib(pid) as f64 / 1024.0));
            }
            readings
        })
    };
    let reloader = {
        let stop = stop.clone();
        on_local_runtime(move || async move {
            let mut client =
                tiltcal::ros::client::RosClient::new(&env(), "tiltcal_bench_reloader").unwrap();
            let reload = client
                .service::<TriggerRequest, TriggerResponse>("/tiltcal_correct/reload", TRIGGER)
                .unwrap();
            let (mut ok, mut calls) = (0, 0);
            while !stop.load(Ordering::SeqCst) {
                tokio::time::sleep(Duration::from_secs(10)).await;
                calls += 1;
                if let Ok(r) = reload
                    .call(
                        &client.node,
                        TriggerRequest::default(),
                        Duration::from_secs(10),
                    )
                    .await
                    && r.success
                {
                    ok += 1;
                }
            }
            (ok, calls)
        })
    };
    let r = run(pid, samples, rate_hz, seconds);
    stop.store(true, Ordering::SeqCst);
    let readings = sampler.join().unwrap();
    let (ok, calls) = reloader.join().unwrap();
    println!(
        "soak {rate_hz:.0} Hz, {minutes} min: sent {}, lost {}, p50 {:.0} µs, p99 {:.0} µs, CPU {:.1}%, reloads {ok}/{calls}",
        r.sent,
        r.sent - r.received,
        r.p50_us,
        r.p99_us,
        100.0 * r.cpu_share
    );
    for (at, mib) in &readings {
        println!("  RSS at {:.0} min: {mib:.1} MiB", at / 60.0);
    }
    if let (Some(first), Some(last)) = (readings.first(), readings.last()) {
        println!(
            "  last/first RSS {:.3} (flat: within 1.10)",
            last.1 / first.1
        );
    }
    drop(proc);
}
