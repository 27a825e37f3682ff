//! Sensors outside the project: a `cotrack up` network with external measurements, fed by
//! `examples/sensor.py` from the ranges `cotrack sim --export-ranges` wrote for the default
//! scenario's seed 1, against the same network fed the same ranges by the target-sim.

mod common;
#[path = "status/mod.rs"]
mod status;

use common::*;
use std::collections::BTreeMap;
use std::ops::RangeInclusive;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// Every run of the test (the export and the three networks) at twice the default scenario's
/// tick: at dt = 0.1 s its consensus takes about 40% of a tick on an idle machine, so a shared
/// machine's load spikes stall agents past their deadlines in one network and not the other,
/// and the comparison would measure the machine instead of where the ranges come from.
const SLOWER_TICKS: [&str; 4] = ["--set", "dt=0.2", "--set", "ticks=160"];
/// Ticks both networks are compared over: the sensors have begun (they start a few seconds
/// after `up` returns, and the tracks re-acquire within a few ticks) and no attack yet.
const COMPARED: RangeInclusive<u32> = 40..=120;
/// The attack on the sensor-fed network starts after this tick.
const ATTACK_AFTER: u64 = 125;

/// Every recorded estimate, by (tick, agent).
fn estimates(recording: &Path) -> BTreeMap<(u32, u32), [f64; 6]> {
    let read = cotrack_experiment::recording::read(recording).expect("the recording reads");
    let run = &read.runs[0].1;
    let mut out = BTreeMap::new();
    let mut gaps: BTreeMap<String, u32> = BTreeMap::new();
    for t in &run.agents {
        for row in &t.agents {
            if let (Some(agent), Some(estimate)) = (row.agent, row.estimate) {
                out.insert((t.tick, agent), estimate);
            }
            if let Some(gap) = &row.gap {
                *gaps.entry(gap.clone()).or_insert(0) += 1;
            }
        }
    }
    eprintln!("{}: {} estimates, gap rows by cause {gaps:?}", recording.display(), out.len());
    out
}

/// The exported truth's positions, by tick.
fn truth(csv: &Path) -> BTreeMap<u32, [f64; 3]> {
    let text = std::fs::read_to_string(csv).expect("truth csv");
    text.lines()
        .skip(1)
        .map(|line| {
            let f: Vec<f64> = line.split(',').map(|x| x.parse().expect("a number")).collect();
            (f[0] as u32, [f[2], f[3], f[4]])
        })
        .collect()
}

/// The mean squared position error over `ticks` of every agent's estimate; and how many
/// estimates each agent reported in them.
fn score(
    estimates: &BTreeMap<(u32, u32), [f64; 6]>,
    truth: &BTreeMap<u32, [f64; 3]>,
    ticks: RangeInclusive<u32>,
) -> (f64, BTreeMap<u32, u32>) {
    let (mut sum, mut n, mut counts) = (0.0, 0u32, BTreeMap::new());
    for ((tick, agent), x) in estimates.range((*ticks.start(), 0)..=(*ticks.end(), u32::MAX)) {
        let t = truth[tick];
        sum += (0..3).map(|i| (x[i] - t[i]).powi(2)).sum::<f64>();
        n += 1;
        *counts.entry(*agent).or_insert(0) += 1;
    }
    assert!(n > 0, "no estimates in ticks {ticks:?}");
    (sum / f64::from(n), counts)
}

/// `examples/sensor.py` playing `ranges` into the network of `net`, with `extra` flags.
fn sensors(net: &UpNetwork, ranges: &Path, extra: &[&str]) -> std::process::Child {
    Command::new(common::browser::python_with_zenoh())
        .arg(workspace().join("examples/sensor.py"))
        .arg(ranges)
        .args(extra)
        .env("COTRACK_STATE", &net.state)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sensor.py starts")
}

/// What sensor.py said it did: sent, dropped, late, past.
fn played(child: std::process::Child) -> serde_json::Value {
    let out = wait_output(child, Duration::from_secs(60));
    assert!(out.status.success(), "sensor.py: {}", stderr(&out));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("sensor.py's counts: {e}: {}", stderr(&out)))
}

fn up(tmp: &Path, name: &str, extra: &[&str]) -> (UpNetwork, std::path::PathBuf) {
    let dir = tmp.join(name);
    std::fs::create_dir_all(&dir).expect("dir");
    let recorded = dir.join("run.mcap");
    let mut flags = vec!["--record", recorded.to_str().expect("utf-8")];
    flags.extend_from_slice(&SLOWER_TICKS);
    flags.extend_from_slice(extra);
    let (net, out) = UpNetwork::start(&dir, "scenarios/default.toml", &flags);
    assert!(out.status.success(), "cotrack up {extra:?}: {}", stderr(&out));
    (net, recorded)
}

fn down(net: &UpNetwork) {
    let out = net.cotrack(&["down"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_all_gone(&net.pids);
}

/// Readings no agent may take, each as sensor 3 would send it; and one on agent 4's key.
const BAD_INPUT: &str = r#"
import json, sys, time, zenoh
sys.path.insert(0, sys.argv[1])
import sensor
state = json.load(open(sys.argv[2]))
deployment = json.load(open(state["dir"] + "/deployment.json"))
run = deployment["run"]
conf = sensor.config_for(state["endpoints"], state["dir"] + "/secrets/sensor-3.json")
with zenoh.open(conf) as s:
    own, other = s.declare_publisher(f"cotrack/{run}/range/3"), s.declare_publisher(f"cotrack/{run}/range/4")
    time.sleep(1.0)
    now = time.time()
    for body in ['{"t": %f, "range_m": NaN}' % now, "not json", '{"range_m": 5}',
                 json.dumps({"t": now, "range_m": -3.0}), json.dumps({"t": now + 10.0, "range_m": 30.0}),
                 json.dumps({"t": now, "range_m": 1e9}), json.dumps({"t": now, "range_m": 30.0, "sigma_m": 0})]:
        own.put(body)
    other.put(json.dumps({"t": now, "range_m": -3.0}))
    time.sleep(1.0)
"#;

/// What sensor.py sends is what the schema says a reading is, and the schema refuses what
/// the agents refuse that a schema can see.
const SCHEMA_CHECK: &str = r#"
import json, sys, jsonschema
schema = json.load(open(sys.argv[1]))
v = jsonschema.Draft202012Validator(schema)
v.validate({"t": 1766419200.125, "range_m": 34.67})
v.validate({"t": 1766419200.125, "range_m": 34.67, "sigma_m": 0.3})
for bad in [{"range_m": 3.0}, {"t": 1.0, "range_m": -1.0}, {"t": 1.0, "range_m": 3.0, "sigma_m": 0}, {"t": "now", "range_m": 3.0}]:
    assert not v.is_valid(bad), bad
"#;

#[test]
fn the_range_schema_takes_a_reading_and_refuses_what_agents_refuse() {
    let out = Command::new(common::browser::python_with_zenoh())
        .args(["-c", SCHEMA_CHECK])
        .arg(workspace().join("examples/range.schema.json"))
        .output()
        .expect("python");
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn sensors_outside_the_project_feed_a_network_as_the_target_sim_does() {
    let _one = serial();
    // Made (the first time) before any network runs: its pip install takes seconds.
    common::browser::python_with_zenoh();
    let tmp = tempfile::tempdir().expect("tempdir");
    let ranges = tmp.path().join("ranges.csv");
    let truth_csv = tmp.path().join("ranges.truth.csv");
    let mut sim = cotrack();
    sim.args(["sim", "scenarios/default.toml", "--quiet", "--no-plots"])
        .args(SLOWER_TICKS)
        .arg("--export-ranges")
        .arg(&ranges)
        .arg("--out")
        .arg(tmp.path().join("sim"));
    let out = run_bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "export: {}", stderr(&out));
    let truth = truth(&truth_csv);
    assert_eq!(truth.len(), 160);

    // The same world's ranges through the target-sim.
    let (fed, fed_mcap) = up(tmp.path(), "target-sim", &[]);
    let compared_end = u64::from(*COMPARED.end());
    fed.wait_status("past the comparison", Duration::from_secs(40), |s| {
        s["tick"].as_u64().is_some_and(|t| t >= compared_end + 10)
    });
    down(&fed);
    let (fed_msee, fed_counts) = score(&estimates(&fed_mcap), &truth, COMPARED);

    // Through the sensors, then a live attack.
    let (sensed, sensed_mcap) = up(tmp.path(), "sensors", &["--external-measurements"]);
    assert!(!sensed.dir.join("logs/target-sim.log").exists(), "a target-sim ran beside the sensors");
    let playing = sensors(&sensed, &ranges, &[]);
    let before = sensed.wait_status("past the comparison", Duration::from_secs(40), |s| {
        s["tick"].as_u64().is_some_and(|t| t >= ATTACK_AFTER)
    });
    assert!(ids(&before["flagged"]).is_empty(), "flags before the attack: {before}");
    assert_eq!(before["ground_truth"], false, "{before}");
    let out = sensed.cotrack(&["attack", "start", "--agents", "5,17", "--level", "high"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let shown = sensed
        .wait_status("agents 5 and 17 flagged", Duration::from_secs(10), |s| status::attacked_and_flagged(s, &[5, 17]));
    status::assert_flagged_within_5_ticks(&shown, &[5, 17], before["tick"].as_u64().expect("tick"));
    let counts = played(playing);
    down(&sensed);
    let sensed_estimates = estimates(&sensed_mcap);
    let (sensed_msee, sensed_counts) = score(&sensed_estimates, &truth, COMPARED);
    eprintln!(
        "ticks {COMPARED:?}: position MSEE {fed_msee:.4} m² through the target-sim, {sensed_msee:.4} m² through the \
         sensors ({:.2}x); sensor.py {counts}",
        sensed_msee / fed_msee
    );
    for agent in 0..20 {
        let (f, s) = (fed_counts.get(&agent).copied().unwrap_or(0), sensed_counts.get(&agent).copied().unwrap_or(0));
        assert!(
            f64::from(s) >= 0.9 * f64::from(f),
            "agent {agent} reported {s} ticks through the sensors, {f} through the target-sim; not through the sensors: {:?}",
            COMPARED.filter(|t| !sensed_estimates.contains_key(&(*t, agent))).collect::<Vec<_>>()
        );
    }
    assert!(sensed_msee <= 1.2 * fed_msee, "MSEE {sensed_msee} through the sensors, {fed_msee} through the target-sim");

    // 10% of the readings lost, 5% late; then readings no agent may take.
    let (lossy, lossy_mcap) = up(tmp.path(), "lossy", &["--external-measurements"]);
    let playing = sensors(&lossy, &ranges, &["--drop", "0.1", "--late", "0.05", "--seed", "7"]);
    let counts = played(playing);
    let late = counts["late"].as_u64().expect("late");
    assert!(late > 0 && counts["dropped"].as_u64() > Some(0), "{counts}");
    // The agents count a late reading when it comes, and report the count with their next
    // tick: the counts are read two ticks after the last reading was sent.
    let last_sent = lossy.status()["tick"].as_u64().expect("tick");
    let at_end = lossy.wait_status("two ticks after the last reading", Duration::from_secs(5), |s| {
        s["tick"].as_u64() >= Some(last_sent + 2)
    });
    let bad = Command::new(common::browser::python_with_zenoh())
        .args(["-c", BAD_INPUT])
        .arg(workspace().join("examples"))
        .arg(&lossy.state)
        .output()
        .expect("python");
    assert!(bad.status.success(), "the bad sensor: {}", stderr(&bad));
    let after = lossy.wait_status("ten more ticks", Duration::from_secs(10), |s| {
        s["tick"].as_u64() >= at_end["tick"].as_u64().map(|t| t + 10)
    });
    assert_eq!(ids(&after["alive"]).len(), 20, "an agent stopped on bad input: {after}");
    down(&lossy);
    let (lossy_msee, _) = score(&estimates(&lossy_mcap), &truth, COMPARED);
    eprintln!(
        "ticks {COMPARED:?} with 10% of readings lost and 5% late: position MSEE {lossy_msee:.4} m² ({:.2}x the target-sim's \
         {fed_msee:.4}); dropped messages {} with {late} late readings sent",
        lossy_msee / fed_msee,
        at_end["dropped_messages"]
    );
    assert!(lossy_msee <= 2.0 * fed_msee, "MSEE {lossy_msee} with losses, {fed_msee} through the target-sim");
    // Every late reading was refused and counted; every lost or late one left a tick without
    // its range, which the agents count too (with the ticks before the sensors began).
    let dropped = at_end["dropped_messages"].as_u64().expect("dropped");
    assert!(dropped >= late, "{dropped} drops counted, {late} late readings sent: {at_end}");
    let unmeasured = at_end["ticks_unmeasured"].as_u64().expect("ticks_unmeasured");
    let lost = counts["dropped"].as_u64().expect("dropped") + late;
    eprintln!("ticks without a range counted: {unmeasured}; readings lost or late: {lost}");
    assert!(unmeasured >= lost, "{unmeasured} ticks without a range counted, {lost} readings lost or late: {at_end}");
    let log = |agent: u32| std::fs::read_to_string(lossy.dir.join(format!("logs/agent-{agent}.log"))).expect("log");
    let (three, four) = (log(3), log(4));
    for kind in ["range_malformed", "range_negative", "range_future", "range_absurd", "range_bad_sigma", "range_late"] {
        assert!(three.contains(kind), "agent 3 did not count a {kind} reading: {three}");
    }
    assert!(!four.contains("range_negative"), "sensor 3's reading on agent 4's key was delivered: {four}");
    let more = after["dropped_messages"].as_u64().expect("dropped") - dropped;
    assert!(more >= 7, "the 7 bad readings added {more} drops: {after}");
}
