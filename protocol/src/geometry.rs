//! Wire geometry: positions in metres and orientations as unit quaternions `[x, y, z, w]`.
//!
//! Frames follow REP-103: x forward, y left, z up.

use serde::{Deserialize, Serialize};

use crate::validate::{QUATERNION_NORM_TOLERANCE, ValidationError, check_finite, check_range};

/// Largest accepted coordinate magnitude, in metres: nothing the operator tracks is further away.
pub const MAX_POSITION_M: f64 = 100.0;

/// A pose: position in metres and a unit quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Pose {
    /// Position `[x, y, z]` in metres.
    pub position: [f64; 3],
    /// Orientation as a unit quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

impl Pose {
    /// The identity pose at the origin.
    pub const IDENTITY: Pose = Pose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };

    pub(crate) fn validate(
        &self,
        position_field: &'static str,
        orientation_field: &'static str,
    ) -> Result<(), ValidationError> {
        check_position(position_field, &self.position)?;
        check_quaternion(orientation_field, &self.orientation)
    }
}

pub(crate) fn check_position(
    field: &'static str,
    position: &[f64; 3],
) -> Result<(), ValidationError> {
    for value in position {
        check_range(field, *value, -MAX_POSITION_M, MAX_POSITION_M)?;
    }
    Ok(())
}

pub(crate) fn check_quaternion(
    field: &'static str,
    quaternion: &[f64; 4],
) -> Result<(), ValidationError> {
    for value in quaternion {
        check_finite(field, *value)?;
    }
    let norm = quaternion.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE {
        Ok(())
    } else {
        Err(ValidationError::NonUnitQuaternion { field, norm })
    }
}
