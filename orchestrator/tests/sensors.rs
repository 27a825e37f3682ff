//! Sensors outside the project: a `cotrack up` network with external measurements, fed by
//! `examples/sensor.py` from the ranges `cotrack sim --export-ranges` wrote for the default
//! scenario's seed 1, against the same network fed the same ranges by the target-sim.

mod common;
mod sensing;
#[path = "status/mod.rs"]
mod status;

use common::*;
use sensing::{estimates, played, score, truth};
use std::ops::RangeInclusive;
use std::path::Path;
use std::process::Command;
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
    let playing = sensing::play(&sensed.state, &ranges, &[]);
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
    sensing::assert_reported_as_often(&sensed_estimates, &sensed_counts, &fed_counts, 20, COMPARED);
    assert!(sensed_msee <= 1.2 * fed_msee, "MSEE {sensed_msee} through the sensors, {fed_msee} through the target-sim");

    // 10% of the readings lost, 5% late; then readings no agent may take.
    let (lossy, lossy_mcap) = up(tmp.path(), "lossy", &["--external-measurements"]);
    let playing = sensing::play(&lossy.state, &ranges, &["--drop", "0.1", "--late", "0.05", "--seed", "7"]);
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
