//! Tests of the rate meter.

use super::*;

#[test]
fn steady_events_give_their_rate() {
    let mut meter = RateMeter::default();
    for tick in 0..=200u64 {
        meter.record(Duration::from_millis(tick * 10));
    }
    assert!((meter.rate_hz(Duration::from_millis(2000)) - 100.0).abs() < 2.0);
    assert_eq!(meter.total(), 201);
}

#[test]
fn silence_reads_as_zero() {
    let mut meter = RateMeter::default();
    meter.record(Duration::ZERO);
    meter.record(Duration::from_millis(500));
    assert!(meter.rate_hz(Duration::from_millis(1000)) > 0.0);
    assert_eq!(meter.rate_hz(Duration::from_millis(3500)), 0.0);
}
