//! The simulator's seeded network faults: lossy runs finish, count what they lost, and stay as
//! accurate as the consensus theory says; delays within a slot change nothing; partitions and
//! silent agents end in deadlines, not a stall.

use cotrack_core::config::Config;
use cotrack_core::faults::{Partition, Silence};
use cotrack_core::metrics;
use cotrack_core::ncv::State;
use cotrack_core::sim::{self, Algorithm, Delivery, RunOutput};
use cotrack_core::world::World;

/// Position MSEE of a run, over agents and ticks.
fn msee(run: &RunOutput, world: &World) -> f64 {
    let estimates: Vec<Vec<State>> =
        run.reports.iter().map(|tick| tick.iter().flatten().map(|r| r.estimate).collect()).collect();
    metrics::average_msee(&estimates, &world.truth).0
}

fn bits(run: &RunOutput) -> Vec<u64> {
    run.all_reports().flat_map(|r| r.estimate.iter().map(|x| x.to_bits()).collect::<Vec<_>>()).collect()
}

fn sum(run: &RunOutput, f: impl Fn(usize) -> u64) -> u64 {
    (0..run.stats.len()).map(f).sum()
}

/// The default scenario (20 agents, p = 0.5, L = 20, 200 ticks), no attack: what loss does to
/// tracking alone.
fn clean() -> Config {
    let mut c = Config::default();
    c.attack.victims = 0;
    c
}

#[test]
fn ten_percent_loss_of_round_messages_costs_no_accuracy_and_is_counted() {
    let mut lossy = clean();
    lossy.faults.loss_consensus = Some(0.1);
    let mut ratios = Vec::new();
    for seed in 1..=20 {
        let world = World::draw(&clean(), seed).expect("world");
        let base = sim::run_consensus(&world, &clean(), Algorithm::Alg2, Delivery::Fifo).expect("lossless");
        let run = sim::run_consensus(&world, &lossy, Algorithm::Alg2, Delivery::Fifo).expect("a lossy run finishes");
        assert_eq!(run.reports.len(), 200, "seed {seed}: every tick reported");
        let lost = sum(&run, |i| run.faults[i].lost);
        let deliveries_lossless = base.deliveries;
        let round_deliveries = deliveries_lossless * 20 / 21;
        // 10% of about 20/21 of the deliveries are round messages; +-5 standard deviations.
        let expected = round_deliveries as f64 * 0.1;
        assert!(
            (lost as f64 - expected).abs() < 5.0 * (expected * 0.9).sqrt() + 0.02 * expected,
            "seed {seed}: lost {lost}, about {expected} expected"
        );
        // Only round messages are lost, each one missed by exactly one stage.
        assert_eq!(sum(&run, |i| run.stats[i].messages_missed), lost, "seed {seed}");
        let closed = sum(&run, |i| run.stats[i].stages_timed_out);
        assert!(closed > 0 && closed <= lost, "seed {seed}: {closed} stages closed by deadline for {lost} lost");
        assert_ne!(bits(&run), bits(&base), "seed {seed}: the loss must change something");
        ratios.push(msee(&run, &world) / msee(&base, &world));
    }
    // Why so little: a lost term only removes eps (x_j - x_i) from one agent's round, so each
    // round stays a convex combination (eps |N_i| < 1) and agreement just comes a little
    // slower; after L = 20 rounds the disagreement is about a hundredth of the tracking error,
    // which the fixed-gain update dominates. Measured (2026-12-13): per-seed ratio 0.935 to
    // 1.053, mean 0.994. Bounds: mean at most 1.03, every seed at most 1.10.
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    let worst = ratios.iter().copied().fold(0.0, f64::max);
    assert!(mean <= 1.03 && worst <= 1.10, "MSEE ratio lossy / lossless: mean {mean}, worst {worst}, {ratios:?}");
}

#[test]
fn a_delay_within_the_slot_changes_no_bit_and_one_beyond_it_is_a_loss() {
    let config = {
        let mut c = clean();
        c.ticks = 30;
        c
    };
    let world = World::draw(&config, 4).expect("world");
    let base = sim::run_consensus(&world, &config, Algorithm::Alg2, Delivery::Fifo).expect("base");
    let mut within = config.clone();
    within.faults.delay = 0.2;
    within.faults.delay_ms = 500;
    let run = sim::run_consensus(&world, &within, Algorithm::Alg2, Delivery::Fifo).expect("delayed");
    assert!(sum(&run, |i| run.faults[i].delayed) > 0);
    assert_eq!(bits(&run), bits(&base), "a message late by less than its slot is still used");
    assert_eq!(sum(&run, |i| run.stats[i].stages_timed_out), 0);
    let mut beyond = within.clone();
    beyond.faults.delay_ms = 5000;
    let run = sim::run_consensus(&world, &beyond, Algorithm::Alg2, Delivery::Fifo).expect("delayed beyond");
    assert_ne!(bits(&run), bits(&base));
    assert!(
        sum(&run, |i| run.stats[i].messages_missed) > 0 && sum(&run, |i| run.stats[i].dropped_total()) > 0,
        "missed, then dropped as late"
    );
}

#[test]
fn partitions_and_silent_agents_end_in_deadlines_not_a_stall() {
    let mut config = clean();
    config.ticks = 40;
    config.faults.partitions = vec![Partition { agents: vec![0, 1, 2, 3, 4], ticks: [10, 15] }];
    config.faults.silent = vec![Silence { agent: 7, ticks: [20, 25] }];
    let world = World::draw(&config, 2).expect("world");
    let run = sim::run_consensus(&world, &config, Algorithm::Alg2, Delivery::Fifo).expect("finishes");
    assert_eq!(run.reports.len(), 40);
    let degree_7 = world.graph.neighbours(7).len() as u64;
    // Every stage (range exchange and 20 rounds) of the 6 silent ticks, at each neighbour.
    let missed_from_7: u64 = world.graph.neighbours(7).iter().map(|&j| run.stats[j as usize].messages_missed).sum();
    assert!(missed_from_7 >= 6 * 21 * degree_7, "{missed_from_7} missed by 7's neighbours");
    let lost = sum(&run, |i| run.faults[i].lost);
    assert!(lost >= 6 * 21 * degree_7, "{lost} lost");
    assert!(run.all_reports().all(|r| r.estimate.iter().all(|x| x.is_finite())));
}

#[test]
fn reordering_is_seeded_and_changes_no_bit() {
    let mut config = clean();
    config.ticks = 20;
    let world = World::draw(&config, 5).expect("world");
    let base = sim::run_consensus(&world, &config, Algorithm::Alg2, Delivery::Fifo).expect("base");
    config.faults.reorder = true;
    let run = sim::run_consensus(&world, &config, Algorithm::Alg2, Delivery::Fifo).expect("reordered");
    assert_eq!(bits(&run), bits(&base));
}
