//! Face: named face-frame weights → face and lip motor targets.
//!
//! Each face motor is a linear combination of weights plus an offset:
//! `target = offset_rad + Σ gain_rad · weight[weight_idx]`.
//! Weight names (jaw_open, lip_corner_left, blink_left, gaze_yaw, …) are resolved to indices
//! once, when the config is built; each weight is clamped to [-1, 1] first, and the safety
//! filter clamps the target to the motor's range.

#[cfg(test)]
mod tests;

/// One term of a face motor's linear combination.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceTerm {
    /// Index into the config's face weight names (and `StepInputs::face_weights`).
    pub weight_idx: usize,
    /// Radians of motor travel per unit weight.
    pub gain_rad: f64,
}

/// True when every weight is finite.
pub fn face_weights_valid(weights: &[f64]) -> bool {
    weights.iter().all(|weight| weight.is_finite())
}

/// The target of one face motor; a missing weight counts as zero.
pub fn face_target(weights: &[f64], terms: &[FaceTerm], offset_rad: f64) -> f64 {
    terms.iter().fold(offset_rad, |sum, term| {
        let weight = weights.get(term.weight_idx).copied().unwrap_or(0.0);
        sum + term.gain_rad * weight.clamp(-1.0, 1.0)
    })
}
