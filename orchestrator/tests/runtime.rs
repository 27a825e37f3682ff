//! The distributed runtime end to end: real processes on loopback, talking over zenoh.
//! Every test bounds its time and stops what it started, by PID, also when it fails.

mod common;
mod status;

use common::{
    alive, all_pids, assert_all_gone, cotrack, ids, pids_in, run_bounded, serial, stderr, KillOnDrop, UpNetwork,
};
use status::{assert_flagged_within_5_ticks, assert_suspected_within_5_ticks, attacked_and_flagged, liar_suspected};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `cotrack run` and `cotrack sim` give the same per-tick estimates, statistics and flags for
/// every agent, bit for bit (byte-identical ticks.csv and summary.json), for the paper's
/// algorithms and the dkf on case 4, and for the detecting ones on case 5 (its attacks).
const ALL: &str = "alg1,alg2,ckf,dkf";
const DETECTING: &str = "alg2,dkf";

#[test]
fn distributed_run_equals_in_process_simulation_case4_and_case5() {
    let _one = serial();
    // Rows: a header, 200 ticks of 20 agents per network, 200 of the CKF.
    for (case, algorithms, rows_expected) in
        [("case4", ALL, 1 + 3 * 200 * 20 + 200), ("case5", DETECTING, 1 + 2 * 200 * 20)]
    {
        let tmp = tempfile::tempdir().expect("tempdir");
        let (run_dir, sim_dir) = (tmp.path().join("run"), tmp.path().join("sim"));
        let scenario = format!("scenarios/{case}.toml");
        let mut run = cotrack();
        run.args([
            "run",
            &scenario,
            "--algorithm",
            algorithms,
            "--out",
            run_dir.to_str().expect("utf-8"),
            "--quiet",
            "--no-plots",
        ]);
        let out = run_bounded(run, Duration::from_secs(240));
        assert!(out.status.success(), "{case}: cotrack run failed: {}", stderr(&out));
        assert_all_gone(&all_pids(&run_dir));
        // Told to stop once the others had left, not killed after waiting out their grace.
        let router_log =
            std::fs::read_to_string(run_dir.join("processes").join("alg2").join("logs").join("router-0.log"))
                .expect("router-0.log");
        assert!(
            router_log.contains("cotrack router: SIGTERM: shutting down"),
            "{case}: the router was not stopped by SIGTERM: {router_log}"
        );
        let mut sim = cotrack();
        sim.args([
            "sim",
            &scenario,
            "--algorithm",
            algorithms,
            "--out",
            sim_dir.to_str().expect("utf-8"),
            "--quiet",
            "--no-plots",
        ]);
        let out = run_bounded(sim, Duration::from_secs(60));
        assert!(out.status.success(), "{}", stderr(&out));
        let (a, b) = (
            std::fs::read(run_dir.join("ticks.csv")).expect("run"),
            std::fs::read(sim_dir.join("ticks.csv")).expect("sim"),
        );
        let rows = a.iter().filter(|c| **c == b'\n').count();
        assert_eq!(rows, rows_expected, "{case}: every agent of {algorithms} reported every tick");
        assert!(a == b, "{case}: the distributed run's ticks.csv differs from the simulator's");
        let (a, b) = (
            std::fs::read(run_dir.join("summary.json")).expect("run"),
            std::fs::read(sim_dir.join("summary.json")).expect("sim"),
        );
        assert!(a == b, "{case}: summary.json differs");
    }
}

/// A compromised agent process runs its strategy itself (random lies drawn per message from
/// the seed; a different lie to each neighbour, on per-link keys) and the honest ones trim with
/// W-MSR: the distributed run still equals the simulator bit for bit, the ground-truth
/// `byzantine` column and the suspicions included.
#[test]
fn a_byzantine_distributed_run_equals_the_simulation() {
    let _one = serial();
    for strategy in ["noise", "equivocate"] {
        byzantine_run_equals_the_simulation(strategy);
    }
}

fn byzantine_run_equals_the_simulation(strategy: &str) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (run_dir, sim_dir) = (tmp.path().join("run"), tmp.path().join("sim"));
    let strategy = format!("byzantine.strategy={strategy}");
    let sets = ["--set", "ticks=40", "--set", &strategy, "--algorithm", "alg2,dkf"];
    let mut run = cotrack();
    run.args(["run", "scenarios/byzantine.toml", "--out", run_dir.to_str().expect("utf-8"), "--quiet", "--no-plots"])
        .args(sets);
    let out = run_bounded(run, Duration::from_secs(240));
    assert!(out.status.success(), "cotrack run failed: {}", stderr(&out));
    assert_all_gone(&all_pids(&run_dir));
    let mut sim = cotrack();
    sim.args(["sim", "scenarios/byzantine.toml", "--out", sim_dir.to_str().expect("utf-8"), "--quiet", "--no-plots"])
        .args(sets);
    let out = run_bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    let (a, b) = (
        std::fs::read(run_dir.join("ticks.csv")).expect("run"),
        std::fs::read(sim_dir.join("ticks.csv")).expect("sim"),
    );
    let text = String::from_utf8_lossy(&a);
    let lying = text.lines().skip(1).filter(|l| l.split(',').nth(16) == Some("1")).count();
    let suspecting = text.lines().skip(1).filter(|l| l.split(',').nth(17).is_some_and(|s| !s.is_empty())).count();
    assert!(suspecting > 0, "no honest agent suspected anyone");
    // One liar of 20 in each of the four networks (alg2, alg2-wmsr, dkf, dkf-wmsr), every tick.
    assert_eq!(lying, 4 * 40, "the byzantine column marks the liar's rows");
    assert!(a == b, "the byzantine distributed run's ticks.csv differs from the simulator's");
    let (a, b) = (
        std::fs::read(run_dir.join("summary.json")).expect("run"),
        std::fs::read(sim_dir.join("summary.json")).expect("sim"),
    );
    assert!(a == b, "summary.json differs");
}

/// The same `[faults]` seed loses and delays the same messages in the agents' receive path as
/// in the simulator's network, and deadlines close the same stages: byte-identical results,
/// the fault counts included. (A short slot keeps the test short: 10% loss closes most stages
/// by their deadline.)
#[test]
fn a_lossy_distributed_run_equals_the_lossy_simulation() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (run_dir, sim_dir) = (tmp.path().join("run"), tmp.path().join("sim"));
    let keys = [
        "agents=8",
        "rounds=5",
        "ticks=8",
        "attack.onset=4",
        "faults.loss=0.1",
        "faults.delay=0.1",
        "faults.delay_ms=40",
    ];
    let sets: Vec<&str> = keys.iter().flat_map(|k| ["--set", *k]).collect();
    let mut run = cotrack();
    run.args([
        "run",
        "scenarios/case4.toml",
        "--round-timeout-ms",
        "250",
        "--out",
        run_dir.to_str().expect("utf-8"),
        "--quiet",
        "--no-plots",
    ])
    .args(&sets);
    let out = run_bounded(run, Duration::from_secs(180));
    assert!(out.status.success(), "cotrack run failed: {}", stderr(&out));
    assert_all_gone(&all_pids(&run_dir));
    let mut sim = cotrack();
    sim.args(["sim", "scenarios/case4.toml", "--out", sim_dir.to_str().expect("utf-8"), "--quiet", "--no-plots"])
        .args(&sets);
    let out = run_bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    let summary = cotrack_experiment::summary::read(&sim_dir).expect("summary");
    let faults = summary.run("alg2").expect("alg2").faults.clone().expect("fault counts");
    for count in [&faults.lost, &faults.delayed, &faults.stages_closed_by_deadline] {
        assert!(count.as_ref().is_some_and(|c| c.mean > 0.0), "the faults did nothing: {faults:?}");
    }
    let (a, b) = (
        std::fs::read(run_dir.join("ticks.csv")).expect("run"),
        std::fs::read(sim_dir.join("ticks.csv")).expect("sim"),
    );
    assert!(a == b, "the lossy distributed run's ticks.csv differs from the simulator's");
    let (a, b) = (
        std::fs::read(run_dir.join("summary.json")).expect("run"),
        std::fs::read(sim_dir.join("summary.json")).expect("sim"),
    );
    assert!(a == b, "summary.json (with the fault counts) differs");
}

/// Outages (`[faults] outages`) in the agents' receive path as in the simulator's network:
/// the silenced agents come back through the same gap path, their neighbours do not wait for
/// them (no stage closed by a deadline, so no slot waited per silent tick), the gaps are
/// recorded with their cause, and an outage that lasts to the last tick leaves no agent "dead".
#[test]
fn a_distributed_run_with_outages_equals_the_simulation() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (run_dir, sim_dir) = (tmp.path().join("run"), tmp.path().join("sim"));
    let outages = "faults.outages=[{ ticks = [10, 14] }, { ticks = [20, 24], agents = [2, 5] }, { ticks = [28, 30], agents = [1] }]";
    let keys = ["agents=8", "rounds=5", "ticks=30", "attack.onset=4", outages];
    let sets: Vec<&str> = keys.iter().flat_map(|k| ["--set", *k]).collect();
    let mut run = cotrack();
    run.args([
        "run",
        "scenarios/case4.toml",
        "--algorithm",
        "alg2,dkf",
        "--out",
        run_dir.to_str().expect("utf-8"),
        "--quiet",
        "--no-plots",
    ])
    .args(&sets);
    let out = run_bounded(run, Duration::from_secs(180));
    assert!(out.status.success(), "cotrack run failed: {}", stderr(&out));
    assert_all_gone(&all_pids(&run_dir));
    let mut sim = cotrack();
    sim.args([
        "sim",
        "scenarios/case4.toml",
        "--algorithm",
        "alg2,dkf",
        "--out",
        sim_dir.to_str().expect("utf-8"),
        "--quiet",
        "--no-plots",
    ])
    .args(&sets);
    let out = run_bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    let (a, b) = (
        std::fs::read(run_dir.join("ticks.csv")).expect("run"),
        std::fs::read(sim_dir.join("ticks.csv")).expect("sim"),
    );
    let text = String::from_utf8_lossy(&a);
    // Per network: ticks 10-14 of 8 agents, 20-24 of two, 28-30 of one.
    let gap_rows = text.lines().filter(|l| l.ends_with(",outage")).count();
    assert_eq!(gap_rows, 2 * (5 * 8 + 5 * 2 + 3), "every silent tick is a row of its own");
    assert!(a == b, "the distributed run's ticks.csv with outages differs from the simulator's");
    let (a, b) = (
        std::fs::read(run_dir.join("summary.json")).expect("run"),
        std::fs::read(sim_dir.join("summary.json")).expect("sim"),
    );
    assert!(a == b, "summary.json with outages differs");
    let summary = cotrack_experiment::summary::read(&run_dir).expect("summary");
    let alg2 = summary.run("alg2").expect("alg2");
    assert_eq!(
        alg2.faults.as_ref().and_then(|f| f.stages_closed_by_deadline.as_ref()).map(|s| s.max),
        Some(0.0),
        "a stage waited for its deadline"
    );
    assert!(alg2.dead_agents.is_none(), "agent 1, silent to the end, is not dead: {:?}", alg2.dead_agents);
    let gaps = &alg2.gaps.as_ref().expect("gaps")[0];
    assert_eq!(gaps.len(), 8 + 2 + 1, "{gaps:?}");
}

/// How far the others' MSEE after a `kill -9` may be from the simulator's with the agent
/// silent: measured 0.9975, 0.9990 and 1.0005 in three runs (2026-12-13), the difference being
/// the messages 7 did or did not send in the tick it died in.
const RATIO_TOLERANCE: f64 = 0.01;

/// `kill -9` of one agent mid-run: the others go on, their MSEE stays bounded, the results
/// name the dead agent, and nothing is left running.
#[test]
fn a_killed_agent_does_not_stop_the_run() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let out_dir = tmp.path().join("out");
    let mut command = cotrack();
    command
        .args([
            "run",
            "scenarios/case4.toml",
            "--set",
            "ticks=200",
            "--out",
            out_dir.to_str().expect("utf-8"),
            "--quiet",
            "--no-plots",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let child: Child = command.spawn().expect("spawns");
    let mut guard = KillOnDrop(vec![child.id()]);
    let processes = out_dir.join("processes").join("alg1").join("processes.json");
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline && pids_in(&processes).len() < 23 {
        std::thread::sleep(Duration::from_millis(50));
    }
    let pids = pids_in(&processes);
    guard.0.extend(pids.iter().map(|(_, p)| *p));
    let victim = pids.iter().find(|(n, _)| n == "agent-7").map(|(_, p)| *p).expect("agent 7 was started");
    // Well into the run (start-up takes about a second; 200 ticks several).
    std::thread::sleep(Duration::from_secs(3));
    assert!(alive(victim), "agent 7 should still be running");
    let status = Command::new("kill").args(["-9", &victim.to_string()]).status().expect("kill");
    assert!(status.success());
    let deadline = Instant::now() + Duration::from_secs(300);
    let mut child = child;
    while Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(matches!(child.try_wait(), Ok(Some(_))), "cotrack run did not finish after the kill");
    let output = child.wait_with_output().expect("output");
    assert!(output.status.success(), "cotrack run failed after the kill: {}", stderr(&output));
    guard.0.extend(all_pids(&out_dir));
    assert_all_gone(&guard.0.clone());
    let summary = cotrack_experiment::summary::read(&out_dir).expect("summary");
    let dead = summary.run("alg1").expect("alg1").dead_agents.clone().unwrap_or_default();
    let entry = dead
        .first()
        .and_then(|d| d.iter().find(|e| e.agent == 7))
        .unwrap_or_else(|| panic!("agent 7 not recorded dead: {dead:?}"));
    let last = u64::from(entry.last_tick);
    assert!(last > 0 && last < 200, "agent 7 died mid-run, not at tick {last}");
    // The others reported every tick.
    let csv = std::fs::read_to_string(out_dir.join("ticks.csv")).expect("csv");
    let alg1_rows = csv.lines().filter(|l| l.starts_with("alg1,")).count() as u64;
    assert_eq!(alg1_rows, 19 * 200 + last);
    // Against the simulator with agent 7 silent from the tick after its last report: the same
    // messages but those of 7 in the tick it died in (sent or not, depending on when the
    // signal came), so the others' estimates are equal up to that tick and close after it.
    let sim_dir = tmp.path().join("sim");
    let silent = format!("faults.silent=[{{agent = 7, ticks = [{}, 200]}}]", last + 1);
    let mut sim = cotrack();
    sim.args([
        "sim",
        "scenarios/case4.toml",
        "--algorithm",
        "alg1",
        "--set",
        "ticks=200",
        "--set",
        &silent,
        "--out",
        sim_dir.to_str().expect("utf-8"),
        "--quiet",
        "--no-plots",
    ]);
    let out = run_bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    let sim_csv = std::fs::read_to_string(sim_dir.join("ticks.csv")).expect("sim csv");
    let others = |text: &str, upto: u64| -> Vec<String> {
        text.lines()
            .filter(|l| {
                l.starts_with("alg1,")
                    && l.split(',').nth(3) != Some("7")
                    && l.split(',').nth(2).and_then(|t| t.parse::<u64>().ok()).is_some_and(|t| t <= upto)
            })
            .map(String::from)
            .collect()
    };
    assert_eq!(others(&csv, last), others(&sim_csv, last), "the others' rows up to tick {last}, bit for bit");
    let msee_others = |text: &str| {
        let errors: Vec<f64> = others(text, 200).iter().filter_map(|l| l.split(',').nth(10)?.parse().ok()).collect();
        errors.iter().sum::<f64>() / errors.len() as f64
    };
    let (run_msee, sim_msee) = (msee_others(&csv), msee_others(&sim_csv));
    eprintln!(
        "the others' position MSEE: run {run_msee:.6} m², simulator with 7 silent {sim_msee:.6} m², ratio {:.4}",
        run_msee / sim_msee
    );
    assert!(
        (run_msee / sim_msee - 1.0).abs() < RATIO_TOLERANCE,
        "the others' MSEE {run_msee} m², the simulator's {sim_msee} m²"
    );
}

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
/// `cotrack down`, no process left.
#[test]
fn live_attack_on_a_running_network() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (net, out) = UpNetwork::start(tmp.path(), "scenarios/default.toml", &[]);
    let state = net.state.clone();
    assert!(out.status.success(), "cotrack up failed: {}", stderr(&out));
    assert_eq!(net.pids.len(), 1 + 25, "the supervisor; two routers, attacker, target-sim, 20 agents, collector");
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
    let s = net.wait_status("agents 5 and 17 flagged", Duration::from_secs(10), |s| attacked_and_flagged(s, &[5, 17]));
    assert_flagged_within_5_ticks(&s, &[5, 17], before["tick"].as_u64().expect("tick"));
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
}

/// An agent killed mid-run and started again joins the run under way: its neighbours use it
/// again and it reports to the end.
#[test]
fn a_restarted_agent_rejoins_the_run() {
    let _one = serial();
    let tmp = tempfile::tempdir().expect("tempdir");
    let out_dir = tmp.path().join("out");
    let mut command = cotrack();
    command
        .args([
            "run",
            "scenarios/case4.toml",
            "--set",
            "ticks=300",
            "--out",
            out_dir.to_str().expect("utf-8"),
            "--quiet",
            "--no-plots",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child: Child = command.spawn().expect("spawns");
    let mut guard = KillOnDrop(vec![child.id()]);
    let net_dir = out_dir.join("processes").join("alg1");
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline && pids_in(&net_dir.join("processes.json")).len() < 23 {
        std::thread::sleep(Duration::from_millis(50));
    }
    let pids = pids_in(&net_dir.join("processes.json"));
    guard.0.extend(pids.iter().map(|(_, p)| *p));
    let victim = pids.iter().find(|(n, _)| n == "agent-7").map(|(_, p)| *p).expect("agent 7 was started");
    std::thread::sleep(Duration::from_secs(3));
    assert!(Command::new("kill").args(["-9", &victim.to_string()]).status().expect("kill").success());
    std::thread::sleep(Duration::from_secs(1));
    let endpoint = std::fs::read_to_string(net_dir.join("endpoint")).expect("endpoint");
    let agent_bin = Path::new(env!("CARGO_BIN_EXE_cotrack")).with_file_name("cotrack-agent");
    let log = std::fs::File::create(tmp.path().join("agent-7-again.log")).expect("log");
    let again = Command::new(agent_bin)
        .args([
            "--id",
            "7",
            "--deployment",
            net_dir.join("deployment.json").to_str().expect("utf-8"),
            "--connect",
            &endpoint,
        ])
        // Its own credential: the run is locked down.
        .args(["--credentials", net_dir.join("secrets").join("agent-7.json").to_str().expect("utf-8")])
        .stdout(log.try_clone().expect("log"))
        .stderr(log)
        .spawn()
        .expect("restarts agent 7");
    guard.0.push(again.id());
    let deadline = Instant::now() + Duration::from_secs(300);
    while Instant::now() < deadline && matches!(child.try_wait(), Ok(None)) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(matches!(child.try_wait(), Ok(Some(_))), "cotrack run did not finish");
    let output = child.wait_with_output().expect("output");
    assert!(output.status.success(), "cotrack run failed: {}", stderr(&output));
    guard.0.extend(all_pids(&out_dir));
    assert_all_gone(&guard.0.clone());
    let csv = std::fs::read_to_string(out_dir.join("ticks.csv")).expect("csv");
    // (tick, the gap's cause or "") of agent 7's rows.
    let rows_of_7: Vec<(u64, String)> = csv
        .lines()
        .filter(|l| l.starts_with("alg1,"))
        .filter_map(|l| {
            let cols: Vec<&str> = l.split(',').collect();
            (cols[3] == "7").then(|| Some((cols[2].parse().ok()?, cols[19].to_string()))).flatten()
        })
        .collect();
    let ticks_of_7: Vec<u64> = rows_of_7.iter().filter(|(_, gap)| gap.is_empty()).map(|(t, _)| *t).collect();
    let gap = ticks_of_7
        .windows(2)
        .find(|w| w[1] > w[0] + 1)
        .map(|w| (w[0], w[1]))
        .expect("agent 7 missed some ticks while it was down");
    eprintln!("agent 7: last report before the kill at tick {}, first after the restart at tick {}", gap.0, gap.1);
    // Nothing silently missing: each tick it went without is a row saying why.
    let missing: Vec<u64> = rows_of_7.iter().filter(|(_, cause)| cause == "rejoined").map(|(t, _)| *t).collect();
    assert_eq!(missing, (gap.0 + 1..gap.1).collect::<Vec<_>>(), "agent 7's gap rows");
    assert_eq!(ticks_of_7.last(), Some(&300), "agent 7 reported to the end after rejoining");
    assert!(gap.1 - gap.0 < 100, "agent 7 was out from tick {} to {}", gap.0, gap.1);
    let others = csv
        .lines()
        .filter(|l| l.starts_with("alg1,") && l.split(',').nth(3) != Some("7") && !l.ends_with(",rejoined"))
        .count();
    assert_eq!(others, 19 * 300, "the other agents reported every tick");
    // The others against the simulator with agent 7 silent while it was away. Not bit for bit:
    // the simulator's 7 goes on estimating while silent, the restarted one starts from its
    // neighbours' mean; so the others' MSEE is compared, and 7's own error after its return
    // with theirs.
    let sim_dir = tmp.path().join("sim");
    let silent = format!("faults.silent=[{{agent = 7, ticks = [{}, {}]}}]", gap.0 + 1, gap.1 - 1);
    let mut sim = cotrack();
    sim.args([
        "sim",
        "scenarios/case4.toml",
        "--algorithm",
        "alg1",
        "--set",
        "ticks=300",
        "--set",
        &silent,
        "--out",
        sim_dir.to_str().expect("utf-8"),
        "--quiet",
        "--no-plots",
    ]);
    let out = run_bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    let sim_csv = std::fs::read_to_string(sim_dir.join("ticks.csv")).expect("sim csv");
    let mean_error = |text: &str, keep: &dyn Fn(u64, &str) -> bool| {
        let errors: Vec<f64> = text
            .lines()
            .filter(|l| l.starts_with("alg1,"))
            .filter_map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                keep(c[2].parse().ok()?, c[3]).then(|| c[10].parse().ok()).flatten()
            })
            .collect();
        errors.iter().sum::<f64>() / errors.len().max(1) as f64
    };
    let others_all = |_: u64, agent: &str| agent != "7";
    let (run_msee, sim_msee) = (mean_error(&csv, &others_all), mean_error(&sim_csv, &others_all));
    let after = gap.1 + 5;
    let own = mean_error(&csv, &|t, agent| agent == "7" && t >= after && t < after + 50);
    let others_after = mean_error(&csv, &|t, agent| agent != "7" && t >= after && t < after + 50);
    eprintln!("the others' MSEE: run {run_msee:.5}, simulator with 7 silent {sim_msee:.5} (ratio {:.4}); agent 7 after its return {own:.4} m², the others {others_after:.4}", run_msee / sim_msee);
    assert!(
        (run_msee / sim_msee - 1.0).abs() < REJOIN_TOLERANCE,
        "the others' MSEE {run_msee} m², the simulator's {sim_msee} m²"
    );
    assert!(own <= 1.5 * others_after, "agent 7 after its return: {own} m² against the others' {others_after} m²");
}

/// How far the others' MSEE around a restart may be from the simulator's with the agent silent
/// while it was away: measured 0.9996 and 0.9994 in two runs (2026-12-13; agent 7 after its
/// return 0.0726 against the others' 0.0732 m², and 0.0807 against 0.0813).
const REJOIN_TOLERANCE: f64 = 0.01;
