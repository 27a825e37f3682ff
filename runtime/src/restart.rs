//! When the supervisor restarts a process that crashed: at once the first time, then after a
//! delay that doubles with every crash that follows a short run (a process that cannot start
//! would otherwise be restarted in a tight loop), back to the first delay once it has run for
//! a while. No clock inside: the caller passes the time since the supervisor started.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Duration;

/// The first restart's delay: a crashed router is back on its endpoint within about a second
/// with its clients' retries (every 250 ms to 1 s).
pub const FIRST_DELAY: Duration = Duration::from_millis(250);
/// The longest delay between restarts of a process that keeps crashing.
pub const MAX_DELAY: Duration = Duration::from_secs(10);
/// A process that ran this long before it crashed starts again from `FIRST_DELAY`.
pub const STABLE_AFTER: Duration = Duration::from_secs(30);

/// What the supervisor does about a process that exited.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// It exited with success by itself: a shutdown or SIGTERM. It stays down.
    LeftOnPurpose,
    /// It crashed: restart it at this time.
    RestartAt(Duration),
}

/// One process's restarts, as `restarts.json` and `cotrack status` show them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub name: String,
    pub restarts: u32,
    /// When it was last restarted, seconds since the Unix epoch.
    pub last_restart_unix_s: Option<f64>,
    /// Down now, waiting for its restart.
    pub down: bool,
}

#[derive(Clone, Debug, Default)]
struct State {
    started_at: Duration,
    delay: Duration,
    next: Option<Duration>,
    record: Record,
}

/// Every supervised process's restart state, by name.
#[derive(Clone, Debug, Default)]
pub struct Restarts {
    processes: BTreeMap<String, State>,
}

impl Restarts {
    /// Processes `names`, all started at time zero.
    pub fn new(names: impl IntoIterator<Item = String>) -> Restarts {
        let processes = names
            .into_iter()
            .map(|name| {
                (
                    name.clone(),
                    State { delay: FIRST_DELAY, record: Record { name, ..Record::default() }, ..State::default() },
                )
            })
            .collect();
        Restarts { processes }
    }

    /// `name` exited at `now`, with success or not.
    pub fn exited(&mut self, name: &str, now: Duration, success: bool) -> Verdict {
        let Some(p) = self.processes.get_mut(name) else { return Verdict::LeftOnPurpose };
        if success {
            p.next = None;
            p.record.down = false;
            return Verdict::LeftOnPurpose;
        }
        if now.saturating_sub(p.started_at) >= STABLE_AFTER {
            p.delay = FIRST_DELAY;
        }
        let at = if p.record.restarts == 0 && p.delay == FIRST_DELAY { now } else { now + p.delay };
        p.delay = (p.delay * 2).min(MAX_DELAY);
        p.next = Some(at);
        p.record.down = true;
        Verdict::RestartAt(at)
    }

    /// The processes whose restart is due at `now`.
    pub fn due(&self, now: Duration) -> Vec<String> {
        self.processes.iter().filter(|(_, p)| p.next.is_some_and(|t| t <= now)).map(|(n, _)| n.clone()).collect()
    }

    /// `name` was started again at `now` (`unix_s`, for the record).
    pub fn restarted(&mut self, name: &str, now: Duration, unix_s: f64) {
        if let Some(p) = self.processes.get_mut(name) {
            p.next = None;
            p.started_at = now;
            p.record.restarts += 1;
            p.record.last_restart_unix_s = Some(unix_s);
            p.record.down = false;
        }
    }

    /// Starting `name` again failed: try once more after the next delay.
    pub fn failed_to_start(&mut self, name: &str, now: Duration) {
        if let Some(p) = self.processes.get_mut(name) {
            p.next = Some(now + p.delay);
            p.delay = (p.delay * 2).min(MAX_DELAY);
        }
    }

    /// The processes that were restarted or are down, by name.
    pub fn records(&self) -> Vec<Record> {
        self.processes.values().filter(|p| p.record.restarts > 0 || p.record.down).map(|p| p.record.clone()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Duration = Duration::from_secs(1);

    #[test]
    fn a_crash_is_restarted_at_once_then_later_and_later_while_it_keeps_crashing() {
        let mut r = Restarts::new(["router-0".to_string()]);
        assert_eq!(r.exited("router-0", 5 * S, false), Verdict::RestartAt(5 * S));
        assert_eq!(r.due(5 * S), ["router-0"]);
        r.restarted("router-0", 5 * S, 100.0);
        assert!(r.due(5 * S).is_empty());
        // Crashing again right away: 0.5 s, then 1 s, ... up to 10 s.
        assert_eq!(r.exited("router-0", 6 * S, false), Verdict::RestartAt(6 * S + FIRST_DELAY * 2));
        r.restarted("router-0", 7 * S, 101.0);
        assert_eq!(r.exited("router-0", 7 * S, false), Verdict::RestartAt(7 * S + FIRST_DELAY * 4));
        for _ in 0..10 {
            r.restarted("router-0", 20 * S, 102.0);
            let _ = r.exited("router-0", 20 * S, false);
        }
        assert_eq!(r.exited("router-0", 20 * S, false), Verdict::RestartAt(20 * S + MAX_DELAY));
        // After a long run, a crash is restarted soon again.
        r.restarted("router-0", 30 * S, 103.0);
        assert_eq!(
            r.exited("router-0", 30 * S + STABLE_AFTER, false),
            Verdict::RestartAt(30 * S + STABLE_AFTER + FIRST_DELAY)
        );
        let record = &r.records()[0];
        assert_eq!((record.name.as_str(), record.restarts, record.down), ("router-0", 13, true));
    }

    #[test]
    fn a_process_that_leaves_on_purpose_stays_down() {
        let mut r = Restarts::new(["agent-3".to_string(), "collector".to_string()]);
        assert_eq!(r.exited("agent-3", S, true), Verdict::LeftOnPurpose);
        assert!(r.due(100 * S).is_empty());
        assert!(r.records().is_empty(), "nothing restarted, nothing down that should come back");
        assert_eq!(r.exited("stranger", S, false), Verdict::LeftOnPurpose, "not ours");
    }

    #[test]
    fn a_failed_start_is_tried_again_after_the_delay() {
        let mut r = Restarts::new(["target-sim".to_string()]);
        let _ = r.exited("target-sim", S, false);
        r.failed_to_start("target-sim", S);
        assert!(r.due(S).is_empty());
        assert_eq!(r.due(S + FIRST_DELAY * 2), ["target-sim"]);
    }
}
