//! Ticks from the shared clock: two sensor-fed nodes against the same pair fed measurements.

use super::super::tests::{exchange, node};
use super::*;
use crate::agent::Event;
use crate::sensor::{RangeReading, Refused, SensorClock};

fn ranges(agent: u32, tick: u32) -> f64 {
    10.0 + f64::from(agent) + 0.25 * f64::from(tick)
}

fn reports(nodes: &mut [Node; 2]) -> Vec<Vec<crate::agent::TickReport>> {
    nodes
        .iter_mut()
        .map(|n| {
            std::iter::from_fn(|| n.poll_event())
                .filter_map(|e| match e {
                    Event::Tick(r) => Some(r),
                    Event::Started { .. } => None,
                })
                .collect()
        })
        .collect()
}

fn started() -> [Node; 2] {
    let mut nodes = [node(0, None), node(1, None)];
    nodes.iter_mut().for_each(|n| {
        n.set_when_behind(WhenBehind::FinishThenNewest);
        n.start(Duration::ZERO);
    });
    exchange(&mut nodes, Duration::ZERO);
    nodes
}

/// Drives a sensor-fed pair on a 1 ms step from 0 to `until_s`; `reading(agent, tick)` says
/// whether the agent's sensor measures in that tick (at its middle, arriving 1 ms later).
fn drive(nodes: &mut [Node; 2], until_s: f64, reading: impl Fn(u32, u32) -> bool) {
    let clock = SensorClock::new(1.0, 0.1, 1000.0);
    nodes.iter_mut().for_each(|n| n.set_sensor_clock(clock));
    let mut sent = std::collections::BTreeSet::new();
    for ms in 0..=(until_s * 1000.0) as u64 {
        let now = Duration::from_millis(ms);
        let now_s = now.as_secs_f64();
        for (i, n) in nodes.iter_mut().enumerate() {
            let i = i as u32;
            let Some(k) = clock.tick_of(now_s - 0.051) else { continue };
            if reading(i, k) && sent.insert((i, k)) {
                let t_s = clock.start_s + (f64::from(k) - 0.5) * clock.dt_s;
                assert_eq!(
                    n.handle_range(now, RangeReading { t_s, range_m: ranges(i, k), sigma_m: None }),
                    Ok(Tick(k))
                );
            }
            if n.poll_timeout().is_some_and(|t| t <= now) {
                n.handle_timeout(now);
            }
        }
        exchange(nodes, now);
    }
}

#[test]
fn a_sensor_fed_pair_ticks_on_the_clock_and_computes_what_a_measurement_fed_pair_does() {
    let mut sensed = started();
    reports(&mut sensed);
    drive(&mut sensed, 1.0, |_, _| true);
    assert!(reports(&mut sensed).iter().all(Vec::is_empty), "no tick before the clock's start");
    drive(&mut sensed, 1.55, |_, _| true);
    let sensed_reports = reports(&mut sensed);
    // Windows 1..=4 have closed by 1.42 s; tick 5's closes at 1.52 s.
    assert_eq!(sensed_reports.iter().map(Vec::len).collect::<Vec<_>>(), vec![5, 5]);

    let mut fed = started();
    reports(&mut fed);
    for k in 1..=5 {
        for (i, n) in fed.iter_mut().enumerate() {
            let mut input = MeasurementInput {
                tick: Tick(k),
                measurement: Some(Measurement::Range { metres: ranges(i as u32, k) }),
                sigma_m: None,
                injections_expected: 0,
            };
            input.tick = Tick(k);
            n.handle_measurement(Duration::ZERO, input);
        }
        exchange(&mut fed, Duration::ZERO);
    }
    let fed_reports = reports(&mut fed);
    for i in 0..2 {
        for (s, f) in sensed_reports[i].iter().zip(&fed_reports[i]) {
            assert_eq!(s.tick, f.tick);
            assert_eq!(s.estimate, f.estimate, "agent {i} tick {}", s.tick.0);
            assert_eq!(s.statistic.map(f64::to_bits), f.statistic.map(f64::to_bits));
        }
    }
    assert_eq!(sensed[0].sensor_stats().map(|s| (s.binned, s.empty_ticks)), Some((5, 0)));
}

#[test]
fn an_empty_window_is_a_tick_without_a_measurement_and_a_late_reading_is_counted() {
    let mut nodes = started();
    drive(&mut nodes, 1.65, |agent, tick| !(agent == 0 && tick == 3));
    let got = reports(&mut nodes);
    assert_eq!(got[0].len(), 6, "the empty window is a tick too");
    assert_eq!(got[0][2].statistic, None, "tick 3: no own range, no statistic");
    assert!(got[0][3].statistic.is_some());
    assert_eq!(nodes[0].stats().measurements_missing, 1);
    assert_eq!(nodes[0].sensor_stats().map(|s| s.empty_ticks), Some(1));
    // Tick 3's reading, arriving after its window closed.
    let now = Duration::from_millis(1650);
    let late = RangeReading { t_s: 1.25, range_m: 11.0, sigma_m: None };
    assert_eq!(nodes[0].handle_range(now, late), Err(Refused::Late));
    let future = RangeReading { t_s: 1.9, range_m: 11.0, sigma_m: None };
    assert_eq!(nodes[0].handle_range(now, future), Err(Refused::Future));
    assert_eq!(nodes[0].sensor_stats().map(|s| s.refused_total()), Some(2));
    assert_eq!(nodes[0].tick(), Tick(7), "refusals leave the agent where it was");
}

/// A dkf pair fed four ticks of ranges, every reading with `sigma_m`.
fn dkf_reports(sigma_m: Option<f64>) -> Vec<crate::agent::TickReport> {
    let mut nodes = [0, 1]
        .map(|i| super::super::tests::node_of(i, crate::algorithm::Algorithm::Dkf, crate::ncv::State::zeros(), None));
    nodes.iter_mut().for_each(|n| n.start(Duration::ZERO));
    exchange(&mut nodes, Duration::ZERO);
    reports(&mut nodes);
    for k in 1..=4 {
        for (i, n) in nodes.iter_mut().enumerate() {
            let input = MeasurementInput {
                tick: Tick(k),
                measurement: Some(Measurement::Range { metres: ranges(i as u32, k) }),
                sigma_m,
                injections_expected: 0,
            };
            n.handle_measurement(Duration::ZERO, input);
        }
        exchange(&mut nodes, Duration::ZERO);
    }
    reports(&mut nodes).remove(0)
}

#[test]
fn a_sensors_sigma_weighs_its_range_in_the_dkf_and_its_absence_is_sigma_r() {
    let config = crate::config::Config::default();
    let (none, as_sigma_r, tight) = (dkf_reports(None), dkf_reports(Some(config.sigma_r)), dkf_reports(Some(0.01)));
    assert_eq!(none.len(), 4);
    let bits = |r: &[crate::agent::TickReport]| -> Vec<Vec<u64>> {
        r.iter()
            .map(|t| t.covariance.as_ref().expect("the dkf's covariance").iter().map(|x| x.to_bits()).collect())
            .collect()
    };
    assert_eq!(bits(&none), bits(&as_sigma_r), "no sigma is the scenario's sigma_r, bit for bit");
    assert_ne!(bits(&none), bits(&tight), "a sensor's sigma is not ignored");
    // A tighter range leaves the agent surer of its position along it.
    let trace = |r: &crate::agent::TickReport| {
        let p = crate::information::unpack(r.covariance.as_ref().expect("covariance"));
        p[(0, 0)] + p[(1, 1)] + p[(2, 2)]
    };
    assert!(trace(&tight[3]) < trace(&none[3]), "{} vs {}", trace(&tight[3]), trace(&none[3]));
}

/// Whether agent 0's range message of tick 4 calls its track stale, after ticks 1-3 in which
/// agent i had a range only where `measured(i, tick)`.
fn stale_at_tick_4(measured: impl Fn(u32, u32) -> bool) -> bool {
    let mut nodes = started();
    let mut stale = None;
    for k in 1..=4 {
        for (i, n) in nodes.iter_mut().enumerate() {
            let metres = ranges(i as u32, k);
            let input = MeasurementInput {
                tick: Tick(k),
                measurement: (k == 4 || measured(i as u32, k)).then_some(Measurement::Range { metres }),
                sigma_m: None,
                injections_expected: 0,
            };
            n.handle_measurement(Duration::ZERO, input);
        }
        loop {
            let mut any = false;
            for from in 0..2 {
                while let Some(m) = nodes[from].poll_transmit() {
                    if let (0, 4, crate::wire::Body::Ranges { stale: s, .. }) = (from, m.tick.0, &m.body) {
                        stale = Some(*s);
                    }
                    nodes[1 - from].handle_neighbour(Duration::ZERO, &m);
                    any = true;
                }
            }
            if !any {
                break;
            }
        }
    }
    stale.expect("agent 0's ranges of tick 4")
}

#[test]
fn ticks_no_range_reached_age_the_track_as_a_gap_does() {
    assert!(!stale_at_tick_4(|_, _| true), "ranges every tick: a live track");
    assert!(!stale_at_tick_4(|i, k| i == 1 || k != 3), "its own range missing, its neighbour's in: live");
    assert!(stale_at_tick_4(|_, k| k != 3), "a tick no range reached: stale, to be re-acquired");
    assert!(stale_at_tick_4(|_, k| k == 1), "two such ticks: stale");
}

#[test]
fn a_reading_handled_after_its_window_should_have_closed_is_late_though_no_timeout_came() {
    let mut nodes = started();
    let clock = SensorClock::new(1.0, 0.1, 1000.0);
    nodes[0].set_sensor_clock(clock);
    // Tick 1's window closed at 1.12 s; the driver never called handle_timeout.
    let reading = RangeReading { t_s: 1.05, range_m: 10.0, sigma_m: None };
    assert_eq!(nodes[0].handle_range(Duration::from_millis(1130), reading), Err(Refused::Late));
    assert_eq!(nodes[0].sensor_stats().map(|s| s.empty_ticks), Some(1), "tick 1 closed empty");
}
