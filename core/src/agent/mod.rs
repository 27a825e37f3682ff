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

use crate::byzantine::Liar;
use crate::config::FMode;
use crate::consensus::{self, Hull};
use crate::detector;
use crate::estimator::{self, Innovation};
use crate::ids::{AgentId, Round, Tick};
use crate::inbox::Inbox;
use crate::multilateration::Geometry;
use crate::ncv::{self, State};
use crate::toa::Measurement;
use crate::wire::{Body, NeighborMessage};
use std::collections::{BTreeMap, VecDeque};

pub(crate) use liveness::Liveness;

mod ahead;
mod gap;
mod information;
mod joining;
mod liveness;
mod outputs;
mod setup;
mod stages;
mod suspecting;

pub use outputs::{AgentStats, Dropped, Event, TickReport, Waiting};
pub use setup::{AgentParams, AgentSetup, InformationParams, Neighbour, SetupError};

/// The measurement-side inputs of the tick in progress.
#[derive(Clone, Debug, Default)]
struct TickInputs {
    measurement_in: bool,
    own_range: Option<f64>,
    /// The own range's standard deviation where its sensor gave one (the dkf's; else `sigma_r`).
    own_sigma: Option<f64>,
    injections_expected: u32,
    injections_received: u32,
    /// Sum of the injections received, one entry per row.
    injection: Option<Vec<f64>>,
    exact_mismatch: Option<f64>,
}

/// How an agent came to take its neighbours' mean: back from an absence (a restarted process:
/// its own state is stale) or on at a later tick because the run is (realtime, slower than dt:
/// it was not away, only behind).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Return {
    Rejoined,
    Skipped,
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
    /// Per neighbour slot: its message stood out this tick.
    suspected: Vec<bool>,
    /// The track was started again from the ranges this tick (see `Agent::reacquisition`).
    reacquired: bool,
    /// Per neighbour slot: left out of this tick's consensus, its track stale while this
    /// agent's is live (empty when none is).
    left_out: Vec<bool>,
    /// No range reached this tick's update, the own nor any neighbour's (Algorithms 1 and 2;
    /// sensors outside the project that are silent): the tick corrected nothing, and the
    /// information it holds ages as through a gap. The dkf's covariance grows by itself.
    uncorrected: bool,
}

/// One agent's protocol state: its estimate, its detector and the tick and stage it is in.
///
/// An `Agent` makes progress only when fed, and holds what it produced until taken:
///
/// - **Inputs**, each a method call: [`Agent::on_measurement`] (its own range of a tick),
///   [`Agent::on_injection`] (an attacker's samples added to it), [`Agent::on_exact_mismatch`]
///   (`f_mode = exact` only), [`Agent::on_neighbor_message`] (a neighbour's message, in any
///   order, any tick), [`Agent::set_neighbour_alive`] (a neighbour's process came or went),
///   [`Agent::on_deadline`] (the current stage may close without the messages still missing)
///   and, from a driver that saw the run go on without it, [`Agent::rejoin`] or
///   [`Agent::skip_to`].
/// - **Outputs**, taken until `None` after every input, in this order:
///   [`Agent::next_outgoing`] (messages for every neighbour), [`Agent::next_directed`] (a
///   message for one neighbour), then [`Agent::next_event`] (start-up done, a tick's report).
///   Messages come before events so that a tick's report is never seen before the messages
///   that closed it went out.
/// - **What it waits for**: [`Agent::waiting`], for a driver that owns deadlines (a
///   [`crate::node::Node`] does).
///
/// A stage closes as soon as every neighbour's message for it is in; nothing inside has a clock
/// or a random number, so two drivers that feed the same inputs get the same outputs, bit for bit.
pub struct Agent {
    id: AgentId,
    neighbours: Vec<AgentId>,
    geometry: Geometry,
    params: AgentParams,
    norm_a: f64,
    mu_all_rows: f64,
    /// `x_i`: after the last completed round, the final estimate between ticks.
    estimate: State,
    /// The tick `estimate` is of: k-1 in stage 0 of tick k, unless ticks were missed.
    estimate_of: Tick,
    /// The oldest tick whose information `estimate` carries (its own, or the neighbours' it
    /// adopted): how far its uncertainty has grown since measurements last corrected it.
    informed: Tick,
    /// `rho_{k-1,i}`.
    error_bound: f64,
    /// From the first tick after a gap of its own until the track is re-acquired or vouched
    /// for again: what the agent was sure of before the gap.
    reacquiring: Option<gap::BeforeGap>,
    /// Re-acquiring: the ticks since the gap whose consensus took a live neighbour's estimate.
    live_ticks_taken: u32,
    /// `f(k-1)` as this agent knows it.
    mismatch: f64,
    tick: Tick,
    stage: u32,
    started: bool,
    hull: Option<Hull>,
    inbox: Inbox,
    /// Neighbours the driver believes present; a stage does not wait for the others.
    alive: Liveness,
    /// After `rejoin` or `skip_to`: start from the neighbours' estimates at the next range
    /// exchange, and how it got there.
    adopting: Option<Return>,
    /// Messages for the stage right after the current one: in a synchronous exchange a
    /// neighbour is at most one stage ahead, so this is where nearly all early ones go.
    next_inbox: Inbox,
    /// Anything further ahead (after deadlines let a neighbour run on), by (tick, stage).
    ahead: BTreeMap<(u32, u32), Vec<(usize, Body)>>,
    inputs: TickInputs,
    outcome: TickOutcome,
    outbox: VecDeque<NeighborMessage>,
    directed: VecDeque<(AgentId, NeighborMessage)>,
    events: VecDeque<Event>,
    stats: AgentStats,
    /// The `dkf`'s information filter (`None` for Algorithms 1 and 2).
    filter: Option<information::Filter>,
    /// A compromised agent's strategy (`None` for an honest one).
    liar: Option<Liar>,
}

impl Agent {
    /// An agent ready for its start-up phase (its first messages are queued), or why its setup cannot run.
    pub fn new(setup: AgentSetup) -> Result<Agent, SetupError> {
        let AgentSetup { id, position, mut neighbours, initial_estimate, params, liar } = setup;
        neighbours.sort_by_key(|n| n.id);
        if neighbours.is_empty() {
            return Err(SetupError::NoNeighbours(id));
        }
        for pair in neighbours.windows(2) {
            if pair[0].id == pair[1].id {
                return Err(SetupError::BadNeighbour { agent: id, neighbour: pair[0].id });
            }
        }
        for n in &neighbours {
            if n.id == id {
                return Err(SetupError::BadNeighbour { agent: id, neighbour: n.id });
            }
            if n.position == position {
                return Err(SetupError::Colocated { agent: id, neighbour: n.id });
            }
            if n.degree == 0 {
                return Err(SetupError::NeighbourDegree { agent: id, neighbour: n.id });
            }
        }
        if params.eps * neighbours.len() as f64 >= 1.0 {
            return Err(SetupError::StepTooLarge { agent: id, eps: params.eps, degree: neighbours.len() });
        }
        if !initial_estimate.iter().all(|v| v.is_finite()) {
            return Err(SetupError::NonFiniteEstimate(id));
        }
        let positions: Vec<_> = neighbours.iter().map(|n| n.position).collect();
        let geometry = Geometry::new(position, &positions, params.row_norm);
        let all_rows = vec![true; geometry.rows()];
        let mu_all_rows = estimator::step_size(params.step, &geometry, &all_rows);
        let degree = neighbours.len();
        let filter = match &params.information {
            Some(p) => Some(
                information::Filter::new(*p, position, &neighbours, params.eps, &initial_estimate)
                    .ok_or(SetupError::NonFiniteEstimate(id))?,
            ),
            None => None,
        };
        let mut agent = Agent {
            id,
            neighbours: neighbours.into_iter().map(|n| n.id).collect(),
            geometry,
            norm_a: ncv::transition_norm(params.dt),
            mu_all_rows,
            estimate: initial_estimate,
            estimate_of: Tick(0),
            informed: Tick(0),
            error_bound: params.rho0,
            reacquiring: None,
            live_ticks_taken: 0,
            mismatch: 0.0,
            tick: Tick(0),
            stage: 1,
            started: false,
            hull: None,
            inbox: Inbox::new(degree),
            alive: Liveness::all(degree),
            adopting: None,
            next_inbox: Inbox::new(degree),
            ahead: BTreeMap::new(),
            inputs: TickInputs::default(),
            outcome: TickOutcome::default(),
            outbox: VecDeque::new(),
            directed: VecDeque::new(),
            events: VecDeque::new(),
            stats: AgentStats::default(),
            params,
            filter,
            liar,
        };
        if agent.filter.is_some() {
            // The dkf's start-up phase averages the initial information (in every f_mode).
            agent.begin_round();
        } else if agent.params.f_mode == FMode::Distributed {
            let hull = Hull::point(&agent.estimate);
            agent.hull = Some(hull);
            agent.send(Body::Startup { round: Round(1), estimate: agent.estimate.into(), hull: Box::new(hull) });
        } else {
            agent.finish_startup();
        }
        Ok(agent)
    }

    /// Compromises the agent (`Some`: its messages lie from the liar's onset) or ends it.
    pub fn set_liar(&mut self, liar: Option<Liar>) {
        self.liar = liar;
    }

    /// Whether its messages of `tick` lie.
    pub fn lies_at(&self, tick: Tick) -> bool {
        self.liar.as_ref().is_some_and(|l| l.lies_at(tick.0))
    }

    /// The first tick of the lies its messages of `tick` are part of (`None`: honest then).
    pub fn lying_since(&self, tick: Tick) -> Option<Tick> {
        self.liar.as_ref().filter(|l| l.lies_at(tick.0)).map(|l| Tick(l.onset()))
    }

    /// The next message to broadcast to every neighbour.
    pub fn next_outgoing(&mut self) -> Option<NeighborMessage> {
        self.outbox.pop_front()
    }

    /// The next message for one neighbour only (an equivocating liar sends only these).
    pub fn next_directed(&mut self) -> Option<(AgentId, NeighborMessage)> {
        self.directed.pop_front()
    }

    /// The next report: start-up done, or a tick's.
    pub fn next_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }

    /// The agent's own observation for `tick`. `injections_expected` is how many injected
    /// samples the attacker announced for this agent and tick (0 without an attack): it only
    /// tells the agent how long to wait, so that no race decides what it computes.
    pub fn on_measurement(&mut self, tick: Tick, measurement: Measurement, injections_expected: u32) {
        self.on_observation(tick, Some(measurement), None, injections_expected);
    }

    /// As [`Agent::on_measurement`], for a tick that may have come without a measurement (an
    /// external sensor's empty window: the agent predicts) and with the range's standard
    /// deviation `sigma_m` where its sensor gave one.
    pub fn on_observation(
        &mut self,
        tick: Tick,
        measurement: Option<Measurement>,
        sigma_m: Option<f64>,
        injections_expected: u32,
    ) {
        if !self.started || tick != self.tick || self.stage != 0 || self.inputs.measurement_in {
            self.stats.drop(Dropped::WrongTick);
            return;
        }
        let range = measurement.and_then(|m| m.range(self.params.signal_speed));
        if measurement.is_some() && range.is_none() {
            self.stats.drop(Dropped::NonFinite);
        }
        self.inputs.measurement_in = true;
        self.inputs.own_range = range;
        self.inputs.own_sigma = sigma_m.filter(|s| s.is_finite() && *s > 0.0);
        self.inputs.injections_expected = injections_expected;
        let stale = self.information_age() > 1
            || (self.reacquiring.is_some() && self.live_ticks_taken < gap::LIVE_TICKS_TO_CATCH_UP);
        self.send(Body::Ranges { range, previous: self.estimate.into(), as_of: self.estimate_of, stale });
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
        // The dkf observes its own range (one value); eq. 3-4 observe one row per neighbour.
        let rows = if self.filter.is_some() { 1 } else { self.geometry.rows() };
        if values.len() != rows {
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

    /// A neighbour's message, of any tick and stage, in any order: buffered if early, dropped and counted if late, malformed or not from a neighbour.
    pub fn on_neighbor_message(&mut self, message: &NeighborMessage) {
        self.on_neighbor_message_in_slot(message, None);
    }

    /// [`Agent::on_neighbor_message`] from a driver that knows where the sender stands in
    /// this agent's neighbour list (the simulator, from its graph): the hint is checked against
    /// the list and searched past when wrong, so it changes nothing but the search it saves.
    pub fn on_neighbor_message_in_slot(&mut self, message: &NeighborMessage, slot_hint: Option<usize>) {
        let hinted = slot_hint.filter(|&s| self.neighbours.get(s) == Some(&message.sender));
        let Some(slot) = hinted.or_else(|| self.neighbours.binary_search(&message.sender).ok()) else {
            self.stats.drop(Dropped::UnknownSender);
            return;
        };
        if !message.is_finite() {
            self.stats.drop(Dropped::NonFinite);
            return;
        }
        let dkf = self.filter.is_some();
        let stage = message.stage();
        let kind_fits = match message.body {
            Body::Startup { .. } => !dkf && message.tick.0 == 0,
            // An estimate is of a tick before the ranges' own.
            Body::Ranges { as_of, .. } => message.tick.0 > 0 && as_of < message.tick,
            Body::Consensus { .. } => !dkf && message.tick.0 > 0 && stage > 0,
            Body::Information { .. } => dkf && stage > 0,
        };
        if !kind_fits || stage > self.params.rounds || (message.tick.0 == 0 && stage == 0) {
            self.stats.drop(Dropped::WrongKind);
            return;
        }
        let key = (message.tick.0, stage);
        let current = (self.tick.0, self.stage);
        if !self.alive.is_alive(slot) && self.started && message.tick.0 + 1 >= self.tick.0 {
            // A neighbour that left is back, a tick behind at most: wait for it again. Not only
            // once its message is exactly in step: after a router's death every agent saw its
            // neighbours leave and come back, closed its stages alone at once, and received
            // their messages late, never in step, for good (measured: every neighbour message
            // dropped as late, no range in any update, the track lost within a minute).
            self.alive.set(slot, true);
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
            self.alive.set(slot, alive);
            if !alive {
                self.advance(false);
            }
        }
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
            if self.stage < self.params.rounds {
                (0, self.stage + 1)
            } else {
                (1, 0)
            }
        } else if self.stage < self.params.rounds {
            (self.tick.0, self.stage + 1)
        } else {
            (self.tick.0 + 1, 0)
        }
    }

    fn send(&mut self, body: Body) {
        let mut message = NeighborMessage { sender: self.id, tick: self.tick, body };
        match &self.liar {
            Some(liar) if liar.equivocates() && liar.lies_at(self.tick.0) => {
                for &neighbour in &self.neighbours {
                    let mut own = message.clone();
                    liar.lie(&mut own, Some(neighbour));
                    self.directed.push_back((neighbour, own));
                }
            }
            Some(liar) => {
                liar.lie(&mut message, None);
                self.outbox.push_back(message);
            }
            None => self.outbox.push_back(message),
        }
    }
}
