//! From the network's four maps to ranked grasps, as the reference does it: Gaussian filtering
//! (quality σ 2, width σ 1), the angle ½·atan2(sin 2θ, cos 2θ) (here the cos and sin maps are
//! blurred before the atan2, so the blur does not smear across the ±90° wrap), the opening as
//! width × width scale, and peak picking (local maxima at least `min_distance` apart and above
//! `threshold`, best first; the global maximum when no peak passes, so top-1 always exists).
//! Also the back-projection of a grasp to a 3D point with pinhole intrinsics.

use crate::geometry::Grasp;
use crate::targets::width_scale;

/// Post-processing settings, in network-input pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PostConfig {
    /// σ of the quality blur.
    pub quality_sigma: f32,
    /// σ of the cos/sin blur.
    pub angle_sigma: f32,
    /// σ of the width blur.
    pub width_sigma: f32,
    /// Smallest distance between two peaks.
    pub min_distance: usize,
    /// Smallest quality of a peak.
    pub threshold: f32,
    /// How many grasps to return.
    pub n_grasps: usize,
}

impl PostConfig {
    /// The reference settings scaled to an input size (min distance 20 px at 300 px).
    pub fn for_size(size: usize) -> PostConfig {
        PostConfig {
            quality_sigma: 2.0,
            angle_sigma: 2.0,
            width_sigma: 1.0,
            min_distance: ((20 * size) as f32 / 300.0).round().max(1.0) as usize,
            threshold: 0.2,
            n_grasps: 5,
        }
    }
}

/// The network's output maps for one image, each `size × size`.
#[derive(Clone, Debug, PartialEq)]
pub struct OutputMaps {
    /// Input size.
    pub size: usize,
    /// Quality.
    pub quality: Vec<f32>,
    /// cos 2θ.
    pub cos: Vec<f32>,
    /// sin 2θ.
    pub sin: Vec<f32>,
    /// Width (opening / width scale).
    pub width: Vec<f32>,
}

/// Separable Gaussian blur with reflected borders (radius 4σ, like skimage's truncate 4): each
/// row, then each column, is copied into a reflect-padded line and convolved with the kernel.
pub fn gaussian_blur(values: &[f32], size: usize, sigma: f32) -> Vec<f32> {
    if sigma <= 0.0 || size == 0 || values.len() != size * size {
        return values.to_vec();
    }
    let radius = (4.0 * sigma).ceil() as i64;
    let mut kernel: Vec<f32> = (-radius..=radius)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= total);
    let reflect = |i: i64| -> usize {
        let n = size as i64;
        let mut i = i;
        while i < 0 || i >= n {
            i = if i < 0 { -i - 1 } else { 2 * n - i - 1 };
        }
        i as usize
    };
    // Source index of each padded position.
    let source: Vec<usize> = (-radius..size as i64 + radius).map(reflect).collect();
    let mut line = vec![0.0f32; source.len()];
    let convolve = |line: &[f32], out: &mut dyn FnMut(usize, f32)| {
        for idx in 0..size {
            let window = &line[idx..idx + kernel.len()];
            let sum = kernel
                .iter()
                .zip(window)
                .fold(0.0f32, |sum, (weight, value)| sum + weight * value);
            out(idx, sum);
        }
    };
    let mut horizontal = vec![0.0f32; values.len()];
    for row in 0..size {
        let values_row = &values[row * size..(row + 1) * size];
        line.iter_mut()
            .zip(&source)
            .for_each(|(l, &s)| *l = values_row[s]);
        convolve(&line, &mut |col, sum| horizontal[row * size + col] = sum);
    }
    let mut out = vec![0.0f32; values.len()];
    for col in 0..size {
        line.iter_mut()
            .zip(&source)
            .for_each(|(l, &s)| *l = horizontal[s * size + col]);
        convolve(&line, &mut |row, sum| out[row * size + col] = sum);
    }
    out
}

/// The maximum of each pixel's `(2d+1)²` window (clamped to the image; NaN ignored), as a
/// separable pass over rows, then columns.
fn window_max(values: &[f32], size: usize, d: usize) -> Vec<f32> {
    let line_max = |line: &[f32], out: &mut dyn FnMut(usize, f32)| {
        for idx in 0..size {
            let (lo, hi) = (idx.saturating_sub(d), (idx + d).min(size - 1));
            out(
                idx,
                line[lo..=hi]
                    .iter()
                    .fold(f32::NEG_INFINITY, |m, &v| m.max(v)),
            );
        }
    };
    let mut rows = vec![f32::NEG_INFINITY; values.len()];
    for row in 0..size {
        line_max(&values[row * size..(row + 1) * size], &mut |col, m| {
            rows[row * size + col] = m
        });
    }
    let mut out = vec![f32::NEG_INFINITY; values.len()];
    let mut column = vec![0.0f32; size];
    for col in 0..size {
        column
            .iter_mut()
            .enumerate()
            .for_each(|(row, v)| *v = rows[row * size + col]);
        line_max(&column, &mut |row, m| out[row * size + col] = m);
    }
    out
}

/// Local maxima of `values` (a pixel equal to the maximum of its (2d+1)² window), at least
/// `min_distance` apart, above `threshold`, best first, at most `n_peaks`.
pub fn peaks(
    values: &[f32],
    size: usize,
    min_distance: usize,
    threshold: f32,
    n_peaks: usize,
) -> Vec<usize> {
    if size == 0 || values.len() != size * size {
        return Vec::new();
    }
    let d = min_distance as i64;
    let maxima = window_max(values, size, min_distance);
    let mut candidates: Vec<usize> = (0..values.len())
        .filter(|&idx| {
            let value = values[idx];
            !value.is_nan() && value > threshold && maxima[idx] <= value
        })
        .collect();
    candidates.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
    let mut chosen: Vec<usize> = Vec::new();
    for idx in candidates {
        let (row, col) = ((idx / size) as i64, (idx % size) as i64);
        let far = chosen.iter().all(|&other| {
            let (r, c) = ((other / size) as i64, (other % size) as i64);
            (r - row).abs().max((c - col).abs()) > d
        });
        if far {
            chosen.push(idx);
            if chosen.len() >= n_peaks {
                break;
            }
        }
    }
    if chosen.is_empty()
        && let Some((best, _)) = values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1))
    {
        chosen.push(best);
    }
    chosen
}

/// The blurred maps the grasps are read from (quality, cos, sin and width each filtered).
pub fn blurred(maps: &OutputMaps, config: &PostConfig) -> OutputMaps {
    let size = maps.size;
    OutputMaps {
        size,
        quality: gaussian_blur(&maps.quality, size, config.quality_sigma),
        cos: gaussian_blur(&maps.cos, size, config.angle_sigma),
        sin: gaussian_blur(&maps.sin, size, config.angle_sigma),
        width: gaussian_blur(&maps.width, size, config.width_sigma),
    }
}

/// Ranked grasps in input pixels from the output maps.
pub fn grasps(maps: &OutputMaps, config: &PostConfig) -> Vec<Grasp> {
    grasps_from_blurred(&blurred(maps, config), config)
}

/// Ranked grasps from maps already passed through `blurred`.
pub fn grasps_from_blurred(blurred: &OutputMaps, config: &PostConfig) -> Vec<Grasp> {
    let size = blurred.size;
    let (quality, cos, sin, width) = (&blurred.quality, &blurred.cos, &blurred.sin, &blurred.width);
    let scale = width_scale(size);
    peaks(
        quality,
        size,
        config.min_distance,
        config.threshold,
        config.n_grasps,
    )
    .into_iter()
    .map(|idx| {
        let length_px = (width[idx] * scale).max(1.0);
        Grasp {
            x: (idx % size) as f32,
            y: (idx / size) as f32,
            angle_rad: crate::geometry::wrap_half_turn(0.5 * sin[idx].atan2(cos[idx])),
            length_px,
            width_px: length_px / 2.0,
            quality: quality[idx],
        }
    })
    .collect()
}

/// A grasp in 3D, in the camera frame (x right, y down, z forward; metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp3d {
    /// The grasp centre on the surface.
    pub position_m: [f32; 3],
    /// Unit closing direction.
    pub closing_axis: [f32; 3],
    /// Gripper opening.
    pub opening_m: f32,
}

/// Back-projects an image grasp with its range (metres along the ray) through pinhole intrinsics
/// `fx, fy, cx, cy` (the opening is measured at that range).
pub fn grasp_3d(grasp: &Grasp, range_m: f32, intrinsics: [f32; 4]) -> Grasp3d {
    let [fx, fy, cx, cy] = intrinsics;
    let ray = |u: f32, v: f32| {
        let (x, y) = ((u - cx) / fx, (v - cy) / fy);
        let norm = (x * x + y * y + 1.0).sqrt();
        [x / norm * range_m, y / norm * range_m, range_m / norm]
    };
    let center = ray(grasp.x, grasp.y);
    let (sin, cos) = grasp.angle_rad.sin_cos();
    let half = grasp.length_px / 2.0;
    let a = ray(grasp.x - half * cos, grasp.y + half * sin);
    let b = ray(grasp.x + half * cos, grasp.y - half * sin);
    let axis = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let opening_m = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let closing_axis = if opening_m > 0.0 {
        axis.map(|v| v / opening_m)
    } else {
        [1.0, 0.0, 0.0]
    };
    Grasp3d {
        position_m: center,
        closing_axis,
        opening_m,
    }
}
