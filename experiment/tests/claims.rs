//! The paper's claims, each over 20 seeds, through the same code path as `cotrack sim`, each
//! held to the effect measured today.
//!
//! The margin: an effect is computed per seed, and the test asks its mean over the 20 seeds
//! to stay within 3 standard errors (sd / sqrt(20)) of the value measured on 2026-12-13. The
//! draws are fixed, so today's code gives the measured value exactly; a change that moves the
//! mean by more than 3 standard errors is more than another draw of seeds would plausibly do,
//! so it is a real change of the effect, not noise.

mod common;

use common::{by_label, holds_at_least, holds_near, reduction, run};
use cotrack_core::config::Profile;

#[test]
fn case1_denser_graph_has_lower_msee() {
    let results = run("case1", None);
    holds_at_least(
        "case 1: MSEE reduction p = 0.3 -> 0.7 (alg1)",
        &reduction(&results, "p0.3/alg1", "p0.7/alg1"),
        MEASURED_CASE1,
    );
}

#[test]
fn case2_more_consensus_rounds_lower_msee() {
    let results = run("case2", None);
    holds_at_least(
        "case 2: MSEE reduction L = 10 -> 100 (alg1)",
        &reduction(&results, "L10/alg1", "L100/alg1"),
        MEASURED_CASE2,
    );
}

#[test]
fn case3_harsher_saturation_and_detection_both_help_against_outliers() {
    let results = run("case3", None);
    holds_at_least(
        "case 3: MSEE reduction xi = 4 -> 2 (alg1)",
        &reduction(&results, "xi4/alg1", "xi2/alg1"),
        MEASURED_CASE3_XI,
    );
    holds_at_least(
        "case 3: MSEE reduction alg1 -> alg2 (xi = 4)",
        &reduction(&results, "xi4/alg1", "xi4/alg2"),
        MEASURED_CASE3_DETECTION,
    );
    // Not a claim of the paper but what the detector does here: it isolates the outlier-hit
    // ranges like faults. A change in either direction is a change of the detector.
    let fpr: Vec<f64> = by_label(&results, "xi4/alg2")
        .seeds
        .iter()
        .map(|s| s.detection.as_ref().and_then(|d| d.fpr_after_warmup).expect("benign ticks"))
        .collect();
    holds_near("case 3: alg2 flags outlier-hit pairs (FPR after warm-up, xi = 4)", &fpr, MEASURED_CASE3_FPR);
}

#[test]
fn case4_flags_both_victims_from_onset_with_few_false_alarms() {
    let results = run("case4", None);
    let (alg1, alg2) = (by_label(&results, "alg1"), by_label(&results, "alg2"));
    for (s1, s2) in alg1.seeds.iter().zip(&alg2.seeds) {
        let d = s2.detection.as_ref().expect("alg2 detects");
        assert_eq!(d.attacked_agents.len(), 2, "seed {}", s2.seed);
        assert_eq!(d.episodes, 2, "seed {}", s2.seed);
        assert_eq!(
            (d.episodes_missed, d.delay_max),
            (0, Some(0)),
            "seed {}: each victim flagged at its first attacked tick",
            s2.seed
        );
        assert_eq!(d.tpr, Some(1.0), "seed {}: flagged at every attacked tick", s2.seed);
        let fpr = d.fpr_after_warmup.expect("benign ticks");
        assert!(fpr < 0.01, "seed {}: false-positive rate after warm-up {fpr}", s2.seed);
        assert!(s2.msee_pos < s1.msee_pos, "seed {}: alg2 {} vs alg1 {}", s2.seed, s2.msee_pos, s1.msee_pos);
    }
    holds_at_least("case 4: MSEE reduction alg1 -> alg2", &reduction(&results, "alg1", "alg2"), MEASURED_CASE4);
}

#[test]
fn case5_detection_cuts_average_msee() {
    let results = run("case5", None);
    holds_at_least("case 5: MSEE reduction alg1 -> alg2", &reduction(&results, "alg1", "alg2"), MEASURED_CASE5);
    let tpr: Vec<f64> = by_label(&results, "alg2")
        .seeds
        .iter()
        .map(|s| s.detection.as_ref().and_then(|d| d.tpr).expect("attacked pairs"))
        .collect();
    holds_at_least("case 5: TPR", &tpr, MEASURED_CASE5_TPR);
}

#[test]
fn case6_every_burst_flagged_at_its_first_tick() {
    let results = run("case6", None);
    for seed in &by_label(&results, "alg2").seeds {
        let d = seed.detection.as_ref().expect("alg2 detects");
        assert_eq!(d.episodes, 8, "seed {}: 4 victims x 2 bursts", seed.seed);
        assert_eq!(d.episodes_missed, 0, "seed {}", seed.seed);
        assert_eq!(d.delay_max, Some(0), "seed {}: worst delay", seed.seed);
        assert_eq!(d.tpr, Some(1.0), "seed {}: flagged at every attacked tick", seed.seed);
    }
}

#[test]
fn literal_profile_is_orders_of_magnitude_worse() {
    let stable = run("case4", Some(Profile::Stable));
    let literal = run("case4", Some(Profile::Literal));
    for label in ["alg1", "alg2"] {
        let orders: Vec<f64> = by_label(&stable, label)
            .seeds
            .iter()
            .zip(&by_label(&literal, label).seeds)
            .map(|(s, l)| (l.msee_pos / s.msee_pos).log10())
            .collect();
        holds_at_least(
            &format!("literal / stable MSEE, orders of magnitude ({label})"),
            &orders,
            if label == "alg1" { MEASURED_LITERAL_ALG1 } else { MEASURED_LITERAL_ALG2 },
        );
    }
}

// Measured on 2026-12-13: means over seeds 1..=20 of the per-seed effects (standard errors in
// brackets; the test prints both). Case 3's saturation effect (0.150 [0.051]) is the weakest:
// its seeds disagree, so 3 standard errors reach down to no effect at all.
const MEASURED_CASE1: f64 = 0.3483; // [0.0306]
const MEASURED_CASE2: f64 = 0.3033; // [0.0242]
const MEASURED_CASE3_XI: f64 = 0.1504; // [0.0508]
const MEASURED_CASE3_DETECTION: f64 = 0.3025; // [0.0231]
const MEASURED_CASE3_FPR: f64 = 0.0988; // [0.0046]
const MEASURED_CASE4: f64 = 0.5136; // [0.0374]
const MEASURED_CASE5: f64 = 0.9414; // [0.0110]
const MEASURED_CASE5_TPR: f64 = 0.8017; // [0.0294]
const MEASURED_LITERAL_ALG1: f64 = 5.9393; // [0.0383]
const MEASURED_LITERAL_ALG2: f64 = 6.0579; // [0.0380]
