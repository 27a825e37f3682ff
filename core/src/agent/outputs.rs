//! What an agent hands back: per-tick reports and events, what it waits for, the counts of
//! everything it could not use, and what a driver may read of its state.

use crate::config::FMode;
use crate::ids::{AgentId, Tick};
use crate::multilateration::Geometry;
use crate::ncv::State;
use std::collections::BTreeMap;

/// Why an input was not used. Each is counted in `AgentStats`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Dropped {
    /// The sender is not a neighbour of this agent.
    UnknownSender,
    /// For a stage that has already closed.
    Late,
    /// A second message from the same sender for the same stage.
    Duplicate,
    /// More than one tick ahead of this agent, and older than the latest such tick (only
    /// that one is kept, for rejoining).
    TooFarAhead,
    /// A NaN or infinite value.
    NonFinite,
    /// The body does not fit the stage (e.g. a start-up message in tick 5).
    WrongKind,
    /// A measurement or injection for another tick than the one the agent is on, or a repeat.
    WrongTick,
    /// An injection whose length is not the agent's number of rows.
    WrongLength,
}

/// Counters of everything that did not go as planned.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AgentStats {
    /// Inputs dropped, by why.
    pub dropped: BTreeMap<Dropped, u64>,
    /// Stages closed by the deadline with at least one neighbour's message missing (not those
    /// that closed without a neighbour known to be gone or silenced).
    pub stages_timed_out: u64,
    /// Neighbour messages that a closed stage had to do without.
    pub messages_missed: u64,
    /// Ticks whose measurement update was skipped for lack of a valid own range.
    pub measurements_missing: u64,
    /// Times the agent joined a run under way.
    pub rejoins: u64,
    /// Times the agent went on at a later tick than its next after a gap: the run was ahead
    /// (realtime, slower than dt) or nothing reached it for a while (an outage).
    pub skips: u64,
    /// Ticks at which the track was started again from the neighbours' ranges after a gap.
    pub reacquisitions: u64,
    /// `dkf` ticks whose fused information was not positive definite (the prediction was kept).
    pub fusions_unusable: u64,
    /// `dkf` ticks whose flagged own range was used less its learnt bias.
    pub ranges_compensated: u64,
}

impl AgentStats {
    pub(crate) fn drop(&mut self, why: Dropped) {
        *self.dropped.entry(why).or_insert(0) += 1;
    }

    /// All inputs dropped, whatever why.
    pub fn dropped_total(&self) -> u64 {
        self.dropped.values().sum()
    }
}

/// The per-tick result an agent reports (the orchestrator's view of the network).
#[derive(Clone, Debug, PartialEq)]
pub struct TickReport {
    /// The reporting agent.
    pub agent: AgentId,
    /// The tick it reports.
    pub tick: Tick,
    /// The final estimate `x_i(k)` after the L rounds.
    pub estimate: State,
    /// The detection statistic, `None` when the agent had no usable rows this tick.
    pub statistic: Option<f64>,
    /// The detector's threshold this tick.
    pub threshold: f64,
    /// Flagged: its own measurement looked attacked this tick, and it left it out.
    pub flagged: bool,
    /// The saturation gain used (`None` when flagged or without rows).
    pub gain: Option<f64>,
    /// The `f(k-1)` the threshold used (`f^` or exact).
    pub mismatch_used: f64,
    /// `rho_{k,i}` after eq. 11.
    pub error_bound: f64,
    /// Neighbour messages this tick's stages had to do without.
    pub messages_missed: u32,
    /// Neighbours whose messages this tick stood out from the others' (ascending id).
    pub suspects: Vec<AgentId>,
    /// The track was started again from the neighbours' ranges this tick, after a gap.
    pub reacquired: bool,
    /// The dkf's covariance `P` of the estimate, its upper triangle row by row
    /// ([`crate::information::pack`]); `None` for the algorithms that keep none. (Boxed: a
    /// report of the others stays small.)
    pub covariance: Option<Box<[f64; crate::information::PACKED]>>,
}

/// An output for the driver.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The start-up phase is over: `f^(0)` is known and tick 1 can take measurements.
    Started {
        /// The network's bound on the mismatch, `f^(0)`.
        f_hat: f64,
    },
    /// A tick is done.
    Tick(TickReport),
}

/// What the agent is waiting for now, for the driver's deadlines and logs.
#[derive(Clone, Debug, PartialEq)]
pub struct Waiting {
    /// The tick it is in.
    pub tick: Tick,
    /// Its stage: 0 for the ranges, the round for consensus.
    pub stage: u32,
    /// Its own measurement of the tick has not come.
    pub measurement: bool,
    /// Injections announced and not yet come.
    pub injections: u32,
    /// `f_mode = exact`: the tick's exact mismatch has not come.
    pub exact_mismatch: bool,
    /// Neighbours whose message for this stage has not come.
    pub neighbours: Vec<AgentId>,
}

impl super::Agent {
    /// Its id.
    pub fn id(&self) -> AgentId {
        self.id
    }

    /// Its neighbours, ascending.
    pub fn neighbours(&self) -> &[AgentId] {
        &self.neighbours
    }

    /// Its current estimate `x_i`.
    pub fn estimate(&self) -> &State {
        &self.estimate
    }

    /// What it dropped, and how often a stage closed short.
    pub fn stats(&self) -> &AgentStats {
        &self.stats
    }

    /// Its measurement model: its own and its neighbours' positions.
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

    /// L: its consensus rounds per tick.
    pub fn rounds(&self) -> u32 {
        self.params.rounds
    }

    /// What it waits for now, for a driver that owns the deadlines.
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
}
