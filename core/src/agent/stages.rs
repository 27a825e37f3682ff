//! When a stage closes (every message it waits for is in, or its deadline forces it) and
//! closing it: the start-up rounds, the measurement update of stage 0 (the multilateration
//! update before consensus, or the `dkf`'s information), the consensus rounds, and the tick's
//! report.

use super::*;
use crate::resilient;

impl Agent {
    /// Closes stages for as long as they are complete (or `force`d, for the first one).
    #[inline]
    pub(super) fn advance(&mut self, force: bool) {
        // Most messages complete no stage: that answer stays inline, the closing does not.
        if force || self.stage_ready() {
            self.close_ready_stages(force);
        }
    }

    /// Every message the current stage waits for is in (and, at a tick's range exchange, the
    /// tick's own inputs).
    #[inline]
    fn stage_ready(&self) -> bool {
        let complete = self.inbox.has_all_alive(&self.alive);
        if self.started && self.stage == 0 {
            let inputs = &self.inputs;
            complete
                && inputs.measurement_in
                && inputs.injections_received >= inputs.injections_expected
                && (self.params.f_mode != FMode::Exact || inputs.exact_mismatch.is_some())
        } else {
            complete
        }
    }

    #[inline(never)]
    fn close_ready_stages(&mut self, mut force: bool) {
        loop {
            let ready = self.stage_ready();
            if !(ready || force) {
                return;
            }
            if !self.inbox.is_complete() {
                let missed = self.inbox.missing() as u64;
                // Without the missing ones' being gone, only the deadline closes it.
                if !ready {
                    self.stats.stages_timed_out += 1;
                }
                self.stats.messages_missed += missed;
                self.outcome.messages_missed += missed as u32;
            }
            force = false;
            self.close_stage();
        }
    }

    pub(super) fn close_stage(&mut self) {
        let following = self.next_key();
        // The next stage's inbox becomes the current one; the closed one is cleared for reuse.
        // (Swapped in place, then taken: each move of an inbox is a call to memcpy.)
        std::mem::swap(&mut self.inbox, &mut self.next_inbox);
        let closing = std::mem::replace(&mut self.next_inbox, Inbox::new(0));
        if !self.started {
            self.close_startup_round(&closing);
        } else if self.stage == 0 && self.filter.is_some() {
            self.dkf_measurement_update(&closing);
            self.stage = 1;
            self.begin_round();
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
        if self.filter.is_some() {
            self.dkf_consensus_step(inbox);
            if self.stage < self.params.rounds {
                self.stage += 1;
                self.begin_round();
            } else {
                self.dkf_fuse();
                self.finish_startup();
            }
            return;
        }
        self.merge_hulls(inbox);
        if self.stage < self.params.rounds {
            self.stage += 1;
            let hull = self.hull.unwrap_or_else(|| Hull::point(&self.estimate));
            self.send(Body::Startup { round: Round(self.stage), estimate: self.estimate.into(), hull: Box::new(hull) });
        } else {
            self.mismatch = self.hull.map_or(0.0, |h| h.diameter());
            self.finish_startup();
        }
    }

    /// Grows the hull by the neighbours' (trimmed with resilient consensus).
    fn merge_hulls(&mut self, inbox: &Inbox) {
        let f = self.params.resilient_f as usize;
        // The trusted hulls are gathered before `self.hull` is borrowed for the merge.
        let trusted: Vec<Hull> = if f == 0 {
            Vec::new()
        } else {
            inbox.hulls_by_slot().filter(|(slot, _)| self.trusted(*slot)).map(|(_, h)| *h).collect()
        };
        let trim = self.trim_after_exclusion();
        let left_out = &self.outcome.left_out;
        let Some(hull) = self.hull.as_mut() else { return };
        if f == 0 && left_out.is_empty() {
            if let Some(other) = inbox.hull() {
                hull.merge(other);
            }
        } else if f == 0 {
            for (_, other) in inbox.hulls_by_slot().filter(|(slot, _)| !left_out.get(*slot).copied().unwrap_or(false)) {
                hull.merge(other);
            }
        } else {
            *hull = resilient::merge_hulls(hull, &trusted, trim);
        }
    }

    /// After `rejoin` or `skip_to`: the mean of the neighbours' estimates (stage 0 carries
    /// their latest, each carried to the tick before this one, trimmed by W-MSR's F with
    /// resilient consensus) becomes the agent's; how it came back if it did. Its information
    /// is then as old as the oldest of theirs. With none in (all timed out) it tries again
    /// next tick: an own estimate from before a long absence would be flagged and never
    /// corrected.
    pub(super) fn adopt_neighbours_mean(&mut self, inbox: &Inbox) -> Option<Return> {
        let how = self.adopting?;
        let f = self.params.resilient_f as usize;
        let last = Tick(self.tick.0 - 1);
        // F = 0 keeps its own sum in ascending neighbour id (the trimmed mean sums in sorted
        // order): the runs without resilient consensus keep their bits.
        let adopted = if f == 0 {
            let (sum, count) =
                inbox.estimates_at(last, self.params.dt).fold((State::zeros(), 0usize), |(s, c), e| (s + e, c + 1));
            (count > 0).then(|| sum / count as f64)
        } else {
            // A liar among them must not set the estimate of an agent that has none to trust.
            resilient::trimmed_mean(&inbox.estimates_at(last, self.params.dt).collect::<Vec<_>>(), f)
        };
        self.estimate = adopted?;
        self.estimate_of = last;
        self.informed = inbox.oldest_as_of().unwrap_or(last);
        self.adopting = None;
        Some(how)
    }

    /// `delta_{k-1}` of eq. 12: the largest distance from the own estimate to a neighbour's,
    /// both of the tick before this one (carried there by the motion model after a gap).
    fn previous_mismatch(&self, inbox: &Inbox) -> f64 {
        let last = Tick(self.tick.0 - 1);
        if self.estimate_of == last && inbox.all_as_of(last) {
            return consensus::local_mismatch(&self.estimate, inbox.estimates());
        }
        let dt = self.params.dt;
        let own = ncv::predict(&self.estimate, dt * f64::from(last.0 - self.estimate_of.0));
        let theirs: Vec<State> = inbox.estimates_at(last, dt).collect();
        consensus::local_mismatch(&own, &theirs)
    }

    pub(super) fn finish_startup(&mut self) {
        self.started = true;
        self.tick = Tick(1);
        self.stage = 0;
        self.hull = None;
        self.inputs = TickInputs::default();
        self.outcome = TickOutcome::default();
        self.events.push_back(Event::Started { f_hat: self.mismatch });
    }

    /// The multilateration update before consensus, for this tick.
    fn measurement_update(&mut self, inbox: &Inbox) {
        self.adopt_neighbours_mean(inbox);
        let inputs = std::mem::take(&mut self.inputs);
        let ranges = inbox.ranges();
        self.outcome.uncorrected = inputs.own_range.is_none() && ranges.iter().all(Option::is_none);
        let delta_prev = self.previous_mismatch(inbox);
        if let Some(exact) = inputs.exact_mismatch {
            self.mismatch = exact;
        }
        let predicted = self.predicted();
        let rho_before = self.bound_before();
        self.begin_reacquiring(|_| 0.0);
        // After a gap the neighbours' ranges may fix the target better than the prediction
        // can: the rows are then tested against that fix, and it becomes the estimate.
        let reacquired = self.reacquisition(inbox, &predicted, rho_before);
        self.mind_stale_neighbours(inbox, true);
        let p = &self.params;
        let (reference, threshold, rho_used) = match &reacquired {
            Some(r) => (r.state, r.threshold, r.bound),
            None => (predicted, detector::threshold(self.norm_a, rho_before, self.mismatch, p.b_w, p.b_v), rho_before),
        };
        self.outcome.threshold = threshold;
        self.outcome.mismatch_used = self.mismatch;
        self.outcome.flagged = false;
        self.outcome.gain = None;
        self.outcome.statistic = None;
        self.outcome.reacquired = reacquired.is_some();
        if reacquired.is_some() {
            self.stats.reacquisitions += 1;
        }
        self.estimate = reference;
        match inputs.own_range {
            None => self.stats.measurements_missing += 1,
            Some(own_range) => {
                let mut innovation =
                    Innovation::new(&self.geometry, own_range, ranges, inputs.injection.as_deref(), &reference);
                if p.resilient_f > 0 {
                    innovation.trim_largest(p.resilient_f as usize);
                }
                if innovation.rows() > 0 {
                    let gamma_norm = innovation.norm();
                    let statistic = detector::statistic(gamma_norm, innovation.rows(), p.statistic);
                    self.outcome.statistic = Some(statistic);
                    let flagged = p.detect && statistic > threshold;
                    self.outcome.flagged = flagged;
                    // A re-acquired estimate is the fix alone: the own rows only test it.
                    if !flagged && reacquired.is_none() {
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
        let p = &self.params;
        self.error_bound = detector::next_error_bound(p.rho_factor, rho_used, p.eps, delta_prev, p.b_w);
    }

    /// Sends this round's message; the hull starts at round L - D + 1 from `x_{i,L-D}`.
    pub(super) fn begin_round(&mut self) {
        if let Some(filter) = &self.filter {
            let (vector, matrix) = filter.pair.to_wire();
            // Tick 0's rounds are the start-up phase, as for the hull.
            self.send(Body::Information { round: Round(self.stage), vector, matrix: Box::new(matrix) });
            return;
        }
        let p = &self.params;
        let hull = if p.f_mode == FMode::Distributed && self.stage + p.hull_rounds > p.rounds {
            Some(Box::new(*self.hull.get_or_insert_with(|| Hull::point(&self.estimate))))
        } else {
            None
        };
        self.send(Body::Consensus { round: Round(self.stage), estimate: self.estimate.into(), hull });
    }

    fn close_consensus_round(&mut self, inbox: &Inbox) {
        self.check_neighbours(inbox);
        if self.filter.is_some() {
            self.dkf_consensus_step(inbox);
        } else {
            let f = self.params.resilient_f as usize;
            self.estimate = if f == 0 && self.outcome.left_out.is_empty() {
                consensus::consensus_step(&self.estimate, inbox.estimates(), self.params.eps)
            } else if f == 0 {
                let live = inbox.estimates_by_slot().filter(|(slot, _)| self.in_consensus(*slot)).map(|(_, x)| x);
                consensus::consensus_step(&self.estimate, live, self.params.eps)
            } else {
                let neighbours: Vec<State> =
                    inbox.estimates_by_slot().filter(|(slot, _)| self.trusted(*slot)).map(|(_, x)| *x).collect();
                resilient::wmsr_step(&self.estimate, &neighbours, self.params.eps, self.trim_after_exclusion())
            };
            self.merge_hulls(inbox);
        }
        if self.stage < self.params.rounds {
            self.stage += 1;
            self.begin_round();
            return;
        }
        if self.filter.is_some() {
            self.dkf_fuse();
        } else if let Some(hull) = self.hull.take() {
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
            suspects: outcome
                .suspected
                .iter()
                .enumerate()
                .filter(|(_, s)| **s)
                .map(|(slot, _)| self.neighbours[slot])
                .collect(),
            reacquired: outcome.reacquired,
            covariance: self.filter.as_ref().map(|f| Box::new(crate::information::pack(&f.covariance))),
        }));
        self.estimate_of = self.tick;
        if !outcome.uncorrected {
            self.informed = self.tick;
        }
        self.tick = Tick(self.tick.0 + 1);
        self.stage = 0;
    }
}
