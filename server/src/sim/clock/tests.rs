//! Tests of the `clock` module.

use super::*;

#[test]
fn manual_clock_advances_only_forward() {
    let clock = ManualClock::new();
    clock.sleep_until(Duration::from_millis(5));
    assert_eq!(clock.now(), Duration::from_millis(5));
    clock.sleep_until(Duration::from_millis(2));
    assert_eq!(clock.now(), Duration::from_millis(5));
    clock.advance(Duration::from_millis(1));
    assert_eq!(clock.now(), Duration::from_millis(6));
}

#[test]
fn real_clock_sleeps_at_least_until_deadline() {
    let clock = RealClock::new();
    let deadline = clock.now() + Duration::from_micros(500);
    clock.sleep_until(deadline);
    assert!(clock.now() >= deadline);
}
