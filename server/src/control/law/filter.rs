//! Per-joint safety filter: position, velocity and acceleration limits on every command.
//!
//! The filter is a discrete-time, time-optimal second-order limiter.
//! Each tick it picks the velocity closest to the one that reaches the target fastest
//! while still being able to stop there (and before either position limit)
//! by decelerating at no more than the acceleration limit, then integrates it.
//! The stopping distance is computed for the discrete sequence the filter really executes,
//! with a margin of a·dt²/8, so a consistent state never overshoots the target or a limit.
//!
//! Guarantees for every step with `dt > 0` from a consistent state
//! (one the filter produced itself, or a standstill seeded inside the limits):
//! `|v| ≤ max(v_limit, |v_prev|)`, `|v - v_prev| ≤ a_max·dt`, and the position stays inside
//! `[lower, upper]`.
//! A state seeded outside the limits (the measured pose of a limp joint) is brought back
//! inside at bounded speed and is never pushed further out.

#[cfg(test)]
mod tests;

/// The limits the filter enforces on one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterLimits {
    /// Lower position limit (rad).
    pub lower_rad: f64,
    /// Upper position limit (rad).
    pub upper_rad: f64,
    /// Velocity limit for this step (rad/s), already scaled by derating, parking and soft start.
    pub max_velocity_rad_s: f64,
    /// Acceleration limit (rad/s²). Never scaled, so braking distances stay valid.
    pub max_acceleration_rad_s2: f64,
}

/// The filter's state: the last commanded position and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterState {
    /// Last commanded position (rad).
    pub position_rad: f64,
    /// Last commanded velocity (rad/s).
    pub velocity_rad_s: f64,
}

impl FilterState {
    /// A standstill at `position_rad`.
    pub fn at_rest(position_rad: f64) -> Self {
        Self {
            position_rad,
            velocity_rad_s: 0.0,
        }
    }

    /// One filter step towards `target_rad` (clamped into the limits first).
    ///
    /// `dt_s <= 0` or a non-finite target leaves the state unchanged.
    pub fn step_towards(&mut self, target_rad: f64, limits: &FilterLimits, dt_s: f64) {
        if dt_s.is_nan() || dt_s <= 0.0 || !target_rad.is_finite() {
            return;
        }
        let target_rad = target_rad.clamp(limits.lower_rad, limits.upper_rad);
        let accel = limits.max_acceleration_rad_s2;
        let v_limit = limits.max_velocity_rad_s.max(0.0);
        let error_rad = target_rad - self.position_rad;
        let desired_speed = approach_speed(error_rad.abs(), v_limit, accel, dt_s);
        let mut desired_velocity = desired_speed.copysign(error_rad);
        if error_rad == 0.0 {
            desired_velocity = 0.0;
        }
        // The walls: never faster than what still stops before a limit.
        let up = approach_speed(
            limits.upper_rad - self.position_rad,
            f64::INFINITY,
            accel,
            dt_s,
        );
        let down = approach_speed(
            self.position_rad - limits.lower_rad,
            f64::INFINITY,
            accel,
            dt_s,
        );
        desired_velocity = desired_velocity.clamp(-down, up);
        self.apply(desired_velocity, limits, dt_s);
    }

    /// One filter step that brakes to a standstill at the acceleration limit (a hold).
    pub fn step_brake(&mut self, limits: &FilterLimits, dt_s: f64) {
        if dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        self.apply(0.0, limits, dt_s);
    }

    /// Stops at once where the command is (e-stop hold): the velocity jumps to zero.
    pub fn freeze(&mut self) {
        self.velocity_rad_s = 0.0;
    }

    fn apply(&mut self, desired_velocity: f64, limits: &FilterLimits, dt_s: f64) {
        let dv = limits.max_acceleration_rad_s2 * dt_s;
        let velocity = desired_velocity.clamp(self.velocity_rad_s - dv, self.velocity_rad_s + dv);
        let mut position = self.position_rad + velocity * dt_s;
        // Hard guarantee: never leave the limits, and never move further out when outside.
        let low = limits.lower_rad.min(self.position_rad);
        let high = limits.upper_rad.max(self.position_rad);
        position = position.clamp(low, high);
        self.velocity_rad_s = (position - self.position_rad) / dt_s;
        self.position_rad = position;
    }
}

/// The largest speed from which the filter's own braking sequence stops within `distance_rad`,
/// capped by `v_limit` and by the speed that lands exactly on the target in one tick.
fn approach_speed(distance_rad: f64, v_limit: f64, accel: f64, dt_s: f64) -> f64 {
    if distance_rad.is_nan() || distance_rad <= 0.0 {
        return 0.0;
    }
    let step = accel * dt_s;
    // Braking from k·step covers step·dt·(k(k+1)/2 + f(1-f)/2) ≤ step·dt·(k(k+1)/2 + 1/8),
    // so k = (sqrt(8x) - 1) / 2 with x = distance / (step·dt) never overshoots.
    let x = distance_rad / (step * dt_s);
    let k = ((8.0 * x).sqrt() - 1.0) / 2.0;
    let braking = step * k.max(0.0);
    // Close to the target, land on it in one tick (the next tick can stop from there).
    let landing = (distance_rad / dt_s).min(step);
    braking.max(landing).min(v_limit)
}
