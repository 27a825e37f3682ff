//! One stage's inbox: what each neighbour sent for one (tick, stage). Estimates are kept per
//! neighbour, because eq. 7 sums them in ascending neighbour order (the same bits whatever the
//! arrival order); hulls are merged on arrival, since max and min do not depend on order.

use crate::agent::Liveness;
use crate::consensus::Hull;
use crate::ids::Tick;
use crate::information::{unpack, Information, PACKED};
use crate::ncv::{self, State};
use crate::wire::Body;

#[derive(Clone, Debug)]
pub(crate) struct Inbox {
    estimates: Vec<Option<State>>,
    ranges: Vec<Option<f64>>,
    /// Stage 0: the tick each neighbour's estimate is of (valid where an estimate is in).
    as_of: Vec<Tick>,
    /// Stage 0: each neighbour's track is stale (see [`Body::Ranges`]).
    stale: Vec<bool>,
    /// The `dkf`'s information matrices (its vectors are kept in `estimates`); empty until
    /// the first comes, so that the other algorithms' inboxes do not carry them.
    matrices: Vec<Option<[f64; PACKED]>>,
    /// Each neighbour's hull too, for the trimmed merge of resilient consensus; empty until
    /// the first comes (the `dkf` sends none).
    hulls: Vec<Option<Hull>>,
    hull: Option<Hull>,
    filled: usize,
    /// Which of the ranges, matrices and hulls rows took something since the last clear:
    /// clearing those rows is most of a stage's memory traffic in a large network, and a stage
    /// fills one kind at most (ranges at stage 0, hulls or matrices in rounds), often none.
    ranges_in: bool,
    matrices_in: bool,
    hulls_in: bool,
}

impl Inbox {
    pub(crate) fn new(neighbours: usize) -> Inbox {
        Inbox {
            estimates: vec![None; neighbours],
            ranges: vec![None; neighbours],
            as_of: vec![Tick(0); neighbours],
            stale: vec![false; neighbours],
            matrices: Vec::new(),
            hulls: Vec::new(),
            hull: None,
            filled: 0,
            ranges_in: false,
            matrices_in: false,
            hulls_in: false,
        }
    }

    pub(crate) fn clear(&mut self) {
        if self.filled > 0 {
            self.estimates.iter_mut().for_each(|e| *e = None);
        }
        if self.ranges_in {
            self.ranges.iter_mut().for_each(|r| *r = None);
            self.stale.iter_mut().for_each(|s| *s = false);
            self.ranges_in = false;
        }
        if self.matrices_in {
            self.matrices.iter_mut().for_each(|m| *m = None);
            self.matrices_in = false;
        }
        if self.hulls_in {
            self.hulls.iter_mut().for_each(|h| *h = None);
            self.hulls_in = false;
        }
        self.hull = None;
        self.filled = 0;
    }

    /// Stores neighbour `slot`'s message; false if it already sent one for this stage.
    pub(crate) fn insert(&mut self, slot: usize, body: &Body) -> bool {
        if self.estimates[slot].is_some() {
            return false;
        }
        let (estimate, hull) = match body {
            Body::Startup { estimate, hull, .. } => (estimate, Some(&**hull)),
            Body::Consensus { estimate, hull, .. } => (estimate, hull.as_deref()),
            Body::Ranges { range, previous, as_of, stale } => {
                self.ranges[slot] = *range;
                self.as_of[slot] = *as_of;
                self.stale[slot] = *stale;
                self.ranges_in = true;
                (previous, None)
            }
            Body::Information { vector, matrix, .. } => {
                if self.matrices.is_empty() {
                    self.matrices = vec![None; self.estimates.len()];
                }
                self.matrices[slot] = Some(**matrix);
                self.matrices_in = true;
                (vector, None)
            }
        };
        self.estimates[slot] = Some(State::from(*estimate));
        if let Some(hull) = hull {
            if self.hulls.is_empty() {
                self.hulls = vec![None; self.estimates.len()];
            }
            self.hulls_in = true;
            self.hulls[slot] = Some(*hull);
            match self.hull.as_mut() {
                Some(merged) => merged.merge(hull),
                None => self.hull = Some(*hull),
            }
        }
        self.filled += 1;
        true
    }

    pub(crate) fn is_complete(&self) -> bool {
        self.filled == self.estimates.len()
    }

    /// Every neighbour marked alive has sent.
    pub(crate) fn has_all_alive(&self, alive: &Liveness) -> bool {
        // Every neighbour sent (the usual case), or some are gone and the rest sent.
        self.is_complete()
            || (alive.any_absent() && self.estimates.iter().zip(alive.slots()).all(|(e, a)| e.is_some() || !a))
    }

    pub(crate) fn missing(&self) -> usize {
        self.estimates.len() - self.filled
    }

    /// The estimates received, in ascending neighbour order.
    pub(crate) fn estimates(&self) -> impl Iterator<Item = &State> {
        self.estimates.iter().flatten()
    }

    /// The estimates (or information vectors) received with their neighbour slots.
    pub(crate) fn estimates_by_slot(&self) -> impl Iterator<Item = (usize, &State)> {
        self.estimates.iter().enumerate().filter_map(|(slot, e)| Some((slot, e.as_ref()?)))
    }

    /// The information pairs received with their neighbour slots (`dkf`).
    pub(crate) fn information_by_slot(&self) -> impl Iterator<Item = (usize, Information)> + '_ {
        self.estimates
            .iter()
            .zip(&self.matrices)
            .enumerate()
            .filter_map(|(slot, (v, m))| Some((slot, Information { vector: (*v)?, matrix: unpack(m.as_ref()?) })))
    }

    /// The hulls received with their neighbour slots.
    pub(crate) fn hulls_by_slot(&self) -> impl Iterator<Item = (usize, &Hull)> {
        self.hulls.iter().enumerate().filter_map(|(slot, h)| Some((slot, h.as_ref()?)))
    }

    /// Stage 0: the oldest tick the received estimates are of (`None` with none in).
    pub(crate) fn oldest_as_of(&self) -> Option<Tick> {
        self.estimates.iter().zip(&self.as_of).filter(|(e, _)| e.is_some()).map(|(_, t)| *t).min()
    }

    /// Stage 0: whether every received estimate is of tick `tick`.
    pub(crate) fn all_as_of(&self, tick: Tick) -> bool {
        self.estimates.iter().zip(&self.as_of).all(|(e, t)| e.is_none() || *t == tick)
    }

    /// Stage 0: the received estimates, in ascending neighbour order, each carried by the
    /// motion model from the tick it is of to `tick` (as they are where already of `tick`).
    pub(crate) fn estimates_at(&self, tick: Tick, dt: f64) -> impl Iterator<Item = State> + '_ {
        self.estimates.iter().zip(&self.as_of).filter_map(move |(e, t)| {
            let e = e.as_ref()?;
            Some(if *t < tick { ncv::predict(e, dt * f64::from(tick.0 - t.0)) } else { *e })
        })
    }

    /// Each neighbour's range (stage 0), `None` where missing.
    pub(crate) fn ranges(&self) -> &[Option<f64>] {
        &self.ranges
    }

    /// Stage 0: which neighbours' tracks are stale, by slot.
    pub(crate) fn stale(&self) -> &[bool] {
        &self.stale
    }

    /// The merge of every received hull.
    pub(crate) fn hull(&self) -> Option<&Hull> {
        self.hull.as_ref()
    }

    /// Which neighbour slots have not sent yet.
    pub(crate) fn absent(&self) -> impl Iterator<Item = usize> + '_ {
        self.estimates.iter().enumerate().filter(|(_, e)| e.is_none()).map(|(i, _)| i)
    }
}
