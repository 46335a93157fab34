//! Tests for the simulated differential-drive base.

use std::f64::consts::PI;
use std::time::Duration;

use super::*;

fn started() -> SimBase {
    let mut base = SimBase::open(SimBaseConfig::default()).unwrap();
    base.start().unwrap();
    base
}

/// Drives `command` for `n_steps` of `dt_ms` and checks the final pose.
fn check(command: BaseVelocity, n_steps: usize, dt_ms: u64, expected: BasePose) {
    let mut base = started();
    let mut odometry = Odometry::default();
    for _ in 0..n_steps {
        odometry = base.step(command, Duration::from_millis(dt_ms)).unwrap();
    }
    let pose = odometry.pose;
    assert!((pose.x_m - expected.x_m).abs() < 1e-9, "{pose:?}");
    assert!((pose.y_m - expected.y_m).abs() < 1e-9, "{pose:?}");
    assert!(
        (pose.theta_rad - expected.theta_rad).abs() < 1e-9,
        "{pose:?}"
    );
}

fn velocity(linear_m_s: f64, angular_rad_s: f64) -> BaseVelocity {
    BaseVelocity {
        linear_m_s,
        angular_rad_s,
    }
}

fn pose(x_m: f64, y_m: f64, theta_rad: f64) -> BasePose {
    BasePose {
        x_m,
        y_m,
        theta_rad,
    }
}

#[test]
fn straight_line() {
    check(velocity(0.5, 0.0), 200, 5, pose(0.5, 0.0, 0.0));
}

#[test]
fn turn_in_place() {
    check(velocity(0.0, PI / 2.0), 100, 10, pose(0.0, 0.0, PI / 2.0));
}

#[test]
fn quarter_circle_left() {
    // Radius 0.5 m at 0.25 m/s, 0.5 rad/s: a quarter turn takes π s.
    let n_steps = (PI / 0.005).round() as usize;
    let dt_s = PI / n_steps as f64;
    let mut base = started();
    let mut odometry = Odometry::default();
    for _ in 0..n_steps {
        odometry = base
            .step(velocity(0.25, 0.5), Duration::from_secs_f64(dt_s))
            .unwrap();
    }
    let p = odometry.pose;
    assert!(
        (p.x_m - 0.5).abs() < 1e-6 && (p.y_m - 0.5).abs() < 1e-6,
        "{p:?}"
    );
    assert!((p.theta_rad - PI / 2.0).abs() < 1e-6, "{p:?}");
}

#[test]
fn full_circle_returns_home() {
    let mut base = started();
    let mut odometry = Odometry::default();
    for _ in 0..1000 {
        odometry = base
            .step(velocity(0.3, 2.0 * PI / 5.0), Duration::from_millis(5))
            .unwrap();
    }
    let p = odometry.pose;
    assert!(p.x_m.abs() < 1e-9 && p.y_m.abs() < 1e-9, "{p:?}");
}

#[test]
fn wheel_saturation_keeps_curvature() {
    let mut base = started();
    let odometry = base
        .step(velocity(1.0, 2.0), Duration::from_millis(5))
        .unwrap();
    // Right wheel 1.0 + 2·0.2 = 1.4 m/s → scaled by 0.8 / 1.4.
    let scale = 0.8 / 1.4;
    assert!((odometry.velocity.linear_m_s - scale).abs() < 1e-12);
    assert!((odometry.velocity.angular_rad_s - 2.0 * scale).abs() < 1e-12);
    let (left, right) = base.wheel_speeds(odometry.velocity);
    assert!(left.abs() <= 0.8 + 1e-12 && right.abs() <= 0.8 + 1e-12);
}

#[test]
fn heading_wraps() {
    check(velocity(0.0, PI), 150, 10, pose(0.0, 0.0, -PI / 2.0));
}

#[test]
fn step_before_start_is_an_error() {
    let mut base = SimBase::open(SimBaseConfig::default()).unwrap();
    assert_eq!(
        base.step(velocity(0.1, 0.0), Duration::from_millis(5)),
        Err(BaseError::NotStarted)
    );
}

#[test]
fn nan_command_stops_and_errors() {
    let mut base = started();
    base.step(velocity(0.4, 0.0), Duration::from_millis(5))
        .unwrap();
    assert_eq!(
        base.step(velocity(f64::NAN, 0.0), Duration::from_millis(5)),
        Err(BaseError::NonFiniteCommand)
    );
    assert_eq!(base.odometry().velocity, BaseVelocity::default());
}

#[test]
fn stop_zeroes_velocity_and_requires_restart() {
    let mut base = started();
    base.step(velocity(0.4, 0.1), Duration::from_millis(5))
        .unwrap();
    base.stop().unwrap();
    assert_eq!(base.odometry().velocity, BaseVelocity::default());
    assert!(
        base.step(velocity(0.4, 0.0), Duration::from_millis(5))
            .is_err()
    );
}

#[test]
fn open_rejects_bad_config() {
    let config = SimBaseConfig {
        track_width_m: 0.0,
        ..SimBaseConfig::default()
    };
    assert_eq!(
        SimBase::open(config).unwrap_err().to_string(),
        "invalid base config: track_width_m = 0"
    );
}
