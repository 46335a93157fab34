//! Two joint trajectories compared (pure): the recorded `robot/joint_state` against the one an
//! emulated robot produced from the recorded operator streams, after aligning time.

use serde::Serialize;

/// Joint positions at one time (s, on a common time base).
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Time, seconds.
    pub t_s: f64,
    /// Positions, rad, in the order of the trajectory's joint names.
    pub positions: Vec<f64>,
}

/// A joint trajectory: joint names and samples in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Joint names.
    pub joints: Vec<String>,
    /// Samples, in time order.
    pub samples: Vec<Sample>,
}

impl Trajectory {
    /// Positions of joint `joint_idx` at `t_s` (linear interpolation; `None` outside the span).
    fn at(&self, joint_idx: usize, t_s: f64, cursor: &mut usize) -> Option<f64> {
        let samples = &self.samples;
        if samples.is_empty() || t_s < samples[0].t_s || t_s > samples[samples.len() - 1].t_s {
            return None;
        }
        while *cursor + 1 < samples.len() && samples[*cursor + 1].t_s < t_s {
            *cursor += 1;
        }
        while *cursor > 0 && samples[*cursor].t_s > t_s {
            *cursor -= 1;
        }
        let a = &samples[*cursor];
        let b = samples.get(*cursor + 1).unwrap_or(a);
        let (pa, pb) = (*a.positions.get(joint_idx)?, *b.positions.get(joint_idx)?);
        let span = b.t_s - a.t_s;
        if span <= 0.0 {
            return Some(pa);
        }
        Some(pa + (pb - pa) * ((t_s - a.t_s) / span).clamp(0.0, 1.0))
    }
}

/// One joint's error.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointError {
    /// Joint name.
    pub joint: String,
    /// Largest absolute error, rad.
    pub max_rad: f64,
    /// Root mean square error, rad.
    pub rms_rad: f64,
    /// Range of the joint's recorded motion in the window (max - min), rad.
    pub recorded_range_rad: f64,
}

/// The comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The time shift applied to the reproduced trajectory that fits best, s (positive: the
    /// reproduction lags the recording).
    pub lag_s: f64,
    /// Compared instants.
    pub compared_samples: usize,
    /// The window compared, seconds on the recording's time base.
    pub window_s: (f64, f64),
    /// Per joint, in the recording's order (joints present in both).
    pub joints: Vec<JointError>,
    /// The largest per-joint max, rad.
    pub max_rad: f64,
    /// RMS over every joint and sample, rad.
    pub rms_rad: f64,
}

/// Joint indices of `names` in `other` (joints present in both).
fn common_joints(recorded: &Trajectory, reproduced: &Trajectory) -> Vec<(usize, usize)> {
    recorded
        .joints
        .iter()
        .enumerate()
        .filter_map(|(idx, name)| {
            reproduced
                .joints
                .iter()
                .position(|other| other == name)
                .map(|other| (idx, other))
        })
        .collect()
}

/// Mean squared error over every common joint at the reproduced samples inside
/// `[from_s, to_s]`, with the reproduction shifted by `lag_s`; and the sample count.
fn mean_squared(
    recorded: &Trajectory,
    reproduced: &Trajectory,
    joints: &[(usize, usize)],
    lag_s: f64,
    window: (f64, f64),
) -> (f64, usize) {
    let (mut sum, mut count, mut cursor) = (0.0, 0usize, 0usize);
    for sample in &reproduced.samples {
        let t_s = sample.t_s - lag_s;
        if t_s < window.0 || t_s > window.1 {
            continue;
        }
        let mut any = false;
        for &(recorded_idx, reproduced_idx) in joints {
            if let (Some(expected), Some(got)) = (
                recorded.at(recorded_idx, t_s, &mut cursor),
                sample.positions.get(reproduced_idx),
            ) {
                sum += (got - expected).powi(2);
                any = true;
            }
        }
        count += usize::from(any);
    }
    let n = (count * joints.len()).max(1);
    (sum / n as f64, count)
}

/// Compares `reproduced` with `recorded` over `window` (recording time), searching the time
/// shift within `±max_lag_s` (steps of `step_s`) that fits best. `None` when nothing overlaps.
pub fn compare(
    recorded: &Trajectory,
    reproduced: &Trajectory,
    window: (f64, f64),
    max_lag_s: f64,
    step_s: f64,
) -> Option<Comparison> {
    let joints = common_joints(recorded, reproduced);
    if joints.is_empty() || step_s.is_nan() || step_s <= 0.0 {
        return None;
    }
    let n_steps = (max_lag_s / step_s).round() as i64;
    let mut best: Option<(f64, f64)> = None;
    for step in -n_steps..=n_steps {
        let lag_s = step as f64 * step_s;
        let (error, count) = mean_squared(recorded, reproduced, &joints, lag_s, window);
        if count > 0 && best.is_none_or(|(_, best_error)| error < best_error) {
            best = Some((lag_s, error));
        }
    }
    let (lag_s, _) = best?;
    let mut errors: Vec<(f64, f64, usize, f64, f64)> =
        vec![(0.0, 0.0, 0, f64::INFINITY, f64::NEG_INFINITY); joints.len()];
    let mut cursor = 0usize;
    let mut compared = 0usize;
    for sample in &reproduced.samples {
        let t_s = sample.t_s - lag_s;
        if t_s < window.0 || t_s > window.1 {
            continue;
        }
        compared += 1;
        for (slot, &(recorded_idx, reproduced_idx)) in joints.iter().enumerate() {
            if let (Some(expected), Some(got)) = (
                recorded.at(recorded_idx, t_s, &mut cursor),
                sample.positions.get(reproduced_idx),
            ) {
                let error = (got - expected).abs();
                let entry = &mut errors[slot];
                entry.0 = entry.0.max(error);
                entry.1 += error * error;
                entry.2 += 1;
                entry.3 = entry.3.min(expected);
                entry.4 = entry.4.max(expected);
            }
        }
    }
    let per_joint: Vec<JointError> = joints
        .iter()
        .zip(&errors)
        .map(|(&(recorded_idx, _), &(max, sum, n, lo, hi))| JointError {
            joint: recorded.joints[recorded_idx].clone(),
            max_rad: max,
            rms_rad: if n > 0 { (sum / n as f64).sqrt() } else { 0.0 },
            recorded_range_rad: if n > 0 { hi - lo } else { 0.0 },
        })
        .collect();
    let total_n: usize = errors.iter().map(|entry| entry.2).sum();
    let total_sum: f64 = errors.iter().map(|entry| entry.1).sum();
    Some(Comparison {
        lag_s,
        compared_samples: compared,
        window_s: window,
        max_rad: per_joint
            .iter()
            .map(|joint| joint.max_rad)
            .fold(0.0, f64::max),
        rms_rad: if total_n > 0 {
            (total_sum / total_n as f64).sqrt()
        } else {
            0.0
        },
        joints: per_joint,
    })
}

#[cfg(test)]
mod tests;
