//! The distributed runtime end to end: real processes on loopback, talking over zenoh, in
//! lockstep runs equal to the simulator, and with agents killed and restarted (the live
//! networks are in `live.rs`).
//! Every test bounds its time and stops what it started, by PID, also when it fails.

mod common;
mod recording;
mod status;

use common::{alive, all_pids, assert_all_gone, cotrack, pids_in, run_bounded, serial, stderr, KillOnDrop};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `cotrack run` and `cotrack sim` give the same per-tick estimates, statistics and flags for
/// every agent, bit for bit (byte-identical ticks.csv and summary.json), for the paper's
/// algorithms and the dkf on case 4, and for the detecting ones on case 5 (its attacks). The
/// case 4 run is recorded with its wire, and its recording read back and replayed, its wire
/// held against the protocol ([`recording`]); recording the wire leaves every result as it was.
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
        let recording = tmp.path().join("run.mcap");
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
        if case == "case4" {
            run.arg("--record").arg(&recording).arg("--record-wire");
        }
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
        let sim_recording = tmp.path().join("sim.mcap");
        if case == "case4" {
            sim.arg("--record").arg(&sim_recording);
        }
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
        if case == "case4" {
            recording::assert_recording_replays(&run_dir, &recording);
            recording::wire::assert_wire_is_the_protocols(&recording, &run_dir);
            recording::assert_same_covariances(&recording, &sim_recording, "dkf");
        }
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
    #[allow(clippy::zombie_processes, reason = "killed by its PID on drop, reaped when the test ends")]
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
