//! The node's timing policy on a two-agent line, driven by hand.

use super::*;
use crate::agent::{AgentParams, AgentSetup, Neighbour};
use crate::algorithm::Algorithm;
use crate::config::Config;
use crate::faults::{FaultConfig, Silence};
use crate::ids::Tick;
use nalgebra::Vector3;

const SLOT: Duration = Duration::from_millis(100);

fn config() -> Config {
    let mut c = Config::default();
    c.rounds = 3;
    c
}

pub(super) fn node(id: u32, faults: Option<FaultPlan>) -> Node {
    node_of(id, Algorithm::Alg2, crate::ncv::State::zeros(), faults)
}

pub(super) fn node_of(
    id: u32,
    algorithm: Algorithm,
    initial_estimate: crate::ncv::State,
    faults: Option<FaultPlan>,
) -> Node {
    let mut c = config();
    c.agents = 2;
    let other = 1 - id;
    let position = |i: u32| Vector3::new(f64::from(i) * 10.0, 0.0, 0.0);
    let agent = Agent::new(AgentSetup {
        id: AgentId(id),
        position: position(id),
        neighbours: vec![Neighbour { id: AgentId(other), position: position(other), degree: 1 }],
        initial_estimate,
        params: AgentParams::new(&c, algorithm, 1),
        liar: None,
    })
    .expect("agent");
    Node::new(agent, SLOT, faults)
}

fn measurement(tick: u32) -> MeasurementInput {
    MeasurementInput {
        tick: Tick(tick),
        measurement: Some(Measurement::Range { metres: 10.0 }),
        sigma_m: None,
        injections_expected: 0,
    }
}

/// Delivers each node's messages to the other until neither has any.
pub(super) fn exchange(nodes: &mut [Node; 2], now: Duration) {
    loop {
        let mut any = false;
        for from in 0..2 {
            while let Some(m) = nodes[from].poll_transmit() {
                nodes[1 - from].handle_neighbour(now, &m);
                any = true;
            }
        }
        if !any {
            return;
        }
    }
}

#[test]
fn a_perfect_exchange_never_reaches_a_deadline_and_times_its_rounds() {
    let mut nodes = [node(0, None), node(1, None)];
    nodes.iter_mut().for_each(|n| n.start(Duration::ZERO));
    exchange(&mut nodes, Duration::ZERO);
    for k in 1..=3 {
        let now = Duration::from_millis(10 * u64::from(k));
        for n in nodes.iter_mut() {
            assert_eq!(n.poll_timeout(), None, "waiting for its measurement: no deadline");
            n.handle_measurement(now, measurement(k));
        }
        exchange(&mut nodes, now);
        assert!(nodes.iter().all(|n| n.tick() == Tick(k + 1)));
        if k == 1 {
            assert_eq!(nodes[0].take_round_us().len(), 3, "one timing per consensus round");
        }
    }
    assert_eq!(nodes[0].stats().stages_timed_out, 0);
    assert_eq!(nodes[0].take_round_us().len(), 2 * 3, "the latest two ticks' timings, when not taken");
}

#[test]
fn a_silent_neighbour_closes_each_stage_at_its_slot_from_the_tick_start() {
    let silent = FaultConfig { silent: vec![Silence { agent: 1, ticks: [2, 2] }], ..FaultConfig::default() };
    let plan = silent.plan(1);
    let mut nodes = [node(0, plan.clone()), node(1, plan)];
    nodes.iter_mut().for_each(|n| n.start(Duration::ZERO));
    exchange(&mut nodes, Duration::ZERO);
    for n in nodes.iter_mut() {
        n.handle_measurement(Duration::ZERO, measurement(1));
    }
    exchange(&mut nodes, Duration::ZERO);
    let anchor = Duration::from_secs(1);
    nodes[0].handle_measurement(anchor, measurement(2));
    exchange(&mut nodes, anchor);
    // Stage s of tick 2 closes at anchor + (s + 1) slots, whenever the previous one closed.
    for stage in 0..=3u32 {
        let due = anchor + SLOT * (stage + 1);
        assert_eq!(nodes[0].poll_timeout(), Some(due), "stage {stage}");
        nodes[0].handle_timeout(due - Duration::from_millis(1));
        assert_eq!(nodes[0].agent().stage(), stage, "not before its slot ends");
        nodes[0].handle_timeout(due);
        let notice = nodes[0].poll_notice();
        assert!(matches!(notice, Some(Notice::StageDeadline { stage: s, .. }) if s == stage), "{notice:?}");
    }
    assert_eq!(nodes[0].tick(), Tick(3));
    assert_eq!(nodes[0].stats().stages_timed_out, 4);
    assert_eq!(nodes[0].stats().messages_missed, 4);
}

#[test]
fn an_injection_ahead_of_its_tick_waits_for_its_measurement() {
    let mut nodes = [node(0, None), node(1, None)];
    nodes.iter_mut().for_each(|n| n.start(Duration::ZERO));
    exchange(&mut nodes, Duration::ZERO);
    let now = Duration::ZERO;
    // Tick 2's injection reaches agent 0 while tick 1 is still open: kept, not dropped.
    nodes[0].handle_injection(now, Tick(2), &[0.5]);
    for n in nodes.iter_mut() {
        n.handle_measurement(now, measurement(1));
    }
    exchange(&mut nodes, now);
    assert_eq!(nodes[0].tick(), Tick(2));
    assert!(nodes[0].agent().needs_measurement());
    nodes[0].handle_measurement(now, MeasurementInput { injections_expected: 1, ..measurement(2) });
    let waiting = nodes[0].waiting();
    assert!(!waiting.measurement && waiting.injections == 0, "the measurement went in with its injection: {waiting:?}");
    assert_eq!(nodes[0].stats().dropped_total(), 0);
}

#[test]
fn a_measurement_ahead_of_the_agent_makes_it_rejoin_there() {
    let mut nodes = [node(0, None), node(1, None)];
    nodes[0].start(Duration::ZERO);
    nodes[0].handle_presence(Duration::ZERO, AgentId(1), true);
    assert_eq!(nodes[0].poll_notice(), Some(Notice::NeighbourPresent { neighbour: AgentId(1), tick: Tick(0) }));
    nodes[0].handle_measurement(Duration::ZERO, measurement(7));
    assert_eq!(nodes[0].poll_notice(), Some(Notice::Rejoined { from: Tick(0), to: Tick(7) }));
    assert_eq!(nodes[0].tick(), Tick(7));
    assert!(!nodes[0].agent().needs_measurement(), "the measurement it joined with is in");
    // Too late for anything: counted.
    nodes[0].handle_measurement(Duration::ZERO, measurement(3));
    assert_eq!(nodes[0].stats().dropped_total(), 1);
    let _ = &mut nodes[1];
}

#[test]
fn a_delayed_message_is_released_at_its_time() {
    let delay = FaultConfig { delay: 1.0, delay_ms: 30, ..FaultConfig::default() }.plan(1);
    let mut nodes = [node(0, delay), node(1, None)];
    nodes.iter_mut().for_each(|n| n.start(Duration::ZERO));
    exchange(&mut nodes, Duration::ZERO);
    assert_eq!(nodes[0].tick(), Tick(0), "agent 1's start-up message is on its way");
    assert_eq!(nodes[0].poll_timeout(), Some(Duration::from_millis(30)), "the release comes before the deadline");
    nodes[0].handle_timeout(Duration::from_millis(29));
    assert_eq!(nodes[0].agent().stage(), 1, "not before its time");
    nodes[0].handle_timeout(Duration::from_millis(30));
    // Agent 1's rounds 1 and 2 were both on their way; round 3 needs agent 0's round 2.
    assert_eq!(nodes[0].fault_stats().delayed, 2);
    assert_eq!(nodes[0].agent().stage(), 3);
    assert_eq!(nodes[0].stats().stages_timed_out, 0);
}

/// The reports a node has emitted since the last call.
fn reports(node: &mut Node) -> Vec<crate::agent::TickReport> {
    std::iter::from_fn(|| node.poll_event())
        .filter_map(|e| if let Event::Tick(r) = e { Some(r) } else { None })
        .collect()
}

/// The ticks of the reports a node has emitted since the last call.
fn reported(node: &mut Node) -> Vec<u32> {
    reports(node).iter().map(|r| r.tick.0).collect()
}

/// Two realtime nodes, each seeing the other present, past the start-up phase.
fn realtime_pair() -> [Node; 2] {
    realtime([node(0, None), node(1, None)])
}

fn realtime(mut nodes: [Node; 2]) -> [Node; 2] {
    for n in nodes.iter_mut() {
        n.set_when_behind(WhenBehind::FinishThenNewest);
        n.start(Duration::ZERO);
        n.handle_presence(Duration::ZERO, AgentId(1 - n.agent().id().0), true);
    }
    exchange(&mut nodes, Duration::ZERO);
    nodes
}

#[test]
fn behind_in_realtime_a_node_finishes_its_tick_then_goes_on_at_the_newest_measurement() {
    let mut nodes = realtime_pair();
    for n in nodes.iter_mut() {
        n.handle_measurement(Duration::ZERO, measurement(1));
    }
    // Slower than dt: ticks 2 and 3 are measured before tick 1's rounds are done.
    for n in nodes.iter_mut() {
        n.handle_measurement(Duration::ZERO, measurement(2));
        n.handle_measurement(Duration::ZERO, measurement(3));
        assert_eq!(n.tick(), Tick(1), "tick 1 goes on");
    }
    for n in nodes.iter_mut() {
        let notices: Vec<Notice> = std::iter::from_fn(|| n.poll_notice()).collect();
        assert!(!notices.iter().any(|n| matches!(n, Notice::Rejoined { .. })), "{notices:?}");
    }
    exchange(&mut nodes, Duration::ZERO);
    for n in nodes.iter_mut() {
        assert_eq!(reported(n), [1, 3], "tick 1 finished and reported, 2 skipped, 3 done");
        let gap = Gap { agent: n.agent().id(), first: Tick(2), last: Tick(2), cause: GapCause::Behind };
        assert_eq!(
            std::iter::from_fn(|| n.poll_notice()).collect::<Vec<_>>(),
            [Notice::Rejoined { from: Tick(2), to: Tick(3) }, Notice::Gap(gap)]
        );
        assert_eq!(n.tick(), Tick(4));
        assert_eq!(n.stats().stages_timed_out, 0, "both went on at the same tick: no one waited");
    }
}

/// Eq. 9's threshold of tick k is `||A|| (rho_{k-1} + f + b_w + b_v)`: after a realtime skip
/// from tick 1 to 3 it is built on tick 1's bound carried through the one tick missed
/// (`||A|| rho_1 + b_w`), not on `rho0` as after a rejoin.
#[test]
fn a_realtime_skip_grows_the_error_bound_by_the_ticks_missed_only() {
    let mut nodes = realtime_pair();
    for n in nodes.iter_mut() {
        for tick in 1..=3 {
            n.handle_measurement(Duration::ZERO, measurement(tick));
        }
    }
    exchange(&mut nodes, Duration::ZERO);
    let reports = reports(&mut nodes[0]);
    let [first, after_skip] = &reports[..] else { panic!("ticks 1 and 3 reported: {reports:?}") };
    assert_eq!((first.tick, after_skip.tick), (Tick(1), Tick(3)));
    let c = config();
    assert!(
        first.error_bound < c.rho0 - 1.0,
        "tick 1's bound {} is below rho0 {}: the check below tells them apart",
        first.error_bound,
        c.rho0
    );
    let norm_a = first.threshold / (c.rho0 + first.mismatch_used + c.b_w + c.b_v);
    let grown = norm_a * first.error_bound + c.b_w;
    let expected = norm_a * (grown + after_skip.mismatch_used + c.b_w + c.b_v);
    assert!(
        (after_skip.threshold - expected).abs() <= 1e-12 * expected,
        "threshold {} after the skip, {expected} from tick 1's bound",
        after_skip.threshold
    );
}

#[test]
fn in_lockstep_a_later_measurement_abandons_the_tick_in_progress() {
    let mut nodes = [node(0, None), node(1, None)];
    nodes.iter_mut().for_each(|n| n.start(Duration::ZERO));
    exchange(&mut nodes, Duration::ZERO);
    nodes[0].handle_presence(Duration::ZERO, AgentId(1), true);
    nodes[0].handle_measurement(Duration::ZERO, measurement(1));
    let _ = std::iter::from_fn(|| nodes[0].poll_notice()).count();
    nodes[0].handle_measurement(Duration::ZERO, measurement(2));
    assert_eq!(
        nodes[0].poll_notice(),
        Some(Notice::Rejoined { from: Tick(1), to: Tick(2) }),
        "the run went on without it"
    );
    let gap = Gap { agent: AgentId(0), first: Tick(1), last: Tick(1), cause: GapCause::Rejoined };
    assert_eq!(nodes[0].poll_notice(), Some(Notice::Gap(gap)));
    nodes[0].handle_presence(Duration::ZERO, AgentId(1), false);
    assert_eq!(reported(&mut nodes[0]), [2], "tick 1 abandoned (alone now, it did tick 2 at once)");
}

#[test]
fn behind_in_realtime_a_node_a_tick_behind_its_neighbours_catches_up_with_them() {
    let mut nodes = realtime_pair();
    // As if they finished a tick either side of tick 3's measurement: 1 goes on at 2, 0 at 3.
    nodes[1].handle_measurement(Duration::ZERO, measurement(2));
    nodes[0].handle_measurement(Duration::ZERO, measurement(3));
    nodes[1].handle_measurement(Duration::ZERO, measurement(3));
    exchange(&mut nodes, Duration::ZERO);
    for n in nodes.iter_mut() {
        assert_eq!(reported(n), [3], "both on at tick 3");
        assert_eq!(n.stats().stages_timed_out, 0, "no one waited for a deadline");
    }
}

/// Left behind at its tick's last stage (its neighbour's last message of the tick lost, as in a
/// router's death), a node goes on at the neighbour's next tick with the neighbour's first
/// message of it, which came while it was still behind: kept, not dropped with the abandoned
/// tick's, or the node waits a whole slot for what it had, and its neighbours for it, until
/// the network falls into step again (measured in compose: every agent skipping about one tick
/// in three for 2 to 3 s after a router's death, each stage-0 deadline missing one neighbour).
#[test]
fn catching_up_from_a_ticks_last_stage_keeps_the_next_ticks_first_messages() {
    let mut nodes = realtime_pair();
    for tick in 1..=2 {
        nodes.iter_mut().for_each(|n| n.handle_measurement(Duration::ZERO, measurement(tick)));
        if tick == 1 {
            exchange(&mut nodes, Duration::ZERO);
        }
    }
    let _ = nodes.iter_mut().map(reported).count();
    // Tick 2 in step up to its last stage.
    while nodes[1].agent().stage() < config().rounds {
        let sent: Vec<Vec<NeighborMessage>> =
            nodes.iter_mut().map(|n| std::iter::from_fn(|| n.poll_transmit()).collect()).collect();
        for (from, messages) in sent.iter().enumerate() {
            messages.iter().for_each(|m| nodes[1 - from].handle_neighbour(Duration::ZERO, m));
        }
    }
    let last_of_1: Vec<NeighborMessage> = std::iter::from_fn(|| nodes[1].poll_transmit()).collect();
    last_of_1.iter().for_each(|m| nodes[0].handle_neighbour(Duration::ZERO, m));
    assert_eq!(reported(&mut nodes[0]), [2]);
    let lost: Vec<NeighborMessage> = std::iter::from_fn(|| nodes[0].poll_transmit()).collect();
    assert!(lost.iter().all(|m| m.tick == Tick(2)), "agent 0's last message of tick 2, lost");
    nodes[0].handle_measurement(Duration::ZERO, measurement(3));
    nodes[1].handle_measurement(Duration::ZERO, measurement(3));
    exchange(&mut nodes, Duration::ZERO);
    assert_eq!(reported(&mut nodes[1]), [3], "agent 1 left tick 2 for tick 3 and did it with agent 0");
    assert_eq!(nodes[1].stats().stages_timed_out, 0, "no deadline waited for");
    assert_eq!(reported(&mut nodes[0]), [3]);
}

/// Five clean ticks of a realtime dkf pair; then ticks 6, 7 and 8 come while both are busy,
/// tick 8 with agent 0's range 3 m long. Agent 0's reports from tick 6 on.
fn dkf_pair_attacked_at_8_after(before_8: impl FnOnce(&mut Node)) -> Vec<crate::agent::TickReport> {
    let start = crate::ncv::State::new(5.5, 8.0, 0.5, 0.0, 0.0, 0.0);
    let mut nodes = realtime([node_of(0, Algorithm::Dkf, start, None), node_of(1, Algorithm::Dkf, start, None)]);
    for tick in 1..=5 {
        nodes.iter_mut().for_each(|n| n.handle_measurement(Duration::ZERO, measurement(tick)));
        exchange(&mut nodes, Duration::ZERO);
    }
    let before = reports(&mut nodes[0]);
    assert_eq!(before.iter().map(|r| r.tick.0).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
    assert!(before.iter().all(|r| !r.flagged), "clean ranges: {before:?}");
    before_8(&mut nodes[0]);
    nodes[0].handle_injection(Duration::ZERO, Tick(8), &[3.0]);
    for n in nodes.iter_mut() {
        for tick in 6..=7 {
            n.handle_measurement(Duration::ZERO, measurement(tick));
        }
        let attacked = u32::from(n.agent().id() == AgentId(0));
        n.handle_measurement(Duration::ZERO, MeasurementInput { injections_expected: attacked, ..measurement(8) });
    }
    exchange(&mut nodes, Duration::ZERO);
    reports(&mut nodes[0])
}

/// A rejoined agent whose neighbours' mean has not come in yet, then behind and on at a later
/// tick, is still back from an absence: it starts over from the prior's covariance (its NIS
/// of the 3 m bias about 9 / 25), not from its stale own.
#[test]
fn a_skip_before_a_rejoins_adoption_still_starts_over() {
    let after = dkf_pair_attacked_at_8_after(|n| {
        n.agent_mut().rejoin(Tick(7));
        n.agent_mut().skip_to(Tick(8));
    });
    let [at_8] = &after[..] else { panic!("tick 8 reported: {after:?}") };
    assert_eq!(at_8.tick, Tick(8));
    let statistic = at_8.statistic.expect("a NIS");
    assert!(statistic < 1.0, "NIS {statistic}: the prior's covariance gives 0.36, the stale own 63");
}

/// The dkf after a realtime skip keeps its covariance, grown over the tick it missed: its own
/// range 3 m off (ten range sigmas) is flagged at the tick it goes on at. Back at the prior's
/// covariance (25 m² per axis) its NIS would be about 9 / 25, far under the threshold, at
/// every tick after a skip. The target stands still 10 m from both agents, at (5, 8.66, 0).
#[test]
fn a_realtime_skip_keeps_the_dkf_covariance() {
    let after = dkf_pair_attacked_at_8_after(|_| {});
    let [sixth, skipped_to] = &after[..] else { panic!("ticks 6 and 8 reported: {after:?}") };
    assert_eq!((sixth.tick, skipped_to.tick), (Tick(6), Tick(8)), "tick 6 finished, then on at the newest");
    let statistic = skipped_to.statistic.expect("a NIS");
    // Measured: 46.9 (67.5 with the covariance not grown over the missed tick; the prior's
    // covariance: 0.36), against a threshold of 15.1.
    assert!(
        skipped_to.flagged && statistic > 40.0,
        "the bias right after the skip: NIS {statistic}, threshold {}",
        skipped_to.threshold
    );
}

/// A neighbour's last message can reach an agent after its liveliness token has gone (the
/// token can overtake it, through another router most of all). Its contents are used, but the
/// neighbour is not waited for again before its token is back: else every later stage waits
/// for it until its slot ends, and a run that lost an agent goes on at one stage per slot.
#[test]
fn a_message_of_a_neighbour_whose_token_has_gone_does_not_make_it_waited_for() {
    let mut nodes = realtime_pair();
    for n in nodes.iter_mut() {
        n.handle_measurement(Duration::ZERO, measurement(1));
    }
    exchange(&mut nodes, Duration::ZERO);
    // Agent 1 is a tick ahead: it sends its ranges of tick 2, then stops.
    nodes[1].handle_measurement(Duration::ZERO, measurement(2));
    let ranges = nodes[1].poll_transmit().expect("agent 1's ranges of tick 2");
    assert_eq!((ranges.tick, ranges.stage()), (Tick(2), 0));
    nodes[0].handle_presence(Duration::ZERO, AgentId(1), false);
    nodes[0].handle_neighbour(Duration::ZERO, &ranges);
    nodes[0].handle_measurement(Duration::ZERO, measurement(2));
    assert_eq!(nodes[0].tick(), Tick(3), "agent 0 finished tick 2 with agent 1's ranges, not waiting for its rounds");
    assert_eq!(nodes[0].poll_timeout(), None, "waiting for its next measurement only");
    let notices: Vec<Notice> = std::iter::from_fn(|| nodes[0].poll_notice()).collect();
    assert!(!notices.iter().any(|n| matches!(n, Notice::StageDeadline { .. })), "{notices:?}");
    // Back (its token again, then a message in step), it is waited for again.
    nodes[0].handle_presence(Duration::ZERO, AgentId(1), true);
    nodes[0].handle_neighbour(Duration::ZERO, &NeighborMessage { tick: Tick(3), ..ranges });
    nodes[0].handle_measurement(Duration::ZERO, measurement(3));
    assert_eq!((nodes[0].tick(), nodes[0].agent().stage()), (Tick(3), 1), "agent 0 used agent 1's ranges of tick 3");
    assert!(nodes[0].poll_timeout().is_some(), "and waits for agent 1's round 1");
}

/// After a router's death every agent sees its neighbours leave and come back at once. Each
/// then closes its stages alone, and their messages reach it late: a neighbour whose token is
/// back is waited for again at its first message of the tick in hand, so by the next tick the
/// two are in step again, each using the other's range.
#[test]
fn neighbours_that_left_and_came_back_together_wait_for_each_other_again() {
    let mut nodes = realtime_pair();
    for n in nodes.iter_mut() {
        n.handle_measurement(Duration::ZERO, measurement(1));
    }
    exchange(&mut nodes, Duration::ZERO);
    for n in nodes.iter_mut() {
        let other = AgentId(1 - n.agent().id().0);
        n.handle_presence(Duration::ZERO, other, false);
        n.handle_presence(Duration::ZERO, other, true);
    }
    // Tick 2: each runs alone before the other's messages come.
    for n in nodes.iter_mut() {
        n.handle_measurement(Duration::ZERO, measurement(2));
        assert_eq!(n.tick(), Tick(3), "alone: tick 2 done at once");
    }
    exchange(&mut nodes, Duration::ZERO);
    let _ = nodes.iter_mut().map(reports).count();
    for n in nodes.iter_mut() {
        n.handle_measurement(Duration::ZERO, measurement(3));
    }
    exchange(&mut nodes, Duration::ZERO);
    for n in nodes.iter_mut() {
        let [third] = &reports(n)[..] else { panic!("tick 3 reported") };
        assert!(third.statistic.is_some(), "agent {}: tick 3's update used the other's range", n.agent().id());
        assert_eq!(n.stats().messages_missed, 4, "only tick 2's four stages went without the other");
    }
}
