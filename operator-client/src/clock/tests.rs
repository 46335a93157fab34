//! Tests of the RTT and clock-offset estimate.

use super::*;

const T0: u64 = 1_700_000_000_000_000;

/// An echo with the robot clock `offset_us` ahead, one-way delays `up_us`/`down_us`, hold `hold_us`.
fn echo(start: u64, offset_us: i64, up_us: u64, hold_us: u64, down_us: u64) -> EchoTimes {
    let robot_rx = (start + up_us) as i64 + offset_us;
    EchoTimes {
        client_tx_us: start,
        robot_rx_us: robot_rx as u64,
        robot_tx_us: (robot_rx as u64) + hold_us,
        client_rx_us: start + up_us + hold_us + down_us,
    }
}

#[test]
fn symmetric_delay_gives_exact_offset_and_rtt() {
    let times = echo(T0, 25_000, 300, 70_000, 300);
    assert_eq!(times.rtt_us(), 600.0);
    assert_eq!(times.offset_us(), 25_000.0);
}

#[test]
fn negative_offset_is_estimated() {
    assert_eq!(echo(T0, -40_000, 500, 1000, 500).offset_us(), -40_000.0);
}

#[test]
fn estimate_uses_lowest_rtt_sample() {
    let mut estimator = ClockEstimator::new();
    assert!(estimator.estimate().is_none());
    assert!(estimator.add(1, echo(T0, 10_000, 5000, 0, 200)));
    assert!(estimator.add(2, echo(T0 + 100_000, 10_000, 200, 0, 200)));
    let estimate = estimator.estimate().unwrap();
    assert_eq!(estimate.min_rtt_us, 400.0);
    assert_eq!(estimate.offset_us, 10_000.0);
    assert_eq!(estimate.rtt_us, 400.0);
}

#[test]
fn repeated_echo_of_the_same_heartbeat_is_ignored() {
    let mut estimator = ClockEstimator::new();
    assert!(estimator.add(1, echo(T0, 0, 100, 0, 100)));
    assert!(!estimator.add(1, echo(T0, 0, 100, 50_000, 100)));
}

#[test]
fn impossible_timing_is_ignored() {
    let mut estimator = ClockEstimator::new();
    let mut times = echo(T0, 0, 100, 0, 100);
    times.client_rx_us = T0 - 10;
    assert!(!estimator.add(1, times));
    assert!(estimator.estimate().is_none());
}

#[test]
fn window_forgets_old_samples() {
    let mut estimator = ClockEstimator::new();
    estimator.add(0, echo(T0, 5_000, 10, 0, 10));
    for seq in 1..=WINDOW as u64 {
        estimator.add(seq, echo(T0 + seq * 100_000, 9_000, 1000, 0, 1000));
    }
    assert_eq!(estimator.estimate().unwrap().offset_us, 9_000.0);
}

#[test]
fn one_way_latency_removes_the_offset() {
    let mut estimator = ClockEstimator::new();
    estimator.add(1, echo(T0, 50_000, 400, 0, 400));
    // Robot stamps at its clock T0 + 1 s + offset, we receive 700 µs later.
    let robot_stamp = T0 + 1_000_000 + 50_000;
    let latency = estimator.one_way_us(robot_stamp, T0 + 1_000_700).unwrap();
    assert!((latency - 700.0).abs() < 1e-6, "{latency}");
}
