//! `cotrack deploy swarm` on a single-node swarm that the test makes on the local engine
//! (advertised on loopback) and removes afterwards, also when it fails. It never touches a swarm
//! it did not make: an engine already in one fails the test, saying so.
//! Needs a Docker engine; ignored unless run with --include-ignored (as CI does).

mod deployed;
#[path = "recording/live.rs"]
mod live_recording;
mod status;

use deployed::*;
use std::time::Duration;

/// The test's own swarm: `docker swarm leave --force` on drop, and the bridge network swarm
/// made (docker_gwbridge) removed if it was not there before.
struct OwnSwarm {
    node: String,
    had_gateway_bridge: bool,
}

impl OwnSwarm {
    fn init() -> OwnSwarm {
        let state = docker(&["info", "--format", "{{.Swarm.LocalNodeState}}"]);
        let state = String::from_utf8_lossy(&state.stdout).trim().to_string();
        assert_eq!(state, "inactive", "this engine is in a swarm already (state {state:?}): the test makes its own single-node swarm and never touches one it did not make");
        let bridge = docker(&["network", "ls", "-q", "--filter", "name=^docker_gwbridge$"]);
        let had_gateway_bridge = !bridge.stdout.trim_ascii().is_empty();
        let listen = format!("127.0.0.1:{}", free_port());
        let out = docker(&[
            "swarm",
            "init",
            "--advertise-addr",
            "127.0.0.1",
            "--listen-addr",
            &listen,
            "--data-path-addr",
            "127.0.0.1",
        ]);
        // From here on, whatever happens, drop leaves the swarm.
        let mut swarm = OwnSwarm { node: String::new(), had_gateway_bridge };
        assert!(out.status.success(), "docker swarm init: {}", text(&out));
        let node = docker(&["info", "--format", "{{.Swarm.NodeID}}"]);
        swarm.node = String::from_utf8_lossy(&node.stdout).trim().to_string();
        swarm
    }

    fn label(&self, labels: &[&str]) {
        let mut args = vec!["node", "update"];
        for l in labels {
            args.extend(["--label-add", l]);
        }
        args.push(&self.node);
        let out = docker(&args);
        assert!(out.status.success(), "docker node update: {}", text(&out));
    }
}

impl Drop for OwnSwarm {
    fn drop(&mut self) {
        let out = docker(&["swarm", "leave", "--force"]);
        if !self.had_gateway_bridge {
            let _ = docker(&["network", "rm", "docker_gwbridge"]);
        }
        let state = docker(&["info", "--format", "{{.Swarm.LocalNodeState}}"]);
        if !std::thread::panicking() {
            assert!(out.status.success(), "docker swarm leave: {}", text(&out));
            assert_eq!(String::from_utf8_lossy(&state.stdout).trim(), "inactive", "the test's swarm is still there");
        }
    }
}

#[test]
#[ignore = "needs a Docker engine (run with --include-ignored)"]
fn single_node_swarm_stacks_spread_over_two_node_groups_equal_the_simulator() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // Declared first, so dropped last: the stack goes before the swarm.
    let swarm = OwnSwarm::init();
    let deployed = Deployed::written_as(
        "swarm",
        "swarm",
        "scenarios/case4.toml",
        8,
        &["--no-port", "--node-groups", "2", "--record", "--record-wire"],
    );
    let stack_text = std::fs::read_to_string(deployed.dir.join("stack.yaml")).expect("stack.yaml");
    let stack: serde_json::Value = serde_json::from_str(&stack_text).expect("stack JSON");
    assert_eq!(stack["x-cotrack"]["tls"], true, "a stack spans machines: TLS by default");
    for entry in std::fs::read_dir(deployed.dir.join("secrets")).expect("secrets") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "json") {
            let credential = read_json(&path);
            let password = credential["password"].as_str().expect("a password");
            assert!(!stack_text.contains(password), "{} leaks into stack.yaml", path.display());
        }
    }
    // A group no node is labelled for would leave its agents pending forever: refused.
    swarm.label(&["cotrack-group-0=true"]);
    let out = bounded(cotrack(&["deploy", "up", deployed.dir.to_str().expect("utf-8")]), Duration::from_secs(60));
    assert!(
        !out.status.success() && text(&out).contains("cotrack-group-1"),
        "an unplaceable group is refused: {}",
        text(&out)
    );
    // One machine standing in for both groups.
    swarm.label(&["cotrack-group-1=true"]);
    deployed.start(&[]);
    let results = deployed.stack_results(Duration::from_secs(300));
    let (sim_rows, sim) = simulated(&deployed.tmp.path().join("sim"));
    assert_same_rows(&results, &sim_rows);
    let ours = alg2_of(&results);
    assert_eq!(ours, sim, "the stack's summary of alg2 is the simulator's");
    // The collector's recording of the stack, beside its results: every tick, the rows of
    // its ticks.csv.
    let recording = results.join("recording.mcap");
    live_recording::assert_live_recording(&recording, &serde_json::json!({}), &[], None);
    live_recording::assert_rows_equal_ticks_csv(&recording, &results.join("ticks.csv"), "alg2");
    // Its wire, over TLS with the recorder's own certificate: the rows are the reports on it,
    // the scenario's victims injected on exactly their logged ticks.
    let read = cotrack_experiment::recording::read(&recording).expect("recording");
    let victims: std::collections::BTreeSet<u32> = read.runs[0]
        .1
        .agents
        .iter()
        .flat_map(|t| t.agents.iter().filter(|r| r.attacked).filter_map(|r| r.agent))
        .collect();
    assert_eq!(victims.len(), 2, "case 4's two victims");
    live_recording::assert_live_wire(&recording, &victims.into_iter().collect::<Vec<_>>(), None);
    let status =
        bounded(cotrack(&["deploy", "status", deployed.dir.to_str().expect("utf-8")]), Duration::from_secs(30));
    assert!(text(&status).contains("agent-7"), "deploy status lists the stack's tasks: {}", text(&status));
    let down = bounded(cotrack(&["deploy", "down", deployed.dir.to_str().expect("utf-8")]), Duration::from_secs(90));
    assert!(down.status.success(), "deploy down: {}", text(&down));
    let label = format!("label=com.docker.stack.namespace={}", deployed.project);
    let left = docker(&["ps", "-aq", "--filter", &label]);
    assert!(left.stdout.trim_ascii().is_empty(), "deploy down left containers: {}", text(&left));
    drop(deployed);

    // A hundred agents in four agent-host containers over the two groups: each host gets its
    // agents' secrets under /run/secrets/agents/, and the run is the simulator's to the byte.
    let sets = ["--set", "p=0.1", "--set", "ticks=30", "--algorithm", "alg2"];
    let mut extra = sets.to_vec();
    extra.extend(["--no-port", "--node-groups", "2", "--agents-per-process", "25"]);
    let hosted = Deployed::written_as("swarm", "swarm-hosts", "scenarios/default.toml", 100, &extra);
    let stack: serde_json::Value =
        serde_json::from_slice(&std::fs::read(hosted.dir.join("stack.yaml")).expect("stack.yaml")).expect("stack JSON");
    let hosts: Vec<&String> =
        stack["services"].as_object().expect("services").keys().filter(|k| k.starts_with("agent")).collect();
    assert_eq!(hosts, ["agent-host-0", "agent-host-1", "agent-host-2", "agent-host-3"]);
    hosted.start(&[]);
    let results = hosted.stack_results(Duration::from_secs(300));
    assert_default_equals_sim(hosted.tmp.path(), &results, 100, 30, &sets);
}
