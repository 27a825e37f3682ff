//! The paper's claims, each over 20 seeds, through the same code path as `cotrack sim`.

use cotrack_experiment::plan::plan;
use cotrack_experiment::runs::{run_all, RunResults};
use cotrack_core::config::Profile;
use std::path::Path;

const SEEDS: &str = "1..=20";

fn run(case: &str, profile: Option<Profile>) -> Vec<RunResults> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(format!("{case}.toml"));
    let plan = plan(&path, None, Some(SEEDS), profile, &[]).expect("scenario resolves");
    assert_eq!(plan.seeds.len(), 20);
    run_all(&plan.runs, &plan.seeds, None, true).expect("runs")
}

fn by_label<'a>(results: &'a [RunResults], label: &str) -> &'a RunResults {
    results.iter().find(|r| r.run.label == label).unwrap_or_else(|| panic!("no run {label}"))
}

fn mean_msee(results: &[RunResults], label: &str) -> f64 {
    let r = by_label(results, label);
    r.seeds.iter().map(|s| s.msee_pos).sum::<f64>() / r.seeds.len() as f64
}

#[test]
fn case1_denser_graph_has_lower_msee() {
    let results = run("case1", None);
    let (sparse, dense) = (mean_msee(&results, "p0.3/alg1"), mean_msee(&results, "p0.7/alg1"));
    assert!(dense < sparse, "p = 0.7: {dense}, p = 0.3: {sparse}");
}

#[test]
fn case2_more_consensus_rounds_lower_msee() {
    let results = run("case2", None);
    let (few, many) = (mean_msee(&results, "L10/alg1"), mean_msee(&results, "L100/alg1"));
    assert!(many < few, "L = 100: {many}, L = 10: {few}");
}

#[test]
fn case4_flags_both_victims_from_onset_with_few_false_alarms() {
    let results = run("case4", None);
    let (alg1, alg2) = (by_label(&results, "alg1"), by_label(&results, "alg2"));
    for (s1, s2) in alg1.seeds.iter().zip(&alg2.seeds) {
        let d = s2.detection.as_ref().expect("alg2 detects");
        assert_eq!(d.attacked_agents.len(), 2, "seed {}", s2.seed);
        assert_eq!(d.episodes, 2, "seed {}", s2.seed);
        assert_eq!((d.episodes_missed, d.delay_max), (0, Some(0)), "seed {}: each victim flagged at its first attacked tick", s2.seed);
        assert_eq!(d.tpr, Some(1.0), "seed {}: flagged at every attacked tick", s2.seed);
        let fpr = d.fpr_after_warmup.expect("benign ticks");
        assert!(fpr < 0.01, "seed {}: false-positive rate after warm-up {fpr}", s2.seed);
        assert!(s2.msee_pos < s1.msee_pos, "seed {}: alg2 {} vs alg1 {}", s2.seed, s2.msee_pos, s1.msee_pos);
    }
}

#[test]
fn case5_detection_cuts_average_msee_by_at_least_65_percent() {
    let results = run("case5", None);
    let (alg1, alg2) = (mean_msee(&results, "alg1"), mean_msee(&results, "alg2"));
    let reduction = 1.0 - alg2 / alg1;
    assert!(reduction >= 0.65, "alg2 {alg2} vs alg1 {alg1}: reduction {:.1}%", 100.0 * reduction);
}

#[test]
fn case6_every_burst_flagged_within_one_tick() {
    let results = run("case6", None);
    for seed in &by_label(&results, "alg2").seeds {
        let d = seed.detection.as_ref().expect("alg2 detects");
        assert_eq!(d.episodes, 8, "seed {}: 4 victims x 2 bursts", seed.seed);
        assert_eq!(d.episodes_missed, 0, "seed {}", seed.seed);
        assert!(d.delay_max.is_some_and(|m| m <= 1), "seed {}: worst delay {:?}", seed.seed, d.delay_max);
    }
}

#[test]
fn literal_profile_is_orders_of_magnitude_worse() {
    let stable = run("case4", Some(Profile::Stable));
    let literal = run("case4", Some(Profile::Literal));
    for label in ["alg1", "alg2"] {
        let (s, l) = (mean_msee(&stable, label), mean_msee(&literal, label));
        assert!(l > 100.0 * s, "{label}: literal {l} vs stable {s}");
    }
}
