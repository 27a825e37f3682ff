//! One agent of Algorithms 1 and 2 as a state machine with no I/O, in the manner of raft-rs's
//! `RawNode`: the driver feeds inputs (`on_measurement`, `on_injection`, `on_neighbor_message`,
//! `on_deadline`, ...) and takes outputs as data (`next_outgoing`, `next_event`). Time is the
//! logical tick; randomness is never used. The in-process simulator and the agent process drive
//! this same type, so both compute the same bits.
//!
//! A tick k >= 1 is a sequence of exchanges with the neighbours: stage 0 shares ranges (and the
//! final estimate of k-1), stages 1..=L are the consensus rounds. A stage closes when every
//! neighbour's message for it is in, or when the driver says its deadline passed. Messages for a
//! later stage are buffered, never dropped; messages for an earlier one are late and dropped.

use crate::config::FMode;
use crate::consensus::{self, Hull};
use crate::detector;
use crate::estimator::{self, Innovation};
use crate::inbox::Inbox;
use crate::ids::{AgentId, Round, Tick};
use crate::multilateration::Geometry;
use crate::ncv::{self, State};
use crate::toa::Measurement;
use crate::wire::{Body, NeighborMessage};
use std::collections::{BTreeMap, VecDeque};

mod ahead;
mod outputs;
mod setup;

pub use outputs::{AgentStats, Dropped, Event, TickReport, Waiting};
pub use setup::{AgentParams, AgentSetup, SetupError};

/// The measurement-side inputs of the tick in progress.
#[derive(Clone, Debug, Default)]
struct TickInputs {
    measurement_in: bool,
    own_range: Option<f64>,
    injections_expected: u32,
    injections_received: u32,
    /// Sum of the injections received, one entry per row.
    injection: Option<Vec<f64>>,
    exact_mismatch: Option<f64>,
}

/// The detection results of the tick in progress, reported when its rounds are done.
#[derive(Clone, Debug, Default)]
struct TickOutcome {
    statistic: Option<f64>,
    threshold: f64,
    flagged: bool,
    gain: Option<f64>,
    mismatch_used: f64,
    messages_missed: u32,
}

pub struct Agent {
    id: AgentId,
    neighbours: Vec<AgentId>,
    geometry: Geometry,
    params: AgentParams,
    norm_a: f64,
    mu_all_rows: f64,
    /// `x_i`: after the last completed round, the final estimate between ticks.
    estimate: State,
    /// `rho_{k-1,i}`.
    error_bound: f64,
    /// `f(k-1)` as this agent knows it.
    mismatch: f64,
    tick: Tick,
    stage: u32,
    started: bool,
    hull: Option<Hull>,
    inbox: Inbox,
    /// Neighbours the driver believes present; a stage does not wait for the others.
    alive: Vec<bool>,
    /// After `rejoin`: start from the neighbours' estimates at the next range exchange.
    adopt_neighbours: bool,
    /// Messages for the stage right after the current one: in a synchronous exchange a
    /// neighbour is at most one stage ahead, so this is where nearly all early ones go.
    next_inbox: Inbox,
    /// Anything further ahead (after deadlines let a neighbour run on), by (tick, stage).
    ahead: BTreeMap<(u32, u32), Vec<(usize, Body)>>,
    inputs: TickInputs,
    outcome: TickOutcome,
    outbox: VecDeque<NeighborMessage>,
    events: VecDeque<Event>,
    stats: AgentStats,
}

impl Agent {
    pub fn new(setup: AgentSetup) -> Result<Agent, SetupError> {
        let AgentSetup { id, position, mut neighbours, initial_estimate, params } = setup;
        neighbours.sort_by_key(|(n, _)| *n);
        if neighbours.is_empty() {
            return Err(SetupError::NoNeighbours(id));
        }
        for pair in neighbours.windows(2) {
            if pair[0].0 == pair[1].0 {
                return Err(SetupError::BadNeighbour { agent: id, neighbour: pair[0].0 });
            }
        }
        for (n, p) in &neighbours {
            if *n == id {
                return Err(SetupError::BadNeighbour { agent: id, neighbour: *n });
            }
            if *p == position {
                return Err(SetupError::Colocated { agent: id, neighbour: *n });
            }
        }
        if params.eps * neighbours.len() as f64 >= 1.0 {
            return Err(SetupError::StepTooLarge { agent: id, eps: params.eps, degree: neighbours.len() });
        }
        if !initial_estimate.iter().all(|v| v.is_finite()) {
            return Err(SetupError::NonFiniteEstimate(id));
        }
        let positions: Vec<_> = neighbours.iter().map(|(_, p)| *p).collect();
        let geometry = Geometry::new(position, &positions, params.row_norm);
        let all_rows = vec![true; geometry.rows()];
        let mu_all_rows = estimator::step_size(params.step, &geometry, &all_rows);
        let degree = neighbours.len();
        let mut agent = Agent {
            id,
            neighbours: neighbours.into_iter().map(|(n, _)| n).collect(),
            geometry,
            norm_a: ncv::transition_norm(params.dt),
            mu_all_rows,
            estimate: initial_estimate,
            error_bound: params.rho0,
            mismatch: 0.0,
            tick: Tick(0),
            stage: 1,
            started: false,
            hull: None,
            inbox: Inbox::new(degree),
            alive: vec![true; degree],
            adopt_neighbours: false,
            next_inbox: Inbox::new(degree),
            ahead: BTreeMap::new(),
            inputs: TickInputs::default(),
            outcome: TickOutcome::default(),
            outbox: VecDeque::new(),
            events: VecDeque::new(),
            stats: AgentStats::default(),
            params,
        };
        if agent.params.f_mode == FMode::Distributed {
            let hull = Hull::point(&agent.estimate);
            agent.hull = Some(hull);
            agent.send(Body::Startup { round: Round(1), estimate: agent.estimate.into(), hull: Box::new(hull) });
        } else {
            agent.finish_startup();
        }
        Ok(agent)
    }

    pub fn id(&self) -> AgentId {
        self.id
    }

    pub fn neighbours(&self) -> &[AgentId] {
        &self.neighbours
    }

    pub fn estimate(&self) -> &State {
        &self.estimate
    }

    pub fn stats(&self) -> &AgentStats {
        &self.stats
    }

    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The tick the agent is working on (0 during start-up).
    pub fn tick(&self) -> Tick {
        self.tick
    }

    /// The exchange the agent is in: 0 for ranges, then the rounds 1..=L.
    pub fn stage(&self) -> u32 {
        self.stage
    }

    /// Whether the agent is in stage 0 of its tick without its own measurement yet.
    pub fn needs_measurement(&self) -> bool {
        self.started && self.stage == 0 && !self.inputs.measurement_in
    }

    /// `f(k-1)` as this agent knows it (`f^` in distributed mode).
    pub fn mismatch(&self) -> f64 {
        self.mismatch
    }

    /// The next message to broadcast to every neighbour.
    pub fn next_outgoing(&mut self) -> Option<NeighborMessage> {
        self.outbox.pop_front()
    }

    pub fn next_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }

    pub fn waiting(&self) -> Waiting {
        let measuring = self.started && self.stage == 0;
        Waiting {
            tick: self.tick,
            stage: self.stage,
            measurement: measuring && !self.inputs.measurement_in,
            injections: if measuring {
                self.inputs.injections_expected.saturating_sub(self.inputs.injections_received)
            } else {
                0
            },
            exact_mismatch: measuring && self.params.f_mode == FMode::Exact && self.inputs.exact_mismatch.is_none(),
            neighbours: self.inbox.absent().map(|slot| self.neighbours[slot]).collect(),
        }
    }

    /// The agent's own observation for `tick`. `injections_expected` is how many injected
    /// samples the attacker announced for this agent and tick (0 without an attack): it only
    /// tells the agent how long to wait, so that no race decides what it computes.
    pub fn on_measurement(&mut self, tick: Tick, measurement: Measurement, injections_expected: u32) {
        if !self.started || tick != self.tick || self.stage != 0 || self.inputs.measurement_in {
            self.stats.drop(Dropped::WrongTick);
            return;
        }
        let range = measurement.range(self.params.signal_speed);
        if range.is_none() {
            self.stats.drop(Dropped::NonFinite);
        }
        self.inputs.measurement_in = true;
        self.inputs.own_range = range;
        self.inputs.injections_expected = injections_expected;
        self.send(Body::Ranges { range, previous: self.estimate.into() });
        self.advance(false);
    }

    /// Injected data for this agent's `y_i` at `tick`, in row-normalised metres, one entry per
    /// row (ascending neighbour id). Several injections add up.
    pub fn on_injection(&mut self, tick: Tick, values: &[f64]) {
        if !self.started || tick != self.tick || self.stage != 0 {
            self.stats.drop(Dropped::WrongTick);
            return;
        }
        self.inputs.injections_received += 1;
        if values.len() != self.geometry.rows() {
            self.stats.drop(Dropped::WrongLength);
        } else if !values.iter().all(|v| v.is_finite()) {
            self.stats.drop(Dropped::NonFinite);
        } else {
            let sum = self.inputs.injection.get_or_insert_with(|| vec![0.0; values.len()]);
            for (s, v) in sum.iter_mut().zip(values) {
                *s += v;
            }
        }
        self.advance(false);
    }

    /// The exact `f(tick)` of eq. 10, for `f_mode = exact` (in-process simulator only): the
    /// threshold of tick `tick + 1` uses it.
    pub fn on_exact_mismatch(&mut self, tick: Tick, mismatch: f64) {
        if self.params.f_mode != FMode::Exact || Tick(tick.0 + 1) != self.tick || self.stage != 0 {
            self.stats.drop(Dropped::WrongTick);
            return;
        }
        self.inputs.exact_mismatch = Some(mismatch);
        self.advance(false);
    }

    pub fn on_neighbor_message(&mut self, message: &NeighborMessage) {
        let Ok(slot) = self.neighbours.binary_search(&message.sender) else {
            self.stats.drop(Dropped::UnknownSender);
            return;
        };
        if !message.is_finite() {
            self.stats.drop(Dropped::NonFinite);
            return;
        }
        let kind_fits = match message.body {
            Body::Startup { .. } => message.tick.0 == 0,
            Body::Ranges { .. } | Body::Consensus { .. } => message.tick.0 > 0,
        };
        let stage = message.stage();
        if !kind_fits || stage > self.params.rounds || (message.tick.0 == 0 && stage == 0) {
            self.stats.drop(Dropped::WrongKind);
            return;
        }
        let key = (message.tick.0, stage);
        let current = (self.tick.0, self.stage);
        if !self.alive[slot] && key == current {
            // A neighbour that left is back, in step with this agent: wait for it again.
            self.alive[slot] = true;
        }
        if key < current {
            self.stats.drop(Dropped::Late);
        } else if key == current {
            if self.inbox.insert(slot, &message.body) {
                self.advance(false);
            } else {
                self.stats.drop(Dropped::Duplicate);
            }
        } else if message.tick.0 > self.tick.0 + 1 {
            self.keep_far_ahead(key, slot, &message.body);
        } else if key == self.next_key() {
            if !self.next_inbox.insert(slot, &message.body) {
                self.stats.drop(Dropped::Duplicate);
            }
        } else {
            let waiting = self.ahead.entry(key).or_default();
            if waiting.iter().any(|(s, _)| *s == slot) {
                self.stats.drop(Dropped::Duplicate);
            } else {
                waiting.push((slot, message.body.clone()));
            }
        }
    }

    /// The driver learnt that a neighbour left (`false`) or is back (`true`). Stages do not
    /// wait for a neighbour that left; whatever it still sends is used.
    pub fn set_neighbour_alive(&mut self, neighbour: AgentId, alive: bool) {
        if let Ok(slot) = self.neighbours.binary_search(&neighbour) {
            self.alive[slot] = alive;
            if !alive {
                self.advance(false);
            }
        }
    }

    /// Joins a run already under way at `tick` (a restarted process): drops everything of
    /// earlier stages, skips the start-up phase, and at its first range exchange takes the
    /// mean of its neighbours' estimates as its own, with the error bound back at `rho0`.
    pub fn rejoin(&mut self, tick: Tick) {
        if self.started && tick <= self.tick {
            return;
        }
        self.started = true;
        self.tick = tick;
        self.stage = 0;
        self.hull = None;
        self.inputs = TickInputs::default();
        self.outcome = TickOutcome::default();
        self.inbox.clear();
        self.next_inbox.clear();
        self.ahead.retain(|(t, _), _| *t >= tick.0);
        self.adopt_neighbours = true;
        self.error_bound = self.params.rho0;
        self.stats.rejoins += 1;
        self.release_buffered();
    }

    /// Counts an input its driver could not use (a measurement for a tick long past, say).
    pub(crate) fn count_drop(&mut self, why: Dropped) {
        self.stats.drop(why);
    }

    /// The driver's deadline for the current stage passed: close it with what is in.
    pub fn on_deadline(&mut self) {
        self.advance(true);
    }

    /// The (tick, stage) that follows the current one.
    fn next_key(&self) -> (u32, u32) {
        if !self.started {
            if self.stage < self.params.rounds { (0, self.stage + 1) } else { (1, 0) }
        } else if self.stage < self.params.rounds {
            (self.tick.0, self.stage + 1)
        } else {
            (self.tick.0 + 1, 0)
        }
    }

    fn send(&mut self, body: Body) {
        self.outbox.push_back(NeighborMessage { sender: self.id, tick: self.tick, body });
    }

    /// Closes stages for as long as they are complete (or `force`d, for the first one).
    fn advance(&mut self, mut force: bool) {
        loop {
            let complete = self.inbox.has_all_alive(&self.alive);
            let ready = if self.started && self.stage == 0 {
                let inputs = &self.inputs;
                complete
                    && inputs.measurement_in
                    && inputs.injections_received >= inputs.injections_expected
                    && (self.params.f_mode != FMode::Exact || inputs.exact_mismatch.is_some())
            } else {
                complete
            };
            if !(ready || force) {
                return;
            }
            if !self.inbox.is_complete() {
                let missed = self.inbox.missing() as u64;
                self.stats.stages_timed_out += 1;
                self.stats.messages_missed += missed;
                self.outcome.messages_missed += missed as u32;
            }
            force = false;
            self.close_stage();
        }
    }

    fn close_stage(&mut self) {
        let following = self.next_key();
        // The next stage's inbox becomes the current one; the closed one is cleared for reuse.
        let closing = std::mem::replace(&mut self.inbox, std::mem::replace(&mut self.next_inbox, Inbox::new(0)));
        if !self.started {
            self.close_startup_round(&closing);
        } else if self.stage == 0 {
            self.measurement_update(&closing);
            self.stage = 1;
            self.begin_round();
        } else {
            self.close_consensus_round(&closing);
        }
        debug_assert_eq!((self.tick.0, self.stage), following);
        self.next_inbox = closing;
        self.next_inbox.clear();
        self.release_buffered();
    }

    fn close_startup_round(&mut self, inbox: &Inbox) {
        if let (Some(hull), Some(other)) = (self.hull.as_mut(), inbox.hull()) {
            hull.merge(other);
        }
        if self.stage < self.params.rounds {
            self.stage += 1;
            let hull = self.hull.unwrap_or_else(|| Hull::point(&self.estimate));
            self.send(Body::Startup { round: Round(self.stage), estimate: self.estimate.into(), hull: Box::new(hull) });
        } else {
            self.mismatch = self.hull.map_or(0.0, |h| h.diameter());
            self.finish_startup();
        }
    }

    fn finish_startup(&mut self) {
        self.started = true;
        self.tick = Tick(1);
        self.stage = 0;
        self.hull = None;
        self.inputs = TickInputs::default();
        self.outcome = TickOutcome::default();
        self.events.push_back(Event::Started { f_hat: self.mismatch });
    }

    /// Steps 1-4 of DESIGN section 2 for this tick.
    fn measurement_update(&mut self, inbox: &Inbox) {
        let p = &self.params;
        let inputs = std::mem::take(&mut self.inputs);
        let ranges = inbox.ranges();
        if self.adopt_neighbours {
            // With no neighbour's estimate in (all timed out), try again next tick: an own
            // estimate from before a long absence would be flagged and never corrected.
            let (sum, count) = inbox.estimates().fold((State::zeros(), 0usize), |(s, c), e| (s + e, c + 1));
            if count > 0 {
                self.estimate = sum / count as f64;
                self.adopt_neighbours = false;
            }
        }
        let delta_prev = consensus::local_mismatch(&self.estimate, inbox.estimates());
        if let Some(exact) = inputs.exact_mismatch {
            self.mismatch = exact;
        }
        let predicted = ncv::predict(&self.estimate, p.dt);
        let threshold = detector::threshold(self.norm_a, self.error_bound, self.mismatch, p.b_w, p.b_v);
        self.outcome.threshold = threshold;
        self.outcome.mismatch_used = self.mismatch;
        self.outcome.flagged = false;
        self.outcome.gain = None;
        self.outcome.statistic = None;
        self.estimate = predicted;
        match inputs.own_range {
            None => self.stats.measurements_missing += 1,
            Some(own_range) => {
                let innovation =
                    Innovation::new(&self.geometry, own_range, ranges, inputs.injection.as_deref(), &predicted);
                if innovation.rows() > 0 {
                    let gamma_norm = innovation.norm();
                    let statistic = detector::statistic(gamma_norm, innovation.rows(), p.statistic);
                    self.outcome.statistic = Some(statistic);
                    let flagged = p.detect && statistic > threshold;
                    self.outcome.flagged = flagged;
                    if !flagged {
                        let mu = if innovation.rows() == self.geometry.rows() {
                            self.mu_all_rows
                        } else {
                            estimator::step_size(p.step, &self.geometry, &innovation.used)
                        };
                        let (correction, gain) = estimator::saturated_correction(&self.geometry, &innovation, mu, p.xi);
                        self.estimate = estimator::apply_correction(&predicted, &correction, p.beta, p.dt);
                        self.outcome.gain = Some(gain);
                    }
                } else {
                    self.stats.measurements_missing += 1;
                }
            }
        }
        self.error_bound = detector::next_error_bound(p.rho_factor, self.error_bound, p.eps, delta_prev, p.b_w);
    }

    /// Sends this round's message; the hull starts at round L - D + 1 from `x_{i,L-D}`.
    fn begin_round(&mut self) {
        let p = &self.params;
        let hull = if p.f_mode == FMode::Distributed && self.stage + p.hull_rounds > p.rounds {
            Some(Box::new(*self.hull.get_or_insert_with(|| Hull::point(&self.estimate))))
        } else {
            None
        };
        self.send(Body::Consensus { round: Round(self.stage), estimate: self.estimate.into(), hull });
    }

    fn close_consensus_round(&mut self, inbox: &Inbox) {
        self.estimate = consensus::consensus_step(&self.estimate, inbox.estimates(), self.params.eps);
        if let (Some(hull), Some(other)) = (self.hull.as_mut(), inbox.hull()) {
            hull.merge(other);
        }
        if self.stage < self.params.rounds {
            self.stage += 1;
            self.begin_round();
            return;
        }
        if let Some(hull) = self.hull.take() {
            self.mismatch = hull.diameter();
        }
        let outcome = std::mem::take(&mut self.outcome);
        self.events.push_back(Event::Tick(TickReport {
            agent: self.id,
            tick: self.tick,
            estimate: self.estimate,
            statistic: outcome.statistic,
            threshold: outcome.threshold,
            flagged: outcome.flagged,
            gain: outcome.gain,
            mismatch_used: outcome.mismatch_used,
            error_bound: self.error_bound,
            messages_missed: outcome.messages_missed,
        }));
        self.tick = Tick(self.tick.0 + 1);
        self.stage = 0;
    }
}
