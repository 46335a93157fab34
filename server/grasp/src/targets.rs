//! Training targets from grasp rectangles (GR-ConvNet's `GraspRectangles.draw`): every pixel of a
//! rectangle's centre third (a third of the opening, the full jaw size) gets quality 1, cos 2θ,
//! sin 2θ of its angle and its opening over the width scale; later rectangles overwrite earlier
//! ones. Rectangles are drawn in order of decreasing |angle|, so where grasps of different
//! directions overlap (square boxes, round objects) the one closest to horizontal wins: one
//! deterministic mode per pixel instead of the average of two, which the cos/sin regression
//! cannot represent.

use crate::geometry::{Grasp, GraspRect};

/// The opening (input pixels) that width 1 stands for at an input size: half the input.
pub fn width_scale(size: usize) -> f32 {
    size as f32 / 2.0
}

/// The four target maps, each `size × size`, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Targets {
    /// Grasp quality (0 or 1).
    pub quality: Vec<f32>,
    /// cos 2θ.
    pub cos: Vec<f32>,
    /// sin 2θ.
    pub sin: Vec<f32>,
    /// Opening / width scale.
    pub width: Vec<f32>,
}

/// Renders the targets of rectangles given in input pixels.
pub fn render(rects: &[GraspRect], size: usize) -> Targets {
    let n_pixels = size * size;
    let mut targets = Targets {
        quality: vec![0.0; n_pixels],
        cos: vec![0.0; n_pixels],
        sin: vec![0.0; n_pixels],
        width: vec![0.0; n_pixels],
    };
    let mut grasps: Vec<Grasp> = rects
        .iter()
        .filter(|rect| rect.is_finite())
        .map(GraspRect::grasp)
        .collect();
    grasps.sort_by(|a, b| b.angle_rad.abs().total_cmp(&a.angle_rad.abs()));
    let scale = width_scale(size);
    for grasp in grasps {
        let compact = Grasp {
            length_px: grasp.length_px / 3.0,
            ..grasp
        }
        .rect();
        let xs = compact.corners.map(|c| c[0]);
        let ys = compact.corners.map(|c| c[1]);
        let min = |v: [f32; 4]| v.iter().cloned().fold(f32::INFINITY, f32::min);
        let max = |v: [f32; 4]| v.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let col0 = min(xs).floor().max(0.0) as usize;
        let row0 = min(ys).floor().max(0.0) as usize;
        let col1 = (max(xs).ceil().max(0.0) as usize).min(size.saturating_sub(1));
        let row1 = (max(ys).ceil().max(0.0) as usize).min(size.saturating_sub(1));
        let (sin2, cos2) = (2.0 * grasp.angle_rad).sin_cos();
        let width = (grasp.length_px / scale).clamp(0.0, 1.0);
        for row in row0..=row1 {
            for col in col0..=col1 {
                if inside(&compact, col as f32, row as f32) {
                    let idx = row * size + col;
                    targets.quality[idx] = 1.0;
                    targets.cos[idx] = cos2;
                    targets.sin[idx] = sin2;
                    targets.width[idx] = width;
                }
            }
        }
    }
    targets
}

fn inside(rect: &GraspRect, x: f32, y: f32) -> bool {
    let mut sign = 0.0f32;
    for idx in 0..4 {
        let a = rect.corners[idx];
        let b = rect.corners[(idx + 1) % 4];
        let cross = (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]);
        if cross != 0.0 {
            if sign != 0.0 && cross.signum() != sign {
                return false;
            }
            sign = cross.signum();
        }
    }
    true
}
