//! Tests for derating: thresholds, hysteresis, overload timers and cooldown.

use super::*;

fn temp(temperature_c: f64) -> HealthSample {
    HealthSample {
        temperature_c: Some(temperature_c),
        ..HealthSample::default()
    }
}

fn load(load: f64) -> HealthSample {
    HealthSample {
        load: Some(load),
        ..HealthSample::default()
    }
}

/// Feeds `(time_us, sample)` pairs and checks the health after each.
fn check(samples: &[(u64, HealthSample)], expected: &[JointHealth]) {
    let config = DerateConfig::default();
    let mut tracker = HealthTracker::default();
    let got: Vec<_> = samples
        .iter()
        .map(|(now_us, sample)| {
            tracker.update(sample, &config, *now_us);
            tracker.health()
        })
        .collect();
    assert_eq!(got, expected);
}

use HealthCause::*;
use JointHealth::*;

#[test]
fn temperature_warns_then_disables() {
    check(
        &[
            (0, temp(40.0)),
            (1, temp(60.0)),
            (2, temp(69.9)),
            (3, temp(70.0)),
        ],
        &[
            Normal,
            Reduced(Temperature),
            Reduced(Temperature),
            Disabled(Temperature),
        ],
    );
}

#[test]
fn temperature_recovers_with_hysteresis() {
    check(
        &[
            (0, temp(71.0)),
            (1, temp(66.0)),
            (2, temp(64.9)),
            (3, temp(56.0)),
            (4, temp(54.9)),
        ],
        &[
            Disabled(Temperature),
            Disabled(Temperature),
            Reduced(Temperature),
            Reduced(Temperature),
            Normal,
        ],
    );
}

#[test]
fn missing_temperature_keeps_the_level() {
    check(
        &[(0, temp(72.0)), (1, HealthSample::default())],
        &[Disabled(Temperature), Disabled(Temperature)],
    );
}

#[test]
fn load_spike_does_not_derate() {
    check(
        &[(0, load(0.99)), (100_000, load(0.99)), (150_000, load(0.1))],
        &[Normal, Normal, Normal],
    );
}

#[test]
fn sustained_load_derates_then_trips() {
    check(
        &[
            (0, load(-0.8)),
            (200_000, load(0.8)),
            (300_000, load(0.97)),
            (1_299_999, load(0.97)),
            (1_300_000, load(0.97)),
        ],
        &[
            Normal,
            Reduced(Overload),
            Reduced(Overload),
            Reduced(Overload),
            Disabled(Overload),
        ],
    );
}

#[test]
fn overload_trip_holds_for_cooldown() {
    check(
        &[
            (0, load(1.0)),
            (1_000_000, load(1.0)),
            (2_000_000, load(0.0)),
            (5_999_999, load(0.0)),
            (6_000_000, load(0.0)),
        ],
        &[
            Normal,
            Disabled(Overload),
            Disabled(Overload),
            Disabled(Overload),
            Normal,
        ],
    );
}

#[test]
fn load_warning_clears_below_hysteresis_band() {
    check(
        &[
            (0, load(0.75)),
            (200_000, load(0.75)),
            (300_000, load(0.65)),
            (400_000, load(0.59)),
        ],
        &[Normal, Reduced(Overload), Reduced(Overload), Normal],
    );
}

#[test]
fn driver_fault_disables_while_reported() {
    let fault = HealthSample {
        driver_fault: true,
        ..HealthSample::default()
    };
    check(
        &[(0, fault), (1, HealthSample::default())],
        &[Disabled(DriverFault), Normal],
    );
}

#[test]
fn conditions_report_each_active_level() {
    let config = DerateConfig::default();
    let mut tracker = HealthTracker::default();
    tracker.update(&temp(61.0), &config, 0);
    let conditions = tracker.conditions();
    assert!(conditions.temperature_warning && !conditions.over_temperature);
    assert!(!conditions.load_warning && !conditions.overload && !conditions.driver_fault);
}
