//! Isolation and reach across hosts: two network namespaces that this test
//! makes, joined by a veth pair whose addresses exist on that pair alone,
//! stand for two hosts. tiltcal_correct runs in one, a Cyclone DDS peer in
//! the other.
//!
//! - With the default environment (DDS on 127.0.0.1 only), nothing passes
//!   the pair: the peer finds no match, and a capture on the node's end of
//!   the pair sees no packet from it.
//! - With `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`, the peer's samples are
//!   corrected and answered across the pair.
//!
//! The namespaces (and with them the pair) are removed when the test ends,
//! also when it fails; every process is stopped by its own PID, read from
//! inside the namespace (`ip netns exec` may fork). Needs root (CI runs as
//! root); domain 136.

mod common;

use common::{Peer, ROOT, calibration, python, tmp};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tiltcal::app::process::Proc;

const NODE: &str = env!("CARGO_BIN_EXE_tiltcal_correct");
const DOMAIN: u16 = 136;

fn ip(args: &[&str]) {
    let status = Command::new("ip").args(args).status().expect("ip runs");
    assert!(status.success(), "ip {}: {status}", args.join(" "));
}

/// Two namespaces and the veth pair between them, removed on drop.
struct Hosts {
    a: String,
    b: String,
    subnet: String,
}

impl Hosts {
    fn new() -> Hosts {
        let id = std::process::id();
        let hosts = Hosts {
            a: format!("tiltcal-a-{id}"),
            b: format!("tiltcal-b-{id}"),
            subnet: format!("10.231.{}", id % 250),
        };
        ip(&["netns", "add", &hosts.a]);
        ip(&["netns", "add", &hosts.b]);
        let (va, vb) = (
            format!("tca{}", id % 100_000),
            format!("tcb{}", id % 100_000),
        );
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
        for (ns, dev, host) in [(&hosts.a, &va, 1), (&hosts.b, &vb, 2)] {
            ip(&["link", "set", dev, "netns", ns]);
            let exec = |args: &[&str]| {
                let mut all = vec!["netns", "exec", ns.as_str()];
                all.extend(args);
                ip(&all);
            };
            // No IPv6: the kernel's own neighbour discovery would be traffic too.
            let sysctl = format!("net.ipv6.conf.{dev}.disable_ipv6=1");
            let status = Command::new("ip")
                .args(["netns", "exec", ns, "sysctl", "-q", "-w", &sysctl])
                .status()
                .unwrap();
            assert!(status.success());
            exec(&[
                "ip",
                "addr",
                "add",
                &format!("{}.{host}/24", hosts.subnet),
                "dev",
                dev,
            ]);
            exec(&["ip", "link", "set", dev, "up"]);
            exec(&["ip", "link", "set", "lo", "up"]);
        }
        hosts
    }

    fn address(&self, host: u8) -> String {
        format!("{}.{host}", self.subnet)
    }

    /// `cmd` run in namespace `ns`, with its own PID in `pid_file`.
    fn command(ns: &str, pid_file: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns, "sh", "-c"])
            .arg(format!("echo $$ > {}; exec \"$@\"", pid_file.display()))
            .arg("sh");
        c
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of the pair, and the pair.
        for ns in [&self.a, &self.b] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// A process in a namespace, stopped by the PID it reported from inside.
struct InNs {
    proc: Proc,
    pid_file: PathBuf,
}

impl InNs {
    fn pid(&self) -> u32 {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(pid) = std::fs::read_to_string(&self.pid_file)
                .ok()
                .and_then(|t| t.trim().parse().ok())
            {
                return pid;
            }
            assert!(
                Instant::now() < deadline,
                "no PID from {}",
                self.pid_file.display()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for InNs {
    fn drop(&mut self) {
        let pid = self.pid();
        if pid != self.proc.pid() {
            // `ip netns exec` forked: stop the process itself, then its parent.
            let _ = Command::new("kill")
                .args(["-TERM", &pid.to_string()])
                .status();
        }
        self.proc.stop();
    }
}

fn start_node(hosts: &Hosts, dir: &Path, cal: &Path, subnet: bool) -> InNs {
    let pid_file = dir.join(format!("node-{subnet}.pid"));
    let mut cmd = Hosts::command(&hosts.a, &pid_file);
    cmd.arg(NODE)
        .args(["--ros-args", "-p"])
        .arg(format!("calibration_file:={}", cal.display()))
        .args(["-p", "input_reliable:=true"])
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .env("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
        .env("RUST_LOG", "warn,rustdds::rtps::writer=error")
        .env_remove("ROS_LOCALHOST_ONLY")
        .stderr(Stdio::inherit());
    if subnet {
        cmd.env("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET");
    } else {
        cmd.env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE");
    }
    let proc = Proc::spawn(&mut cmd, "tiltcal_correct (in a namespace)").unwrap();
    let node = InNs { proc, pid_file };
    node.pid();
    node
}

/// The peer on the other host: discovering by multicast on the pair, or
/// (`probe`) also sending its announcements to the node's address directly.
fn start_peer(hosts: &Hosts, dir: &Path, name: &str, probe: bool) -> Peer {
    let pid_file = dir.join(format!("peer-{name}.pid"));
    let mut cmd = Hosts::command(&hosts.b, &pid_file);
    cmd.arg(python())
        .env("TILTCAL_CYCLONE_ADDRESS", hosts.address(2));
    if probe {
        cmd.env("TILTCAL_CYCLONE_PEER", hosts.address(1));
    }
    Peer::start_with(&mut cmd, DOMAIN)
}

/// Publishes 100 samples from the peer and says whether the node matched.
fn reaches(peer: &mut Peer, samples: &[serde_json::Value], wait_s: u64) -> bool {
    peer.call(json!({"cmd": "subscribe_attitude", "topic": "/attitude"}));
    writeln_call(
        peer,
        json!({"cmd": "publish_imu", "topic": "/imu/data_raw", "samples": samples, "rate_hz": 100, "reliable": true, "match_timeout_s": wait_s}),
    );
    read_reply(peer)["ok"] == json!(true)
}

/// Captures, on the node's end of the pair, UDP packets from the node's address.
fn capture(hosts: &Hosts, dir: &Path, name: &str) -> (InNs, PathBuf) {
    let file = dir.join(format!("pair-{name}.pcap"));
    let pid_file = dir.join(format!("tcpdump-{name}.pid"));
    let dev = format!("tca{}", std::process::id() % 100_000);
    let mut cmd = Hosts::command(&hosts.a, &pid_file);
    cmd.args(["tcpdump", "-i", &dev, "-n", "-U", "-w"])
        .arg(&file)
        .arg(format!("udp and src host {}", hosts.address(1)))
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let proc = Proc::spawn(&mut cmd, "tcpdump").unwrap();
    let t = InNs { proc, pid_file };
    t.pid();
    std::thread::sleep(Duration::from_millis(500));
    (t, file)
}

fn packets(file: &Path) -> usize {
    let out = Command::new("tcpdump")
        .args(["-n", "-r"])
        .arg(file)
        .stderr(Stdio::null())
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).lines().count()
}

#[test]
fn the_default_stays_on_loopback_and_subnet_reaches_across_the_pair() {
    let dir = tmp("cross_host");
    let (cal, samples) = calibration(&dir, "cal.yaml", 31);
    let hosts = Hosts::new();
    let as_json: Vec<_> = samples[..100].iter().map(|s| json!(s)).collect();

    // Default environment, a peer discovering as DDS does (multicast on its
    // network): no match, and not one packet from the node on the pair.
    let (tcpdump, pcap) = capture(&hosts, &dir, "multicast");
    let node = start_node(&hosts, &dir, &cal, false);
    let mut peer = start_peer(&hosts, &dir, "multicast", false);
    assert!(!reaches(&mut peer, &as_json, 8), "no match across the pair");
    drop(peer);
    drop(node);
    std::thread::sleep(Duration::from_millis(500));
    drop(tcpdump);
    assert_eq!(packets(&pcap), 0, "the node sent nothing on the pair");

    // Default environment, a peer that probes the node's address directly:
    // still no match. RustDDS 0.15 binds its sockets to 0.0.0.0 whatever
    // `with_only_networks` says, so it answers such a probe on the pair (it
    // advertises only 127.0.0.1, so nothing matches); counted, not hidden.
    let (tcpdump, pcap) = capture(&hosts, &dir, "probe");
    let node = start_node(&hosts, &dir, &cal, false);
    let mut peer = start_peer(&hosts, &dir, "probe", true);
    assert!(!reaches(&mut peer, &as_json, 8), "no match across the pair");
    drop(peer);
    drop(node);
    std::thread::sleep(Duration::from_millis(500));
    drop(tcpdump);
    eprintln!(
        "a probing peer drew {} packets from the node on the pair (no match)",
        packets(&pcap)
    );

    // SUBNET: reached, corrected and answered.
    let _node = start_node(&hosts, &dir, &cal, true);
    let mut peer = start_peer(&hosts, &dir, "subnet", true);
    assert!(
        reaches(&mut peer, &as_json, 30),
        "SUBNET matches across the pair"
    );
    let got = peer.call(json!({"cmd": "collect_attitude", "count": 100, "timeout_s": 30}));
    let n = got["attitudes"].as_array().unwrap().len();
    assert!(n >= 90, "{n} of 100 samples answered across the pair");
    let _ = ROOT;
}

fn writeln_call(peer: &mut Peer, command: serde_json::Value) {
    use std::io::Write;
    writeln!(peer.stdin, "{command}").unwrap();
    peer.stdin.flush().unwrap();
}

fn read_reply(peer: &mut Peer) -> serde_json::Value {
    use std::io::BufRead;
    let mut line = String::new();
    peer.stdout.read_line(&mut line).unwrap();
    serde_json::from_str(&line).unwrap()
}
