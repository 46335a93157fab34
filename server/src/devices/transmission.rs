//! Pure joint ↔ actuator conversions: geared/belted servo joints, finger tendons, the coupled
//! two-motor wrist, and the shoulder girdle's linear actuators.
//!
//! Servo joints: `ticks = zero + direction · ratio · angle · ticks_per_rad`, where `ratio` is
//! motor turns per joint turn (2:1 belt → 2.0) and `ticks_per_rad` comes from the servo series.
//! Finger tendons are the same law with `ratio = moment_arm / pulley_radius` (the servo pulls
//! `pulley_radius · θ_servo` of wire, which flexes the finger by `length / moment_arm`).
//!
//! Coupled wrist (two SM40BL through universal joints, driven together): linearised
//! differential model, motor horn angles relative to their zeros
//! `θ_a = r · (pitch + roll)`, `θ_b = r · (pitch − roll)`, hence
//! `pitch = (θ_a + θ_b) / 2r`, `roll = (θ_a − θ_b) / 2r`. The universal joints' velocity
//! non-uniformity (a factor of `cos β`, under 3 % over the ±22° range) is neglected.
//!
//! Girdle: an L12-30 pushes a lever of length `lever` at the joint:
//! `stroke = neutral + direction · lever · sin(angle)`, `angle = asin(direction · (stroke −
//! neutral) / lever)`; on a Maestro servo channel `pulse = 1000 µs + 1000 µs · stroke / 30 mm`.

use crate::devices::maestro::QuarterMicros;
use crate::devices::servo::ServoTicks;

/// Errors converting between joint and actuator space.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TransmissionError {
    /// The input was NaN or infinite.
    #[error("non-finite joint value")]
    NonFinite,
    /// The actuator value does not correspond to any joint angle (e.g. stroke beyond lever).
    #[error("actuator value {0} is outside the transmission's range")]
    OutOfRange(f64),
}

/// A joint's allowed range in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower bound, rad.
    pub lower_rad: f64,
    /// Upper bound, rad.
    pub upper_rad: f64,
}

impl JointLimits {
    /// Clamps an angle into the range.
    pub fn clamp(&self, angle_rad: f64) -> f64 {
        angle_rad.clamp(self.lower_rad, self.upper_rad)
    }

    /// Whether the angle is inside the range.
    pub fn contains(&self, angle_rad: f64) -> bool {
        (self.lower_rad..=self.upper_rad).contains(&angle_rad)
    }
}

/// One servo horn's mounting: rotation sense and the tick reading at joint zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoMount {
    /// +1 or −1.
    pub direction: f64,
    /// Ticks at joint angle zero.
    pub zero_ticks: i32,
    /// Encoder ticks per radian of the horn.
    pub ticks_per_rad: f64,
    /// Lowest and highest tick the servo accepts.
    pub tick_range: (i32, i32),
}

impl ServoMount {
    /// Horn angle (rad from zero) → ticks, clamped to the tick range.
    pub fn ticks(&self, horn_rad: f64) -> Result<ServoTicks, TransmissionError> {
        if !horn_rad.is_finite() {
            return Err(TransmissionError::NonFinite);
        }
        let raw = f64::from(self.zero_ticks) + self.direction * horn_rad * self.ticks_per_rad;
        let (low, high) = self.tick_range;
        Ok(ServoTicks::saturating(
            (raw.round() as i64).clamp(i64::from(low), i64::from(high)),
        ))
    }

    /// Ticks → horn angle (rad from zero).
    pub fn horn_rad(&self, ticks: ServoTicks) -> f64 {
        f64::from(ticks.get() - self.zero_ticks) * self.direction / self.ticks_per_rad
    }
}

/// A joint driven by one servo through a fixed ratio (gear, belt, bevel or tendon).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTransmission {
    /// Motor turns per joint turn.
    pub ratio: f64,
    /// Servo mounting.
    pub mount: ServoMount,
    /// Joint range.
    pub limits: JointLimits,
}

impl JointTransmission {
    /// Finger tendon: ratio = moment arm / pulley radius.
    pub fn tendon(
        pulley_radius_mm: f64,
        moment_arm_mm: f64,
        mount: ServoMount,
        limits: JointLimits,
    ) -> Self {
        Self {
            ratio: moment_arm_mm / pulley_radius_mm,
            mount,
            limits,
        }
    }

    /// Joint angle → servo goal (angle clamped to the limits first).
    pub fn to_ticks(&self, angle_rad: f64) -> Result<ServoTicks, TransmissionError> {
        if !angle_rad.is_finite() {
            return Err(TransmissionError::NonFinite);
        }
        self.mount.ticks(self.ratio * self.limits.clamp(angle_rad))
    }

    /// Servo position → joint angle (not clamped: reports what the servo sees).
    pub fn to_angle(&self, ticks: ServoTicks) -> f64 {
        self.mount.horn_rad(ticks) / self.ratio
    }

    /// Servo speed (ticks/s) → joint speed (rad/s).
    pub fn to_angular_speed(&self, ticks_per_s: i32) -> f64 {
        f64::from(ticks_per_s) * self.mount.direction / self.mount.ticks_per_rad / self.ratio
    }

    /// Joint speed (rad/s) → servo speed magnitude (ticks/s), for goal-speed limits.
    pub fn to_tick_speed(&self, speed_rad_s: f64) -> u16 {
        (speed_rad_s.abs() * self.ratio * self.mount.ticks_per_rad)
            .round()
            .clamp(0.0, 32767.0) as u16
    }
}

/// The coupled wrist: two servos, two joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoupledWrist {
    /// Horn radians per joint radian in the differential.
    pub ratio: f64,
    /// Servo A (`θ_a = r · (pitch + roll)`).
    pub a: ServoMount,
    /// Servo B (`θ_b = r · (pitch − roll)`).
    pub b: ServoMount,
    /// Roll range.
    pub roll_limits: JointLimits,
    /// Pitch range.
    pub pitch_limits: JointLimits,
}

impl CoupledWrist {
    /// (roll, pitch) → (ticks A, ticks B), each joint clamped to its limits first.
    pub fn to_ticks(
        &self,
        roll_rad: f64,
        pitch_rad: f64,
    ) -> Result<(ServoTicks, ServoTicks), TransmissionError> {
        if !roll_rad.is_finite() || !pitch_rad.is_finite() {
            return Err(TransmissionError::NonFinite);
        }
        let roll = self.roll_limits.clamp(roll_rad);
        let pitch = self.pitch_limits.clamp(pitch_rad);
        Ok((
            self.a.ticks(self.ratio * (pitch + roll))?,
            self.b.ticks(self.ratio * (pitch - roll))?,
        ))
    }

    /// (ticks A, ticks B) → (roll, pitch).
    pub fn to_angles(&self, a: ServoTicks, b: ServoTicks) -> (f64, f64) {
        let theta_a = self.a.horn_rad(a);
        let theta_b = self.b.horn_rad(b);
        (
            (theta_a - theta_b) / (2.0 * self.ratio),
            (theta_a + theta_b) / (2.0 * self.ratio),
        )
    }
}

/// Actuonix L12-30 full stroke.
pub const L12_STROKE_MM: f64 = 30.0;

/// Shoulder elevation or protraction through a linear actuator on a lever.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GirdleTransmission {
    /// Lever arm from the joint axis to the actuator's attachment, mm.
    pub lever_mm: f64,
    /// Stroke at joint angle zero, mm.
    pub neutral_stroke_mm: f64,
    /// +1 or −1.
    pub direction: f64,
    /// Actuator stroke, mm (30 for the L12-30).
    pub stroke_mm: f64,
    /// Joint range.
    pub limits: JointLimits,
}

impl GirdleTransmission {
    /// Joint angle → stroke (mm), angle clamped to the limits and stroke to the actuator.
    pub fn to_stroke_mm(&self, angle_rad: f64) -> Result<f64, TransmissionError> {
        if !angle_rad.is_finite() {
            return Err(TransmissionError::NonFinite);
        }
        let angle = self.limits.clamp(angle_rad);
        Ok(
            (self.neutral_stroke_mm + self.direction * self.lever_mm * angle.sin())
                .clamp(0.0, self.stroke_mm),
        )
    }

    /// Stroke (mm) → joint angle.
    pub fn to_angle(&self, stroke_mm: f64) -> Result<f64, TransmissionError> {
        let sine = self.direction * (stroke_mm - self.neutral_stroke_mm) / self.lever_mm;
        if !sine.is_finite() || sine.abs() > 1.0 {
            return Err(TransmissionError::OutOfRange(stroke_mm));
        }
        Ok(sine.asin())
    }

    /// Stroke → L12-R pulse on a Maestro servo channel (1.0 ms retracted, 2.0 ms extended).
    pub fn stroke_to_pulse(&self, stroke_mm: f64) -> QuarterMicros {
        let fraction = (stroke_mm / self.stroke_mm).clamp(0.0, 1.0);
        QuarterMicros::from_micros(1000.0 + 1000.0 * fraction)
    }

    /// L12-R pulse → stroke (mm), clamped to the actuator.
    pub fn pulse_to_stroke(&self, pulse: QuarterMicros) -> f64 {
        ((pulse.micros() - 1000.0) / 1000.0).clamp(0.0, 1.0) * self.stroke_mm
    }

    /// Joint angle → Maestro target.
    pub fn to_pulse(&self, angle_rad: f64) -> Result<QuarterMicros, TransmissionError> {
        Ok(self.stroke_to_pulse(self.to_stroke_mm(angle_rad)?))
    }
}

#[cfg(test)]
mod tests;
