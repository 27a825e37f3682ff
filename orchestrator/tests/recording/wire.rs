//! A recorded wire (`cotrack run --record-wire`) against the protocol: every run's messages
//! counted per key and decoded, the counts equal to what docs/src/protocol.md implies for the
//! run's graph, ticks and rounds (and, in agent hosts, its placement), the recorded inputs
//! equal to the measurements and injections on the wire, and `cotrack wire` decoding every
//! payload to the same counts.

use crate::common::{cotrack, run_bounded, stderr};
use cotrack_experiment::recording::{self, RecordedRun};
use cotrack_net::channels::Channel;
use cotrack_net::keys::Keys;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::Duration;

/// What the protocol implies for one run: each key's count of messages.
fn implied(run: &RecordedRun, hosts: Option<&Vec<Vec<u32>>>) -> BTreeMap<String, usize> {
    let setup = run.setup.as_ref().expect("a setup");
    let ticks = run.agents.len();
    let rounds = setup.config["rounds"].as_u64().expect("rounds") as usize;
    let equivocating = setup.config["byzantine"]["strategy"] == "equivocate";
    // Without hosts, each agent is a process of its own.
    let host_of = |i: usize| hosts.map_or(i, |h| h.iter().position(|g| g.contains(&(i as u32))).expect("placed"));
    // Start-up: L rounds; each tick: the ranges, then L rounds.
    let per_agent = rounds + ticks * (1 + rounds);
    let mut counts = BTreeMap::new();
    for (i, row) in setup.adjacency.iter().enumerate() {
        let neighbours: Vec<usize> = (0..row.len()).filter(|&j| row[j] == 1).collect();
        // Messages between agents of one host never reach the wire.
        let remote: Vec<usize> = neighbours.iter().copied().filter(|&j| host_of(j) != host_of(i)).collect();
        if equivocating && setup.liars.contains(&(i as u32)) {
            for j in &remote {
                counts.insert(format!("agent/{i}/to/{j}"), per_agent);
            }
        } else if !remote.is_empty() {
            counts.insert(format!("agent/{i}"), per_agent);
        }
        counts.insert(format!("measurement/{i}"), ticks);
        // Started, then a report a tick.
        counts.insert(format!("report/{i}"), 1 + ticks);
    }
    for key in ["tick", "announce", "truth", "attack/log"] {
        counts.insert(key.to_string(), ticks);
    }
    // The run's end: one shutdown.
    counts.insert("control".to_string(), 1);
    counts
}

/// Checks the wire of every run recorded in `recording` (written by `cotrack run` into
/// `run_dir`) against the protocol, and `cotrack wire` against the same counts.
pub fn assert_wire_is_the_protocols(recording: &Path, run_dir: &Path) {
    let recorded = recording::read(recording).expect("the recording reads");
    let mut all_counts: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for (label, run) in recorded.runs.iter().filter(|(_, r)| r.setup.as_ref().is_some_and(|s| s.algorithm != "ckf")) {
        assert!(!run.wire.is_empty(), "{label}: no wire recorded");
        let run_id = &run.wire[0].run_id;
        let keys = Keys::new(run_id).expect("run id");
        let placement = run_dir.join("processes").join(label.replace('/', "_")).join("placement.json");
        let hosts: Option<Vec<Vec<u32>>> = placement.exists().then(|| {
            let json: serde_json::Value =
                serde_json::from_slice(&std::fs::read(&placement).expect("placement.json")).expect("JSON");
            serde_json::from_value(json["hosts"].clone()).expect("hosts")
        });
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let mut stages: BTreeMap<String, BTreeSet<(u64, u64)>> = BTreeMap::new();
        let mut injected: BTreeMap<u64, u64> = BTreeMap::new();
        // (agent, tick) -> what the agent was sent: its range, its injection.
        let mut ranges: BTreeMap<(u64, u64), Option<f64>> = BTreeMap::new();
        let mut injections: BTreeMap<(u64, u64), Vec<f64>> = BTreeMap::new();
        let signal_speed = run.setup.as_ref().expect("setup").config["signal_speed"].as_f64().expect("signal_speed");
        for message in &run.wire {
            let key = format!("cotrack/{run_id}/{}", message.name);
            let channel = Channel::of_key(&keys, &key).unwrap_or_else(|| panic!("{label}: {key} is no key of the run"));
            let body = channel.decode(run_id, &message.bytes).unwrap_or_else(|e| {
                panic!("{label}: the message on {key} at {} ns does not decode: {e}", message.nanos)
            });
            *counts.entry(message.name.clone()).or_default() += 1;
            match channel {
                Channel::Neighbour(_) | Channel::NeighbourTo(..) => {
                    let stage = match body["body"].as_object().and_then(|b| b.values().next()) {
                        Some(fields) => fields.get("round").and_then(|r| r.as_u64()).unwrap_or(0),
                        None => panic!("{label}: {key}: a body without a stage: {body}"),
                    };
                    let tick = body["tick"].as_u64().expect("tick");
                    let fresh = stages.entry(message.name.clone()).or_default().insert((tick, stage));
                    assert!(fresh, "{label}: {key} sent tick {tick} stage {stage} twice");
                }
                Channel::Measurement(i) => {
                    let m: cotrack_core::toa::Measurement =
                        serde_json::from_value(body["measurement"].clone()).expect("a measurement");
                    ranges.insert((u64::from(i), body["tick"].as_u64().expect("tick")), m.range(signal_speed));
                }
                Channel::Injection(i) => {
                    let values: Vec<f64> = serde_json::from_value(body["values"].clone()).expect("values");
                    injections.insert((u64::from(i), body["tick"].as_u64().expect("tick")), values);
                }
                Channel::Announce => {
                    for pair in body["counts"].as_array().expect("counts") {
                        *injected.entry(pair[0].as_u64().expect("agent")).or_default() += pair[1].as_u64().expect("n");
                    }
                }
                _ => {}
            }
        }
        let mut expected = implied(run, hosts.as_ref());
        // Injections: as many as the attacker announced, victim by victim.
        for (agent, n) in &injected {
            expected.insert(format!("injection/{agent}"), *n as usize);
        }
        let attacked = run.inputs.iter().any(|t| !t.attacked.is_empty());
        assert_eq!(!injected.is_empty(), attacked, "{label}: injections announced, against the attack's ground truth");
        assert_eq!(counts, expected, "{label}: messages per key (left: recorded, right: the protocol's)");
        // Each agent channel carries every stage of every tick once: start-up rounds 1..=L, then 0..=L.
        let rounds = run.setup.as_ref().expect("setup").config["rounds"].as_u64().expect("rounds");
        let ticks = run.agents.len() as u64;
        let every: BTreeSet<(u64, u64)> =
            (1..=rounds).map(|r| (0, r)).chain((1..=ticks).flat_map(|k| (0..=rounds).map(move |r| (k, r)))).collect();
        for (name, seen) in &stages {
            assert_eq!(seen, &every, "{label}: {name}'s ticks and stages");
        }
        // The recorded inputs (what `cotrack replay` runs from) are what the agents were sent.
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for inputs in &run.inputs {
            let k = u64::from(inputs.tick);
            for (i, range) in inputs.ranges.iter().enumerate() {
                let sent =
                    ranges.get(&(i as u64, k)).unwrap_or_else(|| panic!("{label}: no measurement {i} of tick {k}"));
                assert_eq!(range.map(f64::to_bits), sent.map(f64::to_bits), "{label}: tick {k}: agent {i}'s range");
                let recorded = &inputs.injection[i];
                match injections.get(&(i as u64, k)) {
                    Some(values) => {
                        assert_eq!(bits(recorded), bits(values), "{label}: tick {k}: agent {i}'s injection")
                    }
                    None => assert!(
                        recorded.iter().all(|x| *x == 0.0),
                        "{label}: tick {k}: agent {i} injected off the wire"
                    ),
                }
            }
        }
        assert_eq!(run.inputs.len() as u64, ticks, "{label}: inputs for every tick");
        all_counts.insert(label.clone(), counts);
    }
    let mut wire = cotrack();
    wire.arg("wire").arg(recording).arg("--counts");
    let out = run_bounded(wire, Duration::from_secs(120));
    assert!(out.status.success(), "cotrack wire: {}", stderr(&out));
    let printed: BTreeMap<String, BTreeMap<String, usize>> =
        serde_json::from_slice(&out.stdout).expect("cotrack wire --counts prints JSON");
    assert_eq!(printed, all_counts, "cotrack wire --counts");
}
