//! The compose deployment end to end: one container per process on a docker network of the
//! test's own, built offline from a local base image (deploy/base-image.sh builds it the first
//! time and leaves it as a cache). The tests share one image of the workspace's binaries, removed
//! when the test binary has exited; each names every container and network it makes after
//! cotrack, and removes them all when it ends, also when it fails. Needs a Docker engine and a compose tool, hence `#[ignore]`:
//! the README's test command (`.ci/run`) runs them with `--include-ignored`.

mod deployed;
mod heal;
#[path = "recording/live.rs"]
mod live_recording;
mod status;

use deployed::{
    alg2_of, assert_default_equals_sim, assert_same_rows, bounded, cotrack, docker, docker_within, free_port, ids,
    read_json, simulated, text, tick, try_session, Deployed, KillOnDrop, ONE_AT_A_TIME,
};
use serde_json::Value;
use status::{assert_flagged_within_5_ticks, assert_suspected_within_5_ticks, attacked_and_flagged, liar_suspected};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Compose up of case 4 for 8 agents in lockstep gives, bit for bit, what `cotrack sim` gives
/// on the same inputs, and the two attacked agents are flagged.
#[test]
#[ignore = "needs a Docker engine and the base image (deploy/base-image.sh): cargo test -- --include-ignored"]
fn compose_lockstep_run_equals_the_simulator_and_flags_both_victims() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let started = Instant::now();
    let deployed = Deployed::written("lockstep", &[]);
    // Containers start in any order: here every agent is up and done with its start-up before
    // the target-sim exists (the other tests start everything at once).
    let mut first: Vec<String> =
        ["router-0", "router-1", "attacker", "collector"].iter().map(|s| s.to_string()).collect();
    first.extend((0..8).map(|i| format!("agent-{i}")));
    deployed.start(&first);
    deployed.wait_status("all 8 agents present before the target-sim", Duration::from_secs(60), |s| {
        ids(&s["alive"]).len() == 8
    });
    std::thread::sleep(Duration::from_secs(2));
    deployed.start(&["target-sim".to_string()]);
    let results = deployed.results(Duration::from_secs(300));
    eprintln!("compose lockstep run: {:.1} s from image build to results", started.elapsed().as_secs_f64());
    // Every process but the routers exited by itself, successfully.
    let mut services = vec!["target-sim".to_string(), "attacker".into(), "collector".into()];
    services.extend((0..8).map(|i| format!("agent-{i}")));
    for service in &services {
        let id = deployed.container(service);
        let out = docker_within(&["wait", &id], Duration::from_secs(30));
        assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "0", "{service} exit status: {}", text(&out));
    }
    let (sim_rows, sim_summary) = simulated(&deployed.tmp.path().join("sim"));
    assert_same_rows(&results, &sim_rows);
    let ours = alg2_of(&results);
    assert_eq!(ours, sim_summary, "summary of alg2");
    let attacked = &ours.attacked_agents[0];
    assert_eq!(attacked.len(), 2, "case 4 attacks two agents");
    assert_eq!(ours.flagged_agents.as_ref().map(|f| &f[0]), Some(attacked), "exactly the attacked agents are flagged");
    let runtime = read_json(&results.join("runtime.json"));
    assert_eq!(runtime["alg2"]["dropped_messages"], 0);
    assert!(results.join("msee.png").is_file(), "the collector draws the figures");
}

/// `docker kill` of one agent container and `docker network disconnect` of another for 20
/// ticks: the others go on, each comes back and reports within 5 ticks, the error stays bounded.
#[test]
#[ignore = "needs a Docker engine and the base image (deploy/base-image.sh): cargo test -- --include-ignored"]
fn compose_agents_killed_or_cut_off_rejoin_within_five_ticks() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let deployed = Deployed::up("faults", &["--set", "ticks=1400"]);
    let long = Duration::from_secs(90);
    deployed.wait_status("the run reaches tick 100", long, |s| tick(s) >= 100);

    // docker kill: the container stays down (a kill is a manual stop) until started again.
    let out = deployed.compose(&["kill", "agent-3"]);
    assert!(out.status.success(), "{}", text(&out));
    let gone = deployed.wait_status("agent 3 is seen gone", long, |s| !ids(&s["alive"]).contains(&3));
    let down_from = tick(&gone);
    let on = deployed.wait_status("the others go on without agent 3", long, |s| tick(s) >= down_from + 30);
    assert!(!ids(&on["alive"]).contains(&3), "agent 3 came back by itself: {on}");
    let out = deployed.compose(&["start", "agent-3"]);
    assert!(out.status.success(), "{}", text(&out));
    let back = deployed.wait_status("agent 3 reports again", long, |s| {
        s["rejoins"].as_array().is_some_and(|r| r.iter().any(|j| j["agent"] == 3 && j["reported_at"].is_u64()))
    });
    eprintln!("agent 3 killed: rejoins {}", back["rejoins"]);

    // docker network disconnect: cut off until the run has gone 20 ticks without it.
    let container = deployed.container("agent-6");
    let cut_at = tick(&deployed.status().expect("status"));
    let out = docker(&["network", "disconnect", &deployed.network(), &container]);
    assert!(out.status.success(), "{}", text(&out));
    let cut = deployed.wait_status("agent 6 is seen gone", long, |s| !ids(&s["alive"]).contains(&6));
    let gone_at = tick(&cut);
    let on = deployed.wait_status("the others go on for 20 ticks without agent 6", long, |s| tick(s) >= gone_at + 20);
    eprintln!("agent 6 cut off at tick {cut_at}, seen gone at {gone_at}, reconnected at {}", tick(&on));
    let out = docker(&["network", "connect", &deployed.network(), &container]);
    assert!(out.status.success(), "{}", text(&out));
    let back = deployed.wait_status("agent 6 reports again", long, |s| {
        s["rejoins"].as_array().is_some_and(|r| r.iter().any(|j| j["agent"] == 6 && j["reported_at"].is_u64()))
    });
    eprintln!("agent 6 cut off: rejoins {}", back["rejoins"]);

    let results = deployed.results(Duration::from_secs(300));
    let runtime = read_json(&results.join("runtime.json"));
    let rejoins = runtime["alg2"]["rejoins"].as_array().cloned().unwrap_or_default();
    for agent in [3, 6] {
        let r = rejoins
            .iter()
            .find(|r| r["agent"] == agent)
            .unwrap_or_else(|| panic!("no rejoin of agent {agent}: {rejoins:?}"));
        let (back_at, reported_at) =
            (r["back_at"].as_u64().expect("back_at"), r["reported_at"].as_u64().expect("reported_at"));
        assert!(reported_at <= back_at + 5, "agent {agent} back at tick {back_at}, reported at {reported_at}");
    }
    assert_eq!(runtime["alg2"]["dead_agents"], serde_json::json!([]), "both came back");

    // Bounded error: the run's MSEE against the simulator's on the same inputs without faults,
    // and each returning agent against the others over the 50 ticks after its return.
    let msee = alg2_of(&results).msee_pos.expect("msee").mean;
    let sim_dir = deployed.tmp.path().join("sim");
    let out = bounded(
        cotrack(&[
            "sim",
            "scenarios/case4.toml",
            "--set",
            "agents=8",
            "--set",
            "ticks=1400",
            "--out",
            sim_dir.to_str().expect("utf-8"),
            "--quiet",
            "--no-plots",
        ]),
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", text(&out));
    let clean = alg2_of(&sim_dir).msee_pos.expect("msee").mean;
    eprintln!("position MSEE with the faults {msee:.4} m², without (cotrack sim) {clean:.4} m²");
    // Measured 2026-12-13: 0.5199 against 0.5121 m² (1.015).
    assert!(msee.is_finite() && msee <= 1.25 * clean, "MSEE {msee} m² with the faults, {clean} m² without");
    let csv = std::fs::read_to_string(results.join("ticks.csv")).expect("ticks.csv");
    let rows: Vec<(u64, u64, f64)> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<&str>>())
        // A gap row (its cause in the last column) has no estimate and so no error.
        .filter(|c| c[19].is_empty())
        .map(|c| (c[2].parse().expect("tick"), c[3].parse().expect("agent"), c[10].parse().expect("err_pos")))
        .collect();
    assert!(rows.iter().all(|r| r.2.is_finite()), "every reported error is finite");
    // Nothing silently missing: each agent has a row for every tick, a report or a gap that
    // says why; the two that were away have gap rows.
    for agent in 0..8u64 {
        let cols = |l: &&str| l.split(',').map(String::from).collect::<Vec<String>>();
        let of_agent: Vec<Vec<String>> =
            csv.lines().skip(1).map(|l| cols(&l)).filter(|c| c[3] == agent.to_string()).collect();
        let ticks: Vec<u64> = of_agent.iter().map(|c| c[2].parse().expect("tick")).collect();
        assert_eq!(ticks, (1..=1400).collect::<Vec<u64>>(), "agent {agent}: one row per tick");
        let gaps = of_agent.iter().filter(|c| !c[19].is_empty()).count();
        eprintln!("agent {agent}: {gaps} gap rows");
        if agent == 3 || agent == 6 {
            assert!(gaps > 0, "agent {agent} was away, and no gap row says so");
        }
    }
    for r in &rejoins {
        let (agent, from) = (r["agent"].as_u64().expect("agent"), r["reported_at"].as_u64().expect("tick") + 5);
        let window = |mine: bool| {
            let v: Vec<f64> =
                rows.iter().filter(|x| x.0 >= from && x.0 < from + 50 && (x.1 == agent) == mine).map(|x| x.2).collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        let (own, others) = (window(true), window(false));
        eprintln!("agent {agent} after its return: squared position error {own:.4} m², the others {others:.4} m²");
        // Measured 2026-12-13: 0.1187 against 0.1161 m² (agent 3), 0.1029 against 0.1100 (6).
        assert!(own <= 1.5 * others, "agent {agent} after rejoining: {own} m² against the others' {others} m²");
    }
}

/// A deployment over several hosts, emulated on this one, with mutual TLS: the compose project
/// runs the two routers, the world and agents 0..5; agent 6 runs on the host and connects to
/// router 0 by address; agent 7 connects to a third router on the host, which connects to router
/// 0 with the run's router credential. The results are still those of `cotrack sim`.
#[test]
#[ignore = "needs a Docker engine and the base image (deploy/base-image.sh): cargo test -- --include-ignored"]
fn agents_outside_compose_and_behind_a_second_router_join_the_same_run() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let deployed = Deployed::written("hosts", &["--tls"]);
    let mut services: Vec<String> =
        ["router-0", "router-1", "target-sim", "attacker", "collector"].iter().map(|s| s.to_string()).collect();
    services.extend((0..6).map(|i| format!("agent-{i}")));
    deployed.start(&services);
    let bin = |name: &str| Path::new(env!("CARGO_BIN_EXE_cotrack")).with_file_name(name);
    let file = |name: &str| deployed.dir.join(name).to_str().expect("utf-8").to_string();
    let first = deployed.endpoint();
    let second = format!("tls/127.0.0.1:{}", free_port());
    let log = |name: &str| std::fs::File::create(deployed.tmp.path().join(name)).expect("log");
    let spawn = |program: PathBuf, args: Vec<String>, name: &str| {
        let l = log(name);
        Command::new(program).args(args).stdout(l.try_clone().expect("log")).stderr(l).spawn().expect("spawns")
    };
    let mut host = KillOnDrop(Vec::new());
    // The second router authenticates to the first as the run's router, and enforces the same
    // access control on its own clients.
    let router_credential = deployed.credential("router-0").to_str().expect("utf-8").to_string();
    let router_args = vec![
        "router".into(),
        "--config".into(),
        file("router.json5"),
        "--listen".into(),
        second.clone(),
        "--connect".into(),
        first.clone(),
        "--credentials".into(),
        router_credential,
    ];
    host.0.push(spawn(bin("cotrack"), router_args, "router-2.log"));
    for (id, endpoint) in [(6, &first), (7, &second)] {
        let credential = deployed.credential(&format!("agent-{id}")).to_str().expect("utf-8").to_string();
        let args = vec![
            "--deployment".into(),
            file("deployment.json"),
            "--id".into(),
            id.to_string(),
            "--config".into(),
            file("zenoh.json5"),
            "--connect".into(),
            endpoint.clone(),
            "--credentials".into(),
            credential,
        ];
        host.0.push(spawn(bin("cotrack-agent"), args, &format!("agent-{id}.log")));
    }
    let results = deployed.results(Duration::from_secs(300));
    let (sim_rows, sim_summary) = simulated(&deployed.tmp.path().join("sim"));
    assert_same_rows(&results, &sim_rows);
    assert_eq!(alg2_of(&results), sim_summary);
    // The host agents finished the run and exited by themselves.
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline && host.0[1..].iter_mut().any(|c| matches!(c.try_wait(), Ok(None))) {
        std::thread::sleep(Duration::from_millis(100));
    }
    for child in &mut host.0[1..] {
        assert!(child.try_wait().ok().flatten().is_some_and(|s| s.success()), "a host agent did not finish cleanly");
    }
}

/// A realtime compose deployment driven live: `cotrack status` and `cotrack attack` from the
/// host (through the state file `deploy up` writes), and from inside the network with the
/// `cli` service; outsiders refused at the published port; each container holding its own
/// credential and nobody else's; no password in any file or log; `cotrack deploy down`
/// removes it all.
#[test]
#[ignore = "needs a Docker engine and the base image (deploy/base-image.sh): cargo test -- --include-ignored"]
fn live_attack_on_a_realtime_compose_deployment_from_the_host_and_from_inside() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let deployed = Deployed::written(
        "live",
        &["--mode", "realtime", "--set", "attack.victims=0", "--set", "resilient_f=1", "--record", "--record-wire"],
    );
    deployed.start(&[]);
    let state = deployed.dir.join("state.json");
    let host = |args: &[&str]| {
        let mut c = cotrack(args);
        c.env("COTRACK_STATE", &state);
        let out = bounded(c, Duration::from_secs(30));
        assert!(out.status.success(), "cotrack {args:?}: {}", text(&out));
        out
    };
    let long = Duration::from_secs(60);
    let s =
        deployed.wait_status("every agent present and ticking", long, |s| ids(&s["alive"]).len() == 8 && tick(s) >= 20);
    assert_eq!(s["mode"], "realtime");
    assert!(ids(&s["flagged"]).is_empty(), "no attack, no flag: {s}");

    // Outsiders at the published port: no session without the right password.
    let wrong = deployed.tmp.path().join("wrong.json");
    cotrack_net::credentials::Credential { user: "cli".into(), password: "0".repeat(64), tls: None, dictionary: None }
        .save(&wrong)
        .expect("save");
    assert!(
        try_session(&deployed.endpoint(), None).is_err(),
        "a client without credentials opened a session with the compose router"
    );
    assert!(
        try_session(&deployed.endpoint(), Some(&wrong)).is_err(),
        "a wrong password opened a session with the compose router"
    );
    assert_eq!(try_session(&deployed.endpoint(), Some(&deployed.credential("cli"))), Ok(()));

    // Inside each container: its own credential only, 0600 and its user's.
    for service in ["agent-3", "router-1", "collector"] {
        let out = deployed.compose(&[
            "exec",
            "-T",
            service,
            "sh",
            "-c",
            "id -u; stat -c '%a %u' /run/secrets/cotrack.json; ls /run/secrets",
        ]);
        assert!(out.status.success(), "exec {service}: {}", text(&out));
        let lines: Vec<String> = String::from_utf8_lossy(&out.stdout).lines().map(String::from).collect();
        assert_eq!(
            lines[1],
            format!("600 {}", lines[0]),
            "{service}: the credential is 0600 and its user's: {lines:?}"
        );
        let files: Vec<&str> = lines[2..].iter().map(String::as_str).collect();
        // The collector of a deployment that records its wire reads it as the run's recorder.
        let expected: &[&str] = match service {
            "router-1" => &["cotrack.json", "router.dict"],
            "collector" => &["cotrack-recorder.json", "cotrack.json"],
            _ => &["cotrack.json"],
        };
        assert_eq!(files, expected, "{service} holds only its own credentials");
    }
    // An agent's credential cannot start an attack: the router drops its command.
    let out = deployed.compose(&["exec", "-T", "agent-3", "cotrack", "attack", "start", "--agents", "2"]);
    assert!(out.status.success(), "{}", text(&out));
    std::thread::sleep(Duration::from_secs(2));
    let s = deployed.status().expect("status");
    assert!(
        ids(&s["attacked"]).is_empty() && ids(&s["flagged"]).is_empty(),
        "agent 3's attack command got through: {s}"
    );

    // Delays in the run's ticks, from the attacker's log and the agents' own reports (the
    // moment a `cotrack status` asks is a busy machine's).
    let before = deployed.status().expect("status");
    host(&["attack", "start", "--agents", "1,4", "--level", "high"]);
    let flagged = deployed.wait_status("agents 1 and 4 flagged", long, |s| attacked_and_flagged(s, &[1, 4]));
    assert_flagged_within_5_ticks(&flagged, &[1, 4], tick(&before));
    // The dashboard of the deployment: its telemetry, from the collector's container, pushed
    // to `cotrack watch` on the host with the CLI's credential.
    let event = first_watch_event(&state);
    assert_eq!(event["run"], deployed.run.as_str(), "{event}");
    assert_eq!(event["agents"].as_array().map(Vec::len), Some(8));
    assert_eq!(ids(&event["attacked"]), [1, 4], "the attack's ground truth in the telemetry");
    // From inside the network: the cli service holds the CLI's credential, its environment
    // names the run and the router.
    let out = deployed.compose(&["run", "--rm", "-T", "cli", "attack", "stop"]);
    assert!(out.status.success(), "run cli attack stop: {}", text(&out));
    deployed.wait_status("flags clear", long, |s| ids(&s["flagged"]).is_empty() && ids(&s["attacked"]).is_empty());

    // A compromised agent: only the CLI's credential may compromise one (agent 5's put is
    // dropped by the router); agent 3, compromised from the host, is suspected within 5 ticks
    // and W-MSR keeps the others on the target.
    let out = deployed.compose(&["exec", "-T", "agent-5", "cotrack", "attack", "start", "--byzantine", "2"]);
    assert!(out.status.success(), "{}", text(&out));
    std::thread::sleep(Duration::from_secs(2));
    // Agent 2 neither lies (its own report) nor is seen to. Not "nobody suspected": this
    // draw's sparse graph (8 agents, 2-3 neighbours) has benign suspicions of its own, the
    // same in `cotrack sim` (agent 5 at ticks 79, 105, 238 and 241: 5 of 2400 pairs), and
    // CI's status once landed on tick 238.
    let s = deployed.status().expect("status");
    assert!(ids(&s["byzantine"]).is_empty() && !ids(&s["suspected"]).contains(&2), "agent 5 compromised agent 2: {s}");
    let before = deployed.status().expect("status");
    host(&["attack", "start", "--byzantine", "3"]);
    let suspected = deployed.wait_status("agent 3 suspected", long, |s| liar_suspected(s, 3));
    assert_suspected_within_5_ticks(&before, &suspected, 3);
    let later = deployed.wait_status("20 ticks of lies", long, |s| tick(s) >= tick(&suspected) + 20);
    // The honest agents' last 10 ticks (plain consensus: 10^4 m² and more). Measured
    // 2026-12-18: 0.33 and 0.50 m² with the liar, 0.07 to 0.23 m² without it (before it and
    // 20 and 40 ticks after): with 8 agents W-MSR keeps few neighbours' values.
    let recent = later["recent_msee_pos"].as_f64().expect("a recent MSEE");
    assert!(
        recent < 1.0,
        "the liar got through W-MSR: the honest agents' position MSEE over the last ticks {recent} m²: {later}"
    );
    host(&["attack", "stop", "--byzantine", "3"]);
    deployed.wait_status("the compromise ends", long, |s| {
        ids(&s["byzantine"]).is_empty() && ids(&s["suspected"]).is_empty()
    });
    let out = deployed.compose(&["run", "--rm", "-T", "cli", "status", "--json"]);
    assert!(out.status.success(), "run cli status: {}", text(&out));
    let inside = String::from_utf8_lossy(&out.stdout);
    let inside: Value =
        serde_json::from_str(inside.lines().last().unwrap_or_default()).expect("status JSON from inside");
    assert_eq!(ids(&inside["alive"]).len(), 8, "{inside}");

    // No password in any file of the deployment but its secrets, nor in the logs.
    let passwords: Vec<String> = std::fs::read_dir(deployed.dir.join("secrets"))
        .expect("secrets")
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .map(|e| cotrack_net::credentials::Credential::load(&e.path()).expect("credential").password)
        .collect();
    assert_eq!(passwords.len(), 8 + 7, "agents, target-sim, attacker, collector, cli, recorder, two routers");
    let mut texts: Vec<(String, String)> =
        ["compose.yaml", ".env", "deployment.json", "router.json5", "zenoh.json5", "results.json", "state.json"]
            .iter()
            .map(|f| (f.to_string(), std::fs::read_to_string(deployed.dir.join(f)).unwrap_or_default()))
            .collect();
    texts.push(("the containers' logs".into(), text(&deployed.compose(&["logs", "--no-color"]))));
    for (name, text) in &texts {
        assert!(!text.is_empty() || name == "results.json", "{name} is empty");
        for p in &passwords {
            assert!(!text.contains(p.as_str()), "a password appears in {name}");
        }
    }

    host(&["deploy", "down"]);
    // The collector's recording, in the deployment's results directory: every tick of the
    // run, the attack and the flags as the status showed them.
    live_recording::assert_live_recording(
        &deployed.dir.join("results").join("recording.mcap"),
        &flagged,
        &[1, 4],
        None,
    );
    // And its wire, read through the recorder's own credential: the rows are the reports on it.
    live_recording::assert_live_wire(&deployed.dir.join("results").join("recording.mcap"), &[1, 4], None);
    let label = format!("label=cotrack.run={}", deployed.run);
    assert!(
        docker(&["ps", "-aq", "--filter", &label]).stdout.trim_ascii().is_empty(),
        "deploy down leaves no container"
    );
    assert!(!state.exists(), "deploy down removes the state file");
}

/// Starts `cotrack watch` for the network of `state`, reads the first tick its event stream
/// pushes, and stops it.
fn first_watch_event(state: &Path) -> Value {
    use std::io::{BufRead, BufReader, Write};
    let mut c = cotrack(&["watch", "--port", "0"]);
    c.env("COTRACK_STATE", state).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::null());
    let mut child = c.spawn().expect("cotrack watch");
    let stdout = child.stdout.take().expect("stdout");
    let _stop = KillOnDrop(vec![child]);
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).expect("watch's address");
    let url =
        line.split_whitespace().find(|w| w.starts_with("http://")).unwrap_or_else(|| panic!("no address in {line:?}"));
    let (base, token) = url.trim_start_matches("http://").split_once("/?token=").expect("the token");
    let mut stream = std::net::TcpStream::connect(base).expect("connects");
    stream.set_read_timeout(Some(Duration::from_secs(20))).expect("timeout");
    write!(stream, "GET /events?token={token} HTTP/1.1\r\nHost: {base}\r\n\r\n").expect("request");
    let event = BufReader::new(stream)
        .lines()
        .map_while(Result::ok)
        .find_map(|l| l.strip_prefix("data:").map(|d| d.trim().to_string()))
        .expect("an event");
    serde_json::from_str(&event).expect("telemetry JSON")
}

/// `deploy up` of a deployment whose image does not exist says how to build it, and starts
/// nothing (offline, compose would try a registry).
#[test]
#[ignore = "needs a Docker engine and the base image (deploy/base-image.sh): cargo test -- --include-ignored"]
fn deploy_up_without_the_image_says_how_to_build_it() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let image = format!("cotrack:missing-{}", std::process::id());
    let run = format!("test-missing-{}", std::process::id());
    let file = tmp.path().join("compose.yaml");
    let out = bounded(
        cotrack(&[
            "deploy",
            "compose",
            "scenarios/case4.toml",
            "--agents",
            "3",
            "--run",
            &run,
            "--image",
            &image,
            "--out",
            tmp.path().to_str().expect("utf-8"),
        ]),
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "{}", text(&out));
    let mut up = cotrack(&["deploy", "up", file.to_str().expect("utf-8")]);
    up.env("COTRACK_STATE", tmp.path().join("state.json"));
    let out = bounded(up, Duration::from_secs(30));
    assert!(!out.status.success());
    assert!(text(&out).contains("deploy/build-image.sh"), "{}", text(&out));
    let label = format!("label=cotrack.run={run}");
    assert!(docker(&["ps", "-aq", "--filter", &label]).stdout.trim_ascii().is_empty(), "nothing was started");
}

/// 100 agents in four agent-host containers of 25 (`--agents-per-process 25`), each container
/// mounting only its agents' credentials: the lockstep deployment gives, row for row, what
/// `cotrack sim` gives.
#[test]
#[ignore = "needs a Docker engine and the base image (deploy/base-image.sh): cargo test -- --include-ignored"]
fn compose_hundred_agents_in_four_host_containers_equal_the_simulator() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let sets = ["--set", "p=0.1", "--set", "ticks=30", "--algorithm", "alg2"];
    let mut extra = sets.to_vec();
    extra.extend(["--agents-per-process", "25"]);
    let deployed = Deployed::written_of("hosts", "scenarios/default.toml", 100, &extra);
    let compose: Value =
        serde_json::from_slice(&std::fs::read(deployed.dir.join("compose.yaml")).expect("compose.yaml"))
            .expect("compose JSON");
    let hosts: Vec<&String> =
        compose["services"].as_object().expect("services").keys().filter(|k| k.starts_with("agent")).collect();
    assert_eq!(hosts, ["agent-host-0", "agent-host-1", "agent-host-2", "agent-host-3"]);
    deployed.start(&[]);
    let results = deployed.results(Duration::from_secs(300));
    assert_default_equals_sim(deployed.tmp.path(), &results, 100, 30, &sets);
}
