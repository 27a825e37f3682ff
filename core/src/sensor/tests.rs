use super::*;

fn clock() -> SensorClock {
    // Tick 1 opens at 10 s; ticks of 0.1 s, open 0.02 s past their end.
    SensorClock::new(10.0, 0.1, 1000.0)
}

fn reading(t_s: f64, range_m: f64) -> RangeReading {
    RangeReading { t_s, range_m, sigma_m: None }
}

#[test]
fn a_reading_goes_into_the_tick_whose_window_holds_its_stamp() {
    let c = clock();
    assert_eq!(c.tick_of(9.99), None);
    assert_eq!(c.tick_of(10.0), Some(1));
    assert_eq!(c.tick_of(10.099), Some(1));
    assert_eq!(c.tick_of(10.1001), Some(2));
    assert!((c.closes_at(1) - 10.12).abs() < 1e-12);
}

#[test]
fn the_newest_reading_of_a_window_is_its_measurement_and_an_empty_window_is_none() {
    let mut bins = RangeBins::new(clock());
    assert_eq!(bins.offer(10.05, reading(10.03, 5.0)), Ok(Tick(1)));
    assert_eq!(bins.offer(10.09, reading(10.08, 6.0)), Ok(Tick(1)));
    // Stamped earlier, arriving later: not the newest.
    assert_eq!(bins.offer(10.10, reading(10.01, 7.0)), Ok(Tick(1)));
    assert_eq!(bins.offer(10.25, reading(10.22, 8.0)), Ok(Tick(3)));
    assert!(bins.close_due(10.119).is_empty(), "tick 1 is open until 10.12");
    let closed = bins.close_due(10.25);
    assert_eq!(closed.len(), 2);
    assert_eq!(closed[0], (Tick(1), Some(reading(10.08, 6.0))));
    assert_eq!(closed[1], (Tick(2), None));
    assert_eq!(bins.stats().empty_ticks, 1);
    assert_eq!(bins.stats().binned, 4);
    assert_eq!(bins.close_due(10.25), vec![], "each window closes once");
    assert_eq!(bins.close_due(10.35), vec![(Tick(3), Some(reading(10.22, 8.0)))]);
}

#[test]
fn late_future_and_nonsense_readings_are_refused_and_counted() {
    let mut bins = RangeBins::new(clock());
    bins.close_due(10.2);
    assert_eq!(bins.offer(10.2, reading(10.05, 5.0)), Err(Refused::Late), "tick 1 has closed");
    assert_eq!(bins.offer(10.2, reading(9.0, 5.0)), Err(Refused::Late), "before tick 1");
    assert_eq!(bins.offer(10.2, reading(10.31, 5.0)), Err(Refused::Future));
    assert_eq!(bins.offer(10.2, reading(10.29, 5.0)), Ok(Tick(3)), "within a tick ahead is a clock's jitter");
    assert_eq!(bins.offer(10.2, reading(10.15, f64::NAN)), Err(Refused::NotFinite));
    assert_eq!(bins.offer(10.2, reading(f64::INFINITY, 5.0)), Err(Refused::NotFinite));
    assert_eq!(bins.offer(10.2, reading(10.15, -1.0)), Err(Refused::Negative));
    assert_eq!(bins.offer(10.2, reading(10.15, 1e6)), Err(Refused::Absurd));
    let no_sigma = RangeReading { sigma_m: Some(0.0), ..reading(10.15, 5.0) };
    assert_eq!(bins.offer(10.2, no_sigma), Err(Refused::BadSigma));
    let stats = bins.stats();
    assert_eq!(stats.refused_total(), 8);
    assert_eq!(stats.refused[&Refused::Late], 2);
    assert_eq!(stats.binned, 1);
}

#[test]
fn a_driver_woken_late_gets_the_newest_windows_not_a_backlog() {
    let mut bins = RangeBins::new(clock());
    let closed = bins.close_due(10.0 + 1000.0);
    assert_eq!(closed.len(), MOST_CLOSED_AT_ONCE as usize);
    assert_eq!(closed.last().map(|c| c.0), Some(Tick(9999)));
    assert!((bins.next_close_s() - clock().closes_at(10_000)).abs() < 1e-9);
}
