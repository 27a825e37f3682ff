//! Outages in the simulator (`[faults] outages`): the agents they silence report nothing for
//! their ticks and say so, their neighbours go on without waiting for them, and they come back
//! through the path a realtime agent takes after a gap (predicted over the time that passed,
//! re-acquired from the neighbours' ranges), not through lockstep's rejoin.

use cotrack_core::config::Config;
use cotrack_core::faults::Outage;
use cotrack_core::ids::{AgentId, Tick};
use cotrack_core::node::{Gap, GapCause};
use cotrack_core::sim::{self, Algorithm, Delivery, RunOutput};
use cotrack_core::world::World;

fn config(ticks: u32, outages: Vec<Outage>) -> Config {
    let mut c = Config::default();
    c.ticks = ticks;
    c.faults.outages = outages;
    c
}

fn reported(run: &RunOutput, tick: u32, agent: usize) -> bool {
    run.reports[tick as usize - 1][agent].is_some()
}

#[test]
fn silenced_agents_skip_their_ticks_say_so_and_nobody_waits_for_them() {
    let c = config(40, vec![Outage { ticks: [10, 19], agents: vec![3, 4] }]);
    let world = World::draw(&c, 2).expect("world");
    for algorithm in [Algorithm::Alg2, Algorithm::Dkf] {
        let run = sim::run_consensus(&world, &c, algorithm, Delivery::Fifo).expect("an outage stalls nothing");
        for agent in 0..20 {
            for tick in 1..=40 {
                let silenced = (agent == 3 || agent == 4) && (10..=19).contains(&tick);
                assert_eq!(reported(&run, tick, agent), !silenced, "{algorithm:?}: agent {agent}, tick {tick}");
            }
        }
        let gap = |agent| Gap { agent: AgentId(agent), first: Tick(10), last: Tick(19), cause: GapCause::Outage };
        assert_eq!(run.gaps, [gap(3), gap(4)], "{algorithm:?}");
        for agent in [3, 4] {
            let stats = &run.stats[agent];
            assert_eq!(
                (stats.skips, stats.rejoins),
                (1, 0),
                "{algorithm:?}: agent {agent} came back by a skip, not a rejoin"
            );
            assert_eq!(run.faults[agent].inputs_lost, 10, "{algorithm:?}: agent {agent}'s ten measurements held back");
        }
        // No stage closed by its deadline: the neighbours of 3 and 4 did not wait for them
        // (they closed at once without them).
        assert!(
            run.stats.iter().all(|s| s.stages_timed_out == 0),
            "{algorithm:?}: {:?}",
            run.stats.iter().map(|s| s.stages_timed_out).collect::<Vec<_>>()
        );
        assert!(run.all_reports().all(|r| r.estimate.iter().all(|x| x.is_finite())));
    }
}

#[test]
fn before_an_outage_a_run_is_the_run_without_it_to_the_bit() {
    let plain = config(60, Vec::new());
    let cut = config(60, vec![Outage { ticks: [30, 60], agents: Vec::new() }]);
    let world = World::draw(&plain, 4).expect("world");
    let a = sim::run_consensus(&world, &plain, Algorithm::Alg2, Delivery::Fifo).expect("plain");
    let b = sim::run_consensus(&world, &cut, Algorithm::Alg2, Delivery::Fifo).expect("cut");
    assert_eq!(a.reports[..29], b.reports[..29]);
    assert!(b.reports[29..].iter().all(|tick| tick.iter().all(Option::is_none)));
    // An outage that lasts to the last tick is a gap too, although no measurement ends it.
    assert_eq!(b.gaps.len(), 20);
    assert!(
        b.gaps.iter().all(|g| (g.first, g.last, g.cause) == (Tick(30), Tick(60), GapCause::Outage)),
        "{:?}",
        b.gaps[0]
    );
}

/// Thirty ticks of silence for everyone (the target moves about 5 m meanwhile): the agents
/// come back predicted over the whole gap and started again from their neighbours' ranges.
#[test]
fn after_a_network_wide_outage_the_track_is_reacquired_and_tight_again() {
    let c = config(160, vec![Outage { ticks: [100, 129], agents: Vec::new() }]);
    let world = World::draw(&c, 1).expect("world");
    for algorithm in [Algorithm::Alg2, Algorithm::Dkf] {
        let run = sim::run_consensus(&world, &c, algorithm, Delivery::Fifo).expect("runs");
        let back: Vec<_> = run.reports[129].iter().flatten().collect();
        assert_eq!(back.len(), 20, "{algorithm:?}: everyone reports tick 130");
        assert!(back.iter().filter(|r| r.reacquired).count() >= 15, "{algorithm:?}: most re-acquire at tick 130");
        assert!(
            run.all_reports().filter(|r| r.tick.0 != 130).all(|r| !r.reacquired),
            "{algorithm:?}: only right after the gap"
        );
        let error = |tick: u32| {
            let reports: Vec<_> = run.reports[tick as usize - 1].iter().flatten().collect();
            reports
                .iter()
                .map(|r| cotrack_core::metrics::squared_errors(&r.estimate, &world.truth[tick as usize]).0)
                .sum::<f64>()
                / reports.len() as f64
        };
        let before = (90..=99).map(error).sum::<f64>() / 10.0;
        let after = (140..=149).map(error).sum::<f64>() / 10.0;
        assert!(
            after < 3.0 * before,
            "{algorithm:?}: MSEE {after} at ticks 140-149 against {before} before the outage"
        );
        let flagged_after: usize = run.reports[140..].iter().flatten().flatten().filter(|r| r.flagged).count();
        assert!(flagged_after <= 2, "{algorithm:?}: {flagged_after} flags after tick 140");
    }
}

#[test]
fn outages_are_checked_and_named() {
    let read = |text: &str| {
        Config::from_keys(toml::from_str::<toml::Table>(text).expect("toml")).and_then(|c| c.validate().map(|()| c))
    };
    assert_eq!(read("[faults]\noutages = [{ ticks = [5, 4] }]").expect_err("empty").key, "faults.outages");
    assert_eq!(read("[faults]\noutages = [{ ticks = [0, 4] }]").expect_err("tick 0").key, "faults.outages");
    assert_eq!(
        read("[faults]\noutages = [{ ticks = [5, 9], agents = [20] }]").expect_err("unknown agent").key,
        "faults.outages"
    );
    assert_eq!(
        read("f_mode = \"exact\"\n[faults]\noutages = [{ ticks = [5, 9] }]").expect_err("exact f").key,
        "faults.outages"
    );
    let ok = read("[faults]\noutages = [{ ticks = [5, 9] }, { ticks = [20, 30], agents = [1, 2] }]").expect("valid");
    assert_eq!(ok.faults.outages[1], Outage { ticks: [20, 30], agents: vec![1, 2] });
}
