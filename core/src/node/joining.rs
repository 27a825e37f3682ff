//! The node's decisions to go on at a later tick: where the run went on without the agent
//! (rejoin or skip, and the gap it records), neighbours an outage silences, and catching up
//! with neighbours a tick ahead.

use super::*;

impl Node {
    /// Joins the run at `to`, dropping what was buffered for earlier ticks. An agent under way
    /// only skips ticks, its state intact: in realtime (it was slow, not away), or after a gap
    /// in which no measurement came (an outage). A restarted one, or one whose tick in
    /// progress the lockstep run left behind, rejoins.
    pub(super) fn rejoin_at(&mut self, to: Tick) {
        let from = self.agent.tick();
        let waiting = self.agent.needs_measurement();
        self.notices.push_back(Notice::Rejoined { from, to });
        let (first, last) = (from.0.max(1), to.0 - 1);
        if first <= last {
            let cause = if self.faults.as_ref().is_some_and(|f| (first..=last).all(|t| f.out(self.agent.id(), t))) {
                GapCause::Outage
            } else if from.0 == 0 || (self.when_behind == WhenBehind::Rejoin && !waiting) {
                GapCause::Rejoined
            } else if waiting && self.measurements.range(first..=last).next().is_none() {
                GapCause::NoMeasurement
            } else {
                GapCause::Behind
            };
            self.notices.push_back(Notice::Gap(Gap {
                agent: self.agent.id(),
                first: Tick(first),
                last: Tick(last),
                cause,
            }));
        }
        if from.0 >= 1 && (self.when_behind == WhenBehind::FinishThenNewest || waiting) {
            self.agent.skip_to(to);
        } else {
            self.agent.rejoin(to);
        }
        // Cut off, it saw its neighbours leave; those present now are waited for again.
        self.out_neighbours.clear();
        for &j in self.agent.neighbours().to_vec().iter() {
            let expected = !self.tracks_presence || self.present.contains(&j);
            self.agent.set_neighbour_alive(j, expected);
        }
        self.measurements.retain(|t, _| *t >= to.0);
        self.injections.retain(|t, _| *t >= to.0);
    }

    /// At the start of `tick`: the neighbours an outage keeps silent then are not waited for,
    /// and those back from one are waited for again.
    pub(super) fn apply_outages(&mut self, tick: Tick) {
        let Some(plan) = self.faults.as_ref().filter(|f| f.has_outages()) else { return };
        let changes: Vec<(AgentId, bool)> = self
            .agent
            .neighbours()
            .iter()
            .filter_map(|&j| match (plan.out(j, tick.0), self.out_neighbours.contains(&j)) {
                (true, _) => Some((j, true)),
                (false, true) => Some((j, false)),
                (false, false) => None,
            })
            .collect();
        for (j, out) in changes {
            if out {
                self.out_neighbours.insert(j);
                self.agent.set_neighbour_alive(j, false);
            } else {
                self.out_neighbours.remove(&j);
                let expected = !self.gone.contains(&j) && (!self.tracks_presence || self.present.contains(&j));
                self.agent.set_neighbour_alive(j, expected);
            }
        }
    }

    /// Whether a neighbour's message has been of a later tick than the agent's, in realtime.
    #[inline]
    pub(super) fn may_catch_up(&self) -> bool {
        let at = self.agent.tick().0;
        self.when_behind == WhenBehind::FinishThenNewest && at != 0 && self.newest_neighbour_tick > at
    }

    /// Behind in realtime, neighbours that finished a moment earlier may have gone on at a
    /// later tick than this agent: each would wait for the other's messages until its stage
    /// deadlines. A neighbour's message of a later tick whose measurement is here says where
    /// the run is: this agent abandons its tick and goes on there (the latest such tick, so
    /// neighbours agree within a round).
    pub(super) fn catch_up_with_neighbours(&mut self) {
        if !self.may_catch_up() {
            return;
        }
        let at = self.agent.tick().0;
        if let Some((&to, _)) = self.measurements.range(at + 1..=self.newest_neighbour_tick).next_back() {
            self.rejoin_at(Tick(to));
        }
    }
}
