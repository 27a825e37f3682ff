//! Ranges from outside the project: a real ranging sensor's readings, each stamped with the
//! sensor's own time, binned into the run's ticks on a clock every agent shares.
//!
//! Tick k's window is `[start + (k-1) dt, start + k dt)` of that clock. A window stays open
//! for `grace` after its end, for readings still on their way; then it closes, and its newest
//! reading (by time stamp) is the tick's measurement. A window that closes empty is a tick
//! without a measurement: the agent predicts, and counts it. A reading for a window already
//! closed is late: dropped and counted. A reading stamped more than `future` ahead of the
//! agent's clock is refused: a sensor clock that far ahead is wrong, and its ticks would be
//! taken before they happen.
//!
//! The clocks are assumed synchronised (NTP or PTP on every machine, or one machine). An
//! offset `d` between a sensor's clock and its agent's shifts each reading into the window
//! of `t + d`: an offset well below `dt` moves a few readings near a window's edge into the
//! next one (one tick's lag, and the newest of the window wins), an offset of more than
//! `grace` behind makes every reading late, and more than `future` ahead refuses them all.

use crate::ids::Tick;
use std::collections::BTreeMap;

/// The run's tick clock, in the driver's seconds (which may begin after the run's start: its
/// `start_s` is then negative).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorClock {
    /// When tick 1's window opens.
    pub start_s: f64,
    /// The tick length, seconds (the scenario's `dt`).
    pub dt_s: f64,
    /// How long a window stays open after its end.
    pub grace_s: f64,
    /// How far ahead of the agent's clock a reading may be stamped.
    pub future_s: f64,
    /// Ranges above this are refused as absurd, metres.
    pub max_range_m: f64,
}

impl SensorClock {
    /// The clock of a run whose tick 1 opens at `start_s`, with the default grace (a fifth of
    /// a tick) and future tolerance (one tick).
    pub fn new(start_s: f64, dt_s: f64, max_range_m: f64) -> SensorClock {
        SensorClock { start_s, dt_s, grace_s: dt_s / 5.0, future_s: dt_s, max_range_m }
    }

    /// The tick whose window holds `t_s`; `None` before tick 1's.
    pub fn tick_of(&self, t_s: f64) -> Option<u32> {
        let k = ((t_s - self.start_s) / self.dt_s).floor();
        (k >= 0.0 && k < f64::from(u32::MAX - 1)).then(|| k as u32 + 1)
    }

    /// When tick `k`'s window closes.
    pub fn closes_at(&self, k: u32) -> f64 {
        self.start_s + f64::from(k) * self.dt_s + self.grace_s
    }
}

/// One reading of a sensor: its time stamp (the driver's seconds), range and, optionally, its
/// standard deviation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeReading {
    /// When the sensor measured it.
    pub t_s: f64,
    /// Metres.
    pub range_m: f64,
    /// The range's standard deviation, metres (the dkf's; Algorithms 1 and 2 keep `b_v`).
    pub sigma_m: Option<f64>,
}

/// Why a reading was not taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Refused {
    /// Its time, range or sigma is not a finite number.
    NotFinite,
    /// A negative range.
    Negative,
    /// A range above the clock's `max_range_m`.
    Absurd,
    /// A sigma that is not positive.
    BadSigma,
    /// Stamped before tick 1, or for a window already closed.
    Late,
    /// Stamped more than the clock's `future_s` ahead.
    Future,
}

impl Refused {
    /// Every reason, in the order of `name`.
    pub const ALL: [Refused; 6] =
        [Refused::NotFinite, Refused::Negative, Refused::Absurd, Refused::BadSigma, Refused::Late, Refused::Future];

    /// The reason's name in logs and counts.
    pub fn name(self) -> &'static str {
        match self {
            Refused::NotFinite => "not_finite",
            Refused::Negative => "negative",
            Refused::Absurd => "absurd",
            Refused::BadSigma => "bad_sigma",
            Refused::Late => "late",
            Refused::Future => "future",
        }
    }
}

/// What a sensor's readings came to.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SensorStats {
    /// Readings binned into a tick (the newest of each window is the tick's measurement).
    pub binned: u64,
    /// Readings not taken, by why.
    pub refused: BTreeMap<Refused, u64>,
    /// Windows that closed with no reading in them.
    pub empty_ticks: u64,
}

impl SensorStats {
    /// Readings not taken, whatever why.
    pub fn refused_total(&self) -> u64 {
        self.refused.values().sum()
    }
}

/// The open windows of one agent's sensor.
#[derive(Clone, Debug)]
pub struct RangeBins {
    clock: SensorClock,
    /// The newest reading of each open window.
    open: BTreeMap<u32, RangeReading>,
    /// Windows up to this one have closed.
    closed_through: u32,
    stats: SensorStats,
}

/// At most this many windows close in one call: a driver woken after a long stall gets the
/// newest, not a backlog it would skip anyway.
const MOST_CLOSED_AT_ONCE: u32 = 64;

impl RangeBins {
    /// No window closed yet.
    pub fn new(clock: SensorClock) -> RangeBins {
        RangeBins { clock, open: BTreeMap::new(), closed_through: 0, stats: SensorStats::default() }
    }

    /// The clock.
    pub fn clock(&self) -> &SensorClock {
        &self.clock
    }

    /// What the readings came to.
    pub fn stats(&self) -> &SensorStats {
        &self.stats
    }

    /// A reading, at `now_s` on the driver's clock: binned into its tick, or refused and
    /// counted.
    pub fn offer(&mut self, now_s: f64, reading: RangeReading) -> Result<Tick, Refused> {
        let verdict = self.judge(now_s, &reading);
        match verdict {
            Ok(k) => {
                self.stats.binned += 1;
                let slot = self.open.entry(k).or_insert(reading);
                if reading.t_s >= slot.t_s {
                    *slot = reading;
                }
            }
            Err(why) => *self.stats.refused.entry(why).or_insert(0) += 1,
        }
        verdict.map(Tick)
    }

    fn judge(&self, now_s: f64, r: &RangeReading) -> Result<u32, Refused> {
        if !r.t_s.is_finite() || !r.range_m.is_finite() || r.sigma_m.is_some_and(|s| !s.is_finite()) {
            return Err(Refused::NotFinite);
        }
        if r.range_m < 0.0 {
            return Err(Refused::Negative);
        }
        if r.range_m > self.clock.max_range_m {
            return Err(Refused::Absurd);
        }
        if r.sigma_m.is_some_and(|s| s <= 0.0) {
            return Err(Refused::BadSigma);
        }
        if r.t_s > now_s + self.clock.future_s {
            return Err(Refused::Future);
        }
        match self.clock.tick_of(r.t_s) {
            Some(k) if k > self.closed_through => Ok(k),
            _ => Err(Refused::Late),
        }
    }

    /// When the next window closes, on the driver's clock.
    pub fn next_close_s(&self) -> f64 {
        self.clock.closes_at(self.closed_through + 1)
    }

    /// Closes every window due by `now_s` (the newest [`MOST_CLOSED_AT_ONCE`] of them if more
    /// are), giving each tick its newest reading or none.
    pub fn close_due(&mut self, now_s: f64) -> Vec<(Tick, Option<RangeReading>)> {
        let mut closed = Vec::new();
        let Some(newest) = self.clock.tick_of(now_s - self.clock.grace_s).and_then(|k| k.checked_sub(1)) else {
            return closed;
        };
        if newest <= self.closed_through {
            return closed;
        }
        let first = (self.closed_through + 1).max(newest.saturating_sub(MOST_CLOSED_AT_ONCE - 1));
        for k in first..=newest {
            let reading = self.open.remove(&k);
            if reading.is_none() {
                self.stats.empty_ticks += 1;
            }
            closed.push((Tick(k), reading));
        }
        self.open.retain(|k, _| *k > newest);
        self.closed_through = newest;
        closed
    }
}

#[cfg(test)]
mod tests;
