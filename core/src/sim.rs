//! The in-process simulator: N core `Agent`s joined by an in-memory network that carries
//! exactly the messages they emit, fed by the world's measurements and the attack source.
//! Nothing here reads one agent's state on another's behalf; the only central computation is
//! the exact `f(k)` of `f_mode = exact`, which exists for comparison and says so. Each agent
//! is a [`Node`], as in the agent process, on a virtual clock.

use crate::agent::{Agent, AgentParams, AgentSetup, AgentStats, Event, Neighbour, SetupError, TickReport, Waiting};
use crate::byzantine::Liar;
use crate::config::{Config, FMode};
use crate::consensus;
use crate::graph::Graph;
use crate::ids::{AgentId, Tick};
use crate::multilateration::Geometry;
use crate::node::{FaultStats, Gap, GapCause, MeasurementInput, Node, Notice, DEFAULT_SLOT};
use crate::rng;
use crate::wire::NeighborMessage;
use crate::world::{World, WorldError};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::time::Duration;
use thiserror::Error;

pub use crate::algorithm::Algorithm;

/// In which order the network hands over messages in flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Delivery {
    /// First sent, first delivered: by phases for a large network (see `drain_in_phases`),
    /// one message at a time below [`PARALLEL_FROM`] agents. The default.
    Fifo,
    /// First sent, first delivered, one message at a time and serially: the simulator as it
    /// was before phases, kept as the reference they are tested and measured against.
    OneByOne,
    /// A random message in flight next, seeded: the agents must not depend on order.
    Shuffled(u64),
}

/// Why a simulated run could not run.
#[derive(Debug, Error)]
pub enum SimError {
    /// The world cannot be drawn or run.
    #[error(transparent)]
    World(#[from] WorldError),
    /// An agent cannot be set up.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The centralised filter runs over every agent's range, not as a network.
    #[error("{0:?} is no network of agents: the centralised filter runs in ckf::run_ckf")]
    NotDistributed(Algorithm),
    /// No agent could go on: a bug in a driver, not bad input.
    #[error("tick {tick}: agent {agent} is stuck waiting for {waiting:?} with no message in flight")]
    Stalled {
        /// The tick.
        tick: u32,
        /// The first agent that waits.
        agent: AgentId,
        /// What it waits for.
        waiting: Waiting,
    },
}

/// Everything one consensus run produced.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// `reports[k - 1][i]`: agent i's report of tick k (`None` for a tick it went on without:
    /// see `gaps`).
    pub reports: Vec<Vec<Option<TickReport>>>,
    /// Every run of ticks an agent went on without, and why, by agent and tick.
    pub gaps: Vec<Gap>,
    /// Each agent's `f^(0)` from the start-up phase (or the exact `f(0)`).
    pub startup_mismatch: Vec<f64>,
    /// Each agent's counters as of its last report.
    pub stats: Vec<AgentStats>,
    /// What the `[faults]` did to each agent's incoming messages. (With `stats`, as of the
    /// agent's last report for one an outage silences to the end.)
    pub faults: Vec<FaultStats>,
    /// The D used for the distributed f^.
    pub hull_rounds: u32,
    /// Messages the network carried (one broadcast counts once per receiving neighbour).
    pub deliveries: u64,
}

impl RunOutput {
    /// Every report that came in, tick by tick, each tick's in agent order.
    pub fn all_reports(&self) -> impl Iterator<Item = &TickReport> {
        self.reports.iter().flatten().flatten()
    }
}

/// Builds the agents of `world` for `algorithm`.
pub fn build_agents(world: &World, config: &Config, algorithm: Algorithm) -> Result<(Vec<Agent>, u32), SimError> {
    if !algorithm.is_distributed() {
        return Err(SimError::NotDistributed(algorithm));
    }
    world.check_runnable(config)?;
    // The dkf keeps no hull, so its L need not cover the diameter.
    let hull_rounds = if algorithm == Algorithm::Dkf { 0 } else { world.hull_rounds(config)? };
    let params = AgentParams::new(config, algorithm, hull_rounds);
    let agents = (0..world.agents())
        .map(|i| {
            let neighbours = Neighbour::all_of(&world.graph, &world.positions, i);
            Agent::new(AgentSetup {
                id: AgentId(i as u32),
                position: world.positions[i],
                neighbours,
                initial_estimate: world.initial_estimates[i],
                params: params.clone(),
                liar: Liar::of_agent(config, world.seed, i as u32, world.positions[i]),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((agents, hull_rounds))
}

/// From this many agents on, `Fifo` delivers by phases, the receivers of a phase in parallel.
/// Below it one message at a time is faster (20 agents: 65 against 90 ms measured), and a
/// phase too short to share out.
pub const PARALLEL_FROM: usize = 256;

struct Network<'w> {
    world: &'w World,
    /// Messages on their way, with their one recipient if they have one.
    in_flight: VecDeque<(Option<AgentId>, NeighborMessage)>,
    order: Option<ChaCha8Rng>,
    /// `slot_at[s][k]`: where `s` stands in the neighbour list of its `k`-th neighbour, which
    /// spares each delivery the receiver's search for its sender.
    slot_at: Vec<Vec<u32>>,
    one_by_one: bool,
    /// Each node's messages of the phase in hand (`drain_in_phases`), kept between phases.
    outboxes: Vec<Outbox>,
    deliveries: u64,
    /// The virtual clock: it moves only when nothing is in flight and a node waits for a
    /// deadline (or a delayed message), so a perfect network never reaches one.
    now: Duration,
}

impl Network<'_> {
    fn collect(&mut self, nodes: &mut [Node]) {
        for node in nodes.iter_mut() {
            Network::take(node, &mut self.in_flight);
        }
    }

    fn take(node: &mut Node, in_flight: &mut VecDeque<(Option<AgentId>, NeighborMessage)>) {
        while let Some(message) = node.poll_transmit() {
            in_flight.push_back((None, message));
        }
        while let Some((to, message)) = node.poll_directed() {
            in_flight.push_back((Some(to), message));
        }
    }

    /// Delivers until nothing is in flight.
    fn drain(&mut self, nodes: &mut [Node]) {
        if self.order.is_none() && !self.one_by_one && nodes.len() >= PARALLEL_FROM {
            return self.drain_in_phases(nodes);
        }
        self.collect(nodes);
        while !self.in_flight.is_empty() {
            let message = match self.order.as_mut() {
                None => self.in_flight.pop_front(),
                Some(rng) => {
                    let pick = rng.random_range(0..self.in_flight.len());
                    self.in_flight.swap_remove_back(pick)
                }
            };
            let Some((to, message)) = message else { break };
            let sender = message.sender.index();
            for (&j, &slot) in self.world.graph.neighbours(sender).iter().zip(&self.slot_at[sender]) {
                if to.is_some_and(|to| to.0 != j) {
                    continue;
                }
                let receiver = &mut nodes[j as usize];
                receiver.handle_neighbour_in_slot(self.now, &message, slot as usize);
                self.deliveries += 1;
                Network::take(receiver, &mut self.in_flight);
            }
        }
    }

    /// First-sent-first-delivered, by phases: everything the nodes emitted is handed to its
    /// receivers, each receiver taking its messages in sending order, and what that makes them
    /// emit is the next phase. A receiver's messages go in one after another (its memory stays
    /// in cache, where one message at a time to random receivers missed it every time), and the
    /// receivers of a large network take them in parallel: each touches only its own node and
    /// the phase's messages. The agents sum in ascending neighbour id whatever the arrival
    /// order (`delivery_order_does_not_change_a_single_bit`), so this gives the same bits as
    /// one message at a time.
    ///
    /// Each node's messages stay in its own outbox, gathered in parallel, and a receiver reads
    /// its neighbours' outboxes in ascending id: that is the sending order (node by node, a
    /// node's broadcasts before its directed messages), with nothing gathered in one thread.
    fn drain_in_phases(&mut self, nodes: &mut [Node]) {
        use rayon::prelude::*;
        let (now, graph) = (self.now, &self.world.graph);
        let mut outboxes = std::mem::take(&mut self.outboxes);
        outboxes.resize_with(nodes.len(), Outbox::default);
        loop {
            nodes.par_iter_mut().zip(outboxes.par_iter_mut()).with_min_len(32).for_each(|(node, outbox)| {
                outbox.clear();
                while let Some(message) = node.poll_transmit() {
                    outbox.push(None, message);
                }
                while let Some((to, message)) = node.poll_directed() {
                    outbox.push(Some(to), message);
                }
            });
            if outboxes.iter().all(Outbox::is_empty) {
                break;
            }
            let outboxes = &outboxes;
            let deliveries: u64 = nodes
                .par_iter_mut()
                .enumerate()
                .with_min_len(32)
                .map(|(j, node)| {
                    let mut taken = 0;
                    let mut take = |slot: usize, (to, message): &(Option<AgentId>, NeighborMessage)| {
                        if to.is_none_or(|to| to.0 as usize == j) {
                            node.handle_neighbour_in_slot(now, message, slot);
                            taken += 1;
                        }
                    };
                    // The first message and the rest apart: chained, the iterator's state was
                    // a sizeable share of every delivery (see the measurement log).
                    for (slot, &sender) in graph.neighbours(j).iter().enumerate() {
                        let outbox = &outboxes[sender as usize];
                        let Some(first) = &outbox.first else { continue };
                        take(slot, first);
                        outbox.more.iter().for_each(|message| take(slot, message));
                    }
                    taken
                })
                .sum();
            self.deliveries += deliveries;
        }
        self.outboxes = outboxes;
    }

    /// Delivers, and moves the clock to the next deadline while some node is not yet at
    /// `expected` (ready for that tick's measurement).
    fn settle(&mut self, nodes: &mut [Node], expected: Tick) -> Result<(), SimError> {
        loop {
            self.drain(nodes);
            let Some(behind) = nodes.iter().find(|n| !n.ready_for(expected)) else { return Ok(()) };
            let Some(next) = nodes.iter().filter(|n| !n.ready_for(expected)).filter_map(Node::poll_timeout).min()
            else {
                return Err(SimError::Stalled {
                    tick: behind.tick().0,
                    agent: behind.agent().id(),
                    waiting: behind.waiting(),
                });
            };
            self.now = self.now.max(next);
            for node in nodes.iter_mut() {
                if node.poll_timeout().is_some_and(|t| t <= self.now) {
                    node.handle_timeout(self.now);
                }
            }
        }
    }
}

/// One node's messages of a phase. Nearly always one broadcast, kept inline so that the
/// receivers of a large network find it in one array, in sending order, rather than behind
/// a pointer per node; the rest (an equivocating liar's, a node that closed two stages)
/// follow it.
#[derive(Default)]
struct Outbox {
    first: Option<(Option<AgentId>, NeighborMessage)>,
    more: Vec<(Option<AgentId>, NeighborMessage)>,
}

impl Outbox {
    fn clear(&mut self) {
        self.first = None;
        self.more.clear();
    }

    fn push(&mut self, to: Option<AgentId>, message: NeighborMessage) {
        if self.first.is_none() {
            self.first = Some((to, message));
        } else {
            self.more.push((to, message));
        }
    }

    fn is_empty(&self) -> bool {
        self.first.is_none()
    }
}

/// For each node and each of its neighbours, where the node stands in that neighbour's list.
fn slots_at_neighbours(graph: &Graph) -> Vec<Vec<u32>> {
    (0..graph.len())
        .map(|s| {
            let at = |&j: &u32| graph.neighbours(j as usize).binary_search(&(s as u32)).map_or(u32::MAX, |k| k as u32);
            graph.neighbours(s).iter().map(at).collect()
        })
        .collect()
}

/// Runs Algorithm 1 or 2 over `world` with the config's estimator keys (and its `[faults]`).
pub fn run_consensus(
    world: &World,
    config: &Config,
    algorithm: Algorithm,
    delivery: Delivery,
) -> Result<RunOutput, SimError> {
    let (agents, hull_rounds) = build_agents(world, config, algorithm)?;
    let faults = config.faults.plan(world.seed);
    let delivery = match (&faults, delivery) {
        (Some(f), Delivery::Fifo) if f.reorder() => Delivery::Shuffled(f.seed()),
        (_, d) => d,
    };
    let mut nodes: Vec<Node> = agents.into_iter().map(|a| Node::new(a, DEFAULT_SLOT, faults.clone())).collect();
    let n = nodes.len();
    let mut network = Network {
        world,
        in_flight: VecDeque::new(),
        order: match delivery {
            Delivery::Fifo | Delivery::OneByOne => None,
            Delivery::Shuffled(seed) => Some(rng::cell(seed, rng::Stream::AttackNoise, u64::MAX, 0)),
        },
        slot_at: slots_at_neighbours(&world.graph),
        one_by_one: delivery == Delivery::OneByOne,
        outboxes: Vec::new(),
        deliveries: 0,
        now: Duration::ZERO,
    };
    let exact = config.f_mode == FMode::Exact;
    let mut startup_mismatch = vec![f64::NAN; n];
    nodes.iter_mut().for_each(|node| node.start(Duration::ZERO));
    network.settle(&mut nodes, Tick(1))?;
    for (i, node) in nodes.iter_mut().enumerate() {
        while let Some(event) = node.poll_event() {
            if let Event::Started { f_hat } = event {
                startup_mismatch[i] = f_hat;
            }
        }
    }
    if exact {
        let f0 = consensus::global_mismatch(&world.initial_estimates);
        startup_mismatch.iter_mut().for_each(|f| *f = f0);
        nodes.iter_mut().for_each(|a| a.handle_exact_mismatch(network.now, Tick(0), f0));
    }
    // The attacker's view of each victim; built once, only for agents that are ever attacked.
    let geometries: Vec<Option<Geometry>> = (0..n)
        .map(|i| (1..=world.ticks() as u32).any(|k| world.attacked(i, k)).then(|| world.normalised_geometry(i)))
        .collect();
    let mut reports = Vec::with_capacity(world.ticks());
    let mut gaps = Vec::new();
    // The counters of an agent an outage silences to the end, as of its last report: what a
    // distributed run's collector knows of them.
    let mut as_last_reported: Vec<Option<(AgentStats, FaultStats)>> = vec![None; n];
    for k in 1..=world.ticks() as u32 {
        for (i, node) in nodes.iter_mut().enumerate() {
            let injection = match (algorithm, &geometries[i]) {
                (Algorithm::Dkf, Some(_)) => world.range_injection(i, k)?,
                (_, g) => g.as_ref().and_then(|g| world.injection(i, k, g)),
            };
            let expected = u32::from(injection.is_some());
            if let Some(values) = injection {
                node.handle_injection(network.now, Tick(k), &values);
            }
            let input = MeasurementInput {
                tick: Tick(k),
                measurement: Some(world.measurements[k as usize - 1][i]),
                sigma_m: None,
                injections_expected: expected,
            };
            node.handle_measurement(network.now, input);
        }
        network.settle(&mut nodes, Tick(k + 1))?;
        let mut tick_reports = vec![None; n];
        for (i, node) in nodes.iter_mut().enumerate() {
            while let Some(event) = node.poll_event() {
                if let Event::Tick(report) = event {
                    let silenced_next = faults.as_ref().is_some_and(|f| f.out(report.agent, k + 1));
                    as_last_reported[i] = silenced_next.then(|| (node.stats().clone(), node.fault_stats().clone()));
                    tick_reports[i] = Some(report);
                }
            }
            while let Some(notice) = node.poll_notice() {
                if let Notice::Gap(gap) = notice {
                    gaps.push(gap);
                }
            }
        }
        if exact {
            let finals: Vec<_> = tick_reports.iter().flatten().map(|r| r.estimate).collect();
            let f = consensus::global_mismatch(&finals);
            nodes.iter_mut().for_each(|a| a.handle_exact_mismatch(network.now, Tick(k), f));
        }
        reports.push(tick_reports);
    }
    // An outage that lasts past the last tick ends no gap by a measurement.
    let last = world.ticks() as u32;
    let mut stats = Vec::with_capacity(n);
    let mut fault_stats = Vec::with_capacity(n);
    for (node, reported) in nodes.iter().zip(as_last_reported) {
        let at = node.tick().0;
        let silenced_to_the_end = at >= 1 && at <= last;
        if silenced_to_the_end {
            gaps.push(Gap { agent: node.agent().id(), first: Tick(at), last: Tick(last), cause: GapCause::Outage });
        }
        let (s, f) = match reported {
            Some(counts) if silenced_to_the_end => counts,
            None if silenced_to_the_end => Default::default(),
            _ => (node.stats().clone(), node.fault_stats().clone()),
        };
        stats.push(s);
        fault_stats.push(f);
    }
    gaps.sort_by_key(|g| (g.agent, g.first));
    Ok(RunOutput {
        reports,
        gaps,
        startup_mismatch,
        stats,
        faults: fault_stats,
        hull_rounds,
        deliveries: network.deliveries,
    })
}
