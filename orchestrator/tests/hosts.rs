//! Agent hosts: several agents in one `cotrack-agent` process (`--agents-per-process`), each
//! with its own session, credential and keys, hosted neighbours exchanging in memory. Real
//! processes on loopback; every test bounds its time and stops what it started, by PID.

mod common;
#[path = "recording/wire.rs"]
mod wire;

use common::{all_pids, assert_all_gone, cotrack, run_bounded, serial, stderr, UpNetwork};
use std::path::Path;
use std::time::Duration;

fn equal_files(run_dir: &Path, sim_dir: &Path, what: &str) {
    for file in ["ticks.csv", "summary.json"] {
        let (a, b) = (std::fs::read(run_dir.join(file)).expect("run"), std::fs::read(sim_dir.join(file)).expect("sim"));
        assert!(!a.is_empty() && a == b, "{what}: the hosted run's {file} differs from the simulator's");
    }
}

/// With `wire`, the run records its wire and the wire is held against the protocol: only the
/// messages between agents of different hosts are on it.
fn hosted_run_equals_the_simulation(scenario: &str, sets: &[&str], hosting: &[&str], wire: bool) -> serde_json::Value {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (run_dir, sim_dir) = (tmp.path().join("run"), tmp.path().join("sim"));
    let recording = tmp.path().join("run.mcap");
    let mut run = cotrack();
    run.args(["run", scenario, "--out", run_dir.to_str().expect("utf-8"), "--quiet", "--no-plots"])
        .args(sets)
        .args(hosting);
    if wire {
        run.arg("--record").arg(&recording).arg("--record-wire");
    }
    let out = run_bounded(run, Duration::from_secs(240));
    assert!(out.status.success(), "cotrack run {hosting:?} failed: {}", stderr(&out));
    assert_all_gone(&all_pids(&run_dir));
    let mut sim = cotrack();
    sim.args(["sim", scenario, "--out", sim_dir.to_str().expect("utf-8"), "--quiet", "--no-plots"]).args(sets);
    let out = run_bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    equal_files(&run_dir, &sim_dir, &format!("{scenario} {hosting:?}"));
    if wire {
        wire::assert_wire_is_the_protocols(&recording, &run_dir);
    }
    let first = std::fs::read_dir(run_dir.join("processes"))
        .expect("processes")
        .next()
        .expect("a network")
        .expect("entry")
        .path();
    serde_json::from_slice(&std::fs::read(first.join("placement.json")).expect("placement.json"))
        .expect("placement JSON")
}

/// Hosts of 6 (20 agents: 6, 6, 6 and 2), locked down: the attacked case 5 with the detecting
/// algorithms, and a compromised agent that tells each neighbour a different lie (messages to
/// one neighbour, in memory or over zenoh), bit for bit as the simulator.
#[test]
fn agents_hosted_six_per_process_equal_the_simulation() {
    let _one = serial();
    let placement = hosted_run_equals_the_simulation(
        "scenarios/case5.toml",
        &["--set", "ticks=60", "--algorithm", "alg2,dkf"],
        &["--agents-per-process", "6"],
        true,
    );
    let hosts: Vec<usize> =
        placement["hosts"].as_array().expect("hosts").iter().map(|h| h.as_array().expect("ids").len()).collect();
    assert_eq!(hosts, [6, 6, 6, 2], "{placement}");
    let sets = ["--set", "ticks=40", "--set", "byzantine.strategy=equivocate", "--algorithm", "alg2"];
    hosted_run_equals_the_simulation(
        "scenarios/byzantine.toml",
        &sets,
        &["--agents-per-process", "6", "--placement", "contiguous"],
        true,
    );
}

/// Case 2's L = 100 network of 20 agents cannot keep up with dt = 0.1 s as 20 processes here
/// (each of the 101 exchanges of a tick is a router hop: 5.2 ticks a second measured). In one
/// host every exchange stays in memory: 300 ticks in realtime with no tick skipped, no agent
/// behind the target-sim and no stage closed by its deadline.
#[test]
fn case2_with_100_rounds_keeps_up_in_realtime_in_one_host() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (net, out) =
        UpNetwork::start(tmp.path(), "scenarios/case2.toml", &["--set", "rounds=100", "--agents-per-process", "20"]);
    assert!(out.status.success(), "cotrack up: {}", stderr(&out));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("20 agents in 1 host processes"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let status =
        net.wait_status("300 ticks", Duration::from_secs(60), |s| s["network_tick"].as_u64().unwrap_or(0) >= 300);
    eprintln!("{status}");
    assert!(status["tick"].as_u64().unwrap_or(0) >= 299, "the agents fell behind the target-sim: {status}");
    assert_eq!(status["skipped"], serde_json::json!([]), "ticks skipped: {status}");
    assert_eq!(status["rejoins"], serde_json::json!([]), "rejoins: {status}");
    assert_eq!(status["alive"].as_array().map(Vec::len), Some(20));
    let down = net.cotrack(&["down"]);
    assert!(down.status.success(), "down: {}", stderr(&down));
    let log = std::fs::read_to_string(net.dir.join("logs").join("agent-host-0.log")).expect("the host's log");
    assert!(!log.contains("stage deadline"), "a stage closed by its deadline: {log}");
    assert_all_gone(&net.pids);
}

/// 200 agents (mean degree about 10, L = 20) on this machine, four hosts of 50 grown from the
/// graph (495 of the 987 edges cross the router): the simulator's bits.
#[test]
fn two_hundred_agents_in_four_hosts_equal_the_simulation() {
    let _one = serial();
    let sets =
        ["--set", "agents=200", "--set", "p=0.05", "--set", "rounds=20", "--set", "ticks=20", "--algorithm", "alg2"];
    let placement =
        hosted_run_equals_the_simulation("scenarios/default.toml", &sets, &["--agents-per-process", "50"], false);
    assert_eq!(placement["hosts"].as_array().map(Vec::len), Some(4), "{placement}");
    let cut = placement["edges_across_processes"].as_u64().expect("cut");
    assert!(cut > 0 && cut < 987, "{placement}");
}
