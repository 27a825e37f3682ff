//! A compose deployment fed by sensors outside it: `cotrack deploy compose
//! --external-measurements` runs no target-sim; `deploy up` sets the start of tick 1 on the
//! shared clock; `examples/sensor.py` on the host plays the ranges `cotrack sim
//! --export-ranges` wrote for case 4 (8 agents) through the router's published port with each
//! sensor's own credential. Needs a Docker engine and the base image, hence `#[ignore]`: the
//! README's test command (`.ci/run`) runs it with `--include-ignored`. It removes every image,
//! container and network it made, also on failure.

mod common;
mod deployed;
mod sensing;
mod status;

use deployed::{bounded, cotrack, docker, ids, text, tick, Deployed, ONE_AT_A_TIME};
use std::ops::RangeInclusive;
use std::time::Duration;

/// Every run of the test: case 4's world for 8 agents, with no attack of the scenario's own
/// (the test sends one live), the same keys for the export, the simulator and the deployment.
const WORLD: [&str; 2] = ["--set", "attack.victims=0"];
/// Ticks compared with the simulator: the sensors have begun (tick 1 comes 12 s after `deploy
/// up`, the agents have started by then and re-acquire within a few ticks) and no attack yet.
const COMPARED: RangeInclusive<u32> = 30..=130;
/// The live attack is sent after this tick.
const ATTACK_AFTER: u64 = 140;

#[test]
#[ignore = "needs a Docker engine and the base image (deploy/base-image.sh): cargo test -- --include-ignored"]
fn a_compose_deployment_fed_by_sensors_tracks_as_the_simulator_and_flags_a_live_attack() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // Made (the first time) before the deployment runs: its pip install takes seconds.
    common::browser::python_with_zenoh();
    let tmp = tempfile::tempdir().expect("tempdir");
    let (ranges, sim_mcap) = (tmp.path().join("ranges.csv"), tmp.path().join("sim.mcap"));
    let mut sim = cotrack(&["sim", "scenarios/case4.toml", "--set", "agents=8", "--algorithm", "alg2"]);
    sim.args(WORLD)
        .args(["--quiet", "--no-plots", "--export-ranges"])
        .arg(&ranges)
        .arg("--record")
        .arg(&sim_mcap)
        .arg("--out")
        .arg(tmp.path().join("sim"));
    let out = bounded(sim, Duration::from_secs(60));
    assert!(out.status.success(), "export: {}", text(&out));
    let truth = sensing::truth(&tmp.path().join("ranges.truth.csv"));

    let mut flags = vec!["--external-measurements", "--sensor-start", "up+12", "--record"];
    flags.extend_from_slice(&WORLD);
    let deployed = Deployed::written("sensors", &flags);
    let compose = std::fs::read_to_string(deployed.dir.join("compose.yaml")).expect("compose.yaml");
    assert!(!compose.contains("target-sim"), "a target-sim service beside the sensors");
    deployed.start(&[]);
    let state = deployed.dir.join("state.json");
    let playing = sensing::play(&state, &ranges, &[]);
    let long = Duration::from_secs(60);
    let before = deployed.wait_status("the sensors' ticks past the comparison", long, |s| tick(s) >= ATTACK_AFTER);
    assert_eq!(ids(&before["alive"]).len(), 8, "{before}");
    assert!(ids(&before["flagged"]).is_empty(), "flags before the attack: {before}");
    assert_eq!(before["ground_truth"], false, "{before}");
    assert_eq!(before["mode"], "realtime");

    let mut attack = cotrack(&["attack", "start", "--agents", "1,4", "--level", "high"]);
    attack.env("COTRACK_STATE", &state);
    let out = bounded(attack, Duration::from_secs(30));
    assert!(out.status.success(), "attack: {}", text(&out));
    let shown = deployed.wait_status("agents 1 and 4 flagged", long, |s| status::attacked_and_flagged(s, &[1, 4]));
    status::assert_flagged_within_5_ticks(&shown, &[1, 4], tick(&before));
    let counts = sensing::played(playing);
    let label = format!("label=cotrack.run={}", deployed.run);
    let containers = docker(&["ps", "-a", "--filter", &label, "--format", "{{.Label \"cotrack.role\"}}"]);
    let roles = String::from_utf8_lossy(&containers.stdout).to_string();
    assert!(!roles.contains("target-sim") && roles.contains("agent"), "containers by role: {roles}");

    let mut down = cotrack(&["deploy", "down"]);
    down.env("COTRACK_STATE", &state);
    let out = bounded(down, Duration::from_secs(120));
    assert!(out.status.success(), "deploy down: {}", text(&out));
    let ours = sensing::estimates(&deployed.dir.join("results/recording.mcap"));
    let simulated = sensing::estimates(&sim_mcap);
    let (our_msee, our_counts) = sensing::score(&ours, &truth, COMPARED);
    let (sim_msee, sim_counts) = sensing::score(&simulated, &truth, COMPARED);
    eprintln!(
        "ticks {COMPARED:?}: position MSEE {our_msee:.4} m² fed by sensors in containers, {sim_msee:.4} m² in the \
         simulator ({:.2}x); sensor.py {counts}",
        our_msee / sim_msee
    );
    sensing::assert_reported_as_often(&ours, &our_counts, &sim_counts, 8, COMPARED);
    assert!(our_msee <= 1.2 * sim_msee, "MSEE {our_msee} fed by sensors, {sim_msee} in the simulator");
}
