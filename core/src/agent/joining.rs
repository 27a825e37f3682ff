//! Going on at a later tick than the one in hand: a restarted agent's rejoin, and the skip of an
//! agent under way after a gap (slower than dt, or an outage).

use super::*;

impl Agent {
    /// Joins a run already under way at `tick` (a restarted process): drops everything of
    /// earlier stages, skips the start-up phase, and at its first range exchange takes the
    /// mean of its neighbours' estimates as its own, with the error bound back at `rho0`.
    pub fn rejoin(&mut self, tick: Tick) {
        self.go_on_at(tick, Return::Rejoined);
    }

    fn go_on_at(&mut self, tick: Tick, how: Return) {
        if self.started && tick <= self.tick {
            return;
        }
        // Left at a tick's last stage for the next tick, the messages already in for that
        // tick's first stage are the new stage's.
        let next_is_new = self.started && self.next_key() == (tick.0, 0);
        self.started = true;
        self.tick = tick;
        self.stage = 0;
        self.hull = None;
        self.inputs = TickInputs::default();
        self.outcome = TickOutcome::default();
        if next_is_new {
            std::mem::swap(&mut self.inbox, &mut self.next_inbox);
        } else {
            self.inbox.clear();
        }
        self.next_inbox.clear();
        self.ahead.retain(|(t, _), _| *t >= tick.0);
        // A skip before a rejoin's adoption could take place leaves the state as stale.
        self.adopting = Some(if self.adopting == Some(Return::Rejoined) { Return::Rejoined } else { how });
        match how {
            Return::Rejoined => {
                self.error_bound = self.params.rho0;
                self.stats.rejoins += 1;
            }
            Return::Skipped => self.stats.skips += 1,
        }
        self.release_buffered();
    }

    /// Goes on at `tick`, ahead of the tick in hand, after a gap: the run is ahead (realtime,
    /// slower than dt) or nothing reached the agent for a while (an outage). As
    /// [`Agent::rejoin`], the neighbours' mean becomes its estimate, carried to the tick before
    /// `tick` by the motion model, but its error bound is not reset: it grows with the age of
    /// what the agent holds (see `gap.rs`). Behind by a tick or two, the mean it adopts is as
    /// good as its neighbours', whose bounds ran as its own did, and the threshold stays
    /// tight. Back at `rho0` at every skip, it stayed near its start-up value (18 against 3.6
    /// between skips, measured on the default scenario with the network skipping every other
    /// tick), and only attacks far above that were flagged. The dkf keeps its CUSUM and
    /// learnt bias for the same reason, and its covariance grows with the same age: back at
    /// the prior's (25 m² per axis) a range 3 m off had a NIS of about 0.3 at every tick after
    /// a skip, against 40 to 80 between skips (measured on `cotrack up --algorithm dkf`, the
    /// machine busy).
    pub fn skip_to(&mut self, tick: Tick) {
        self.go_on_at(tick, Return::Skipped);
    }
}
