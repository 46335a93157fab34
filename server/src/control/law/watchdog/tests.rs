//! Tests for the staged watchdog.

use super::*;

const CONFIG: WatchdogConfig = WatchdogConfig {
    hold_after_us: 100_000,
    park_after_us: 2_000_000,
};

fn fed_at(sample_us: u64) -> Watchdog {
    let mut watchdog = Watchdog::default();
    assert_eq!(
        watchdog.offer(Some(sample_us), true, sample_us),
        Offer::Accepted
    );
    watchdog
}

fn check(age_us: u64, expected: WatchdogState) {
    let watchdog = fed_at(1_000);
    assert_eq!(
        watchdog.state(&CONFIG, 1_000 + age_us),
        expected,
        "age {age_us}"
    );
}

#[test]
fn fresh_just_before_hold() {
    check(99_999, WatchdogState::Fresh);
}

#[test]
fn stale_at_hold_threshold() {
    check(100_000, WatchdogState::Stale);
}

#[test]
fn stale_just_before_park() {
    check(1_999_999, WatchdogState::Stale);
}

#[test]
fn lost_at_park_threshold() {
    check(2_000_000, WatchdogState::Lost);
}

#[test]
fn no_data_before_first_sample() {
    assert_eq!(Watchdog::default().state(&CONFIG, 5), WatchdogState::NoData);
}

#[test]
fn rejected_sample_does_not_feed_and_counts_once() {
    let mut watchdog = fed_at(0);
    assert_eq!(watchdog.offer(Some(50_000), false, 50_000), Offer::Rejected);
    assert_eq!(
        watchdog.offer(Some(50_000), false, 60_000),
        Offer::NoNewSample
    );
    assert_eq!(watchdog.state(&CONFIG, 100_000), WatchdogState::Stale);
}

#[test]
fn repeated_timestamp_does_not_refresh() {
    let mut watchdog = fed_at(0);
    assert_eq!(watchdog.offer(Some(0), true, 150_000), Offer::NoNewSample);
    assert_eq!(watchdog.state(&CONFIG, 150_000), WatchdogState::Stale);
}

#[test]
fn future_timestamp_counts_as_now() {
    let mut watchdog = Watchdog::default();
    watchdog.offer(Some(10_000_000), true, 1_000);
    assert_eq!(watchdog.last_accepted_us(), Some(1_000));
    assert_eq!(watchdog.state(&CONFIG, 101_000), WatchdogState::Stale);
}

#[test]
fn late_sample_never_rewinds() {
    let mut watchdog = fed_at(500_000);
    watchdog.offer(Some(100_000), true, 510_000);
    assert_eq!(watchdog.last_accepted_us(), Some(500_000));
}
