//! The network's input from a depth image, as in the reference pipeline: a square crop (centred
//! on the image or on a given point, clamped to the frame), a bilinear resize to the network size,
//! inpainting of missing depth (an iterative diffusion fill standing in for OpenCV's
//! `INPAINT_NS`), and the normalisation `clip(d − mean(d), −1, 1)` in metres.
//! `CropTransform` maps between image pixels and network-input pixels in both directions.

/// A depth image in metres, row-major; 0 or a non-finite value means missing.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width × height` values.
    pub data: Vec<f32>,
}

impl DepthImage {
    /// The value at (col, row), `None` when missing or outside.
    pub fn get(&self, col: usize, row: usize) -> Option<f32> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let value = self.data[row * self.width + col];
        (value.is_finite() && value > 0.0).then_some(value)
    }

    /// The depth near a pixel: the median of the valid values in a 5×5 neighbourhood.
    pub fn depth_near(&self, x: f32, y: f32) -> Option<f32> {
        let (col, row) = (x.round() as i64, y.round() as i64);
        let mut values = Vec::new();
        for dy in -2..=2 {
            for dx in -2..=2 {
                let (c, r) = (col + dx, row + dy);
                if c >= 0 && r >= 0 {
                    values.extend(self.get(c as usize, r as usize));
                }
            }
        }
        if values.is_empty() {
            return None;
        }
        values.sort_by(f32::total_cmp);
        Some(values[values.len() / 2])
    }
}

/// Image pixels ↔ network-input pixels: input pixel i samples image coordinate
/// `x0 + (i + 0.5)·scale − 0.5` (pixel centres at integer coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CropTransform {
    /// Left edge of the crop (image pixels).
    pub x0: f32,
    /// Top edge of the crop.
    pub y0: f32,
    /// Image pixels per input pixel.
    pub scale: f32,
    /// Input size (square).
    pub size: usize,
}

impl CropTransform {
    /// The square crop of `crop_px` centred at `center` (default: the image centre), clamped to
    /// an image of `width × height`, resized to `size`.
    pub fn new(
        width: usize,
        height: usize,
        crop_px: usize,
        size: usize,
        center: Option<[f32; 2]>,
    ) -> CropTransform {
        let crop = crop_px.min(width).min(height).max(1) as f32;
        let [cx, cy] = center.unwrap_or([width as f32 / 2.0, height as f32 / 2.0]);
        let x0 = (cx - crop / 2.0).round().clamp(0.0, width as f32 - crop);
        let y0 = (cy - crop / 2.0).round().clamp(0.0, height as f32 - crop);
        CropTransform {
            x0,
            y0,
            scale: crop / size as f32,
            size,
        }
    }

    /// Image coordinate → input coordinate.
    pub fn to_input(&self, point: [f32; 2]) -> [f32; 2] {
        [
            (point[0] - self.x0 + 0.5) / self.scale - 0.5,
            (point[1] - self.y0 + 0.5) / self.scale - 0.5,
        ]
    }

    /// Input coordinate → image coordinate.
    pub fn to_image(&self, point: [f32; 2]) -> [f32; 2] {
        [
            self.x0 + (point[0] + 0.5) * self.scale - 0.5,
            self.y0 + (point[1] + 0.5) * self.scale - 0.5,
        ]
    }
}

/// Bilinear resample of the crop; a sample whose neighbours are all missing is missing, otherwise
/// the valid neighbours are weighted.
pub fn resample(image: &DepthImage, transform: &CropTransform) -> Vec<f32> {
    let size = transform.size;
    let mut out = vec![0.0f32; size * size];
    for row in 0..size {
        for col in 0..size {
            let [x, y] = transform.to_image([col as f32, row as f32]);
            let (xf, yf) = (x.floor(), y.floor());
            let (fx, fy) = (x - xf, y - yf);
            let (mut sum, mut weight) = (0.0f32, 0.0f32);
            for (dx, dy, w) in [
                (0, 0, (1.0 - fx) * (1.0 - fy)),
                (1, 0, fx * (1.0 - fy)),
                (0, 1, (1.0 - fx) * fy),
                (1, 1, fx * fy),
            ] {
                let (c, r) = (xf as i64 + dx, yf as i64 + dy);
                if c < 0 || r < 0 || w <= 0.0 {
                    continue;
                }
                if let Some(value) = image.get(c as usize, r as usize) {
                    sum += w * value;
                    weight += w;
                }
            }
            out[row * size + col] = if weight > 1e-6 { sum / weight } else { 0.0 };
        }
    }
    out
}

/// Fills missing values (≤ 0 or non-finite) by diffusion from their valid neighbours: an onion
/// peel pass (each missing pixel next to known ones takes their mean), then smoothing passes on
/// the filled pixels only. An image with no valid value becomes all zeros.
pub fn inpaint(values: &mut [f32], width: usize) {
    let height = values.len() / width.max(1);
    let mut known: Vec<bool> = values.iter().map(|v| v.is_finite() && *v > 0.0).collect();
    let missing: Vec<usize> = (0..values.len()).filter(|&idx| !known[idx]).collect();
    if missing.is_empty() {
        return;
    }
    if missing.len() == values.len() {
        values.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    let neighbours = |idx: usize| {
        let (row, col) = (idx / width, idx % width);
        let mut list = [usize::MAX; 4];
        if col > 0 {
            list[0] = idx - 1;
        }
        if col + 1 < width {
            list[1] = idx + 1;
        }
        if row > 0 {
            list[2] = idx - width;
        }
        if row + 1 < height {
            list[3] = idx + width;
        }
        list
    };
    let mut frontier = missing.clone();
    while !frontier.is_empty() {
        let mut filled = Vec::new();
        let mut next = Vec::new();
        for &idx in &frontier {
            let (mut sum, mut count) = (0.0f32, 0u32);
            for n in neighbours(idx) {
                if n != usize::MAX && known[n] {
                    sum += values[n];
                    count += 1;
                }
            }
            if count > 0 {
                filled.push((idx, sum / count as f32));
            } else {
                next.push(idx);
            }
        }
        if filled.is_empty() {
            break;
        }
        for (idx, value) in filled {
            values[idx] = value;
            known[idx] = true;
        }
        frontier = next;
    }
    for _ in 0..4 {
        for &idx in &missing {
            let (mut sum, mut count) = (0.0f32, 0u32);
            for n in neighbours(idx) {
                if n != usize::MAX {
                    sum += values[n];
                    count += 1;
                }
            }
            if count > 0 {
                values[idx] = sum / count as f32;
            }
        }
    }
}

/// `clip(d − mean(d), −1, 1)`.
pub fn normalise(values: &mut [f32]) {
    let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / values.len().max(1) as f64;
    for value in values.iter_mut() {
        *value = (f64::from(*value) - mean).clamp(-1.0, 1.0) as f32;
    }
}

/// The whole input path: crop, resize, inpaint, normalise.
pub fn network_input(image: &DepthImage, transform: &CropTransform) -> Vec<f32> {
    let mut values = resample(image, transform);
    inpaint(&mut values, transform.size);
    normalise(&mut values);
    values
}
