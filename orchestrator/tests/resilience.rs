//! A realtime network that keeps running (`cotrack up`: two routers, a supervisor) heals from
//! the death of any of its processes: the busy router and then the other (the agents fail
//! over), every router at once for 1, 10 and 60 s (killed with the restarts held back, and
//! frozen), the target-sim, the collector, the attacker. One network for all of it; the test
//! bounds every wait and stops what it started, also when it fails.

mod common;
mod heal;
mod status;

use common::{alive, assert_all_gone, ids, serial, stderr, UpNetwork};
use heal::{assert_heals_from_outage, assert_went_on, mean_of, sessions_on, signal, window};
use serde_json::Value;
use status::{assert_flagged_within_5_ticks, attacked_and_flagged};
use std::time::{Duration, Instant};

/// The client sessions a router of this host has now.
fn clients_of(port: u16) -> usize {
    sessions_on(&std::fs::read_to_string("/proc/net/tcp").unwrap_or_default(), port)
}

fn router_ports(net: &UpNetwork) -> Vec<u16> {
    let state = net.state();
    state["endpoints"]
        .as_array()
        .expect("endpoints")
        .iter()
        .map(|e| e.as_str().and_then(|e| e.rsplit(':').next()).and_then(|p| p.parse().ok()).expect("a port"))
        .collect()
}

fn try_status(net: &UpNetwork) -> Option<Value> {
    let out = net.cotrack(&["status", "--json"]);
    out.status.success().then(|| serde_json::from_slice(&out.stdout).ok()).flatten()
}

fn restarts(net: &UpNetwork, name: &str) -> u64 {
    let text = std::fs::read_to_string(net.dir.join("restarts.json")).unwrap_or_default();
    let list: Vec<Value> = serde_json::from_str(&text).unwrap_or_default();
    list.iter().find(|r| r["name"] == name).and_then(|r| r["restarts"].as_u64()).unwrap_or(0)
}

fn wait_restarted(net: &UpNetwork, name: &str, times: u64) {
    let deadline = Instant::now() + Duration::from_secs(15);
    while restarts(net, name) < times {
        assert!(Instant::now() < deadline, "the supervisor did not restart {name}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_running_network_heals_from_every_process_death() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (net, out) = UpNetwork::start(tmp.path(), "scenarios/default.toml", &[]);
    assert!(out.status.success(), "cotrack up failed: {}", stderr(&out));
    net.wait_status("past the warm-up", Duration::from_secs(30), |s| s["tick"].as_u64() > Some(30));
    let ports = router_ports(&net);
    assert_eq!(ports.len(), 2, "two routers by default");

    // One router at a time, the busy one: the agents fail over; nobody is flagged.
    let status = || try_status(&net);
    let (quiet, _) = window(&status, 20, || {});
    for _ in 0..2 {
        let busy = (0..2).max_by_key(|&k| clients_of(ports[k])).expect("a router");
        let name = format!("router-{busy}");
        let clients = clients_of(ports[busy]);
        assert!(clients >= 20, "{name} carries the network: {clients} sessions");
        let pid = net.pid_of(&name);
        let (skips, flagged) = window(&status, 20, || signal(pid, "KILL"));
        assert_went_on(
            &format!("{name}'s death ({clients} sessions)"),
            &skips,
            &mean_of(&[&quiet]),
            heal::SKIPS_ALLOWED,
            &flagged,
        );
        // Each router dies once here: the busy one, then the other, busy since.
        wait_restarted(&net, &name, 1);
        assert!(clients_of(ports[1 - busy]) >= 20, "the other router carries the network now");
    }

    // Every router at once, killed with the restarts held back, then frozen.
    for (how, seconds) in [("kill", 1), ("kill", 10), ("kill", 60), ("freeze", 1), ("freeze", 10), ("freeze", 60)] {
        let pids: Vec<u32> = (0..2).map(|k| net.pid_of(&format!("router-{k}"))).collect();
        let hold = net.dir.join("hold-restarts");
        assert_heals_from_outage(&status, 20, &format!("every router {how} for {seconds} s"), || {
            if how == "kill" {
                std::fs::write(&hold, "").expect("hold the restarts");
                pids.iter().for_each(|p| signal(*p, "KILL"));
            } else {
                pids.iter().for_each(|p| signal(*p, "STOP"));
            }
            std::thread::sleep(Duration::from_secs(seconds));
            if how == "kill" {
                std::fs::remove_file(&hold).expect("release the restarts");
            } else {
                pids.iter().for_each(|p| signal(*p, "CONT"));
            }
        });
    }

    // A live attack is flagged within 5 ticks, as on a network that never failed.
    let before = net.status();
    let out = net.cotrack(&["attack", "start", "--agents", "5,17", "--level", "high"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let s = net.wait_status("agents 5 and 17 flagged", Duration::from_secs(10), |s| attacked_and_flagged(s, &[5, 17]));
    assert_flagged_within_5_ticks(&s, &[5, 17], before["tick"].as_u64().expect("tick"));
    // The attacker's death ends its attacks: the restarted one knows none.
    let killed = Instant::now();
    signal(net.pid_of("attacker"), "KILL");
    wait_restarted(&net, "attacker", 1);
    eprintln!("attacker restarted {:.2} s after its death", killed.elapsed().as_secs_f64());
    net.wait_status("the attacks over with the attacker's death", Duration::from_secs(15), |s| {
        ids(&s["attacked"]).is_empty() && ids(&s["flagged"]).is_empty()
    });

    // The target-sim's death: measurements stop, and go on where the run was once it is back.
    let before = net.status();
    let killed = Instant::now();
    signal(net.pid_of("target-sim"), "KILL");
    wait_restarted(&net, "target-sim", 1);
    let t0 = before["network_tick"].as_u64().expect("tick");
    let ticking = net.wait_status("ticks again after the target-sim's restart", Duration::from_secs(20), |s| {
        s["network_tick"].as_u64() > Some(t0 + 1)
    });
    eprintln!(
        "target-sim killed at tick {t0}: the network at tick {} {:.2} s later",
        ticking["network_tick"],
        killed.elapsed().as_secs_f64()
    );
    let after = net.wait_status("20 ticks after the target-sim's restart", Duration::from_secs(20), |s| {
        s["tick"].as_u64() > Some(t0 + 20)
    });
    assert!(ids(&after["flagged"]).is_empty() && ids(&after["alive"]).len() == 20, "{after}");
    let log = std::fs::read_to_string(net.dir.join("logs").join("target-sim.log")).expect("target-sim.log");
    assert!(log.contains("the network was under way"), "the restarted target-sim went on at the run's tick: {log}");

    // The collector's death: the agents go on; status comes back with the collector.
    let killed = Instant::now();
    signal(net.pid_of("collector"), "KILL");
    wait_restarted(&net, "collector", 1);
    let s = net.wait_status("status from the restarted collector", Duration::from_secs(20), |s| {
        ids(&s["alive"]).len() == 20 && s["tick"].as_u64() > Some(t0 + 30)
    });
    eprintln!("collector killed: a full status again {:.2} s later", killed.elapsed().as_secs_f64());
    assert!(ids(&s["flagged"]).is_empty(), "{s}");

    let pids = net.current_pids();
    let out = net.cotrack(&["down"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_all_gone(&pids);
    assert!(pids.iter().all(|p| !alive(*p)));
}
