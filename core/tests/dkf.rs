//! The distributed Kalman filter (`dkf`) against the centralised one it approximates, and its
//! NIS test against the false-alarm probability it is given.

use cotrack_core::ckf;
use cotrack_core::config::{Config, ConsensusWeights};
use cotrack_core::sim::{self, Algorithm, Delivery};
use cotrack_core::world::World;

fn ranges(world: &World, config: &Config) -> Vec<Vec<Option<f64>>> {
    world.measurements.iter().map(|tick| tick.iter().map(|m| m.range(config.signal_speed)).collect()).collect()
}

/// On a complete graph with eps = 1/N one round is the exact average (and so are Metropolis
/// weights, 1/(1 + (N - 1)) = 1/N), so the dkf's agents hold the centralised information every
/// tick: every agent's estimate equals the CKF's (the same EKF linearisation at the same
/// prediction) up to rounding, at every tick.
#[test]
fn on_a_complete_graph_with_exact_averaging_every_agent_is_the_centralised_filter() {
    for weights in [ConsensusWeights::Eps, ConsensusWeights::Metropolis] {
        exact_averaging_is_the_centralised_filter(weights);
    }
}

fn exact_averaging_is_the_centralised_filter(weights: ConsensusWeights) {
    let mut config = Config::default();
    config.dkf_weights = weights;
    config.agents = 6;
    config.p = 1.0;
    config.eps = 1.0 / 6.0;
    config.rounds = 3;
    config.ticks = 100;
    // The test compares estimates, so the NIS test must not drop a range the CKF uses.
    config.false_alarm = 1e-12;
    let world = World::draw(&config, 3).expect("a world");
    let out = sim::run_consensus(&world, &config, Algorithm::Dkf, Delivery::Fifo).expect("runs");
    let reference = ckf::run_ckf(&config, &world.positions, &world.initial_estimates, &ranges(&world, &config));
    let mut worst: f64 = 0.0;
    for (tick, (reports, x)) in out.reports.iter().zip(&reference).enumerate() {
        for r in reports.iter().flatten() {
            assert!(!r.flagged, "tick {}: agent {} flagged", tick + 1, r.agent);
            let relative = (r.estimate - x).norm() / x.norm();
            worst = worst.max(relative);
        }
    }
    eprintln!("{weights:?}: largest relative difference to the CKF over 100 ticks: {worst:e}");
    assert!(worst < 1e-9, "the dkf left the centralised filter by {worst:e} (relative)");
}

/// With no attack the NIS of a clean range is chi-square with one degree of freedom, and so is
/// its residual against the neighbours' ranges' fit; a range is flagged when both exceed the
/// quantile of `1 - false_alarm`, so the share of (agent, tick) pairs flagged after the warm-up
/// is at most the false-alarm probability (within 4 binomial standard deviations of it). Both
/// share the own range's noise, so it is well above the square of it: measured 61 of 18 000
/// (0.34%) at 1%, where the NIS alone gave 171 (0.95%); under 40 would be a detector that has
/// stopped looking (3 Poisson standard deviations below).
#[test]
fn the_range_tests_false_alarm_rate_is_at_most_its_nominal_probability() {
    let mut config = Config::default();
    config.false_alarm = 0.01;
    // The per-tick test alone: the CUSUM's alarms come on top.
    config.cusum_threshold = 1e9;
    let (mut pairs, mut flags) = (0u64, 0u64);
    for seed in 1..=5 {
        let world = World::draw(&config, seed).expect("a world");
        let out = sim::run_consensus(&world, &config, Algorithm::Dkf, Delivery::Fifo).expect("runs");
        for reports in out.reports.iter().skip(config.warmup as usize) {
            pairs += reports.iter().flatten().count() as u64;
            flags += reports.iter().flatten().filter(|r| r.flagged).count() as u64;
        }
    }
    let expected = pairs as f64 * config.false_alarm;
    let sd = (expected * (1.0 - config.false_alarm)).sqrt();
    eprintln!("{flags} false alarms in {pairs} pairs, {expected:.0} +- {sd:.1} expected");
    assert!(
        flags as f64 <= expected + 4.0 * sd,
        "{flags} false alarms in {pairs} pairs: at most {expected:.0} + 4 x {sd:.1} expected"
    );
    assert!(flags >= 40, "{flags} false alarms in {pairs} pairs: 61 measured, the test has stopped looking");
}
