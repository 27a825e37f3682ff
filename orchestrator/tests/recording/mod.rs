//! A recorded `cotrack run`: read by the Python `mcap` package and checked against the run's
//! ticks.csv to the bit, its messages checked against their schemas (Foxglove's published
//! SceneUpdate among them), replayed to the same ticks.csv, and replayed from what it recorded
//! rather than from its seed.

pub mod wire;

use super::common::{cotrack, run_bounded, stderr, workspace};
use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// A Python with the `mcap` reader and the schema checkers, made under target/ the first time.
fn python_with_mcap() -> PathBuf {
    let venv = workspace().join("target").join("python-mcap");
    let python = venv.join("bin").join("python");
    let packages = [
        "mcap==1.6.0",
        "zstandard==0.25.0",
        "jsonschema==4.26.0",
        "foxglove-schemas-protobuf==0.4.0",
        "protobuf==7.36.2",
    ];
    let ready = venv.join(format!("ready-{}", packages.join("-")));
    if !ready.exists() {
        let made = Command::new("python3").args(["-m", "venv"]).arg(&venv).status().expect("python3 -m venv");
        assert!(made.success(), "python3 -m venv {} failed", venv.display());
        let pip = Command::new(venv.join("bin").join("pip"))
            .args(["install", "--quiet"])
            .args(packages)
            .status()
            .expect("pip");
        assert!(pip.success(), "pip install {packages:?} failed (the Python package registry must be reachable)");
        std::fs::write(&ready, "").expect("marker");
    }
    python
}

fn read_mcap(recording: &Path, extra: &[&str]) -> std::process::Output {
    let mut python = Command::new(python_with_mcap());
    python.arg(workspace().join("examples").join("read_mcap.py")).arg(recording).args(extra);
    run_bounded(python, Duration::from_secs(180))
}

/// Copies a recording, changing what `change` returns for a message (its topic and bytes).
fn rewrite(from: &Path, to: &Path, mut change: impl FnMut(&str, &[u8]) -> Option<Vec<u8>>) {
    let bytes = std::fs::read(from).expect("recording");
    let file = std::fs::File::create(to).expect("copy");
    let mut writer = mcap::Writer::new(std::io::BufWriter::new(file)).expect("writer");
    for message in mcap::MessageStream::new(&bytes).expect("mcap") {
        let mut message = message.expect("message");
        if let Some(data) = change(&message.channel.topic, &message.data) {
            message.data = Cow::Owned(data);
        }
        writer.write(&message).expect("write");
    }
    writer.finish().expect("finish");
}

pub fn replay(recording: &Path, out: &Path) -> std::process::Output {
    let mut replay = cotrack();
    replay.args(["replay"]).arg(recording).arg("--out").arg(out).args(["--quiet", "--no-plots"]);
    run_bounded(replay, Duration::from_secs(120))
}

/// `run_dir` holds a finished `cotrack run` of case 4 (alg1, alg2, ckf, dkf), recorded to
/// `recording`.
pub fn assert_recording_replays(run_dir: &Path, recording: &Path) {
    let ticks_csv = run_dir.join("ticks.csv");
    let checked = read_mcap(recording, &["--check", ticks_csv.to_str().expect("utf-8"), "--validate"]);
    let said = String::from_utf8_lossy(&checked.stdout);
    assert!(checked.status.success(), "read_mcap.py --check --validate: {said}{}", stderr(&checked));
    // Three distributed runs of 20 agents and the centralised filter, 200 ticks each.
    assert!(said.contains(&format!("checked {} agent ticks", 3 * 20 * 200 + 200)), "{said}");
    assert!(said.contains("scenes as foxglove.SceneUpdate"), "{said}");
    let shown = read_mcap(recording, &["--run", "alg2", "--every", "50"]);
    let said = String::from_utf8_lossy(&shown.stdout);
    assert!(shown.status.success() && said.contains("flagged agents per tick") && said.contains(" 200  "), "{said}");

    let tmp = tempfile::tempdir().expect("tempdir");
    let again = tmp.path().join("replay");
    let out = replay(recording, &again);
    assert!(out.status.success(), "cotrack replay: {}", stderr(&out));
    let (a, b) = (std::fs::read(&ticks_csv).expect("run"), std::fs::read(again.join("ticks.csv")).expect("replay"));
    assert!(a == b, "the replay's ticks.csv differs from the recorded run's");

    // One range of alg2 at tick 50 moved by 5 m: only a replay that reads the recorded ranges
    // (not one that draws the world again from the seed) changes.
    let changed = tmp.path().join("changed.mcap");
    let mut moved = false;
    rewrite(recording, &changed, |topic, data| {
        let mut inputs: serde_json::Value = serde_json::from_slice(data).ok()?;
        if topic != "/alg2/inputs" || inputs["tick"] != 50 {
            return None;
        }
        let range = inputs["ranges"][3].as_f64()?;
        inputs["ranges"][3] = serde_json::json!(range + 5.0);
        moved = true;
        serde_json::to_vec(&inputs).ok()
    });
    assert!(moved, "no alg2 inputs at tick 50 in the recording");
    let moved_dir = tmp.path().join("moved");
    let out = replay(&changed, &moved_dir);
    assert!(out.status.success(), "cotrack replay of the changed file: {}", stderr(&out));
    let c = std::fs::read(moved_dir.join("ticks.csv")).expect("replay");
    assert!(c != a, "a changed recorded range left the replay's ticks.csv as it was");
    let differing: Vec<&str> = std::str::from_utf8(&a)
        .expect("utf-8")
        .lines()
        .zip(std::str::from_utf8(&c).expect("utf-8").lines())
        .filter(|(x, y)| x != y)
        .map(|(x, _)| x.split(',').next().unwrap_or(""))
        .collect();
    assert!(differing.iter().all(|run| *run == "alg2"), "runs other than alg2 changed: {differing:?}");
    let first = std::str::from_utf8(&c).expect("utf-8").lines().zip(std::str::from_utf8(&a).expect("utf-8").lines());
    let first_tick = first.filter(|(x, y)| x != y).filter_map(|(x, _)| x.split(',').nth(2)?.parse::<u32>().ok()).min();
    assert_eq!(first_tick, Some(50), "the change shows first at tick 50");

    // A message that is not JSON: the reader and the replay both refuse the file, naming it.
    let broken = tmp.path().join("broken.mcap");
    rewrite(recording, &broken, |topic, _| (topic == "/alg1/agents").then(|| b"{not json".to_vec()));
    let read = read_mcap(&broken, &["--check", ticks_csv.to_str().expect("utf-8")]);
    assert!(!read.status.success(), "read_mcap.py read a file with a broken message");
    assert!(String::from_utf8_lossy(&read.stderr).contains("/alg1/agents"), "{}", stderr(&read));
    let out = replay(&broken, &tmp.path().join("broken"));
    assert_eq!(out.status.code(), Some(2), "cotrack replay of a broken file: {}", stderr(&out));
    assert!(stderr(&out).contains("/alg1/agents") && stderr(&out).contains("does not parse"), "{}", stderr(&out));
}

/// The covariances of run `label` in two recordings (a network run's and the simulator's) are
/// the same, to the bit, agent by agent and tick by tick, and there is one for every estimate.
pub fn assert_same_covariances(a: &Path, b: &Path, label: &str) {
    let of = |path: &Path| -> Vec<(u32, Option<u32>, Option<Vec<u64>>)> {
        let read = cotrack_experiment::recording::read(path).expect("recording");
        let (_, run) = read.runs.iter().find(|(l, _)| l == label).expect("the run");
        run.agents
            .iter()
            .flat_map(|t| {
                t.agents.iter().map(|r| {
                    assert_eq!(r.covariance.is_some(), r.estimate.is_some(), "{label}: a covariance for each estimate");
                    (t.tick, r.agent, r.covariance.as_ref().map(|c| c.iter().map(|x| x.to_bits()).collect()))
                })
            })
            .collect()
    };
    let (first, second) = (of(a), of(b));
    assert!(first.iter().any(|(_, _, c)| c.is_some()), "{label}: no covariance recorded");
    assert!(first == second, "{label}: the network run's covariances differ from the simulator's");
}
