//! Tests for the safety filter: bounds under random targets, convergence, no overshoot.

use proptest::prelude::*;

use super::*;

const DT: f64 = 0.005;
const EPS: f64 = 1e-9;

fn limits(v: f64, a: f64) -> FilterLimits {
    FilterLimits {
        lower_rad: -1.0,
        upper_rad: 1.0,
        max_velocity_rad_s: v,
        max_acceleration_rad_s2: a,
    }
}

/// Steps towards `target` from rest at `start` and returns the trajectory.
fn run(start: f64, target: f64, lim: &FilterLimits, n_steps: usize) -> Vec<FilterState> {
    let mut state = FilterState::at_rest(start);
    (0..n_steps)
        .map(|_| {
            state.step_towards(target, lim, DT);
            state
        })
        .collect()
}

/// Checks position, velocity and acceleration bounds along a trajectory starting at rest.
fn check_bounds(trajectory: &[FilterState], lim: &FilterLimits) {
    let mut previous_velocity = 0.0;
    for state in trajectory {
        assert!(state.position_rad >= lim.lower_rad - EPS, "{state:?}");
        assert!(state.position_rad <= lim.upper_rad + EPS, "{state:?}");
        assert!(
            state.velocity_rad_s.abs() <= lim.max_velocity_rad_s + EPS,
            "{state:?}"
        );
        let dv = (state.velocity_rad_s - previous_velocity).abs();
        assert!(
            dv <= lim.max_acceleration_rad_s2 * DT + EPS,
            "dv {dv} at {state:?}"
        );
        previous_velocity = state.velocity_rad_s;
    }
}

fn check_reaches(start: f64, target: f64, v: f64, a: f64, n_steps: usize, expected_final: f64) {
    let lim = limits(v, a);
    let trajectory = run(start, target, &lim, n_steps);
    check_bounds(&trajectory, &lim);
    let last = trajectory.last().unwrap();
    assert!(
        (last.position_rad - expected_final).abs() < 1e-9,
        "{last:?}"
    );
    assert!(last.velocity_rad_s.abs() < 1e-9, "{last:?}");
}

#[test]
fn reaches_target_and_stops() {
    check_reaches(0.0, 0.5, 2.0, 10.0, 400, 0.5);
}

#[test]
fn reaches_target_downwards() {
    check_reaches(0.3, -0.7, 1.0, 5.0, 800, -0.7);
}

#[test]
fn target_beyond_limit_stops_at_limit() {
    check_reaches(0.0, 5.0, 2.0, 10.0, 400, 1.0);
}

#[test]
fn tiny_step_lands_exactly() {
    check_reaches(0.0, 1e-7, 2.0, 10.0, 3, 1e-7);
}

#[test]
fn slow_acceleration_still_converges() {
    check_reaches(-1.0, 1.0, 0.5, 0.2, 20_000, 1.0);
}

#[test]
fn never_overshoots_the_target() {
    let lim = limits(2.0, 10.0);
    let trajectory = run(-0.8, 0.6, &lim, 500);
    assert!(trajectory.iter().all(|s| s.position_rad <= 0.6 + 1e-12));
}

#[test]
fn travel_time_matches_trapezoid() {
    // 1 rad at v = 1, a = 10: 0.1 s ramp up, 0.9 s cruise, 0.1 s ramp down ≈ 1.1 s.
    let lim = limits(1.0, 10.0);
    let trajectory = run(-0.5, 0.5, &lim, 400);
    let arrive = trajectory
        .iter()
        .position(|s| (s.position_rad - 0.5).abs() < 1e-9)
        .unwrap();
    let seconds = arrive as f64 * DT;
    assert!((1.09..1.15).contains(&seconds), "arrived after {seconds} s");
}

#[test]
fn brake_stops_within_stopping_distance() {
    let lim = limits(2.0, 10.0);
    let mut state = FilterState {
        position_rad: 0.0,
        velocity_rad_s: 2.0,
    };
    for _ in 0..100 {
        state.step_brake(&lim, DT);
    }
    assert_eq!(state.velocity_rad_s, 0.0);
    // v²/2a = 0.2 rad, plus at most one tick of motion.
    assert!(state.position_rad <= 0.2 + 2.0 * DT, "{state:?}");
}

#[test]
fn reduced_velocity_limit_decelerates_at_bounded_rate() {
    let fast = limits(2.0, 10.0);
    let mut state = FilterState::at_rest(-1.0);
    for _ in 0..100 {
        state.step_towards(1.0, &fast, DT);
    }
    assert!((state.velocity_rad_s - 2.0).abs() < 1e-9);
    let slow = limits(0.5, 10.0);
    let before = state.velocity_rad_s;
    state.step_towards(1.0, &slow, DT);
    assert!((before - state.velocity_rad_s - 10.0 * DT).abs() < 1e-9);
}

#[test]
fn seeded_outside_limits_moves_inside_and_never_further_out() {
    let lim = limits(1.0, 10.0);
    let trajectory = run(1.3, 1.0, &lim, 400);
    let mut previous = 1.3;
    for state in &trajectory {
        assert!(state.position_rad <= previous + 1e-12);
        previous = state.position_rad;
    }
    assert!((previous - 1.0).abs() < 1e-9);
    // A target further out is clamped to the limit, so an outside seed still comes in.
    let trajectory = run(1.3, 3.0, &lim, 400);
    assert!((trajectory.last().unwrap().position_rad - 1.0).abs() < 1e-9);
}

#[test]
fn zero_dt_and_nan_target_change_nothing() {
    let lim = limits(1.0, 10.0);
    let mut state = FilterState {
        position_rad: 0.2,
        velocity_rad_s: 0.4,
    };
    let before = state;
    state.step_towards(0.9, &lim, 0.0);
    state.step_towards(f64::NAN, &lim, DT);
    state.step_brake(&lim, -1.0);
    assert_eq!(state, before);
}

proptest! {
    #[test]
    fn random_targets_respect_all_bounds(
        start in -1.0f64..1.0,
        targets in prop::collection::vec((-3.0f64..3.0, 1usize..80), 1..12),
        v in 0.05f64..5.0,
        a in 0.5f64..50.0,
    ) {
        let lim = limits(v, a);
        let mut state = FilterState::at_rest(start);
        let mut trajectory = Vec::new();
        for (target, n) in targets {
            for _ in 0..n {
                state.step_towards(target, &lim, DT);
                trajectory.push(state);
            }
        }
        check_bounds(&trajectory, &lim);
    }

    #[test]
    fn random_velocity_scales_keep_accel_bound(
        scales in prop::collection::vec((0.05f64..1.0, 1usize..60), 1..10),
        target in -1.0f64..1.0,
    ) {
        let mut state = FilterState::at_rest(-target);
        let mut previous_velocity = 0.0;
        for (scale, n) in scales {
            let lim = limits(2.0 * scale, 10.0);
            for _ in 0..n {
                state.step_towards(target, &lim, DT);
                prop_assert!((state.velocity_rad_s - previous_velocity).abs() <= 10.0 * DT + EPS);
                prop_assert!(state.position_rad.abs() <= 1.0 + EPS);
                previous_velocity = state.velocity_rad_s;
            }
        }
    }
}
