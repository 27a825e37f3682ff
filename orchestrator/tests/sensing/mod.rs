//! What the tests of networks fed by sensors share: `examples/sensor.py` playing a CSV of
//! ranges into a running network, and the recorded estimates scored against the exported
//! truth. Needs the test binary's `common` module (the Python, the workspace).
#![allow(dead_code, reason = "each test file uses a part")]

use std::collections::BTreeMap;
use std::ops::RangeInclusive;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Every recorded estimate of the file's first run, by (tick, agent).
pub fn estimates(recording: &Path) -> BTreeMap<(u32, u32), [f64; 6]> {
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

/// The exported truth's positions (`cotrack sim --export-ranges`'s second file), by tick.
pub fn truth(csv: &Path) -> BTreeMap<u32, [f64; 3]> {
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
pub fn score(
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

/// Every agent of `0..agents` reported at least 90% as many of `ticks` in `ours` as in
/// `reference`; the ticks it did not report are named.
pub fn assert_reported_as_often(
    ours: &BTreeMap<(u32, u32), [f64; 6]>,
    our_counts: &BTreeMap<u32, u32>,
    reference_counts: &BTreeMap<u32, u32>,
    agents: u32,
    ticks: RangeInclusive<u32>,
) {
    for agent in 0..agents {
        let (f, s) = (reference_counts.get(&agent).copied().unwrap_or(0), our_counts.get(&agent).copied().unwrap_or(0));
        assert!(
            f64::from(s) >= 0.9 * f64::from(f),
            "agent {agent} reported {s} ticks through the sensors, {f} in the reference; not through the sensors: {:?}",
            ticks.clone().filter(|t| !ours.contains_key(&(*t, agent))).collect::<Vec<_>>()
        );
    }
}

/// `examples/sensor.py` playing `ranges` into the network of the state file `state`, with
/// `extra` flags.
pub fn play(state: &Path, ranges: &Path, extra: &[&str]) -> Child {
    Command::new(crate::common::browser::python_with_zenoh())
        .arg(crate::common::workspace().join("examples/sensor.py"))
        .arg(ranges)
        .args(extra)
        .env("COTRACK_STATE", state)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sensor.py starts")
}

/// What sensor.py said it did: sent, dropped, late, past.
pub fn played(child: Child) -> serde_json::Value {
    let out = crate::common::wait_output(child, Duration::from_secs(60));
    assert!(out.status.success(), "sensor.py: {}", crate::common::stderr(&out));
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("sensor.py's counts: {e}: {}", crate::common::stderr(&out)))
}
