//! The Cornell rectangle metric: a predicted grasp is correct when, for any ground-truth
//! rectangle, the angle difference (modulo π) is at most 30° and the IoU is above 25%.
//! Top-k: a scene counts as correct when any of its first k predictions is.

use crate::geometry::{GraspRect, angle_difference};

/// The metric's thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RectangleMetric {
    /// Largest angle difference that still matches (radians; Cornell: π/6).
    pub max_angle_rad: f32,
    /// IoU that must be exceeded (Cornell: 0.25).
    pub min_iou: f32,
    /// Rasterised IoU (reference-compatible) instead of the exact polygon IoU.
    pub raster_iou: bool,
}

impl Default for RectangleMetric {
    fn default() -> Self {
        RectangleMetric {
            max_angle_rad: std::f32::consts::FRAC_PI_6,
            min_iou: 0.25,
            raster_iou: false,
        }
    }
}

impl RectangleMetric {
    /// Whether `predicted` matches any of `truth`.
    pub fn matches(&self, predicted: &GraspRect, truth: &[GraspRect]) -> bool {
        truth.iter().any(|gt| {
            angle_difference(predicted.angle_rad(), gt.angle_rad()) <= self.max_angle_rad + 1e-6
                && self.iou(predicted, gt) > self.min_iou
        })
    }

    /// Whether any of the first `top_k` predictions matches.
    pub fn scene_correct(
        &self,
        predicted: &[GraspRect],
        truth: &[GraspRect],
        top_k: usize,
    ) -> bool {
        predicted
            .iter()
            .take(top_k.max(1))
            .any(|rect| self.matches(rect, truth))
    }

    fn iou(&self, a: &GraspRect, b: &GraspRect) -> f32 {
        if self.raster_iou {
            a.raster_iou(b)
        } else {
            a.iou(b)
        }
    }
}

/// Correct scenes out of the total.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Report {
    /// Scenes whose prediction matched.
    pub correct: usize,
    /// Scenes evaluated.
    pub total: usize,
}

impl Report {
    /// Adds one scene.
    pub fn add(&mut self, correct: bool) {
        self.correct += usize::from(correct);
        self.total += 1;
    }

    /// Accuracy in percent (0 for no scenes).
    pub fn percent(&self) -> f64 {
        if self.total == 0 {
            0.0
        } else {
            100.0 * self.correct as f64 / self.total as f64
        }
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}/{} = {:.1}%",
            self.correct,
            self.total,
            self.percent()
        )
    }
}
