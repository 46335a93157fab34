//! Base: pedal axes → differential-drive velocity command, with deadband and acceleration limits.
//!
//! Each of the three axes is clamped to [-1, 1], passed through its deadband
//! (`sign(a)·max(0, |a| − d)/(1 − d)`, so the output is continuous and reaches ±1),
//! and contributes `linear_m_s` and `angular_rad_s` per unit deflection.
//! The sums are clamped to the speed limits and then slewed at the acceleration limits.
//! Stopping is not slewed: a stale pedal stream, a released deadman or any non-teleop mode
//! zeroes the command at once (see [`BaseLimiter::stop`]).

#[cfg(test)]
mod tests;

use crate::devices::base::BaseVelocity;

/// Number of pedal axes.
pub const N_PEDAL_AXES: usize = 3;

/// One pedal sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PedalInput {
    /// Axis deflections, nominally in [-1, 1] (clamped).
    pub axes: [f64; N_PEDAL_AXES],
    /// The deadman switch is pressed.
    pub deadman: bool,
}

impl PedalInput {
    /// True when every axis is finite.
    pub fn is_valid(&self) -> bool {
        self.axes.iter().all(|axis| axis.is_finite())
    }
}

/// The mapping of one pedal axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PedalAxisConfig {
    /// Deadband around zero, in [0, 1).
    pub deadband: f64,
    /// Linear velocity at full deflection (m/s); negative reverses.
    pub linear_m_s: f64,
    /// Angular velocity at full deflection (rad/s, positive turns left).
    pub angular_rad_s: f64,
}

/// The pedal mapping and base limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseMapping {
    /// Per-axis mapping.
    pub axes: [PedalAxisConfig; N_PEDAL_AXES],
    /// Linear speed limit (m/s).
    pub max_linear_m_s: f64,
    /// Angular speed limit (rad/s).
    pub max_angular_rad_s: f64,
    /// Linear acceleration limit (m/s²).
    pub max_linear_acc_m_s2: f64,
    /// Angular acceleration limit (rad/s²).
    pub max_angular_acc_rad_s2: f64,
    /// The base moves only while the deadman is pressed.
    pub require_deadman: bool,
}

impl Default for BaseMapping {
    /// Axis 0 drives forward, axis 1 reverses, axis 2 (a rudder) turns.
    fn default() -> Self {
        Self {
            axes: [
                PedalAxisConfig {
                    deadband: 0.05,
                    linear_m_s: 0.5,
                    angular_rad_s: 0.0,
                },
                PedalAxisConfig {
                    deadband: 0.05,
                    linear_m_s: -0.25,
                    angular_rad_s: 0.0,
                },
                PedalAxisConfig {
                    deadband: 0.1,
                    linear_m_s: 0.0,
                    angular_rad_s: 0.8,
                },
            ],
            max_linear_m_s: 0.5,
            max_angular_rad_s: 0.8,
            max_linear_acc_m_s2: 0.5,
            max_angular_acc_rad_s2: 1.5,
            require_deadman: true,
        }
    }
}

/// Applies a deadband to a deflection clamped into [-1, 1].
pub fn apply_deadband(axis: f64, deadband: f64) -> f64 {
    let axis = axis.clamp(-1.0, 1.0);
    let magnitude = (axis.abs() - deadband).max(0.0) / (1.0 - deadband);
    if magnitude > 0.0 {
        magnitude.copysign(axis)
    } else {
        0.0
    }
}

/// The unslewed velocity the pedals ask for, clamped to the speed limits.
pub fn pedal_velocity(pedals: &PedalInput, mapping: &BaseMapping) -> BaseVelocity {
    let (linear, angular) = pedals.axes.iter().zip(mapping.axes.iter()).fold(
        (0.0, 0.0),
        |(linear, angular), (&axis, axis_config)| {
            let deflection = apply_deadband(axis, axis_config.deadband);
            (
                linear + deflection * axis_config.linear_m_s,
                angular + deflection * axis_config.angular_rad_s,
            )
        },
    );
    BaseVelocity {
        linear_m_s: linear.clamp(-mapping.max_linear_m_s, mapping.max_linear_m_s),
        angular_rad_s: angular.clamp(-mapping.max_angular_rad_s, mapping.max_angular_rad_s),
    }
}

/// Slews the base command at the acceleration limits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseLimiter {
    command: BaseVelocity,
}

impl BaseLimiter {
    /// Moves the command towards `desired` by at most the acceleration limits times `dt_s`.
    pub fn step(
        &mut self,
        desired: BaseVelocity,
        mapping: &BaseMapping,
        dt_s: f64,
    ) -> BaseVelocity {
        let dt_s = dt_s.max(0.0);
        let dv = mapping.max_linear_acc_m_s2 * dt_s;
        let dw = mapping.max_angular_acc_rad_s2 * dt_s;
        let current = self.command;
        self.command = BaseVelocity {
            linear_m_s: desired
                .linear_m_s
                .clamp(current.linear_m_s - dv, current.linear_m_s + dv),
            angular_rad_s: desired
                .angular_rad_s
                .clamp(current.angular_rad_s - dw, current.angular_rad_s + dw),
        };
        self.command
    }

    /// Zeroes the command at once (no slew).
    pub fn stop(&mut self) -> BaseVelocity {
        self.command = BaseVelocity::default();
        self.command
    }
}
