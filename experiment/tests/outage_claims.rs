//! Outages, held to what was measured on seeds 1..=20 with the margins of claims.rs (3
//! standard errors of the per-seed effect): the track heals after every agent has heard
//! nothing for 30 or 300 ticks, detection is as good after re-acquisition as without the
//! outage, and an attack that starts right after re-acquisition is flagged at once.
//!
//! "Before the outage" is the same seed without it: the run is the same to the bit until the
//! outage starts, and over 300 ticks the default target leaves the agents' box, so the MSEE of
//! ticks before the outage is no yardstick for ticks 400 on (the run without the outage has
//! 3.1 times its own earlier MSEE there, measured).

mod common;

use common::{by_label, holds_at_most, mean_and_error, run_with};
use cotrack_experiment::runs::{RunResults, SeedResult};
use cotrack_experiment::scenario::Algorithm;
use std::collections::BTreeMap;

const TRACKERS: &[Algorithm] = &[Algorithm::Alg2, Algorithm::Dkf];

/// Honest agents' mean squared position error over ticks `first..=last`.
fn msee(seed: &SeedResult, first: u32, last: u32) -> f64 {
    let errors: Vec<f64> = seed
        .rows
        .iter()
        .filter(|r| r.gap.is_none() && !r.byzantine && (first..=last).contains(&r.tick))
        .map(|r| r.err_pos)
        .collect();
    errors.iter().sum::<f64>() / errors.len() as f64
}

/// Flags per agent from tick `first` on.
fn flags_from(seed: &SeedResult, first: u32) -> BTreeMap<u32, u32> {
    let mut flags = BTreeMap::new();
    for r in seed.rows.iter().filter(|r| r.flagged && r.tick >= first) {
        *flags.entry(r.agent.expect("an agent's row")).or_insert(0) += 1;
    }
    flags
}

/// TPR over the attacked pairs of ticks `first..=last`.
fn tpr(seed: &SeedResult, first: u32, last: u32) -> f64 {
    let attacked: Vec<bool> = seed
        .rows
        .iter()
        .filter(|r| r.attacked && r.gap.is_none() && (first..=last).contains(&r.tick))
        .map(|r| r.flagged)
        .collect();
    attacked.iter().filter(|f| **f).count() as f64 / attacked.len() as f64
}

fn outage(first: u32, last: u32) -> String {
    format!("faults.outages=[{{ ticks = [{first}, {last}] }}]")
}

fn per_seed(with: &RunResults, without: &RunResults, effect: impl Fn(&SeedResult, &SeedResult) -> f64) -> Vec<f64> {
    with.seeds.iter().zip(&without.seeds).map(|(w, o)| effect(w, o)).collect()
}

/// Every agent silent for ticks 100..=last: MSEE of ticks last+11..=last+20 against the run
/// without the outage, then no agent flagged more often than without it.
fn heals(last: u32, measured: [(Algorithm, f64); 2]) {
    let ticks = format!("ticks={}", last + 100);
    let with = run_with("default", &[ticks.clone(), outage(100, last)], TRACKERS);
    let without = run_with("default", &[ticks], TRACKERS);
    for (algorithm, measured) in measured {
        let label = algorithm.name();
        let (w, o) = (by_label(&with, label), by_label(&without, label));
        let ratio = per_seed(w, o, |w, o| msee(w, last + 11, last + 20) / msee(o, last + 11, last + 20));
        let (mean, _) = mean_and_error(&ratio);
        assert!(
            mean < 2.0,
            "{label}: {} ticks out, MSEE 11-20 ticks after {mean} times the run's without the outage",
            last - 99
        );
        holds_at_most(
            &format!("{label}, {} ticks out: MSEE of ticks b+11..b+20 / without the outage", last - 99),
            &ratio,
            measured,
        );
        let literal = per_seed(w, o, |w, _| msee(w, last + 11, last + 20) / msee(w, 90, 99));
        eprintln!(
            "{label}, {} ticks out: MSEE of ticks b+11..b+20 / ticks 90..99 of the same run: mean {:.3}",
            last - 99,
            mean_and_error(&literal).0
        );
        let extra = per_seed(w, o, |w, o| {
            let (fw, fo) = (flags_from(w, last + 21), flags_from(o, last + 21));
            fw.iter().map(|(agent, n)| n.saturating_sub(fo.get(agent).copied().unwrap_or(0))).sum::<u32>() as f64
        });
        holds_at_most(
            &format!("{label}, {} ticks out: flags beyond the run's without the outage, from b+21 on", last - 99),
            &extra,
            0.0,
        );
    }
}

#[test]
fn after_thirty_ticks_of_silence_the_track_heals() {
    heals(129, [(Algorithm::Alg2, MEASURED_30_ALG2), (Algorithm::Dkf, MEASURED_30_DKF)]);
    // Thirty ticks the target stays in the box: the MSEE before the outage is a fair yardstick.
    let with = run_with("default", &["ticks=229".to_string(), outage(100, 129)], TRACKERS);
    for (algorithm, measured) in
        [(Algorithm::Alg2, MEASURED_30_ALG2_LITERAL), (Algorithm::Dkf, MEASURED_30_DKF_LITERAL)]
    {
        let literal: Vec<f64> =
            by_label(&with, algorithm.name()).seeds.iter().map(|s| msee(s, 140, 149) / msee(s, 90, 99)).collect();
        assert!(
            mean_and_error(&literal).0 < 2.0,
            "{}: MSEE of ticks 140..149 / 90..99 {literal:.3?}",
            algorithm.name()
        );
        holds_at_most(&format!("{}: MSEE of ticks 140..149 / 90..99", algorithm.name()), &literal, measured);
    }
}

#[test]
fn after_three_hundred_ticks_of_silence_the_track_heals() {
    heals(399, [(Algorithm::Alg2, MEASURED_300_ALG2), (Algorithm::Dkf, MEASURED_300_DKF)]);
}

/// Case 4 and 5 with ticks 51..=150 silent: TPR over ticks 151..=200 at least that of the same
/// ticks without the outage, less 3 of its standard errors.
#[test]
fn after_an_outage_detection_is_as_good_as_without_it() {
    for case in ["case4", "case5"] {
        let with = run_with(case, &[outage(51, 150)], TRACKERS);
        let without = run_with(case, &[], TRACKERS);
        for algorithm in TRACKERS {
            let label = algorithm.name();
            let after: Vec<f64> = by_label(&with, label).seeds.iter().map(|s| tpr(s, 151, 200)).collect();
            let before: Vec<f64> = by_label(&without, label).seeds.iter().map(|s| tpr(s, 151, 200)).collect();
            let (today, margin) = mean_and_error(&before);
            let (mean, _) = mean_and_error(&after);
            eprintln!(
                "{case} {label}: TPR over 151..200 {mean:.4} after the outage, {today:.4} +- {margin:.4} without"
            );
            assert!(mean >= today - 3.0 * margin, "{case} {label}: TPR {mean:.4} after re-acquisition < {today:.4} - 3 x {margin:.4}; per seed {after:.3?}");
        }
    }
}

/// Two victims attacked from the tick after re-acquisition (ticks 100..=129 silent, the
/// agents back and re-acquired at 130, the attack from 131): flagged as without the outage.
#[test]
fn an_attack_right_after_reacquisition_is_flagged() {
    for (level, measured_delay) in [("high", 0.0), ("low", MEASURED_LOW_DELAY)] {
        let keys = |cut: bool| {
            let mut keys = vec![
                "ticks=250".to_string(),
                "attack.victims=2".to_string(),
                format!("attack.levels=[\"{level}\"]"),
                "attack.onset=131".to_string(),
            ];
            if cut {
                keys.push(outage(100, 129));
            }
            keys
        };
        let with = run_with("default", &keys(true), TRACKERS);
        let without = run_with("default", &keys(false), TRACKERS);
        for algorithm in TRACKERS {
            let label = algorithm.name();
            let (w, o) = (by_label(&with, label), by_label(&without, label));
            assert!(
                w.seeds.iter().all(|s| s.rows.iter().any(|r| r.reacquired && r.tick == 130)),
                "{label}: re-acquired at tick 130"
            );
            let detection = |s: &SeedResult| s.detection.clone().expect("a detecting run");
            let tprs: Vec<f64> = w.seeds.iter().map(|s| detection(s).tpr.expect("attacked pairs")).collect();
            let (today, margin) =
                mean_and_error(&o.seeds.iter().map(|s| detection(s).tpr.expect("attacked pairs")).collect::<Vec<_>>());
            assert!(
                mean_and_error(&tprs).0 >= today - 3.0 * margin,
                "{label}, {level}: TPR {tprs:.3?} against {today:.4} +- {margin:.4} without the outage"
            );
            let delays: Vec<f64> =
                w.seeds.iter().map(|s| detection(s).delay_mean.expect("every episode flagged")).collect();
            let delay = if *algorithm == Algorithm::Dkf { 0.0 } else { measured_delay };
            holds_at_most(&format!("{label}, {level}: mean ticks from onset to the first flag"), &delays, delay);
            assert!(
                w.seeds.iter().all(|s| detection(s).episodes_missed == 0),
                "{label}, {level}: an episode went unflagged"
            );
        }
    }
}

// Measured on seeds 1..=20 (the measurement log in the docs has the runs).
const MEASURED_30_ALG2: f64 = 1.029;
const MEASURED_30_DKF: f64 = 1.042;
const MEASURED_30_ALG2_LITERAL: f64 = 1.438;
const MEASURED_30_DKF_LITERAL: f64 = 1.490;
const MEASURED_300_ALG2: f64 = 0.994;
const MEASURED_300_DKF: f64 = 1.464;
const MEASURED_LOW_DELAY: f64 = 1.25;
