//! ROS 2 out: a `cotrack up --ros2` network read as a ROS 2 node on rmw_zenoh reads it, by
//! examples/ros2_listen.py (eclipse-zenoh for the wire, the rosbags package to decode CDR and
//! to compute type hashes: neither shares code with cotrack), against the run's own recording.

mod common;

use common::*;
use cotrack_net::ros2::{self, DIAGNOSTIC_ARRAY, POSE_WITH_COVARIANCE_STAMPED};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

const AGENTS: u32 = 20;

fn python(args: &[&str], net: &UpNetwork) -> Output {
    let mut c = Command::new(common::browser::python_with_zenoh());
    c.args(args).env("COTRACK_STATE", &net.state);
    let out = run_bounded(c, Duration::from_secs(60));
    assert!(out.status.success(), "python {args:?}: {}", stderr(&out));
    out
}

/// What ros2_listen.py heard, one JSON value per message: written to a file, since a pipe
/// nobody reads until the end would fill and stall it.
fn listen(net: &UpNetwork, extra: &[&str]) -> Vec<Value> {
    let file = net.dir.with_file_name("ros2-heard.jsonl");
    let mut args = vec!["--output", file.to_str().expect("utf-8")];
    args.extend_from_slice(extra);
    listen_raw(net, &args);
    std::fs::read_to_string(&file)
        .expect("the listener's output")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not a JSON line: {e}: {l}")))
        .collect()
}

/// The type hashes rosbags computes from its own copy of the Jazzy message definitions.
const HASHES: &str = r#"
import json, sys
from rosbags.typesys import Stores, get_typestore
store = get_typestore(Stores.ROS2_JAZZY)
print(json.dumps({name: store.hash_rihs01(name) for name in sys.argv[1:]}))
"#;

/// A ROS 2 session may not publish what an agent publishes, nor read the run's own keys.
const SPOOF: &str = r#"
import json, os, sys, time, zenoh
sys.path.insert(0, sys.argv[1])
import sensor
state = json.load(open(os.environ["COTRACK_STATE"]))
run = json.load(open(state["dir"] + "/deployment.json"))["run"]
conf = lambda: sensor.config_for(state["endpoints"], state["dir"] + "/secrets/ros2.json")
seen = {"estimate": 0, "spoofed": 0, "run_keys": 0}
with zenoh.open(conf()) as reader, zenoh.open(conf()) as spoofer:
    def on_estimate(s):
        seen["spoofed" if s.payload.to_bytes() == b"spoof" else "estimate"] += 1
    def on_run(s):
        seen["run_keys"] += 1
    a = reader.declare_subscriber(sys.argv[2], on_estimate)
    b = reader.declare_subscriber(f"cotrack/{run}/**", on_run)
    p = spoofer.declare_publisher(sys.argv[2])
    time.sleep(1.0)
    for _ in range(20):
        p.put(b"spoof")
        time.sleep(0.05)
    time.sleep(1.0)
print(json.dumps(seen))
"#;

/// One recorded report: its estimate, flag and covariance.
type Report = ([f64; 6], bool, Option<Vec<f64>>);

/// What the collector recorded of each (tick, agent), and the agent-ticks it recorded as gaps.
struct Recorded {
    reports: BTreeMap<(u32, u32), Report>,
    gaps: BTreeSet<(u32, u32)>,
}

fn recorded(recording: &Path) -> Recorded {
    let read = cotrack_experiment::recording::read(recording).expect("the recording reads");
    let (mut reports, mut gaps) = (BTreeMap::new(), BTreeSet::new());
    for t in &read.runs[0].1.agents {
        for row in &t.agents {
            match (row.agent, row.estimate) {
                (Some(agent), Some(estimate)) => {
                    reports.insert((t.tick, agent), (estimate, row.flagged, row.covariance.clone()));
                }
                (Some(agent), None) if row.gap.is_some() => {
                    gaps.insert((t.tick, agent));
                }
                _ => {}
            }
        }
    }
    Recorded { reports, gaps }
}

fn agent_of_node(node: &str) -> u32 {
    node.strip_prefix("agent_").and_then(|i| i.parse().ok()).unwrap_or_else(|| panic!("node {node}"))
}

/// Every agent is a node with two publishers, each token in rmw_zenoh's format.
fn check_graph(tokens: &[String]) {
    let mut zids: BTreeMap<u32, BTreeSet<String>> = BTreeMap::new();
    let mut kinds: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    for t in tokens {
        let c: Vec<&str> = t.split('/').collect();
        assert_eq!(&c[..2], ["@ros2_lv", "0"], "{t}");
        assert!(c[2].chars().all(|x| x.is_ascii_hexdigit()), "zid {t}");
        assert_eq!((c[3], c[6], c[7]), ("0", "%", "%cotrack"), "{t}");
        let agent = agent_of_node(c[8]);
        zids.entry(agent).or_default().insert(c[2].to_string());
        match (c[4], c[5], c.len()) {
            ("0", "NN", 9) => kinds.entry(agent).or_default().push("node".into()),
            (entity, "MP", 13) => {
                assert_eq!(c[12], ros2::QOS, "{t}");
                let topic = c[9].replace('%', "/");
                let expected = if topic == "/diagnostics" {
                    DIAGNOSTIC_ARRAY
                } else {
                    assert_eq!(topic, format!("/cotrack/agent_{agent}/estimate"), "{t}");
                    POSE_WITH_COVARIANCE_STAMPED
                };
                assert_eq!((c[10], c[11]), (expected.dds, expected.hash), "{t}");
                kinds.entry(agent).or_default().push(format!("{entity} {topic}"));
            }
            _ => panic!("not a node's or publisher's token: {t}"),
        }
    }
    for agent in 0..AGENTS {
        let mut k = kinds.remove(&agent).unwrap_or_default();
        k.sort();
        let want = vec![format!("1 /cotrack/agent_{agent}/estimate"), "2 /diagnostics".into(), "node".into()];
        assert_eq!(k, want, "agent {agent}'s tokens");
        assert_eq!(zids[&agent].len(), 1, "agent {agent}'s tokens name one session");
    }
    let all: BTreeSet<&String> = zids.values().flatten().collect();
    assert_eq!(all.len(), AGENTS as usize, "each agent is its own session (context)");
}

#[test]
fn ros2_nodes_on_zenoh_read_every_agents_estimate_and_detector() {
    let _one = serial();
    common::browser::python_with_zenoh();
    let tmp = tempfile::tempdir().expect("tempdir");
    let recording = tmp.path().join("run.mcap");
    let (net, out) = UpNetwork::start(
        tmp.path(),
        "scenarios/default.toml",
        &["--ros2", "--algorithm", "dkf", "--record", recording.to_str().expect("utf-8")],
    );
    assert!(out.status.success(), "cotrack up --ros2: {}", stderr(&out));
    net.wait_status("tick 20", Duration::from_secs(40), |s| s["tick"].as_u64().is_some_and(|t| t >= 20));

    let tokens: Vec<String> =
        String::from_utf8_lossy(&listen_raw(&net, &["--graph"]).stdout).lines().map(String::from).collect();
    check_graph(&tokens);

    // An attack, so that some statuses are flagged.
    let out = net.cotrack(&["attack", "start", "--agents", "5,17", "--level", "high"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let messages = listen(&net, &["--seconds", "4"]);
    let spoof = python(
        &["-c", SPOOF, workspace().join("examples").to_str().expect("utf-8"), &ros2::Topic::estimate(0).key(0)],
        &net,
    );
    let out = net.cotrack(&["down"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_all_gone(&net.pids);

    let spoof: Value = serde_json::from_slice(&spoof.stdout).expect("spoof JSON");
    assert!(spoof["estimate"].as_u64().is_some_and(|n| n > 10), "agent 0's estimates reach a ROS 2 reader: {spoof}");
    assert_eq!(spoof["spoofed"], 0, "a ROS 2 session published an agent's estimate: {spoof}");
    assert_eq!(spoof["run_keys"], 0, "a ROS 2 session read the run's own keys: {spoof}");

    let hashes = python(&["-c", HASHES, POSE_WITH_COVARIANCE_STAMPED.name, DIAGNOSTIC_ARRAY.name], &net);
    let hashes: Value = serde_json::from_slice(&hashes.stdout).expect("hashes JSON");
    check_messages(&messages, &recorded(&recording), &hashes);
}

fn listen_raw(net: &UpNetwork, extra: &[&str]) -> Output {
    let script = workspace().join("examples/ros2_listen.py");
    let mut args = vec![script.to_str().expect("utf-8")];
    args.extend_from_slice(extra);
    python(&args, net)
}

/// Every message decodes to what the agent reported; one estimate and one status per agent
/// per reported tick; attachments count up per publisher and carry the stamp.
fn check_messages(messages: &[Value], recorded: &Recorded, hashes: &Value) {
    assert!(!messages.is_empty(), "no ROS 2 message in 4 s");
    // By (agent, stamp): the estimate and the status of one tick share their stamp.
    let mut poses: BTreeMap<(u32, (i64, i64)), &Value> = BTreeMap::new();
    let mut ticks: BTreeMap<(u32, (i64, i64)), (u32, bool)> = BTreeMap::new();
    let mut sequences: BTreeMap<String, Vec<i64>> = BTreeMap::new();
    let mut flags_seen = 0;
    for m in messages {
        assert!(m.get("error").is_none() && m.get("undecoded").is_none(), "a payload did not decode: {m}");
        let name = m["type"].as_str().expect("type");
        assert_eq!(m["type_hash"], hashes[name], "the key's type hash against rosbags' for {name}");
        let stamp = (m["stamp"][0].as_i64().expect("sec"), m["stamp"][1].as_i64().expect("nanosec"));
        let a = &m["attachment"];
        let ns = a["source_unix_ns"].as_i64().expect("an rmw_zenoh attachment");
        assert_eq!(ns, stamp.0 * 1_000_000_000 + stamp.1, "the attachment's time is the header's: {m}");
        sequences
            .entry(a["gid"].as_str().expect("gid").to_string())
            .or_default()
            .push(a["sequence"].as_i64().expect("seq"));
        if name == POSE_WITH_COVARIANCE_STAMPED.name {
            assert_eq!(m["frame_id"], ros2::FRAME);
            let topic = m["topic"].as_str().expect("topic");
            let agent = agent_of_node(topic.trim_start_matches("/cotrack/").trim_end_matches("/estimate"));
            assert!(poses.insert((agent, stamp), m).is_none(), "two estimates of agent {agent} at {stamp:?}");
        } else {
            assert_eq!(m["topic"], "/diagnostics");
            let status = &m["status"][0];
            let agent = agent_of_node(status["hardware_id"].as_str().expect("hardware_id"));
            let tick: u32 = status["values"]["tick"].as_str().and_then(|t| t.parse().ok()).expect("tick");
            let flagged = status["values"]["flagged"] == "true";
            assert_eq!(status["level"], if flagged { 1 } else { 0 }, "{m}");
            flags_seen += usize::from(flagged);
            assert!(
                ticks.insert((agent, stamp), (tick, flagged)).is_none(),
                "two statuses of agent {agent} at {stamp:?}"
            );
        }
    }
    for (gid, seq) in &sequences {
        assert!(seq.windows(2).all(|w| w[1] == w[0] + 1), "publisher {gid}: sequence numbers {seq:?}");
    }
    assert_eq!(sequences.len(), 2 * AGENTS as usize, "two publishers per agent");
    assert_eq!(
        poses.keys().collect::<BTreeSet<_>>(),
        ticks.keys().collect::<BTreeSet<_>>(),
        "each tick's estimate and status share a stamp"
    );
    // The ticks heard by every agent, the first and last of the listening left out (cut).
    let heard: BTreeSet<(u32, u32)> =
        ticks.values().zip(ticks.keys()).map(|(&(tick, _), &(agent, _))| (tick, agent)).collect();
    assert_eq!(heard.len(), ticks.len(), "one status per agent per tick");
    let first = heard.iter().map(|k| k.0).min().expect("ticks") + 1;
    let last = heard.iter().map(|k| k.0).max().expect("ticks") - 1;
    assert!(last >= first + 20, "ticks {first}..={last} heard in 4 s");
    let window = |k: &&(u32, u32)| (first..=last).contains(&k.0);
    let expected: BTreeSet<(u32, u32)> = recorded.reports.keys().filter(window).copied().collect();
    let got: BTreeSet<(u32, u32)> = heard.iter().filter(window).copied().collect();
    let missing: Vec<_> = expected.difference(&got).collect();
    assert!(missing.is_empty(), "reported ticks without ROS 2 messages (tick, agent): {missing:?}");
    // Published but not in the recording: only where the collector recorded a gap.
    let extra: Vec<_> = got.difference(&expected).collect();
    assert!(
        extra.iter().all(|k| recorded.gaps.contains(k)),
        "ROS 2 messages of agent-ticks the collector neither recorded nor marked as gaps: {extra:?}"
    );
    for (&(agent, stamp), &(tick, flagged)) in &ticks {
        let Some((estimate, was_flagged, covariance)) = recorded.reports.get(&(tick, agent)) else { continue };
        assert_eq!(flagged, *was_flagged, "agent {agent} tick {tick}: the flag");
        let pose = poses[&(agent, stamp)];
        let floats =
            |v: &Value| -> Vec<f64> { v.as_array().expect("array").iter().map(|x| x.as_f64().expect("f64")).collect() };
        assert_eq!(
            floats(&pose["position"]),
            estimate[..3].to_vec(),
            "agent {agent} tick {tick}: the estimate, to the bit"
        );
        assert_eq!(floats(&pose["orientation"]), vec![0.0, 0.0, 0.0, 1.0]);
        let c = floats(&pose["covariance"]);
        let full = covariance.as_ref().expect("the dkf's covariance is recorded");
        for r in 0..3 {
            for k in 0..3 {
                assert_eq!(c[r * 6 + k], full[r * 6 + k], "agent {agent} tick {tick}: covariance ({r}, {k})");
            }
            assert_eq!(c[(r + 3) * 6 + r + 3], ros2::report::UNKNOWN_VARIANCE);
        }
    }
    assert!(flags_seen >= 10, "agents 5 and 17 attacked for 4 s: {flags_seen} flagged statuses");
    eprintln!(
        "{} ROS 2 messages in 4 s, ticks {first}..={last} compared ({} agent-ticks, {} more published where the \
         collector recorded a gap), {flags_seen} statuses flagged",
        messages.len(),
        expected.len(),
        extra.len()
    );
}
