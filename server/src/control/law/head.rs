//! Head: HMD orientation relative to the chest tracker → neck yaw, pitch and roll.
//!
//! The quaternion `(w, x, y, z)` rotates the chest frame into the HMD frame, both in the
//! robot convention (x forward, y left, z up); the operator client converts from OpenXR.
//! It is decomposed as intrinsic Z-Y-X (yaw, then pitch, then roll):
//! positive yaw looks left, positive pitch looks down, positive roll lowers the right ear.
//! Each neck joint takes `gain · angle + offset_rad`; the safety filter then applies the
//! joint's position, velocity and acceleration limits.

#[cfg(test)]
mod tests;

/// A neck axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NeckAxis {
    /// Rotation about z (look left/right).
    Yaw,
    /// Rotation about y (look down/up).
    Pitch,
    /// Rotation about x (tilt).
    Roll,
}

/// One HMD sample: orientation relative to the chest tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HmdInput {
    /// Unit quaternion `[w, x, y, z]`; it is normalized here, so any non-zero scale works.
    pub orientation_wxyz: [f64; 4],
}

impl Default for HmdInput {
    fn default() -> Self {
        Self {
            orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }
}

/// Neck angles in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NeckAngles {
    /// Yaw (rad).
    pub yaw_rad: f64,
    /// Pitch (rad).
    pub pitch_rad: f64,
    /// Roll (rad).
    pub roll_rad: f64,
}

impl NeckAngles {
    /// The angle about `axis`.
    pub fn axis(&self, axis: NeckAxis) -> f64 {
        match axis {
            NeckAxis::Yaw => self.yaw_rad,
            NeckAxis::Pitch => self.pitch_rad,
            NeckAxis::Roll => self.roll_rad,
        }
    }
}

/// Quaternions shorter than this are rejected (not a rotation).
const MIN_QUATERNION_NORM: f64 = 1e-6;

impl HmdInput {
    /// The Z-Y-X angles, or `None` for a non-finite or (near-)zero quaternion.
    pub fn neck_angles(&self) -> Option<NeckAngles> {
        let [w, x, y, z] = self.orientation_wxyz;
        let norm = (w * w + x * x + y * y + z * z).sqrt();
        if !norm.is_finite() || norm < MIN_QUATERNION_NORM {
            return None;
        }
        let (w, x, y, z) = (w / norm, x / norm, y / norm, z / norm);
        let yaw_rad = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        let pitch_rad = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
        let roll_rad = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        Some(NeckAngles {
            yaw_rad,
            pitch_rad,
            roll_rad,
        })
    }
}
