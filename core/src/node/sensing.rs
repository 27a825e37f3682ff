//! Ticks from the run's shared clock, for agents whose ranges come from an external sensor
//! ([`crate::sensor`]): the node bins the readings and, as each window closes, hands its
//! newest (or none) to the agent as the target-sim's measurement would be, through the same
//! buffering and catching up.

use super::*;
use crate::sensor::{RangeBins, RangeReading, Refused, SensorClock, SensorStats};

impl Node {
    /// Takes ticks from `clock` (on the driver's clock, as every `now`) instead of from
    /// measurements handed in.
    pub fn set_sensor_clock(&mut self, clock: SensorClock) {
        self.sensor = Some(RangeBins::new(clock));
    }

    /// A reading of the agent's sensor (its stamp on the driver's clock): binned into its
    /// tick, or refused and counted. The windows due by `now` close first: the clock, not
    /// when the driver got round to its timeout, decides what is late. Refused without a
    /// sensor clock.
    pub fn handle_range(&mut self, now: Duration, reading: RangeReading) -> Result<Tick, Refused> {
        self.close_sensor_windows(now);
        let Some(bins) = self.sensor.as_mut() else { return Err(Refused::Late) };
        let taken = bins.offer(now.as_secs_f64(), reading);
        self.settle(now);
        taken
    }

    /// What the sensor's readings came to; `None` without a sensor clock.
    pub fn sensor_stats(&self) -> Option<&SensorStats> {
        self.sensor.as_ref().map(|b| b.stats())
    }

    /// When the next window closes (a timeout: [`Node::poll_timeout`] includes it).
    pub(super) fn sensor_due(&self) -> Option<Duration> {
        let at = self.sensor.as_ref()?.next_close_s();
        Some(Duration::from_secs_f64(at.max(0.0)))
    }

    /// Each window due by `now` becomes a measurement input of its tick.
    pub(super) fn close_sensor_windows(&mut self, now: Duration) {
        let Some(bins) = self.sensor.as_mut() else { return };
        let closed = bins.close_due(now.as_secs_f64());
        for (tick, reading) in closed {
            let input = MeasurementInput {
                tick,
                measurement: reading.map(|r| Measurement::Range { metres: r.range_m }),
                sigma_m: reading.and_then(|r| r.sigma_m),
                injections_expected: 0,
            };
            self.handle_measurement(now, input);
        }
    }
}

#[cfg(test)]
#[path = "sensing_tests.rs"]
mod tests;
