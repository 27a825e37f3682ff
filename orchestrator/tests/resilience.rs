//! A realtime network that keeps running (`cotrack up`: two routers, a supervisor) heals from
//! the death of any of its processes: the busy router and then the other (the agents fail
//! over), every router at once for 1, 10 and 60 s (killed with the restarts held back, and
//! frozen), the target-sim, the collector, the attacker. One network for all of it; the test
//! bounds every wait and stops what it started, also when it fails.

mod common;
mod status;

use common::{alive, assert_all_gone, ids, serial, stderr, UpNetwork};
use serde_json::Value;
use status::{assert_flagged_within_5_ticks, attacked_and_flagged};
use std::collections::BTreeMap;
use std::process::Command;
use std::time::{Duration, Instant};

/// How long a window of skipped ticks is watched, with and without a fault.
const WINDOW: Duration = Duration::from_secs(6);
/// Two seconds of ticks (dt = 0.1 s): what a router's death may cost an agent beyond what the
/// same window costs it without one.
const SKIPS_ALLOWED: u64 = 20;

fn signal(pid: u32, name: &str) {
    assert!(Command::new("kill").args([&format!("-{name}"), &pid.to_string()]).status().expect("kill").success(), "kill -{name} {pid}");
}

/// The client sessions a router has now: established sockets on its port (Linux).
fn clients_of(port: u16) -> usize {
    let table = std::fs::read_to_string("/proc/net/tcp").unwrap_or_default();
    let local = format!(":{port:04X}");
    table.lines().skip(1).filter(|l| {
        let cols: Vec<&str> = l.split_whitespace().collect();
        cols.len() > 3 && cols[1].ends_with(&local) && cols[3] == "01"
    }).count()
}

fn router_ports(net: &UpNetwork) -> Vec<u16> {
    let state = net.state();
    state["endpoints"].as_array().expect("endpoints").iter().map(|e| e.as_str().and_then(|e| e.rsplit(':').next()).and_then(|p| p.parse().ok()).expect("a port")).collect()
}

fn try_status(net: &UpNetwork) -> Option<Value> {
    let out = net.cotrack(&["status", "--json"]);
    out.status.success().then(|| serde_json::from_slice(&out.stdout).ok()).flatten()
}

fn skipped(s: &Value) -> BTreeMap<u64, u64> {
    s["skipped"].as_array().map(|a| a.iter().filter_map(|p| Some((p[0].as_u64()?, p[1].as_u64()?))).collect()).unwrap_or_default()
}

/// Per agent, the ticks skipped over the next `WINDOW` (after `fault` at its start), and every
/// agent flagged in a status meanwhile.
fn window(net: &UpNetwork, fault: impl FnOnce()) -> (BTreeMap<u64, u64>, Vec<u64>) {
    let before = skipped(&net.status());
    fault();
    let end = Instant::now() + WINDOW;
    let mut flagged = Vec::new();
    let mut last = None;
    while Instant::now() < end {
        if let Some(s) = try_status(net) {
            flagged.extend(ids(&s["flagged"]));
            last = Some(s);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let after = skipped(&last.expect("the network answered during the window"));
    let delta = (0..20).map(|a| (a, after.get(&a).copied().unwrap_or(0).saturating_sub(before.get(&a).copied().unwrap_or(0)))).collect();
    (delta, flagged)
}

/// The honest recent MSEE (a window of 10 ticks) averaged over `n` statuses 0.4 s apart, and
/// every agent flagged in them. One window is noisy: in a network without faults one in eleven
/// was more than twice the average of the 4 s before it; five windows against ten were never
/// (99 tries, measured).
fn recent(net: &UpNetwork, n: usize) -> (f64, Vec<u64>) {
    let mut flagged = Vec::new();
    let samples: Vec<f64> = (0..n)
        .filter_map(|_| {
            std::thread::sleep(Duration::from_millis(400));
            let s = net.status();
            flagged.extend(ids(&s["flagged"]));
            s["recent_msee_pos"].as_f64()
        })
        .collect();
    assert!(samples.len() * 2 > n, "most statuses have a recent MSEE: {samples:?}");
    (samples.iter().sum::<f64>() / samples.len() as f64, flagged)
}

/// After every router was away (from the network's tick `before`): the first status of a tick
/// past the outage (a frozen router's first answers are of before it, the collector's backlog
/// not yet read), then the one 20 ticks later.
fn back_and_20_ticks_on(net: &UpNetwork, what: &str, before: u64) -> Value {
    let deadline = Instant::now() + Duration::from_secs(30);
    let back = loop {
        if let Some(s) = try_status(net).filter(|s| s["network_tick"].as_u64() > Some(before + 5)) {
            break s;
        }
        assert!(Instant::now() < deadline, "{what}: no status of a later tick 30 s after the routers' return");
        std::thread::sleep(Duration::from_millis(100));
    };
    let t0 = back["network_tick"].as_u64().expect("network_tick");
    net.wait_status(&format!("{what}: 20 ticks after the return at tick {t0}"), Duration::from_secs(20), |s| s["network_tick"].as_u64() >= Some(t0 + 20))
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
    let (quiet, _) = window(&net, || {});
    for _ in 0..2 {
        let busy = (0..2).max_by_key(|&k| clients_of(ports[k])).expect("a router");
        let name = format!("router-{busy}");
        let clients = clients_of(ports[busy]);
        assert!(clients >= 20, "{name} carries the network: {clients} sessions");
        let pid = net.pid_of(&name);
        let (skips, flagged) = window(&net, || signal(pid, "KILL"));
        eprintln!("{name} killed ({clients} sessions): ticks skipped per agent {skips:?}, without a fault {quiet:?}");
        assert!(flagged.is_empty(), "{name}'s death flagged {flagged:?}");
        for (agent, n) in &skips {
            assert!(*n <= quiet[agent] + SKIPS_ALLOWED, "agent {agent} skipped {n} ticks after {name}'s death, {} without a fault", quiet[agent]);
        }
        // Each router dies once here: the busy one, then the other, busy since.
        wait_restarted(&net, &name, 1);
        assert!(clients_of(ports[1 - busy]) >= 20, "the other router carries the network now");
    }

    // Every router at once, killed with the restarts held back, then frozen.
    for (how, seconds) in [("kill", 1), ("kill", 10), ("kill", 60), ("freeze", 1), ("freeze", 10), ("freeze", 60)] {
        let what = format!("every router {how} for {seconds} s");
        let (before, _) = recent(&net, 10);
        let tick = net.status()["network_tick"].as_u64().expect("network_tick");
        let pids: Vec<u32> = (0..2).map(|k| net.pid_of(&format!("router-{k}"))).collect();
        let hold = net.dir.join("hold-restarts");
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
        let after = back_and_20_ticks_on(&net, &what, tick);
        assert!(ids(&after["flagged"]).is_empty(), "{what}: flagged 20 ticks after the return: {after}");
        assert_eq!(ids(&after["alive"]).len(), 20, "{what}: {after}");
        let (now, flagged) = recent(&net, 5);
        eprintln!("{what}: recent MSEE {before:.4} m² before, {now:.4} m² from 20 ticks after the return on; flagged {flagged:?}");
        assert!(now < 2.0 * before, "{what}: recent MSEE {now} m² from 20 ticks after the return on, {before} m² before");
        assert!(flagged.is_empty(), "{what}: flagged after the return: {flagged:?}");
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
    net.wait_status("the attacks over with the attacker's death", Duration::from_secs(15), |s| ids(&s["attacked"]).is_empty() && ids(&s["flagged"]).is_empty());

    // The target-sim's death: measurements stop, and go on where the run was once it is back.
    let before = net.status();
    let killed = Instant::now();
    signal(net.pid_of("target-sim"), "KILL");
    wait_restarted(&net, "target-sim", 1);
    let t0 = before["network_tick"].as_u64().expect("tick");
    let ticking = net.wait_status("ticks again after the target-sim's restart", Duration::from_secs(20), |s| s["network_tick"].as_u64() > Some(t0 + 1));
    eprintln!("target-sim killed at tick {t0}: the network at tick {} {:.2} s later", ticking["network_tick"], killed.elapsed().as_secs_f64());
    let after = net.wait_status("20 ticks after the target-sim's restart", Duration::from_secs(20), |s| s["tick"].as_u64() > Some(t0 + 20));
    assert!(ids(&after["flagged"]).is_empty() && ids(&after["alive"]).len() == 20, "{after}");
    let log = std::fs::read_to_string(net.dir.join("logs").join("target-sim.log")).expect("target-sim.log");
    assert!(log.contains("the network was under way"), "the restarted target-sim went on at the run's tick: {log}");

    // The collector's death: the agents go on; status comes back with the collector.
    let killed = Instant::now();
    signal(net.pid_of("collector"), "KILL");
    wait_restarted(&net, "collector", 1);
    let s = net.wait_status("status from the restarted collector", Duration::from_secs(20), |s| ids(&s["alive"]).len() == 20 && s["tick"].as_u64() > Some(t0 + 30));
    eprintln!("collector killed: a full status again {:.2} s later", killed.elapsed().as_secs_f64());
    assert!(ids(&s["flagged"]).is_empty(), "{s}");

    let pids = net.current_pids();
    let out = net.cotrack(&["down"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_all_gone(&pids);
    assert!(pids.iter().all(|p| !alive(*p)));
}
