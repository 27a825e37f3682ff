//! Measuring how a live network heals, from its `cotrack status --json` alone, in the tests of
//! `cotrack up` (`resilience.rs`) and of compose (`compose.rs`): the ticks each agent skipped
//! over a window with a fault against one without, and the honest recent MSEE before a fault
//! and after the network is back.
#![allow(dead_code)]

use serde_json::Value;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How long a window of skipped ticks is watched, with and without a fault.
pub const WINDOW: Duration = Duration::from_secs(6);
/// Two seconds of ticks (dt = 0.1 s): what a router's death may cost an agent beyond what the
/// same window costs it without one.
pub const SKIPS_ALLOWED: u64 = 20;

fn ids(v: &Value) -> Vec<u64> {
    v.as_array().map(|a| a.iter().filter_map(Value::as_u64).collect()).unwrap_or_default()
}

/// Sends `kill -<name>` to `pid`, asserting it was delivered.
pub fn signal(pid: u32, name: &str) {
    let sent = std::process::Command::new("kill").args([&format!("-{name}"), &pid.to_string()]).status().expect("kill");
    assert!(sent.success(), "kill -{name} {pid}");
}

/// Established TCP sockets on local port `port` in a `/proc/net/tcp` table: a router's client
/// sessions (Linux).
pub fn sessions_on(table: &str, port: u16) -> usize {
    let local = format!(":{port:04X}");
    table
        .lines()
        .skip(1)
        .filter(|l| {
            let cols: Vec<&str> = l.split_whitespace().collect();
            cols.len() > 3 && cols[1].ends_with(&local) && cols[3] == "01"
        })
        .count()
}

/// Ticks skipped so far, per agent.
pub fn skipped(s: &Value) -> BTreeMap<u64, u64> {
    s["skipped"]
        .as_array()
        .map(|a| a.iter().filter_map(|p| Some((p[0].as_u64()?, p[1].as_u64()?))).collect())
        .unwrap_or_default()
}

/// Per agent (of `agents`), the ticks skipped over the next [`WINDOW`] (after `fault` at its
/// start), and every agent flagged in a status meanwhile. `status` is `None` while nothing
/// answers.
pub fn window(
    status: &impl Fn() -> Option<Value>,
    agents: u64,
    fault: impl FnOnce(),
) -> (BTreeMap<u64, u64>, Vec<u64>) {
    let before = skipped(&status().expect("a status before the window"));
    fault();
    let end = Instant::now() + WINDOW;
    let mut flagged = Vec::new();
    let mut last = None;
    while Instant::now() < end {
        if let Some(s) = status() {
            flagged.extend(ids(&s["flagged"]));
            last = Some(s);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let after = skipped(&last.expect("the network answered during the window"));
    let delta = (0..agents)
        .map(|a| (a, after.get(&a).copied().unwrap_or(0).saturating_sub(before.get(&a).copied().unwrap_or(0))))
        .collect();
    (delta, flagged)
}

/// Per agent, the mean of the ticks skipped in several windows without a fault.
pub fn mean_of(windows: &[&BTreeMap<u64, u64>]) -> BTreeMap<u64, f64> {
    let agents: std::collections::BTreeSet<u64> = windows.iter().flat_map(|w| w.keys().copied()).collect();
    agents
        .into_iter()
        .map(|a| {
            (
                a,
                windows.iter().map(|w| w.get(&a).copied().unwrap_or(0) as f64).sum::<f64>()
                    / windows.len().max(1) as f64,
            )
        })
        .collect()
}

/// Asserts that no agent skipped more than `allowed` ticks beyond what it skipped without a
/// fault (`quiet`, per agent), and that nobody was flagged.
pub fn assert_went_on(
    what: &str,
    skips: &BTreeMap<u64, u64>,
    quiet: &BTreeMap<u64, f64>,
    allowed: u64,
    flagged: &[u64],
) {
    eprintln!("{what}: ticks skipped per agent {skips:?}, without a fault {quiet:?}");
    assert!(flagged.is_empty(), "{what} flagged {flagged:?}");
    for (agent, n) in skips {
        let without = quiet.get(agent).copied().unwrap_or(0.0);
        assert!(
            *n as f64 <= without + allowed as f64,
            "agent {agent} skipped {n} ticks after {what}, {without} without a fault ({allowed} more allowed)"
        );
    }
}

/// The honest recent MSEE (a window of 10 ticks) averaged over `n` statuses 0.4 s apart, and
/// every agent flagged in them. One window is noisy: in a network without faults one in eleven
/// was more than twice the average of the 4 s before it; five windows against ten were never
/// (99 tries, measured).
pub fn recent(status: &impl Fn() -> Option<Value>, n: usize) -> (f64, Vec<u64>) {
    let mut flagged = Vec::new();
    let samples: Vec<f64> = (0..n)
        .filter_map(|_| {
            std::thread::sleep(Duration::from_millis(400));
            let s = status()?;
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
pub fn back_and_20_ticks_on(status: &impl Fn() -> Option<Value>, what: &str, before: u64) -> Value {
    let tick_of = |s: &Value| s["network_tick"].as_u64().unwrap_or(0);
    let wait = |limit: Duration, done: &dyn Fn(&Value) -> bool, why: &str| {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(s) = status().filter(|s| done(s)) {
                return s;
            }
            assert!(Instant::now() < deadline, "{what}: {why} not within {limit:?}");
            std::thread::sleep(Duration::from_millis(100));
        }
    };
    let back = wait(
        Duration::from_secs(30),
        &|s| tick_of(s) > before + 5,
        "a status of a later tick after the routers' return",
    );
    let t0 = tick_of(&back);
    wait(Duration::from_secs(20), &|s| tick_of(s) >= t0 + 20, &format!("20 ticks after the return at tick {t0}"))
}

/// Every router away at once (`fault` takes them away and brings them back), then: within 20
/// ticks of their return, all `agents` alive, nobody flagged, and the honest recent MSEE under
/// 2x its value before.
pub fn assert_heals_from_outage(status: &impl Fn() -> Option<Value>, agents: usize, what: &str, fault: impl FnOnce()) {
    let (before, _) = recent(status, 10);
    let tick = status().expect("a status before the fault")["network_tick"].as_u64().expect("network_tick");
    fault();
    let after = back_and_20_ticks_on(status, what, tick);
    assert!(ids(&after["flagged"]).is_empty(), "{what}: flagged 20 ticks after the return: {after}");
    assert_eq!(ids(&after["alive"]).len(), agents, "{what}: {after}");
    let (now, flagged) = recent(status, 5);
    eprintln!(
        "{what}: recent MSEE {before:.4} m² before, {now:.4} m² from 20 ticks after the return on; flagged {flagged:?}"
    );
    assert!(now < 2.0 * before, "{what}: recent MSEE {now} m² from 20 ticks after the return on, {before} m² before");
    assert!(flagged.is_empty(), "{what}: flagged after the return: {flagged:?}");
}
