//! The agent's check of its neighbours' messages (see [`crate::suspicion`]): the estimates of
//! the tick's first consensus round (for the `dkf`, the estimates its pairs imply), and the
//! hulls of the first round that carries them.

use super::*;
use crate::suspicion;

impl Agent {
    pub(super) fn check_neighbours(&mut self, inbox: &Inbox) {
        let degree = self.neighbours.len();
        if self.outcome.suspected.len() != degree {
            self.outcome.suspected = vec![false; degree];
        }
        if self.stage == 1 {
            let estimates = match &self.filter {
                Some(filter) => filter.pair.state().map(|own| {
                    let implied =
                        inbox.information_by_slot().filter_map(|(slot, pair)| Some((slot, pair.state()?))).collect();
                    (own, implied)
                }),
                None => {
                    let mut by_slot = Vec::with_capacity(degree);
                    by_slot.extend(inbox.estimates_by_slot().map(|(slot, x)| (slot, *x)));
                    Some((self.estimate, by_slot))
                }
            };
            if let Some((own, by_slot)) = estimates {
                self.mark(&own, by_slot);
            }
        }
        let p = &self.params;
        let first_hull_round =
            p.f_mode == FMode::Distributed && p.hull_rounds > 0 && self.stage == p.rounds + 1 - p.hull_rounds;
        if let (true, Some(own)) = (first_hull_round, self.hull) {
            let (mut slots, mut diameters) = (Vec::with_capacity(degree), Vec::with_capacity(degree));
            for (slot, hull) in inbox.hulls_by_slot() {
                slots.push(slot);
                diameters.push(hull.diameter());
            }
            for (slot, out) in slots.into_iter().zip(suspicion::outlying_diameters(own.diameter(), &diameters)) {
                self.outcome.suspected[slot] |= out;
            }
        }
    }

    /// Whether the rounds with resilient consensus take neighbour `slot`'s message: not when it
    /// is suspected this tick and `exclude_suspects` is on, nor when its track is stale and
    /// this agent's is not.
    pub(super) fn trusted(&self, slot: usize) -> bool {
        !(self.params.exclude_suspects && self.outcome.suspected.get(slot).copied().unwrap_or(false))
            && self.in_consensus(slot)
    }

    /// W-MSR's F for the rest once the suspects are out: each one left out is one of the F
    /// liars the trimming no longer has to allow for.
    pub(super) fn trim_after_exclusion(&self) -> usize {
        let f = self.params.resilient_f as usize;
        if !self.params.exclude_suspects {
            return f;
        }
        f.saturating_sub(self.outcome.suspected.iter().filter(|s| **s).count())
    }

    fn mark(&mut self, own: &State, by_slot: Vec<(usize, State)>) {
        let values: Vec<State> = by_slot.iter().map(|(_, x)| *x).collect();
        for ((slot, _), out) in by_slot.iter().zip(suspicion::outlying_estimates(own, &values)) {
            self.outcome.suspected[*slot] |= out;
        }
    }
}
