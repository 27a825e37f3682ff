//! Deterministic simulation: the same inputs give the same bits, whatever order the network
//! delivers messages in; the exact-f mode runs; bad inputs are counted, not fatal.

use cotrack_core::agent::{Agent, AgentParams, AgentSetup, Dropped, Event, Neighbour};
use cotrack_core::config::{Config, FMode};
use cotrack_core::ids::{AgentId, Round, Tick};
use cotrack_core::ncv::State;
use cotrack_core::sim::{self, Algorithm, Delivery, RunOutput};
use cotrack_core::toa::Measurement;
use cotrack_core::wire::{Body, NeighborMessage};
use cotrack_core::world::World;
use nalgebra::Vector3;

fn attacked_config() -> Config {
    let mut c = Config::default();
    c.ticks = 80;
    c.attack.victims = 3;
    c.attack.onset = 30;
    c
}

fn bits(run: &RunOutput) -> Vec<u64> {
    run.all_reports()
        .flat_map(|r| {
            let mut v: Vec<u64> = r.estimate.iter().map(|x| x.to_bits()).collect();
            v.push(r.statistic.map_or(0, f64::to_bits));
            v.push(r.threshold.to_bits());
            v.push(u64::from(r.flagged));
            v
        })
        .collect()
}

#[test]
fn delivery_order_does_not_change_a_single_bit() {
    let config = attacked_config();
    for seed in [1, 2, 3] {
        let world = World::draw(&config, seed).expect("world");
        let fifo = sim::run_consensus(&world, &config, Algorithm::Alg2, Delivery::Fifo).expect("fifo");
        for order in [7, 8] {
            let shuffled =
                sim::run_consensus(&world, &config, Algorithm::Alg2, Delivery::Shuffled(order)).expect("shuffled");
            assert_eq!(bits(&fifo), bits(&shuffled), "seed {seed}, order {order}");
            assert!(shuffled.stats.iter().all(|s| s.dropped_total() == 0 && s.stages_timed_out == 0));
        }
        assert!(fifo.all_reports().any(|r| r.flagged), "seed {seed}: the attack is flagged");
    }
}

#[test]
fn same_seed_same_bits_other_seed_other_bits() {
    let config = attacked_config();
    let run = |seed| {
        let world = World::draw(&config, seed).expect("world");
        bits(&sim::run_consensus(&world, &config, Algorithm::Alg1, Delivery::Fifo).expect("runs"))
    };
    assert_eq!(run(4), run(4));
    assert_ne!(run(4), run(5));
}

#[test]
fn exact_f_mode_runs_and_uses_the_true_mismatch() {
    let mut config = attacked_config();
    config.f_mode = FMode::Exact;
    let world = World::draw(&config, 3).expect("world");
    let run = sim::run_consensus(&world, &config, Algorithm::Alg2, Delivery::Fifo).expect("runs");
    let finals: Vec<State> = run.reports[9].iter().flatten().map(|r| r.estimate).collect();
    let f = cotrack_core::consensus::global_mismatch(&finals);
    assert!(run.reports[10].iter().flatten().all(|r| r.mismatch_used == f));
}

#[test]
fn a_disconnected_or_too_dense_config_is_an_error_not_a_panic() {
    let mut config = Config::default();
    config.eps = 0.5;
    let err = World::draw(&config, 1).expect_err("eps too large").to_string();
    assert!(err.contains("`eps`"), "{err}");
    config.eps = 0.04;
    config.p = 0.01;
    let err = World::draw(&config, 1).expect_err("never connected").to_string();
    assert!(err.contains("not connected"), "{err}");
}

/// Three agents on a line, 0 - 1 - 2, driven by hand.
fn line() -> Vec<Agent> {
    let positions = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(10.0, 0.0, 0.0), Vector3::new(20.0, 5.0, 0.0)];
    let mut config = Config::default();
    config.rounds = 2;
    let params = AgentParams::new(&config, Algorithm::Alg2, 2);
    let links: [&[usize]; 3] = [&[1], &[0, 2], &[1]];
    (0..3)
        .map(|i| {
            Agent::new(AgentSetup {
                id: AgentId(i as u32),
                position: positions[i],
                neighbours: links[i]
                    .iter()
                    .map(|&j| Neighbour {
                        id: AgentId(j as u32),
                        position: positions[j],
                        degree: links[j].len() as u32,
                    })
                    .collect(),
                initial_estimate: State::new(5.0, 5.0, 5.0, 0.0, 0.0, 0.0),
                params: params.clone(),
                liar: None,
            })
            .expect("valid agent")
        })
        .collect()
}

fn exchange(agents: &mut [Agent], silent: Option<usize>) {
    for _ in 0..100 {
        let mut any = false;
        for i in 0..agents.len() {
            while let Some(m) = agents[i].next_outgoing() {
                any = true;
                if Some(i) == silent {
                    continue;
                }
                for j in 0..agents.len() {
                    if j != i && agents[j].neighbours().contains(&AgentId(i as u32)) {
                        agents[j].on_neighbor_message(&m);
                    }
                }
            }
        }
        if !any {
            return;
        }
    }
    panic!("the exchange did not settle");
}

/// [`exchange`], each message handed over with the slot hint `hint(receiver, sender)`.
fn exchange_with_hint(agents: &mut [Agent], hint: impl Fn(usize, usize) -> Option<usize>) {
    for _ in 0..100 {
        let mut any = false;
        for i in 0..agents.len() {
            while let Some(m) = agents[i].next_outgoing() {
                any = true;
                for j in 0..agents.len() {
                    if j != i && agents[j].neighbours().contains(&AgentId(i as u32)) {
                        agents[j].on_neighbor_message_in_slot(&m, hint(j, i));
                    }
                }
            }
        }
        if !any {
            return;
        }
    }
    panic!("the exchange did not settle");
}

#[test]
fn a_slot_hint_is_checked_so_a_wrong_one_changes_nothing() {
    // Hint 0 is right for agent 1's first neighbour (0), wrong for its second (2), and out
    // of range or wrong for the ends; none of it may change a bit or a count.
    let (mut plain, mut hinted) = (line(), line());
    for tick in 0..=3 {
        for agents in [&mut plain, &mut hinted] {
            if tick > 0 {
                agents.iter_mut().for_each(|a| a.on_measurement(Tick(tick), Measurement::Range { metres: 8.0 }, 0));
            }
        }
        exchange(&mut plain, None);
        exchange_with_hint(&mut hinted, |receiver, _| if receiver == 0 { Some(7) } else { Some(0) });
    }
    for (a, b) in plain.iter().zip(&hinted) {
        assert_eq!(a.tick(), Tick(4));
        let bits = |x: &State| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(a.estimate()), bits(b.estimate()), "agent {:?}", a.id());
        assert_eq!(a.stats().dropped, b.stats().dropped, "agent {:?}", a.id());
    }
    // A stranger is refused whatever slot it is said to be in.
    let stranger = NeighborMessage {
        sender: AgentId(7),
        tick: Tick(4),
        body: Body::Ranges { range: Some(1.0), previous: [0.0; 6], as_of: Tick(3), stale: false },
    };
    hinted[1].on_neighbor_message_in_slot(&stranger, Some(1));
    assert_eq!(hinted[1].stats().dropped.get(&Dropped::UnknownSender), Some(&1));
}

#[test]
fn a_silent_neighbour_is_closed_out_by_the_deadline_and_counted() {
    let mut agents = line();
    exchange(&mut agents, Some(2));
    // Agent 1 waits for agent 2's start-up messages until its deadline.
    assert_eq!(agents[1].waiting().neighbours, vec![AgentId(2)]);
    while agents[1].tick() == Tick(0) {
        agents[1].on_deadline();
        exchange(&mut agents, Some(2));
    }
    assert!(agents[1].stats().stages_timed_out >= 1);
    assert_eq!(agents[0].tick(), Tick(1));
    for tick in 1..=3 {
        for agent in agents.iter_mut().take(2) {
            agent.on_measurement(Tick(tick), Measurement::Range { metres: 8.0 }, 0);
        }
        exchange(&mut agents, Some(2));
        while agents[1].tick() == Tick(tick) {
            agents[1].on_deadline();
            exchange(&mut agents, Some(2));
        }
        assert_eq!(agents[0].tick(), Tick(tick + 1), "agent 0 only needs agent 1");
    }
    let mut reports = 0;
    while let Some(event) = agents[1].next_event() {
        if let Event::Tick(r) = event {
            assert!(r.estimate.iter().all(|v| v.is_finite()));
            assert!(r.messages_missed >= 1);
            reports += 1;
        }
    }
    assert_eq!(reports, 3);
    assert!(agents[1].stats().messages_missed >= 3 * 3);
}

#[test]
fn bad_inputs_are_dropped_and_counted() {
    let mut agents = line();
    exchange(&mut agents, None);
    let a = &mut agents[1];
    assert_eq!(a.tick(), Tick(1));
    // A stranger, a late start-up message, a message from too far ahead, a NaN estimate.
    let msg = |sender, tick, body| NeighborMessage { sender: AgentId(sender), tick: Tick(tick), body };
    a.on_neighbor_message(&msg(
        7,
        1,
        Body::Ranges { range: Some(1.0), previous: [0.0; 6], as_of: Tick(0), stale: false },
    ));
    a.on_neighbor_message(&msg(0, 0, Body::Consensus { round: Round(1), estimate: [0.0; 6], hull: None }));
    // Far ahead, only the latest tick is kept (for rejoining): tick 9 is evicted by tick 12,
    // and tick 7, older than the kept one, is dropped.
    for tick in [9, 12, 7] {
        a.on_neighbor_message(&msg(
            0,
            tick,
            Body::Ranges { range: Some(1.0), previous: [0.0; 6], as_of: Tick(tick - 1), stale: false },
        ));
    }
    a.on_neighbor_message(&msg(
        0,
        1,
        Body::Ranges { range: Some(1.0), previous: [f64::NAN; 6], as_of: Tick(0), stale: false },
    ));
    a.on_injection(Tick(1), &[1.0]);
    a.on_injection(Tick(5), &[1.0, 2.0]);
    // A NaN measurement: counted, the tick goes on as a prediction.
    a.on_measurement(Tick(1), Measurement::Range { metres: f64::NAN }, 1);
    let dropped = &a.stats().dropped;
    assert_eq!(dropped.get(&Dropped::UnknownSender), Some(&1));
    assert_eq!(dropped.get(&Dropped::WrongKind), Some(&1));
    assert_eq!(dropped.get(&Dropped::TooFarAhead), Some(&2));
    assert_eq!(dropped.get(&Dropped::NonFinite), Some(&2));
    assert_eq!(dropped.get(&Dropped::WrongLength), Some(&1));
    assert_eq!(dropped.get(&Dropped::WrongTick), Some(&1));
    for agent in [0, 2] {
        agents[agent].on_measurement(Tick(1), Measurement::Range { metres: 8.0 }, 0);
    }
    exchange(&mut agents, None);
    assert!(agents.iter().all(|a| a.tick() == Tick(2)));
    assert_eq!(agents[1].stats().measurements_missing, 1);
    assert!(agents[1].estimate().iter().all(|v| v.is_finite()));
}

#[test]
fn a_rejoining_agent_skips_start_up_and_adopts_its_neighbours_estimates() {
    // Agents 0 and 2 are far along; agent 1 is a fresh process that joins at tick 5.
    let far = State::new(40.0, 41.0, 42.0, 1.0, 1.0, 1.0);
    let mut fresh = line().remove(1);
    fresh.rejoin(Tick(5));
    assert_eq!((fresh.tick(), fresh.stage()), (Tick(5), 0));
    assert!(fresh.needs_measurement());
    fresh.on_measurement(Tick(5), Measurement::Range { metres: 8.0 }, 0);
    for sender in [0u32, 2] {
        fresh.on_neighbor_message(&NeighborMessage {
            sender: AgentId(sender),
            tick: Tick(5),
            body: Body::Ranges { range: Some(8.0), previous: far.into(), as_of: Tick(4), stale: false },
        });
    }
    assert_eq!(fresh.stage(), 1, "the range exchange closed");
    // It started from its neighbours' estimate (predicted and updated), not its stale x0 of 5 m.
    assert!((fresh.estimate()[0] - 40.0).abs() < 5.0, "{:?}", fresh.estimate());
    assert_eq!((fresh.stats().rejoins, fresh.stats().skips), (1, 0));
    fresh.skip_to(Tick(7));
    assert_eq!((fresh.stats().rejoins, fresh.stats().skips), (1, 1), "a skip is no rejoin");
    // A late start-up message from before the rejoin is just dropped.
    fresh.on_neighbor_message(&NeighborMessage {
        sender: AgentId(0),
        tick: Tick(0),
        body: Body::Startup {
            round: Round(1),
            estimate: [0.0; 6],
            hull: Box::new(cotrack_core::consensus::Hull::point(&State::zeros())),
        },
    });
    assert_eq!(fresh.stats().dropped.get(&Dropped::Late), Some(&1));
}

fn ranges(sender: u32, tick: u32, previous: State) -> NeighborMessage {
    NeighborMessage {
        sender: AgentId(sender),
        tick: Tick(tick),
        body: Body::Ranges { range: Some(8.0), previous: previous.into(), as_of: Tick(tick - 1), stale: false },
    }
}

#[test]
fn an_agent_cut_off_rejoins_with_the_messages_that_came_before_its_own_measurement() {
    let far = State::new(40.0, 41.0, 42.0, 1.0, 1.0, 1.0);
    let mut agents = line();
    exchange(&mut agents, None);
    let mut cut = agents.remove(1);
    assert_eq!((cut.tick(), cut.stage()), (Tick(1), 0));
    // Cut off, it saw both neighbours leave, and the run went on to tick 30 without it.
    cut.set_neighbour_alive(AgentId(0), false);
    cut.set_neighbour_alive(AgentId(2), false);
    // Back: the neighbours' tick-30 ranges arrive before its own tick-30 measurement.
    for sender in [0, 2] {
        cut.on_neighbor_message(&ranges(sender, 30, far));
    }
    cut.rejoin(Tick(30));
    cut.on_measurement(Tick(30), Measurement::Range { metres: 8.0 }, 0);
    assert!((cut.estimate()[0] - 40.0).abs() < 5.0, "adopted the neighbours' estimate: {:?}", cut.estimate());
    // Both neighbours count as back: the first consensus round waits for them, where with
    // both still marked gone it would run on alone to tick 31.
    assert_eq!((cut.tick(), cut.stage()), (Tick(30), 1));
    assert_eq!(cut.stats().dropped.get(&Dropped::TooFarAhead), None);
}

#[test]
fn a_rejoining_agent_that_hears_no_neighbour_adopts_their_estimate_at_the_next_tick() {
    let far = State::new(40.0, 41.0, 42.0, 1.0, 1.0, 1.0);
    let mut fresh = line().remove(1);
    fresh.rejoin(Tick(5));
    fresh.on_measurement(Tick(5), Measurement::Range { metres: 8.0 }, 0);
    while fresh.tick() == Tick(5) {
        fresh.on_deadline();
    }
    assert!((fresh.estimate()[0] - 5.0).abs() < 5.0, "nothing to adopt yet: {:?}", fresh.estimate());
    fresh.on_measurement(Tick(6), Measurement::Range { metres: 8.0 }, 0);
    for sender in [0, 2] {
        fresh.on_neighbor_message(&ranges(sender, 6, far));
    }
    assert_eq!(fresh.stage(), 1);
    assert!((fresh.estimate()[0] - 40.0).abs() < 5.0, "adopted at tick 6: {:?}", fresh.estimate());
}

/// With resilient consensus a rejoining agent trims its neighbours' estimates as W-MSR would:
/// one liar among three neighbours cannot set the estimate it starts again from.
#[test]
fn a_rejoining_agent_with_resilient_consensus_is_not_set_by_a_lying_neighbour() {
    let honest = State::new(40.0, 41.0, 42.0, 1.0, 1.0, 1.0);
    let lie = State::new(1040.0, 1041.0, 42.0, 1.0, 1.0, 1.0);
    let positions = [
        Vector3::new(10.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(20.0, 5.0, 0.0),
        Vector3::new(10.0, 12.0, 0.0),
    ];
    for (f, near_honest) in [(1, true), (0, false)] {
        let mut config = Config::default();
        config.rounds = 2;
        config.resilient_f = f;
        let mut fresh = Agent::new(AgentSetup {
            id: AgentId(0),
            position: positions[0],
            // Only agent 0 is built; its neighbours' other links do not matter to Algorithm 2.
            neighbours: (1..4)
                .map(|j| Neighbour { id: AgentId(j), position: positions[j as usize], degree: 1 })
                .collect(),
            initial_estimate: State::new(5.0, 5.0, 5.0, 0.0, 0.0, 0.0),
            params: AgentParams::new(&config, Algorithm::Alg2, 2),
            liar: None,
        })
        .expect("valid agent");
        fresh.rejoin(Tick(5));
        fresh.on_measurement(Tick(5), Measurement::Range { metres: 8.0 }, 0);
        for (sender, previous) in [(1, honest), (2, lie), (3, honest)] {
            fresh.on_neighbor_message(&ranges(sender, 5, previous));
        }
        assert_eq!(fresh.stage(), 1, "the range exchange closed");
        let off = (fresh.estimate()[0] - 40.0).abs();
        assert_eq!(off < 5.0, near_honest, "F = {f}: {:?}", fresh.estimate());
    }
}

#[test]
fn a_neighbour_marked_gone_is_not_waited_for_until_it_is_back_in_step() {
    let mut agents = line();
    exchange(&mut agents, None);
    agents[1].set_neighbour_alive(AgentId(2), false);
    for agent in agents.iter_mut().take(2) {
        agent.on_measurement(Tick(1), Measurement::Range { metres: 8.0 }, 0);
    }
    exchange(&mut agents, Some(2));
    assert_eq!(agents[1].tick(), Tick(2), "agent 1 finished tick 1 without agent 2, with no deadline");
    assert!(agents[1].stats().messages_missed > 0);
}

/// A network large enough for the receivers of a phase to take their messages in parallel
/// (300 agents, mean degree about 12), with an attack, two equivocating liars (messages to one
/// neighbour each), W-MSR and lost and delayed messages: phases give the same bits and the
/// same delivery count as one message at a time, serially, for alg2 and the dkf.
#[test]
fn phased_parallel_delivery_equals_one_message_at_a_time() {
    let keys: toml::Value = toml::from_str(
        r#"
        agents = 300
        p = 0.04
        eps = 0.03
        ticks = 12
        resilient_f = 1
        [attack]
        victims = 5
        onset = 4
        [byzantine]
        count = 2
        strategy = "equivocate"
        [faults]
        loss_consensus = 0.05
        delay = 0.05
        delay_ms = 40
        "#,
    )
    .expect("toml");
    let config = Config::from_keys(keys).expect("config");
    config.validate().expect("valid");
    let world = World::draw(&config, 3).expect("world");
    for algorithm in [Algorithm::Alg2, Algorithm::Dkf] {
        let phased = sim::run_consensus(&world, &config, algorithm, Delivery::Fifo).expect("phased");
        let serial = sim::run_consensus(&world, &config, algorithm, Delivery::OneByOne).expect("one by one");
        assert_eq!(phased.reports.len(), 12);
        assert_eq!(bits(&phased), bits(&serial), "{algorithm:?}");
        assert_eq!(phased.deliveries, serial.deliveries, "{algorithm:?}");
        assert_eq!(phased.faults, serial.faults, "{algorithm:?}: the same messages lost and delayed");
        let (lost, delayed): (u64, u64) =
            (phased.faults.iter().map(|f| f.lost).sum(), phased.faults.iter().map(|f| f.delayed).sum());
        assert!(lost > 0 && delayed > 0, "{algorithm:?}: the faults did nothing ({lost} lost, {delayed} delayed)");
        assert!(phased.all_reports().any(|r| r.flagged), "{algorithm:?}: the attack is flagged");
    }
}

/// A network that keeps running steps the target past the scenario's `ticks`: there it stays
/// near the agents' box (it left it within a minute before), and up to `ticks` it is the
/// scenario's to the bit, whatever happens after.
#[test]
fn past_the_scenarios_ticks_the_target_stays_near_the_agents() {
    use cotrack_core::world::Target;
    let scenario = Config::default();
    let mut longer = scenario.clone();
    longer.ticks = 10 * 60 * 60;
    let positions = [Vector3::zeros()];
    for seed in 1..=5 {
        let (mut kept, mut free) = (Target::new(&scenario, seed), Target::new(&longer, seed));
        let outside =
            |t: &Target| (0..3).map(|a| (-t.state()[a]).max(t.state()[a] - scenario.box_size)).fold(0.0, f64::max);
        let (mut furthest, mut free_furthest): (f64, f64) = (0.0, 0.0);
        for tick in 1..=6000u32 {
            kept.step(&positions);
            free.step(&positions);
            if tick <= scenario.ticks {
                assert_eq!(kept.state(), free.state(), "seed {seed}, tick {tick}: a scenario's own ticks unchanged");
            }
            furthest = furthest.max(outside(&kept));
            free_furthest = free_furthest.max(outside(&free));
        }
        eprintln!("seed {seed}: at most {furthest:.1} m outside the box in ten minutes (unkept: {free_furthest:.0} m)");
        assert!(furthest < 10.0, "seed {seed}: {furthest} m outside the box");
        assert!(free_furthest > 300.0, "seed {seed}: without it the target is {free_furthest} m out");
    }
}
