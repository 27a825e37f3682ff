//! The in-process simulator: N core `Agent`s joined by an in-memory network that carries
//! exactly the messages they emit, fed by the world's measurements and the attack source.
//! Nothing here reads one agent's state on another's behalf; the only central computation is
//! the exact `f(k)` of `f_mode = exact`, which exists for comparison and says so.

use crate::agent::{Agent, AgentParams, AgentSetup, AgentStats, Event, SetupError, TickReport, Waiting};
use crate::config::{Config, FMode};
use crate::consensus;
use crate::ids::{AgentId, Tick};
use crate::multilateration::Geometry;
use crate::rng;
use crate::wire::NeighborMessage;
use crate::world::{World, WorldError};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use thiserror::Error;

/// Algorithm 1 (no detection) or Algorithm 2 (detection and isolation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    Alg1,
    Alg2,
}

impl Algorithm {
    pub fn detects(self) -> bool {
        self == Algorithm::Alg2
    }
}

/// In which order the network hands over messages in flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Delivery {
    /// First sent, first delivered.
    Fifo,
    /// A random message in flight next, seeded: the agents must not depend on order.
    Shuffled(u64),
}

#[derive(Debug, Error)]
pub enum SimError {
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error("tick {tick}: agent {agent} is stuck waiting for {waiting:?} with no message in flight")]
    Stalled { tick: u32, agent: AgentId, waiting: Waiting },
}

/// Everything one consensus run produced.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// `reports[k - 1][i]`: agent i's report of tick k.
    pub reports: Vec<Vec<TickReport>>,
    /// Each agent's `f^(0)` from the start-up phase (or the exact `f(0)`).
    pub startup_mismatch: Vec<f64>,
    pub stats: Vec<AgentStats>,
    /// The D used for the distributed f^.
    pub hull_rounds: u32,
    /// Messages the network carried (one broadcast counts once per receiving neighbour).
    pub deliveries: u64,
}

/// Builds the agents of `world` for `algorithm`.
pub fn build_agents(world: &World, config: &Config, algorithm: Algorithm) -> Result<(Vec<Agent>, u32), SimError> {
    world.check_runnable(config)?;
    let hull_rounds = world.hull_rounds(config)?;
    let params = AgentParams::new(config, algorithm.detects(), hull_rounds);
    let agents = (0..world.agents())
        .map(|i| {
            let neighbours = world
                .graph
                .neighbours(i)
                .iter()
                .map(|&j| (AgentId(j), world.positions[j as usize]))
                .collect();
            Agent::new(AgentSetup {
                id: AgentId(i as u32),
                position: world.positions[i],
                neighbours,
                initial_estimate: world.initial_estimates[i],
                params: params.clone(),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((agents, hull_rounds))
}

struct Network<'w> {
    world: &'w World,
    in_flight: VecDeque<NeighborMessage>,
    order: Option<ChaCha8Rng>,
    deliveries: u64,
}

impl Network<'_> {
    fn collect(&mut self, agents: &mut [Agent]) {
        for agent in agents.iter_mut() {
            while let Some(message) = agent.next_outgoing() {
                self.in_flight.push_back(message);
            }
        }
    }

    /// Delivers until nothing is in flight.
    fn drain(&mut self, agents: &mut [Agent]) {
        self.collect(agents);
        while !self.in_flight.is_empty() {
            let message = match self.order.as_mut() {
                None => self.in_flight.pop_front(),
                Some(rng) => {
                    let pick = rng.random_range(0..self.in_flight.len());
                    self.in_flight.swap_remove_back(pick)
                }
            };
            let Some(message) = message else { break };
            let sender = message.sender.index();
            for &j in self.world.graph.neighbours(sender) {
                let receiver = &mut agents[j as usize];
                receiver.on_neighbor_message(&message);
                self.deliveries += 1;
                while let Some(reply) = receiver.next_outgoing() {
                    self.in_flight.push_back(reply);
                }
            }
        }
    }
}

/// Runs Algorithm 1 or 2 over `world` with the config's estimator keys.
pub fn run_consensus(world: &World, config: &Config, algorithm: Algorithm, delivery: Delivery) -> Result<RunOutput, SimError> {
    let (mut agents, hull_rounds) = build_agents(world, config, algorithm)?;
    let n = agents.len();
    let mut network = Network {
        world,
        in_flight: VecDeque::new(),
        order: match delivery {
            Delivery::Fifo => None,
            Delivery::Shuffled(seed) => Some(rng::cell(seed, rng::Stream::AttackNoise, u64::MAX, 0)),
        },
        deliveries: 0,
    };
    let exact = config.f_mode == FMode::Exact;
    let mut startup_mismatch = vec![f64::NAN; n];
    network.drain(&mut agents);
    for (i, agent) in agents.iter_mut().enumerate() {
        while let Some(event) = agent.next_event() {
            if let Event::Started { f_hat } = event {
                startup_mismatch[i] = f_hat;
            }
        }
    }
    if exact {
        let f0 = consensus::global_mismatch(&world.initial_estimates);
        startup_mismatch.iter_mut().for_each(|f| *f = f0);
        agents.iter_mut().for_each(|a| a.on_exact_mismatch(Tick(0), f0));
    }
    check_progress(&agents, Tick(1))?;
    // The attacker's view of each victim; built once, only for agents that are ever attacked.
    let geometries: Vec<Option<Geometry>> = (0..n)
        .map(|i| (1..=world.ticks() as u32).any(|k| world.attacked(i, k)).then(|| world.normalised_geometry(i)))
        .collect();
    let mut reports = Vec::with_capacity(world.ticks());
    for k in 1..=world.ticks() as u32 {
        for (i, agent) in agents.iter_mut().enumerate() {
            let injection = geometries[i].as_ref().and_then(|g| world.injection(i, k, g));
            let expected = u32::from(injection.is_some());
            if let Some(values) = injection {
                agent.on_injection(Tick(k), &values);
            }
            agent.on_measurement(Tick(k), world.measurements[k as usize - 1][i], expected);
        }
        network.drain(&mut agents);
        check_progress(&agents, Tick(k + 1))?;
        let mut tick_reports = Vec::with_capacity(n);
        for agent in agents.iter_mut() {
            while let Some(event) = agent.next_event() {
                if let Event::Tick(report) = event {
                    tick_reports.push(report);
                }
            }
        }
        if exact {
            let finals: Vec<_> = tick_reports.iter().map(|r| r.estimate).collect();
            let f = consensus::global_mismatch(&finals);
            agents.iter_mut().for_each(|a| a.on_exact_mismatch(Tick(k), f));
        }
        reports.push(tick_reports);
    }
    Ok(RunOutput {
        reports,
        startup_mismatch,
        stats: agents.iter().map(|a| a.stats().clone()).collect(),
        hull_rounds,
        deliveries: network.deliveries,
    })
}

fn check_progress(agents: &[Agent], expected: Tick) -> Result<(), SimError> {
    match agents.iter().find(|a| a.tick() != expected) {
        None => Ok(()),
        Some(agent) => Err(SimError::Stalled { tick: agent.tick().0, agent: agent.id(), waiting: agent.waiting() }),
    }
}
