use super::messages::AgentRow;
use super::*;
use crate::plan::{plan, PlanOptions, Seeds};
use crate::runs::{self, TickRow};
use crate::scenario::Algorithm;
use std::path::Path;

fn case4() -> (crate::plan::Plan, Vec<crate::runs::RunResults>) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace");
    let options = PlanOptions {
        seeds: Some(Seeds::one(2)),
        overrides: vec!["ticks=60".parse().expect("assignment")],
        // The dkf too: its attack is on its range, which a recording keeps in that form.
        algorithms: vec![Algorithm::Alg1, Algorithm::Alg2, Algorithm::Ckf, Algorithm::Dkf],
        ..PlanOptions::default()
    };
    let plan = plan(&root.join("scenarios/case4.toml"), &options).expect("plan");
    let results = runs::run_all(&plan.runs, &plan.seeds, None, true).expect("runs");
    (plan, results)
}

#[test]
fn a_recorded_sim_reads_back_and_replays_to_the_same_rows() {
    let (plan, results) = case4();
    assert_eq!(results.len(), 4);
    let dkf = &results[3].seeds[0];
    assert!(dkf.rows.iter().any(|r| r.attacked), "case 4 attacks the dkf within 60 ticks");
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("case4.mcap");
    let written = record_plan(&file, &plan, &results, 2, &Default::default()).expect("recorded");
    assert_eq!(written.ticks, 60 * results.len() as u64);
    // Setup once, then five channels a tick, per run.
    assert_eq!(written.messages, results.len() as u64 * (1 + 5 * 60));
    let recording = read(&file).expect("reads");
    let labels: Vec<&str> = recording.runs.iter().map(|(l, _)| l.as_str()).collect();
    let expected: Vec<&str> = results.iter().map(|r| r.run.label.as_str()).collect();
    assert_eq!(labels, expected);
    for ((_, recorded), result) in recording.runs.iter().zip(&results) {
        let rows: Vec<AgentRow> = result.seeds[0].rows.iter().map(AgentRow::of).collect();
        let read_back: Vec<AgentRow> = recorded.agents.iter().flat_map(|t| t.agents.clone()).collect();
        assert_eq!(read_back, rows, "{}: rows read back", result.run.label);
        let as_rows: Vec<TickRow> =
            recorded.agents.iter().flat_map(|t| t.agents.iter().map(|r| r.to_tick_row(t.tick))).collect();
        assert_eq!(as_rows, result.seeds[0].rows, "{}: rows back as ticks.csv's", result.run.label);
        let last = recorded.metrics.last().and_then(|m| m.msee_pos).expect("msee");
        assert_eq!(
            last.to_bits(),
            result.seeds[0].msee_pos.to_bits(),
            "{}: the running MSEE ends at the run's",
            result.run.label
        );
    }
    // The dkf's and the centralised filter's covariance is recorded for every estimate, a
    // symmetric 6 x 6 with a positive diagonal; Algorithms 1 and 2 keep none.
    for ((_, recorded), result) in recording.runs.iter().zip(&results) {
        let rows = recorded.agents.iter().flat_map(|t| &t.agents).filter(|r| r.estimate.is_some());
        for row in rows {
            match (&row.covariance, result.run.algorithm) {
                (Some(p), Algorithm::Dkf | Algorithm::Ckf) => {
                    assert_eq!(p.len(), 36);
                    assert!((0..6).all(|i| p[i * 7] > 0.0), "a variance not positive: {p:?}");
                    assert!((0..6).all(|i| (0..6).all(|j| p[i * 6 + j] == p[j * 6 + i])), "not symmetric: {p:?}");
                }
                (None, Algorithm::Alg1 | Algorithm::Alg2) => {}
                (c, a) => panic!("{}: {a:?} with covariance {c:?}", result.run.label),
            }
        }
    }
    let (replayed_plan, replayed) = replay::replay(&recording).expect("replays");
    assert_eq!(replayed_plan.seeds, vec![2]);
    for (a, b) in results.iter().zip(&replayed) {
        assert_eq!(a.run.config, b.run.config, "{}: the scenario keys read back", a.run.label);
        assert_eq!(a.seeds[0].rows, b.seeds[0].rows, "{}: the replay's rows", a.run.label);
    }
}

#[test]
fn a_replay_refuses_a_recording_with_a_lost_tick() {
    let (plan, results) = case4();
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("case4.mcap");
    record_plan(&file, &plan, &results, 2, &Default::default()).expect("recorded");
    let mut recording = read(&file).expect("reads");
    recording.runs[0].1.inputs.remove(17);
    let error = format!("{:#}", replay::replay(&recording).err().expect("a hole"));
    assert!(error.contains("tick 19 where tick 18 was expected"), "{error}");
}

#[test]
fn what_is_not_a_recording_says_so() {
    let error = format!("{:#}", read_bytes(b"not an mcap file at all").expect_err("garbage"));
    assert!(error.contains("not an MCAP file") || error.contains("damaged"), "{error}");
}
