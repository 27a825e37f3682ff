//! Compromised agents (docs/src/byzantine.md): which agents lie, and what a lying agent sends. The
//! lie is computed inside the compromised agent from its own honest state (it knows no ground
//! truth), so the simulator and a compromised agent process send the same bits. Honest agents
//! never see who lies: the set reaches only the liars themselves and the metrics.

use crate::config::{ByzantineConfig, Config, Strategy};
use crate::consensus::Hull;
use crate::ids::AgentId;
use crate::information::Information;
use crate::ncv::State;
use crate::rng::{self, Stream};
use crate::wire::{Body, NeighborMessage};
use nalgebra::Vector3;
use rand::seq::index;

/// The compromised agents of a draw, ascending: `ids`, or `count` drawn from the seed.
pub fn members(config: &ByzantineConfig, seed: u64, agents: u32) -> Vec<u32> {
    let mut ids = if config.ids.is_empty() {
        let count = config.count.min(agents) as usize;
        index::sample(&mut rng::stream(seed, Stream::Byzantine), agents as usize, count)
            .into_iter()
            .map(|i| i as u32)
            .collect()
    } else {
        config.ids.clone()
    };
    ids.sort_unstable();
    ids
}

/// One compromised agent's strategy.
#[derive(Clone, Debug, PartialEq)]
pub struct Liar {
    id: u32,
    position: Vector3<f64>,
    seed: u64,
    strategy: Strategy,
    magnitude: f64,
    pull_ticks: u32,
    onset: u32,
    dt: f64,
    rounds: u32,
}

impl Liar {
    /// The liar agent `id` is in this draw, `None` if it is honest.
    pub fn of_agent(config: &Config, seed: u64, id: u32, position: Vector3<f64>) -> Option<Liar> {
        members(&config.byzantine, seed, config.agents)
            .contains(&id)
            .then(|| Liar::live(config, &config.byzantine, seed, id, position))
    }

    /// Agent `id` lying as `lie` says (its strategy, magnitude, pull_ticks and onset; the
    /// members are not looked at): a compromise started live.
    pub fn live(config: &Config, lie: &ByzantineConfig, seed: u64, id: u32, position: Vector3<f64>) -> Liar {
        Liar {
            id,
            position,
            seed,
            strategy: lie.strategy,
            magnitude: lie.magnitude,
            pull_ticks: lie.pull_ticks.max(1),
            onset: lie.onset,
            dt: config.dt,
            rounds: config.rounds,
        }
    }

    /// Whether its messages of `tick` lie.
    pub fn lies_at(&self, tick: u32) -> bool {
        tick >= self.onset
    }

    /// The first tick whose messages lie.
    pub fn onset(&self) -> u32 {
        self.onset
    }

    /// Whether it tells each neighbour a different lie (its messages go one by one).
    pub fn equivocates(&self) -> bool {
        self.strategy == Strategy::Equivocate
    }

    /// What the lie adds to an honest estimate in the message of (tick, stage) to `recipient`.
    fn displacement(&self, tick: u32, stage: u32, recipient: Option<AgentId>) -> State {
        let m = self.magnitude;
        match self.strategy {
            Strategy::Equivocate => {
                // Each neighbour its own direction, the golden angle apart: no two pulled alike.
                let angle = f64::from(recipient.map_or(0, |r| r.0)) * 2.399_963_229_728_653;
                State::new(m * angle.cos(), m * angle.sin(), 0.0, 0.0, 0.0, 0.0)
            }
            Strategy::Offset => State::new(m, m, 0.0, 0.0, 0.0, 0.0),
            Strategy::Noise => {
                // A fresh draw per message: Box-Muller on the message's own cell.
                let cell = u64::from(tick) * u64::from(self.rounds + 1) + u64::from(stage);
                let [u, v] = rng::units(self.seed, Stream::Byzantine, u64::from(self.id), cell);
                let radius = (-2.0 * (1.0 - u).ln()).sqrt() * m;
                let angle = std::f64::consts::TAU * v;
                State::new(radius * angle.cos(), radius * angle.sin(), 0.0, 0.0, 0.0, 0.0)
            }
            Strategy::Pull => {
                // A fake trajectory that drifts away at a constant velocity, then keeps its offset.
                let elapsed = f64::from(tick.saturating_sub(self.onset) + 1);
                let ramp = f64::from(self.pull_ticks);
                let share = (elapsed / ramp).min(1.0);
                let speed = if elapsed < ramp { m / (ramp * self.dt) } else { 0.0 };
                State::new(share * m, share * m, 0.0, speed, speed, 0.0)
            }
            Strategy::Hull => State::zeros(),
        }
    }

    /// Replaces an honest outgoing message by the lie (from `onset` on); `recipient` is the
    /// neighbour it goes to when it goes to one only (`equivocate`).
    pub fn lie(&self, message: &mut NeighborMessage, recipient: Option<AgentId>) {
        let tick = message.tick.0;
        if tick < self.onset {
            return;
        }
        let d = self.displacement(tick, message.stage(), recipient);
        let widen = if self.strategy == Strategy::Hull { self.magnitude } else { 0.0 };
        let shift = |estimate: &mut [f64; 6]| {
            let lied = State::from(*estimate) + d;
            *estimate = lied.into();
        };
        // The hull a liar sends covers its lied estimate, and the `hull` strategy widens it.
        let cover = |hull: &mut Hull, estimate: &[f64; 6]| {
            hull.merge(&Hull::point(&State::from(*estimate)));
            for c in 0..6 {
                hull.max[c] += widen;
                hull.min[c] -= widen;
            }
        };
        match &mut message.body {
            Body::Startup { estimate, hull, .. } => {
                shift(estimate);
                cover(hull, estimate);
            }
            Body::Consensus { estimate, hull, .. } => {
                shift(estimate);
                if let Some(hull) = hull {
                    cover(hull, estimate);
                }
            }
            Body::Ranges { range, previous, .. } => {
                // The range a sensor would measure if the target were where the lie puts it:
                // the honest range moved by the lie's change of distance at the prediction.
                let predicted = crate::ncv::predict(&State::from(*previous), self.dt);
                let at = Vector3::new(predicted[0], predicted[1], predicted[2]);
                let fake = at + Vector3::new(d[0], d[1], d[2]);
                if let Some(r) = range {
                    *r += (self.position - fake).norm() - (self.position - at).norm();
                }
                shift(previous);
            }
            Body::Information { vector, matrix, .. } => {
                // The same matrix, the vector of the lied estimate: v + V d.
                let pair = Information::from_wire(vector, matrix);
                *vector = (pair.vector + pair.matrix * d).into();
            }
        }
    }
}
