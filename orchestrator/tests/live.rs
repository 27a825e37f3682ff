//! Live networks end to end (`cotrack up`, realtime): real processes on loopback, attacked and
//! compromised live, overloaded, slower than dt. Every test bounds its time and stops what it
//! started, by PID, also when it fails.

mod common;
#[path = "recording/live.rs"]
mod live_recording;
mod status;

use common::{alive, assert_all_gone, ids, serial, stderr, UpNetwork};
use status::{assert_flagged_within_5_ticks, assert_suspected_within_5_ticks, attacked_and_flagged, liar_suspected};
use std::process::Command;
use std::time::{Duration, Instant};

/// `cotrack up` with W-MSR, agent 3 compromised live (`attack start --byzantine 3`): a
/// neighbour suspects it within 5 ticks, the honest estimates stay bounded, the status names it
/// compromised (from its own report: ground truth), and `attack stop --byzantine 3` ends it.
#[test]
fn a_live_compromised_agent_is_tolerated_and_suspected() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (net, out) = UpNetwork::start(tmp.path(), "scenarios/default.toml", &["--set", "resilient_f=1"]);
    assert!(out.status.success(), "cotrack up failed: {}", stderr(&out));
    // Suspicion's false alarms count after the warm-up (20 ticks), as in summary.json: on a
    // busy machine an agent that skipped ticks in the start-up was once suspected at tick 13.
    let before =
        net.wait_status("past the warm-up", Duration::from_secs(20), |s| s["tick"].as_u64().is_some_and(|t| t > 20));
    assert!(ids(&before["suspected"]).is_empty(), "nobody lies yet: {before}");
    let out = net.cotrack(&["attack", "start", "--byzantine", "3", "--strategy", "offset", "--magnitude", "20"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let tick = |s: &serde_json::Value| s["tick"].as_u64().expect("tick");
    // The delay in the run's ticks, from the liar's and its neighbours' own reports: the
    // moments `attack start` returned and `cotrack status` asked are a busy machine's.
    let s = net.wait_status("agent 3 suspected", Duration::from_secs(10), |s| liar_suspected(s, 3));
    assert_suspected_within_5_ticks(&before, &s, 3);
    let suspected_at = tick(&s);
    // Twenty ticks of lies later the honest network still tracks (plain consensus: 10^5 m²).
    // The running mean since tick 1 is still the start-up's here (0.6 m² over the first 36
    // ticks of `cotrack sim` without any liar):
    // the honest agents' last 10 ticks say what the liar does. Measured 2026-12-18: 0.030 to
    // 0.044 m² with the liar (also with a busy loop on a core), 0.015 to 0.031 m² twenty ticks
    // after it stopped lying.
    let s = net.wait_status("twenty ticks of lies", Duration::from_secs(20), |s| tick(s) >= suspected_at + 20);
    let recent = s["recent_msee_pos"].as_f64().expect("a recent MSEE");
    assert!(
        recent < 0.1,
        "the liar got through W-MSR: the honest agents' position MSEE over the last ticks {recent} m²: {s}"
    );
    assert!(ids(&s["suspected"]).iter().all(|a| *a == 3), "only the liar is suspected: {s}");
    let out = net.cotrack(&["attack", "stop", "--byzantine", "3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    net.wait_status("the compromise ends", Duration::from_secs(10), |s| {
        ids(&s["suspected"]).is_empty() && ids(&s["byzantine"]).is_empty()
    });
    let out = net.cotrack(&["down"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_all_gone(&net.pids);
}

/// A realtime network whose agents cannot finish a tick within dt (6001 exchanges in 100 ms, far
/// beyond any router hop) fails at once and says why and what to change, instead of waiting a
/// minute; it leaves no process and no state file behind. "At once" is counted in the run's
/// ticks from tick 1, which the error names: before tick 1 come the start-up rounds, whose
/// time is the machine's, not the check's. The rounds are chosen for a margin both ways: `up`
/// calls a network overloaded when no tick is done within 3 s, and gives the start-up 60 s.
/// With 2000 rounds, once zenoh's spans were no longer built, CI's agents finished a tick in
/// 2.8 s (1.4 ms an exchange) and `up` rightly only warned (2026-12-20); an idle machine took
/// more than 3 s. With 6000 a tick takes about 8.4 s at CI's pace, and `up` failed after 15.4 s
/// and 13.1 s in all, the start-up included (two runs here, idle): a quarter of its deadline.
#[test]
fn an_overloaded_realtime_network_says_so_at_once() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let started = Instant::now();
    let (net, out) = UpNetwork::start(tmp.path(), "scenarios/default.toml", &["--set", "rounds=6000"]);
    let error = stderr(&out);
    eprintln!("after {:.1} s: {error}", started.elapsed().as_secs_f64());
    assert_eq!(out.status.code(), Some(1), "a run that cannot keep up is a failure of the run: {error}");
    for words in [
        "cannot keep up with dt",
        "no agent has finished one",
        "6001 exchanges",
        "--set rounds=N",
        "--set dt=S",
        "--agents-per-process K",
    ] {
        assert!(error.contains(words), "the error does not say {words:?}: {error}");
    }
    // The rule is 3 s of ticks (30); `up` asks every 200 ms plus a status query: 32 and 30 measured.
    let ticks: u32 = error
        .split("has started ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .expect("the error names the ticks started");
    let rule = cotrack_runtime::live::overloaded_after_ticks(0.1);
    assert!(
        (rule..=rule + 10).contains(&ticks),
        "said so after {ticks} ticks of the run (the rule is {rule}): {error}"
    );
    assert!(!net.state.exists(), "no state file of a network that is not up");
    assert_all_gone(&net.pids);
    let logs = std::fs::read_dir(net.dir.join("logs")).expect("logs").count();
    assert!(logs > 0, "the logs the error names are there");
}

/// Slower than dt (L = 100 as 20 processes: about 250 ms a tick against dt = 100 ms here), the
/// agents finish the tick in hand and go on at the newest measurement: `up` says so, and they
/// keep reporting at the pace their consensus allows. How many ticks that is depends on the
/// machine, so each agent's finished ticks are held against what the measured consensus time
/// per tick leaves room for (`dt / consensus time` of the target-sim's ticks). Measured: on
/// 2026-12-17 (4 runs, consensus about 250 ms) every agent finished 23% to 33% of the ticks,
/// 0.58 to 0.66 of that room; on 2026-12-18 on a busier machine (450 to 580 ms a tick) 16% to
/// 23%, 0.89 to 1.18 of it (3 runs).
/// Before, none: each measurement abandoned the tick in progress and `up` failed.
#[test]
fn a_realtime_network_slower_than_dt_warns_and_reports_what_it_finishes() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (net, out) = UpNetwork::start(tmp.path(), "scenarios/default.toml", &["--set", "rounds=100"]);
    let warning = stderr(&out);
    assert!(out.status.success(), "cotrack up failed: {warning}");
    for words in
        ["slower than dt", "against dt = 100 ms", "skipping those between", "--set rounds=N", "--agents-per-process K"]
    {
        assert!(warning.contains(words), "the warning does not say {words:?}: {warning}");
    }
    let pairs = |s: &serde_json::Value, key: &str| -> std::collections::BTreeMap<u64, u64> {
        s[key].as_array().into_iter().flatten().filter_map(|p| Some((p[0].as_u64()?, p[1].as_u64()?))).collect()
    };
    let first = net.status();
    std::thread::sleep(Duration::from_secs(6));
    let last = net.status();
    let started = last["network_tick"].as_u64().expect("tick") - first["network_tick"].as_u64().expect("tick");
    assert!(started >= 40, "the target-sim ticks every dt: {started} ticks in 6 s");
    let consensus_ms = |s: &serde_json::Value| s["consensus_ms"].as_f64().expect("a consensus time");
    let per_tick_ms = (consensus_ms(&first) + consensus_ms(&last)) / 2.0;
    let room = started as f64 * (100.0 / per_tick_ms).min(1.0);
    let (reported0, reported1) = (pairs(&first, "reported"), pairs(&last, "reported"));
    let (skipped0, skipped1) = (pairs(&first, "skipped"), pairs(&last, "skipped"));
    assert_eq!(reported1.len(), 20, "every agent reports: {last}");
    for (agent, latest) in &reported1 {
        let advanced = latest - reported0.get(agent).copied().unwrap_or(0);
        let skipped = skipped1.get(agent).copied().unwrap_or(0) - skipped0.get(agent).copied().unwrap_or(0);
        let finished = advanced - skipped;
        assert!(skipped > 0, "agent {agent} is behind, so it skips: {last}");
        eprintln!(
            "agent {agent}: finished {finished} of {started} ticks, room for {room:.1} at {per_tick_ms:.0} ms a tick"
        );
        assert!(finished as f64 >= 0.4 * room, "agent {agent} finished {finished} of {started} ticks, room for {room:.1} at {per_tick_ms:.0} ms a tick: {last}");
    }
    let out = net.cotrack(&["down"]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// `cotrack up`, a live attack on two agents flagged within 5 ticks, stopped, flags clear,
/// `cotrack down`, no process left; recorded with its wire, which holds what the rows say.
#[test]
fn live_attack_on_a_running_network() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let recorded = tmp.path().join("live.mcap");
    let (net, out) = UpNetwork::start(
        tmp.path(),
        "scenarios/default.toml",
        &["--record", recorded.to_str().expect("utf-8"), "--record-wire"],
    );
    let state = net.state.clone();
    assert!(out.status.success(), "cotrack up failed: {}", stderr(&out));
    // Should a process have exited before the supervisor first listed them, say which: its log.
    let exited = || {
        let listed = std::fs::read_to_string(net.dir.join("processes.json")).unwrap_or_default();
        let logs: Vec<String> = std::fs::read_dir(net.dir.join("logs"))
            .map(|d| d.flatten().map(|e| e.path()).collect::<Vec<_>>())
            .unwrap_or_default()
            .iter()
            .filter_map(|p| {
                let text = std::fs::read_to_string(p).ok()?;
                let name = p.file_name()?.to_string_lossy().into_owned();
                (!listed.contains(name.trim_end_matches(".log")) || text.contains("error"))
                    .then(|| format!("{name}: {}", text.lines().rev().take(5).collect::<Vec<_>>().join(" | ")))
            })
            .collect();
        format!("processes.json: {listed}; logs of the unlisted or failed: {logs:?}")
    };
    assert_eq!(
        net.pids.len(),
        1 + 25,
        "the supervisor; two routers, attacker, target-sim, 20 agents, collector; {}",
        exited()
    );
    // After the warm-up (20 ticks): in the first ticks Algorithm 2's threshold still carries
    // the start-up's error bound; on a busy machine an attack sent at tick 12 was flagged at 21.
    let before =
        net.wait_status("past the warm-up", Duration::from_secs(20), |s| s["tick"].as_u64().is_some_and(|t| t > 20));
    assert_eq!(ids(&before["alive"]).len(), 20);
    assert!(ids(&before["flagged"]).is_empty());
    let out = net.cotrack(&["attack", "start", "--agents", "5,17", "--level", "high"]);
    assert!(out.status.success(), "{}", stderr(&out));
    // The delay in the run's ticks, from the attacker's log and the agents' own reports: the
    // moments `attack start` returned and `cotrack status` asked are a busy machine's (in CI
    // an attack seen at tick 22 of the fastest agent was flagged when it had reached 29).
    let shown =
        net.wait_status("agents 5 and 17 flagged", Duration::from_secs(10), |s| attacked_and_flagged(s, &[5, 17]));
    assert_flagged_within_5_ticks(&shown, &[5, 17], before["tick"].as_u64().expect("tick"));
    let out = net.cotrack(&["attack", "stop"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let s = net.status();
        if ids(&s["flagged"]).is_empty() && ids(&s["attacked"]).is_empty() {
            break;
        }
        assert!(Instant::now() < deadline, "flags did not clear: {s}");
        std::thread::sleep(Duration::from_millis(50));
    }
    // SIGTERM (what `docker stop` and `kill` send) makes an agent leave as on a shutdown: it
    // says so, exits without an error, and the others go on without it.
    let agent_3 = net.pid_of("agent-3");
    let tick_before = net.status()["tick"].as_u64().expect("tick");
    assert!(Command::new("kill").args(["-TERM", &agent_3.to_string()]).status().expect("kill").success());
    let deadline = Instant::now() + Duration::from_secs(5);
    while alive(agent_3) {
        assert!(Instant::now() < deadline, "agent 3 still running 5 s after SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    }
    let log = std::fs::read_to_string(net.dir.join("logs").join("agent-3.log")).expect("agent-3.log");
    assert!(log.contains("SIGTERM: shutting down") && !log.contains("cotrack-agent: error"), "agent 3's log: {log}");
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let s = net.status();
        if !ids(&s["alive"]).contains(&3) && s["tick"].as_u64().expect("tick") >= tick_before + 10 {
            assert_eq!(ids(&s["alive"]).len(), 19, "{s}");
            break;
        }
        assert!(Instant::now() < deadline, "the network did not go on without agent 3: {s}");
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = net.cotrack(&["down"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_all_gone(&net.pids);
    assert!(!state.exists(), "down removes the state file");
    live_recording::assert_live_recording(&recorded, &shown, &[5, 17], Some((3, tick_before as u32)));
    live_recording::assert_live_wire(&recorded, &[5, 17], Some(3));
    // A realtime run is not run again: the replay says so and what to do instead.
    let mut replay = common::cotrack();
    replay.arg("replay").arg(&recorded).arg("--out").arg(tmp.path().join("replay"));
    let replayed = common::run_bounded(replay, Duration::from_secs(30));
    assert_eq!(replayed.status.code(), Some(2), "a realtime recording was run again");
    assert!(stderr(&replayed).contains("cotrack watch"), "{}", stderr(&replayed));
}
