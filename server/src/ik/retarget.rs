//! Retargeting: the operator's wrist pose, relative to the chest tracker, becomes a robot hand
//! target relative to the robot torso.
//!
//! Position: the wrist's offset from the operator's shoulder is rotated into torso axes, scaled
//! by the arm-length ratio and added to the robot's shoulder (plus an offset captured in the
//! neutral pose, so that the neutral wrist maps exactly onto the robot's neutral hand).
//! Orientation: `hand = chest_to_torso · wrist · wrist_to_hand`, with `wrist_to_hand` captured in
//! the neutral pose. Targets outside the workspace (a reach shell around the robot shoulder and
//! an optional box) are moved onto its boundary and flagged.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Errors from retargeting.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RetargetError {
    /// A pose with NaN or infinite values.
    #[error("{0} pose is not finite")]
    NonFinite(&'static str),
    /// A rotation quaternion whose norm is not 1.
    #[error("{what} quaternion is not unit length (norm {norm})")]
    NonUnitQuaternion {
        /// Which input.
        what: &'static str,
        /// Its norm.
        norm: f64,
    },
    /// An invalid calibration value.
    #[error("invalid calibration: {0}")]
    InvalidCalibration(&'static str),
}

/// Where the robot hand may be sent, in the torso frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// Largest distance of the hand target from the robot shoulder (metres).
    pub max_reach_m: f64,
    /// Smallest distance of the hand target from the robot shoulder (metres).
    pub min_reach_m: f64,
    /// Optional axis-aligned box `(min corner, max corner)` in the torso frame.
    pub bounds: Option<(Vector3<f64>, Vector3<f64>)>,
}

/// The calibration applied by a [`Retargeter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The operator's shoulder centre in the chest-tracker frame (metres).
    pub operator_shoulder: Vector3<f64>,
    /// The robot's shoulder centre in the torso frame (metres).
    pub robot_shoulder: Vector3<f64>,
    /// Rotation from chest-tracker axes to torso axes.
    pub chest_to_torso: UnitQuaternion<f64>,
    /// Robot arm length divided by operator arm length.
    pub scale: f64,
    /// Offset added to the mapped position in the torso frame (metres).
    pub position_offset: Vector3<f64>,
    /// Orientation offset applied on the right of the mapped wrist orientation.
    pub wrist_to_hand: UnitQuaternion<f64>,
    /// Workspace clamping.
    pub workspace: Workspace,
}

/// Measurements taken while operator and robot hold the neutral pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeutralPose {
    /// The operator's wrist in the chest-tracker frame.
    pub operator_wrist: Isometry3<f64>,
    /// The operator's shoulder centre in the chest-tracker frame.
    pub operator_shoulder: Vector3<f64>,
    /// The operator's arm length, shoulder to wrist (metres).
    pub operator_arm_length_m: f64,
    /// The robot's hand in the torso frame in its neutral posture (for example its FK).
    pub robot_hand: Isometry3<f64>,
    /// The robot's shoulder centre in the torso frame.
    pub robot_shoulder: Vector3<f64>,
    /// The robot's arm length, shoulder to wrist (metres).
    pub robot_arm_length_m: f64,
    /// Rotation from chest-tracker axes to torso axes.
    pub chest_to_torso: UnitQuaternion<f64>,
    /// Workspace clamping.
    pub workspace: Workspace,
}

/// A retargeted hand target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetargetOutput {
    /// The robot hand target in the torso frame.
    pub target: Isometry3<f64>,
    /// The position was moved onto the workspace boundary.
    pub clamped: bool,
}

fn check_pose(what: &'static str, pose: &Isometry3<f64>) -> Result<(), RetargetError> {
    check_vector(what, &pose.translation.vector)?;
    check_rotation(what, &pose.rotation)
}

fn check_vector(what: &'static str, vector: &Vector3<f64>) -> Result<(), RetargetError> {
    if vector.iter().all(|value| value.is_finite()) {
        Ok(())
    } else {
        Err(RetargetError::NonFinite(what))
    }
}

fn check_rotation(what: &'static str, rotation: &UnitQuaternion<f64>) -> Result<(), RetargetError> {
    let coords = rotation.as_ref().coords;
    if !coords.iter().all(|value| value.is_finite()) {
        return Err(RetargetError::NonFinite(what));
    }
    let norm = coords.norm();
    if (norm - 1.0).abs() > 1e-6 {
        return Err(RetargetError::NonUnitQuaternion { what, norm });
    }
    Ok(())
}

impl Workspace {
    fn validate(&self) -> Result<(), RetargetError> {
        let reach_ok = self.min_reach_m.is_finite()
            && self.max_reach_m.is_finite()
            && self.min_reach_m >= 0.0
            && self.max_reach_m > self.min_reach_m;
        if !reach_ok {
            return Err(RetargetError::InvalidCalibration(
                "workspace needs 0 <= min_reach_m < max_reach_m, both finite",
            ));
        }
        if let Some((low, high)) = &self.bounds {
            let finite = low.iter().chain(high.iter()).all(|value| value.is_finite());
            if !finite || low.iter().zip(high.iter()).any(|(a, b)| a > b) {
                return Err(RetargetError::InvalidCalibration(
                    "workspace box must be finite with min <= max",
                ));
            }
        }
        Ok(())
    }

    /// Moves `position` into the workspace around `shoulder`; returns whether it moved.
    fn clamp(&self, shoulder: &Vector3<f64>, position: &mut Vector3<f64>) -> bool {
        let mut clamped = false;
        let offset = *position - shoulder;
        let distance = offset.norm();
        if distance > self.max_reach_m {
            *position = shoulder + offset * (self.max_reach_m / distance);
            clamped = true;
        } else if distance < self.min_reach_m {
            // Push outwards; a target exactly at the shoulder goes straight down.
            let direction = if distance > 1e-12 {
                offset / distance
            } else {
                -Vector3::z()
            };
            *position = shoulder + direction * self.min_reach_m;
            clamped = true;
        }
        if let Some((low, high)) = &self.bounds {
            for axis in 0..3 {
                let value = position[axis].max(low[axis]).min(high[axis]);
                if value != position[axis] {
                    position[axis] = value;
                    clamped = true;
                }
            }
        }
        clamped
    }
}

impl Calibration {
    /// Captures the scale and the position and orientation offsets from a neutral pose, so that
    /// the neutral operator wrist maps exactly onto the robot's neutral hand.
    pub fn from_neutral(neutral: &NeutralPose) -> Result<Calibration, RetargetError> {
        check_pose("neutral operator wrist", &neutral.operator_wrist)?;
        check_pose("neutral robot hand", &neutral.robot_hand)?;
        check_vector("operator shoulder", &neutral.operator_shoulder)?;
        check_vector("robot shoulder", &neutral.robot_shoulder)?;
        check_rotation("chest to torso", &neutral.chest_to_torso)?;
        let lengths_ok = [neutral.operator_arm_length_m, neutral.robot_arm_length_m]
            .iter()
            .all(|length| length.is_finite() && *length > 0.0);
        if !lengths_ok {
            return Err(RetargetError::InvalidCalibration(
                "arm lengths must be finite and positive",
            ));
        }
        neutral.workspace.validate()?;
        let scale = neutral.robot_arm_length_m / neutral.operator_arm_length_m;
        let mapped = neutral.robot_shoulder
            + neutral.chest_to_torso
                * ((neutral.operator_wrist.translation.vector - neutral.operator_shoulder) * scale);
        let position_offset = neutral.robot_hand.translation.vector - mapped;
        let wrist_to_hand = (neutral.chest_to_torso * neutral.operator_wrist.rotation).inverse()
            * neutral.robot_hand.rotation;
        Ok(Calibration {
            operator_shoulder: neutral.operator_shoulder,
            robot_shoulder: neutral.robot_shoulder,
            chest_to_torso: neutral.chest_to_torso,
            scale,
            position_offset,
            wrist_to_hand,
            workspace: neutral.workspace,
        })
    }

    fn validate(&self) -> Result<(), RetargetError> {
        check_vector("operator shoulder", &self.operator_shoulder)?;
        check_vector("robot shoulder", &self.robot_shoulder)?;
        check_vector("position offset", &self.position_offset)?;
        check_rotation("chest to torso", &self.chest_to_torso)?;
        check_rotation("wrist to hand", &self.wrist_to_hand)?;
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(RetargetError::InvalidCalibration(
                "scale must be finite and positive",
            ));
        }
        self.workspace.validate()
    }
}

/// Maps operator wrist poses to robot hand targets with a fixed calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Retargeter {
    calibration: Calibration,
}

impl Retargeter {
    /// A retargeter for a validated calibration.
    pub fn new(calibration: Calibration) -> Result<Retargeter, RetargetError> {
        calibration.validate()?;
        Ok(Retargeter { calibration })
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// The robot hand target (torso frame) for the operator's wrist pose (chest-tracker frame).
    pub fn retarget(
        &self,
        wrist_in_chest: &Isometry3<f64>,
    ) -> Result<RetargetOutput, RetargetError> {
        check_pose("operator wrist", wrist_in_chest)?;
        let calibration = &self.calibration;
        let mut position = calibration.robot_shoulder
            + calibration.chest_to_torso
                * ((wrist_in_chest.translation.vector - calibration.operator_shoulder)
                    * calibration.scale)
            + calibration.position_offset;
        let clamped = calibration
            .workspace
            .clamp(&calibration.robot_shoulder, &mut position);
        let rotation =
            calibration.chest_to_torso * wrist_in_chest.rotation * calibration.wrist_to_hand;
        Ok(RetargetOutput {
            target: Isometry3::from_parts(Translation3::from(position), rotation),
            clamped,
        })
    }
}

#[cfg(test)]
mod tests;
