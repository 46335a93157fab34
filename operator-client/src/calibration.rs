//! Operator calibration from a neutral pose and a T-pose: arm lengths, shoulder offsets,
//! tracker-to-wrist offsets and neutral orientations (pure math).
//!
//! The two poses, held still for a moment each:
//! - **neutral**: standing upright, facing forward, arms hanging straight down, palms against the thighs;
//! - **T-pose**: arms straight out to the sides at shoulder height, palms down.
//!
//! In the chest tracker's frame (x forward, y left, z up) a straight arm of length `L` from the
//! shoulder `S` puts the wrist centre at `S − L·z` in the neutral pose and at `S ± L·y` in the T-pose,
//! so `S.y` comes from the neutral wrist, `S.z` from the T-pose wrist and `L` twice (down and
//! sideways); the two estimates must agree, which catches a badly held pose.
//! The wrist trackers sit on the back of the wrist: the wrist centre is medial to the tracker in the
//! neutral pose and below it in the T-pose; both directions, expressed in the tracker's own frame,
//! give the tracker-to-wrist direction however the strap is turned, and the configured tracker
//! thickness gives the distance.
//! The tracker-to-wrist rotation makes the wrist frame line up with the chest frame in the neutral pose.

use asha_protocol::Header;
use asha_protocol::codec::Message;
use asha_protocol::geometry::Pose;
use asha_protocol::operator_to_robot::{Calibration, TrackerFrame, TrackerPose};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Fewest samples per pose.
pub const MIN_SAMPLES: usize = 10;
/// Largest distance of any sample from its pose's mean, metres: the operator must hold still.
pub const MAX_SPREAD_M: f64 = 0.03;
/// Largest disagreement between the downward and the sideways arm-length estimate, metres.
pub const MAX_LENGTH_DISAGREEMENT_M: f64 = 0.08;
/// Largest angle between the two tracker-to-wrist direction estimates, radians.
pub const MAX_STRAP_DISAGREEMENT_RAD: f64 = 0.8;

/// One of the two captured poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum CapturePose {
    /// Arms hanging.
    Neutral,
    /// Arms out to the sides.
    TPose,
}

impl std::fmt::Display for CapturePose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            CapturePose::Neutral => "neutral pose",
            CapturePose::TPose => "T-pose",
        })
    }
}

/// Why no calibration could be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// Too few samples with every tracker valid.
    #[error(
        "{pose}: only {got} samples with all trackers tracked, at least {MIN_SAMPLES} are needed"
    )]
    NotEnoughSamples {
        /// The pose.
        pose: CapturePose,
        /// Samples usable.
        got: usize,
    },
    /// The operator moved during the capture.
    #[error(
        "{pose}: the {tracker} tracker moved {spread_m:.3} m during the capture (hold still, at most {MAX_SPREAD_M} m)"
    )]
    Unsteady {
        /// The pose.
        pose: CapturePose,
        /// `chest`, `left wrist` or `right wrist`.
        tracker: &'static str,
        /// Largest distance from the mean.
        spread_m: f64,
    },
    /// The two poses do not fit straight arms.
    #[error(
        "{arm} arm: length {down_m:.3} m from the neutral pose but {side_m:.3} m from the T-pose (arms straight, T-pose at shoulder height?)"
    )]
    LengthMismatch {
        /// `left` or `right`.
        arm: &'static str,
        /// Shoulder height minus neutral wrist height.
        down_m: f64,
        /// Sideways reach in the T-pose.
        side_m: f64,
    },
    /// The wrist tracker turned on the wrist between the poses, or the palms faced the wrong way.
    #[error(
        "{arm} wrist tracker: the poses disagree by {angle_rad:.2} rad about where the wrist is (palms to the thighs, then palms down)"
    )]
    StrapMismatch {
        /// `left` or `right`.
        arm: &'static str,
        /// Angle between the two estimates.
        angle_rad: f64,
    },
    /// The result breaks the protocol's ranges.
    #[error("calibration out of range: {0}")]
    OutOfRange(asha_protocol::ValidationError),
}

/// Averaged poses of one capture.
struct Averaged {
    chest_position: Vector3<f64>,
    chest: UnitQuaternion<f64>,
    /// Wrist tracker positions in the chest frame, `[left, right]`.
    wrist_in_chest: [Vector3<f64>; 2],
    /// Wrist tracker orientations relative to the chest, `[left, right]`.
    wrist_relative: [UnitQuaternion<f64>; 2],
}

fn unit(orientation: [f64; 4]) -> UnitQuaternion<f64> {
    let [x, y, z, w] = orientation;
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

fn to_array(rotation: UnitQuaternion<f64>) -> [f64; 4] {
    let coords = rotation.into_inner().coords;
    [coords.x, coords.y, coords.z, coords.w]
}

fn mean_rotation(rotations: &[UnitQuaternion<f64>]) -> UnitQuaternion<f64> {
    let Some(first) = rotations.first() else {
        return UnitQuaternion::identity();
    };
    let mut sum = Quaternion::new(0.0, 0.0, 0.0, 0.0);
    for rotation in rotations {
        let q = rotation.into_inner();
        // q and −q are the same rotation: align signs before summing.
        sum += if q.dot(&first.into_inner()) < 0.0 {
            -q
        } else {
            q
        };
    }
    UnitQuaternion::from_quaternion(sum)
}

fn average(pose: CapturePose, samples: &[TrackerFrame]) -> Result<Averaged, CalibrationError> {
    let usable: Vec<&TrackerFrame> = samples
        .iter()
        .filter(|frame| frame.chest.valid && frame.left_wrist.valid && frame.right_wrist.valid)
        .collect();
    if usable.len() < MIN_SAMPLES {
        return Err(CalibrationError::NotEnoughSamples {
            pose,
            got: usable.len(),
        });
    }
    let mut means = Vec::new();
    for (tracker, pick) in [
        (
            "chest",
            (|frame: &TrackerFrame| frame.chest) as fn(&TrackerFrame) -> TrackerPose,
        ),
        ("left wrist", |frame| frame.left_wrist),
        ("right wrist", |frame| frame.right_wrist),
    ] {
        let positions: Vec<Vector3<f64>> = usable
            .iter()
            .map(|frame| Vector3::from(pick(frame).position))
            .collect();
        let mean = positions.iter().sum::<Vector3<f64>>() / positions.len() as f64;
        let spread_m = positions
            .iter()
            .map(|position| (position - mean).norm())
            .fold(0.0, f64::max);
        if spread_m > MAX_SPREAD_M {
            return Err(CalibrationError::Unsteady {
                pose,
                tracker,
                spread_m,
            });
        }
        let rotations: Vec<UnitQuaternion<f64>> = usable
            .iter()
            .map(|frame| unit(pick(frame).orientation))
            .collect();
        means.push((mean, mean_rotation(&rotations)));
    }
    let (chest_position, chest) = means[0];
    let in_chest = |index: usize| chest.inverse() * (means[index].0 - chest_position);
    let relative = |index: usize| chest.inverse() * means[index].1;
    Ok(Averaged {
        chest_position,
        chest,
        wrist_in_chest: [in_chest(1), in_chest(2)],
        wrist_relative: [relative(1), relative(2)],
    })
}

/// Computes the calibration from the two captures.
pub fn compute(
    neutral: &[TrackerFrame],
    tpose: &[TrackerFrame],
    tracker_thickness_m: f64,
    header: Header,
    client_id: &str,
) -> Result<Calibration, CalibrationError> {
    let neutral = average(CapturePose::Neutral, neutral)?;
    let tpose = average(CapturePose::TPose, tpose)?;
    let _ = tpose.chest_position;
    let mut arm_length = [0.0; 2];
    let mut shoulder = [[0.0; 3]; 2];
    let mut tracker_to_wrist = [Pose::IDENTITY; 2];
    for (index, (arm, side)) in [("left", 1.0), ("right", -1.0)].into_iter().enumerate() {
        let neutral_relative = neutral.wrist_relative[index];
        let tpose_relative = tpose.wrist_relative[index];
        // The wrist centre's direction from the tracker, in the tracker's frame, from each pose.
        let from_neutral = neutral_relative.inverse() * Vector3::new(0.0, -side, 0.0);
        let from_tpose = tpose_relative.inverse() * Vector3::new(0.0, 0.0, -1.0);
        let angle_rad = from_neutral.angle(&from_tpose);
        if angle_rad > MAX_STRAP_DISAGREEMENT_RAD {
            return Err(CalibrationError::StrapMismatch { arm, angle_rad });
        }
        let direction = (from_neutral + from_tpose)
            .try_normalize(1e-9)
            .unwrap_or(from_neutral);
        let offset = direction * tracker_thickness_m;
        let neutral_wrist = neutral.wrist_in_chest[index] + neutral_relative * offset;
        let tpose_wrist = tpose.wrist_in_chest[index] + tpose_relative * offset;
        let down_m = tpose_wrist.z - neutral_wrist.z;
        let side_m = side * (tpose_wrist.y - neutral_wrist.y);
        if (down_m - side_m).abs() > MAX_LENGTH_DISAGREEMENT_M || down_m <= 0.0 || side_m <= 0.0 {
            return Err(CalibrationError::LengthMismatch {
                arm,
                down_m,
                side_m,
            });
        }
        arm_length[index] = (down_m + side_m) / 2.0;
        shoulder[index] = [
            (neutral_wrist.x + tpose_wrist.x) / 2.0,
            neutral_wrist.y,
            tpose_wrist.z,
        ];
        tracker_to_wrist[index] = Pose {
            position: offset.into(),
            orientation: to_array(neutral_relative.inverse()),
        };
    }
    let calibration = Calibration {
        header,
        client_id: client_id.to_owned(),
        left_arm_length_m: arm_length[0],
        right_arm_length_m: arm_length[1],
        left_shoulder_in_chest: shoulder[0],
        right_shoulder_in_chest: shoulder[1],
        left_tracker_to_wrist: tracker_to_wrist[0],
        right_tracker_to_wrist: tracker_to_wrist[1],
        chest_neutral: to_array(neutral.chest),
        left_wrist_neutral: to_array(neutral.wrist_relative[0]),
        right_wrist_neutral: to_array(neutral.wrist_relative[1]),
    };
    Message::validate(&calibration).map_err(CalibrationError::OutOfRange)?;
    Ok(calibration)
}

#[cfg(test)]
mod tests;
