//! Mobile base: the narrow driver trait the control thread uses, and a simulated
//! differential-drive base.
//!
//! The control law computes a limited `(v, ω)` command ([`BaseVelocity`]); a [`BaseDriver`]
//! executes it and reports odometry.
//! [`SimBase`] integrates the pose exactly along the arc driven during each step, after
//! saturating the wheel speeds (keeping the curvature) at `max_wheel_speed_m_s`.

#[cfg(test)]
mod tests;

use std::time::Duration;

/// A base velocity command or measurement.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseVelocity {
    /// Forward velocity (m/s).
    pub linear_m_s: f64,
    /// Yaw rate (rad/s, positive turns left).
    pub angular_rad_s: f64,
}

/// A planar pose in the odometry frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BasePose {
    /// x (m).
    pub x_m: f64,
    /// y (m).
    pub y_m: f64,
    /// Heading (rad), wrapped to (-π, π].
    pub theta_rad: f64,
}

/// Odometry after one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Odometry {
    /// Integrated pose.
    pub pose: BasePose,
    /// Velocity actually executed during the step.
    pub velocity: BaseVelocity,
}

/// Errors of a base driver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BaseError {
    /// `step` was called before `start` or after `stop`.
    #[error("base driver is not started")]
    NotStarted,
    /// A configuration value is out of range.
    #[error("invalid base config: {field} = {value}")]
    InvalidConfig {
        /// The field name.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The command contained NaN or infinity; the base was stopped.
    #[error("non-finite base command; base stopped")]
    NonFiniteCommand,
}

/// A mobile-base driver: `start`, then one `step` per control tick, then `stop`.
///
/// `stop` always leaves the base stopped, even after an error.
pub trait BaseDriver: Send {
    /// Enables the drive.
    fn start(&mut self) -> Result<(), BaseError>;
    /// Executes `command` for `dt` and returns the odometry.
    fn step(&mut self, command: BaseVelocity, dt: Duration) -> Result<Odometry, BaseError>;
    /// Stops the base (zero velocity) and disables the drive.
    fn stop(&mut self) -> Result<(), BaseError>;
}

/// Geometry and limits of the simulated base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimBaseConfig {
    /// Distance between the wheel contact points (m).
    pub track_width_m: f64,
    /// Maximum wheel surface speed (m/s).
    pub max_wheel_speed_m_s: f64,
}

impl Default for SimBaseConfig {
    fn default() -> Self {
        Self {
            track_width_m: 0.4,
            max_wheel_speed_m_s: 0.8,
        }
    }
}

/// A simulated differential-drive base.
#[derive(Debug, Clone, PartialEq)]
pub struct SimBase {
    config: SimBaseConfig,
    odometry: Odometry,
    started: bool,
}

impl SimBase {
    /// Validates the config and creates a stopped base at the origin.
    pub fn open(config: SimBaseConfig) -> Result<Self, BaseError> {
        for (field, value) in [
            ("track_width_m", config.track_width_m),
            ("max_wheel_speed_m_s", config.max_wheel_speed_m_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(BaseError::InvalidConfig { field, value });
            }
        }
        Ok(Self {
            config,
            odometry: Odometry::default(),
            started: false,
        })
    }

    /// The last odometry.
    pub fn odometry(&self) -> Odometry {
        self.odometry
    }

    /// Wheel speeds `(left, right)` (m/s) for a body velocity, before saturation.
    pub fn wheel_speeds(&self, velocity: BaseVelocity) -> (f64, f64) {
        let half_track = self.config.track_width_m / 2.0;
        (
            velocity.linear_m_s - velocity.angular_rad_s * half_track,
            velocity.linear_m_s + velocity.angular_rad_s * half_track,
        )
    }

    fn saturate(&self, velocity: BaseVelocity) -> BaseVelocity {
        let (left, right) = self.wheel_speeds(velocity);
        let fastest = left.abs().max(right.abs());
        let scale = if fastest > self.config.max_wheel_speed_m_s {
            self.config.max_wheel_speed_m_s / fastest
        } else {
            1.0
        };
        BaseVelocity {
            linear_m_s: velocity.linear_m_s * scale,
            angular_rad_s: velocity.angular_rad_s * scale,
        }
    }
}

/// Wraps an angle to (-π, π].
fn wrap_angle(angle_rad: f64) -> f64 {
    let wrapped = angle_rad.rem_euclid(std::f64::consts::TAU);
    if wrapped > std::f64::consts::PI {
        wrapped - std::f64::consts::TAU
    } else {
        wrapped
    }
}

impl BaseDriver for SimBase {
    fn start(&mut self) -> Result<(), BaseError> {
        self.started = true;
        Ok(())
    }

    fn step(&mut self, command: BaseVelocity, dt: Duration) -> Result<Odometry, BaseError> {
        if !self.started {
            return Err(BaseError::NotStarted);
        }
        if !(command.linear_m_s.is_finite() && command.angular_rad_s.is_finite()) {
            self.odometry.velocity = BaseVelocity::default();
            return Err(BaseError::NonFiniteCommand);
        }
        let velocity = self.saturate(command);
        let dt_s = dt.as_secs_f64();
        let BasePose {
            x_m,
            y_m,
            theta_rad,
        } = self.odometry.pose;
        let dtheta = velocity.angular_rad_s * dt_s;
        let (dx, dy) = if dtheta.abs() < 1e-9 {
            let distance = velocity.linear_m_s * dt_s;
            (distance * theta_rad.cos(), distance * theta_rad.sin())
        } else {
            let radius = velocity.linear_m_s / velocity.angular_rad_s;
            (
                radius * ((theta_rad + dtheta).sin() - theta_rad.sin()),
                -radius * ((theta_rad + dtheta).cos() - theta_rad.cos()),
            )
        };
        self.odometry = Odometry {
            pose: BasePose {
                x_m: x_m + dx,
                y_m: y_m + dy,
                theta_rad: wrap_angle(theta_rad + dtheta),
            },
            velocity,
        };
        Ok(self.odometry)
    }

    fn stop(&mut self) -> Result<(), BaseError> {
        self.odometry.velocity = BaseVelocity::default();
        self.started = false;
        Ok(())
    }
}
