//! Messages that arrive ahead of the agent's stage: kept until their stage comes, within
//! bounds (one tick far ahead at most, for rejoining), and dropped as late once it has passed.

use super::{Agent, Dropped};
use crate::wire::Body;

impl Agent {
    /// A message more than a tick ahead: the run went on without this agent (it was cut off),
    /// and it will rejoin at that tick. Only the latest such tick is kept, so the buffer stays
    /// within one tick's messages however long the agent was away.
    pub(super) fn keep_far_ahead(&mut self, key: (u32, u32), slot: usize, body: &Body) {
        let near = self.tick.0 + 1;
        if self.ahead.keys().any(|(t, _)| *t > key.0) {
            self.stats.drop(Dropped::TooFarAhead);
            return;
        }
        let older: Vec<(u32, u32)> = self.ahead.keys().filter(|(t, _)| *t > near && *t < key.0).copied().collect();
        for k in older {
            let evicted = self.ahead.remove(&k).map_or(0, |v| v.len() as u64);
            *self.stats.dropped.entry(Dropped::TooFarAhead).or_insert(0) += evicted;
        }
        let waiting = self.ahead.entry(key).or_default();
        if waiting.iter().any(|(s, _)| *s == slot) {
            self.stats.drop(Dropped::Duplicate);
        } else {
            waiting.push((slot, body.clone()));
        }
    }

    pub(super) fn release_buffered(&mut self) {
        if self.ahead.is_empty() {
            return;
        }
        let key = (self.tick.0, self.stage);
        if let Some(waiting) = self.ahead.remove(&key) {
            for (slot, body) in waiting {
                // In step with this agent: a neighbour marked gone is back.
                self.alive.set(slot, true);
                self.inbox.insert(slot, &body);
            }
        }
        let next = self.next_key();
        if let Some(waiting) = self.ahead.remove(&next) {
            for (slot, body) in waiting {
                self.next_inbox.insert(slot, &body);
            }
        }
        // Anything buffered for a stage that is now behind can never be used.
        while let Some(entry) = self.ahead.first_entry() {
            if *entry.key() < key {
                let stale = entry.remove().len() as u64;
                *self.stats.dropped.entry(Dropped::Late).or_insert(0) += stale;
            } else {
                break;
            }
        }
    }
}
