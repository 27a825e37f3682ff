//! An agent with the policy that needs time, sans-IO in the manner of quinn-proto's
//! `Connection`: the driver passes `now` with every input, asks [`Node::poll_timeout`] when to
//! wake it and calls [`Node::handle_timeout`] then; it takes messages, reports and notices out
//! as data. The node owns the round deadlines, buffers measurements and injections that arrive
//! ahead of the agent, decides when to rejoin a run that went on without it, applies the
//! network's seeded faults on receipt and times its consensus rounds. The agent process drives
//! it with the wall clock, the simulator with a virtual one: both run this code.
//!
//! Deadlines are slots anchored at the tick's start (its measurement's arrival; the start-up
//! phase at [`Node::start`]): stage s of a tick closes by `anchor + (s + 1) * slot` (start-up
//! round s by `anchor + s * slot`). Anchored, not counted from each stage's start, so that a
//! neighbour held up by its own deadline sends its next message a whole slot before the
//! receiver's deadline: which messages a closed stage used never depends on a race between
//! two clocks, and a run with lost messages gives the simulator's bits. A perfect network
//! never reaches a deadline.

use crate::agent::{Agent, AgentStats, Dropped, Event, Waiting};
use crate::faults::{Fate, FaultPlan};
use crate::ids::{AgentId, Tick};
use crate::toa::Measurement;
use crate::wire::NeighborMessage;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::Duration;

/// The default slot: far above a round's milliseconds on a loaded machine, so that a lockstep
/// run never closes a stage early and changes the numbers.
pub const DEFAULT_SLOT: Duration = Duration::from_millis(2000);

/// An agent's own observation of a tick, as the target-sim sends it or an external sensor's
/// window gives it ([`crate::sensor`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasurementInput {
    /// The tick it is of.
    pub tick: Tick,
    /// The raw observation: a time of arrival or a range; `None` for a sensor's empty window.
    pub measurement: Option<Measurement>,
    /// The range's standard deviation, where a sensor gave one.
    pub sigma_m: Option<f64>,
    /// How many injected samples the attacker announced for this agent and tick.
    pub injections_expected: u32,
}

/// A decision of the node that its driver may want to log.
#[derive(Clone, Debug, PartialEq)]
pub enum Notice {
    /// A stage's slot ended with these neighbours' messages missing.
    StageDeadline {
        /// The tick of the stage.
        tick: Tick,
        /// 0 for the ranges, the round for consensus.
        stage: u32,
        /// The neighbours whose messages it went without.
        without: Vec<AgentId>,
    },
    /// A measurement ahead of the agent: the run went on without it, and it joins at `to`.
    Rejoined {
        /// The tick it was in.
        from: Tick,
        /// The tick it joins at.
        to: Tick,
    },
    /// A neighbour's process went away (its liveliness token).
    NeighbourLeft {
        /// Who left.
        neighbour: AgentId,
        /// The agent's tick when it saw it.
        tick: Tick,
    },
    /// A neighbour's process is back.
    NeighbourPresent {
        /// Who came back.
        neighbour: AgentId,
        /// The agent's tick when it saw it.
        tick: Tick,
    },
    /// Ticks the agent will never report, and why.
    Gap(Gap),
}

/// Ticks `first..=last` that an agent went on without: it reports none of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Gap {
    /// The agent that went on without them.
    pub agent: AgentId,
    /// The first tick it will not report.
    pub first: Tick,
    /// The last tick it will not report.
    pub last: Tick,
    /// Why.
    pub cause: GapCause,
}

/// Why an agent went on without some ticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GapCause {
    /// The scenario's `[faults] outages` kept its inputs from it.
    Outage,
    /// No measurement came for those ticks (the target-sim, or the router between, was silent).
    NoMeasurement,
    /// Their measurements came while it was still busy with an earlier tick (realtime, slower
    /// than dt).
    Behind,
    /// The run went on without it: a restarted process, or one cut off in lockstep.
    Rejoined,
    /// Its report of the tick never reached the collector (lost on the way, as in a
    /// partition): the agent may have done the tick, nobody knows what it estimated.
    Unreported,
}

impl GapCause {
    /// Every cause, in the order of `name`'s list.
    pub const ALL: [GapCause; 5] =
        [GapCause::Outage, GapCause::NoMeasurement, GapCause::Behind, GapCause::Rejoined, GapCause::Unreported];

    /// The name written in `ticks.csv`'s gap column.
    pub fn name(self) -> &'static str {
        match self {
            GapCause::Outage => "outage",
            GapCause::NoMeasurement => "no_measurement",
            GapCause::Behind => "behind",
            GapCause::Rejoined => "rejoined",
            GapCause::Unreported => "unreported",
        }
    }

    /// The cause of a name `name` gives; `None` for any other text.
    pub fn parse(name: &str) -> Option<GapCause> {
        GapCause::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// What a node does with a measurement of a later tick that comes while it is still in one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum WhenBehind {
    /// Rejoin the run at that tick at once. In lockstep the target-sim measures tick k only
    /// when every agent in step has finished k-1: a later measurement means the run went on
    /// without this agent (it was restarted or cut off), and its tick in progress is dead.
    #[default]
    Rejoin,
    /// Finish the tick in progress (it is reported), then start at the newest measurement come
    /// meanwhile, skipping those between. In realtime the target-sim measures every dt whatever
    /// the agents do: a later measurement means only that they are slower than dt, and
    /// rejoining at each one would abandon every tick and report none.
    FinishThenNewest,
}

/// What the network's faults did to this node's incoming messages.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// Messages the faults lost before the agent saw them.
    pub lost: u64,
    /// Messages the faults held back by `delay_ms`.
    pub delayed: u64,
    /// Measurements and injections an outage kept from the agent.
    pub inputs_lost: u64,
}

/// An [`Agent`] with the deadlines, buffering, rejoining and faults that need time.
///
/// Every input carries `now`, the driver's clock (wall time since the run's start in the agent
/// process, a virtual time in the simulator); the node never reads a clock itself.
///
/// - **Inputs**: [`Node::start`] once, then [`Node::handle_measurement`],
///   [`Node::handle_injection`], [`Node::handle_exact_mismatch`], [`Node::handle_neighbour`],
///   [`Node::handle_presence`] as they arrive, and [`Node::handle_timeout`] when the time
///   [`Node::poll_timeout`] named has come.
/// - **Outputs**, taken until `None` after every input, in this order: [`Node::poll_transmit`]
///   and [`Node::poll_directed`] (messages to send), [`Node::poll_event`] (reports),
///   [`Node::poll_notice`] (decisions worth a log line: deadlines, rejoins, gaps), and last
///   [`Node::poll_timeout`], the next time to call `handle_timeout` (`None`: only an input
///   can move it on).
///
/// A driver loop is: wait for an input or the timeout, hand it over, drain the outputs, ask for
/// the next timeout. The agent process and the simulator both run this loop, with different
/// clocks, over this one type.
pub struct Node {
    agent: Agent,
    slot: Duration,
    faults: Option<FaultPlan>,
    /// The start of the current tick's slots; `None` while its measurement has not come.
    anchor: Option<Duration>,
    at: (u32, u32),
    stage_began: Duration,
    round_us: Vec<u32>,
    measurements: BTreeMap<u32, MeasurementInput>,
    injections: BTreeMap<u32, Vec<Vec<f64>>>,
    /// Neighbours whose processes the driver reported present (the simulator reports none:
    /// its agents never leave, so it never rejoins).
    present: BTreeSet<AgentId>,
    /// Whether the driver reports presence at all (the agent process does, the simulator not).
    tracks_presence: bool,
    /// Neighbours an outage keeps silent at the agent's tick: not waited for meanwhile.
    out_neighbours: BTreeSet<AgentId>,
    /// Neighbours whose token went away and has not come back. Not waited for, whatever of
    /// theirs still arrives: a message in step would make the agent wait for the sender again.
    gone: BTreeSet<AgentId>,
    /// Delayed messages by (release time, arrival order).
    delayed: BTreeMap<(Duration, u64), NeighborMessage>,
    arrivals: u64,
    notices: VecDeque<Notice>,
    fault_stats: FaultStats,
    when_behind: WhenBehind,
    /// The latest tick a neighbour's message was of.
    newest_neighbour_tick: u32,
    /// An external sensor's open windows, when ticks come from the shared clock instead of
    /// the target-sim's measurements.
    sensor: Option<crate::sensor::RangeBins>,
}

impl Node {
    /// A node for `agent` whose stages close `slot` after they may (see the module), with the run's seeded faults applied on receipt, if any.
    pub fn new(agent: Agent, slot: Duration, faults: Option<FaultPlan>) -> Node {
        let at = (agent.tick().0, agent.stage());
        Node {
            agent,
            slot,
            faults,
            anchor: None,
            at,
            stage_began: Duration::ZERO,
            round_us: Vec::new(),
            measurements: BTreeMap::new(),
            injections: BTreeMap::new(),
            present: BTreeSet::new(),
            tracks_presence: false,
            out_neighbours: BTreeSet::new(),
            gone: BTreeSet::new(),
            delayed: BTreeMap::new(),
            arrivals: 0,
            notices: VecDeque::new(),
            fault_stats: FaultStats::default(),
            when_behind: WhenBehind::Rejoin,
            newest_neighbour_tick: 0,
            sensor: None,
        }
    }

    /// See [`WhenBehind`] (a realtime driver sets `FinishThenNewest`).
    pub fn set_when_behind(&mut self, policy: WhenBehind) {
        self.when_behind = policy;
    }

    /// The start-up phase begins now (its first round's messages are already queued).
    pub fn start(&mut self, now: Duration) {
        self.anchor = Some(now);
        self.stage_began = now;
    }

    /// The agent it drives.
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    #[cfg(test)]
    fn agent_mut(&mut self) -> &mut Agent {
        &mut self.agent
    }

    /// See [`Agent::set_liar`].
    pub fn set_liar(&mut self, liar: Option<crate::byzantine::Liar>) {
        self.agent.set_liar(liar);
    }

    /// The tick the agent is in.
    pub fn tick(&self) -> Tick {
        self.agent.tick()
    }

    /// What the agent dropped and how often a stage closed short.
    pub fn stats(&self) -> &AgentStats {
        self.agent.stats()
    }

    /// What the run's faults did to this node's incoming messages.
    pub fn fault_stats(&self) -> &FaultStats {
        &self.fault_stats
    }

    /// What the agent waits for now (see [`Waiting`]).
    pub fn waiting(&self) -> Waiting {
        self.agent.waiting()
    }

    /// Whether the node has nothing left to do before the measurement of `tick` (the
    /// simulator's barrier between ticks): it waits for that one, or for an earlier one that an
    /// outage keeps from it until then.
    pub fn ready_for(&self, tick: Tick) -> bool {
        if !self.agent.needs_measurement() {
            return false;
        }
        let at = self.agent.tick().0;
        at == tick.0
            || (at < tick.0 && self.faults.as_ref().is_some_and(|f| (at..tick.0).all(|t| f.out(self.agent.id(), t))))
    }

    /// Whether an outage keeps this agent's inputs of `tick` from it.
    fn out_at(&self, tick: Tick) -> bool {
        self.faults.as_ref().is_some_and(|f| f.out(self.agent.id(), tick.0))
    }

    /// Whether every neighbour is present (the driver's start-up barrier).
    pub fn all_neighbours_present(&self) -> bool {
        self.agent.neighbours().iter().all(|n| self.present.contains(n))
    }

    /// The next message to broadcast to every neighbour.
    pub fn poll_transmit(&mut self) -> Option<NeighborMessage> {
        self.agent.next_outgoing()
    }

    /// A message for one neighbour only (see [`Agent::next_directed`]).
    pub fn poll_directed(&mut self) -> Option<(AgentId, NeighborMessage)> {
        self.agent.next_directed()
    }

    /// The next report: start-up done, or a tick's.
    pub fn poll_event(&mut self) -> Option<Event> {
        self.agent.next_event()
    }

    /// The next decision worth a log line.
    pub fn poll_notice(&mut self) -> Option<Notice> {
        self.notices.pop_front()
    }

    /// The durations of the consensus rounds closed since the last call, microseconds: at
    /// most the latest two ticks' (a driver that never takes them, as the simulator, does not
    /// make them grow without end).
    pub fn take_round_us(&mut self) -> Vec<u32> {
        std::mem::take(&mut self.round_us)
    }

    /// When the node wants [`Node::handle_timeout`]: the current stage's deadline or a
    /// delayed message's release. `None` while it waits for its measurement (in lockstep that
    /// comes when the whole network is ready, so it has no deadline).
    pub fn poll_timeout(&self) -> Option<Duration> {
        let release = self.delayed.keys().next().map(|(t, _)| *t);
        [release, self.deadline(), self.sensor_due()].into_iter().flatten().min()
    }

    fn deadline(&self) -> Option<Duration> {
        if self.agent.needs_measurement() {
            return None;
        }
        let anchor = self.anchor?;
        let stage = self.agent.stage();
        let slots = if self.agent.tick().0 == 0 { stage } else { stage + 1 };
        Some(anchor + self.slot * slots)
    }

    /// Releases the delayed messages due by `now`, then closes the current stage if its
    /// deadline has passed. One stage at most: inputs that came meanwhile go first.
    pub fn handle_timeout(&mut self, now: Duration) {
        while let Some(entry) = self.delayed.first_entry() {
            if entry.key().0 > now {
                break;
            }
            let message = entry.remove();
            self.agent.on_neighbor_message(&message);
        }
        if self.deadline().is_some_and(|d| d <= now) {
            let waiting = self.agent.waiting();
            self.notices.push_back(Notice::StageDeadline {
                tick: waiting.tick,
                stage: waiting.stage,
                without: waiting.neighbours,
            });
            self.agent.on_deadline();
        }
        self.close_sensor_windows(now);
        self.settle(now);
    }

    /// A neighbour's message, as it arrived: the faults decide its fate, then the agent takes it.
    pub fn handle_neighbour(&mut self, now: Duration, message: &NeighborMessage) {
        self.receive_neighbour(now, message, None);
    }

    /// [`Node::handle_neighbour`] with where the sender stands in this node's neighbour list
    /// (see [`Agent::on_neighbor_message_in_slot`]).
    pub fn handle_neighbour_in_slot(&mut self, now: Duration, message: &NeighborMessage, slot: usize) {
        self.receive_neighbour(now, message, Some(slot));
    }

    fn receive_neighbour(&mut self, now: Duration, message: &NeighborMessage, slot: Option<usize>) {
        self.newest_neighbour_tick = self.newest_neighbour_tick.max(message.tick.0);
        match self.faults.as_ref().map_or(Fate::Delivered, |f| f.fate(message, self.agent.id())) {
            Fate::Delivered => self.agent.on_neighbor_message_in_slot(message, slot),
            Fate::Lost => self.fault_stats.lost += 1,
            Fate::Delayed(by) => {
                self.fault_stats.delayed += 1;
                self.arrivals += 1;
                self.delayed.insert((now + by, self.arrivals), message.clone());
            }
        }
        self.settle(now);
    }

    /// The agent's own measurement of a tick; one of a later tick than the agent's is kept until it can take it, or starts a rejoin (see [`WhenBehind`]).
    pub fn handle_measurement(&mut self, now: Duration, input: MeasurementInput) {
        if self.out_at(input.tick) {
            self.fault_stats.inputs_lost += 1;
            return;
        }
        let (k, at) = (input.tick.0, self.agent.tick());
        // A measurement ahead of this agent: see WhenBehind. A tick in progress is finished
        // first only when so told, and a restarted agent (at tick 0) always joins.
        let in_progress = at.0 >= 1 && !self.agent.needs_measurement();
        let finish_first = self.when_behind == WhenBehind::FinishThenNewest && in_progress;
        if at.0 == 0 || (k > at.0 && !finish_first) {
            self.rejoin_at(input.tick);
        }
        if k >= self.agent.tick().0 {
            self.measurements.insert(k, input);
        } else {
            self.agent.count_drop(Dropped::WrongTick);
        }
        self.settle(now);
    }

    /// An attacker's injection for `tick`; kept like a measurement until the agent is at that tick.
    pub fn handle_injection(&mut self, now: Duration, tick: Tick, values: &[f64]) {
        if self.out_at(tick) {
            self.fault_stats.inputs_lost += 1;
            return;
        }
        let at = self.agent.tick();
        if tick == at && self.agent.stage() == 0 && !self.agent.needs_measurement() {
            self.agent.on_injection(tick, values);
        } else if tick >= at {
            self.injections.entry(tick.0).or_default().push(values.to_vec());
        } else {
            self.agent.count_drop(Dropped::WrongTick);
        }
        self.settle(now);
    }

    /// `f_mode = exact` (the in-process simulator only).
    pub fn handle_exact_mismatch(&mut self, now: Duration, tick: Tick, mismatch: f64) {
        self.agent.on_exact_mismatch(tick, mismatch);
        self.settle(now);
    }

    /// A neighbour's process appeared or went away (its liveliness token).
    pub fn handle_presence(&mut self, now: Duration, neighbour: AgentId, present: bool) {
        self.tracks_presence = true;
        if !self.agent.neighbours().contains(&neighbour) {
            return;
        }
        let tick = self.agent.tick();
        if present {
            // Waited for again once its messages are in step (the agent sees to that); its
            // token alone says nothing about where it is.
            self.gone.remove(&neighbour);
            if self.present.insert(neighbour) {
                self.notices.push_back(Notice::NeighbourPresent { neighbour, tick });
            }
        } else {
            self.gone.insert(neighbour);
            if self.present.remove(&neighbour) {
                self.notices.push_back(Notice::NeighbourLeft { neighbour, tick });
            }
            self.agent.set_neighbour_alive(neighbour, false);
        }
        self.settle(now);
    }
}

mod joining;
mod sensing;
mod settling;
#[cfg(test)]
mod tests;
