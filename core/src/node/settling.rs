//! Keeping the node in step with its agent: handing it a buffered measurement (and its
//! injections) once it can take it, and following its stages for the slot anchor and the round
//! timings.

use super::*;

impl Node {
    /// Hands the agent a buffered measurement (with its injections first) once it can take
    /// it, and keeps the slot anchor and the round timings in step with the agent.
    #[inline]
    pub(super) fn settle(&mut self, now: Duration) {
        // After nearly every message the agent is in the stage it was in and waits for no
        // measurement: nothing to hand over or follow (the check costs less than the work).
        let unmoved = (self.agent.tick().0, self.agent.stage()) == self.at && !self.agent.needs_measurement();
        if unmoved && self.gone.is_empty() && !self.may_catch_up() {
            return;
        }
        self.settle_moved(now);
    }

    #[inline(never)]
    fn settle_moved(&mut self, now: Duration) {
        self.catch_up_with_neighbours();
        loop {
            // A gone neighbour's last messages can come after its token (which can overtake
            // them), in step or buffered for a stage that has just begun.
            for &j in &self.gone {
                self.agent.set_neighbour_alive(j, false);
            }
            self.follow(now);
            if !self.agent.needs_measurement() {
                return;
            }
            let newest = self.measurements.last_key_value().map(|(t, _)| *t);
            if let Some(newest) =
                newest.filter(|t| self.when_behind == WhenBehind::FinishThenNewest && *t > self.agent.tick().0)
            {
                // Its tick finished; later ticks came meanwhile: on at the newest.
                self.rejoin_at(Tick(newest));
            }
            let k = self.agent.tick().0;
            let Some(input) = self.measurements.remove(&k) else { return };
            for values in self.injections.remove(&k).unwrap_or_default() {
                self.agent.on_injection(Tick(k), &values);
            }
            self.apply_outages(Tick(k));
            self.anchor = Some(now);
            self.agent.on_observation(input.tick, input.measurement, input.sigma_m, input.injections_expected);
        }
    }

    fn follow(&mut self, now: Duration) {
        let at = (self.agent.tick().0, self.agent.stage());
        if at == self.at {
            return;
        }
        if self.at.0 >= 1 && self.at.1 >= 1 {
            let per_tick = self.agent.rounds() as usize;
            if self.round_us.len() >= 2 * per_tick {
                self.round_us.drain(..per_tick);
            }
            self.round_us.push(u32::try_from(now.saturating_sub(self.stage_began).as_micros()).unwrap_or(u32::MAX));
        }
        if at.1 == 0 {
            // Between ticks: no deadline until the next measurement sets the anchor.
            self.anchor = None;
        }
        self.at = at;
        self.stage_began = now;
    }
}
