//! The synthetic camera: a stereo scene with real motion, rendered as I420, with its depth.
//!
//! A textured wall (value noise, panning 2 px per frame) whose distance grows from 2 m at the
//! bottom of the view to 3.5 m at the top, and a textured box at 1.2 m moving on a Lissajous
//! path (about 6 px per frame at 1280×720), with ±3 luma of sensor noise. The right view of a
//! stereo pair sees the same scene shifted by the disparity of each point (focal length
//! 0.8 × view width in pixels, a 63 mm baseline, as on a ZED mini), so stereo and depth agree.
//! The frame stamp (capture time and counter, [`asha_protocol::stamp`]) goes into the top-left
//! of the left view. Pure: the caller passes the counter and the capture time.

use asha_protocol::media::StereoLayout;

use super::frame::{DepthFrame, I420Frame};

const TILE: usize = 512;
const NOISE: usize = 4096;
/// Stereo baseline, millimetres.
pub const BASELINE_MM: f64 = 63.0;
/// Distance of the box, millimetres.
pub const BOX_MM: u16 = 1200;

/// The scene and its pre-computed textures.
#[derive(Debug, Clone)]
pub struct PatternScene {
    width: usize,
    height: usize,
    layout: StereoLayout,
    tile: Vec<u8>,
    noise: Vec<i8>,
}

/// The box's rectangle in the left view, pixels: `(x0, y0, x1, y1)`.
fn box_rect(counter: u32, view_w: usize, view_h: usize) -> (i64, i64, i64, i64) {
    let t = f64::from(counter) / 30.0;
    let (box_w, box_h) = (view_w as f64 / 5.0, view_h as f64 / 3.75);
    let cx = view_w as f64 / 2.0 + view_w as f64 / 3.0 * (t * 0.45).sin();
    let cy = view_h as f64 / 2.0 + view_h as f64 / 5.0 * (t * 0.7).sin();
    (
        (cx - box_w / 2.0) as i64,
        (cy - box_h / 2.0) as i64,
        (cx + box_w / 2.0) as i64,
        (cy + box_h / 2.0) as i64,
    )
}

/// The wall's distance at row `row` of a view `view_h` tall, millimetres.
fn wall_mm(row: usize, view_h: usize) -> f64 {
    3500.0 - 1500.0 * row as f64 / view_h.max(1) as f64
}

impl PatternScene {
    /// A scene for frames of `width × height` (the whole frame, both views).
    pub fn new(width: usize, height: usize, layout: StereoLayout) -> Self {
        let mut rng = fastrand::Rng::with_seed(0x05a5_4a11);
        // Value noise: two octaves of bilinearly interpolated random lattices, wrapped.
        let mut tile = vec![0u8; TILE * TILE];
        let octaves: [(usize, f64); 2] = [(32, 0.7), (8, 0.3)];
        let lattices: Vec<Vec<f64>> = octaves
            .iter()
            .map(|(cell, _)| {
                let n = TILE / cell;
                (0..n * n).map(|_| rng.f64()).collect()
            })
            .collect();
        for y in 0..TILE {
            for x in 0..TILE {
                let mut value = 0.0;
                for ((cell, weight), lattice) in octaves.iter().zip(&lattices) {
                    let n = TILE / cell;
                    let (gx, gy) = (x / cell, y / cell);
                    let (fx, fy) = (
                        (x % cell) as f64 / *cell as f64,
                        (y % cell) as f64 / *cell as f64,
                    );
                    let at = |ix: usize, iy: usize| lattice[(iy % n) * n + (ix % n)];
                    let top = at(gx, gy) * (1.0 - fx) + at(gx + 1, gy) * fx;
                    let bottom = at(gx, gy + 1) * (1.0 - fx) + at(gx + 1, gy + 1) * fx;
                    value += weight * (top * (1.0 - fy) + bottom * fy);
                }
                tile[y * TILE + x] = (40.0 + 170.0 * value) as u8;
            }
        }
        let noise = (0..NOISE).map(|_| rng.i8(-3..=3)).collect();
        Self {
            width,
            height,
            layout,
            tile,
            noise,
        }
    }

    /// The left view's size, pixels.
    pub fn view(&self) -> (usize, usize) {
        match self.layout {
            StereoLayout::SideBySide => (self.width / 2, self.height),
            StereoLayout::TopBottom => (self.width, self.height / 2),
            _ => (self.width, self.height),
        }
    }

    fn focal_px(&self) -> f64 {
        0.8 * self.view().0 as f64
    }

    /// Disparity of a point at `mm`, pixels.
    fn disparity(&self, mm: f64) -> i64 {
        (self.focal_px() * BASELINE_MM / mm).round() as i64
    }

    /// Renders frame `counter` captured at `stamp_us` into `frame` (resized if needed), stamp
    /// included.
    pub fn render(&self, counter: u32, stamp_us: u64, frame: &mut I420Frame) {
        if frame.width != self.width || frame.height != self.height {
            *frame = I420Frame::new(self.width, self.height);
        }
        frame.counter = counter;
        frame.stamp_us = stamp_us;
        let (view_w, view_h) = self.view();
        let views: &[(usize, usize, bool)] = match self.layout {
            StereoLayout::SideBySide => &[(0, 0, false), (view_w, 0, true)],
            StereoLayout::TopBottom => &[(0, 0, false), (0, view_h, true)],
            _ => &[(0, 0, false)],
        };
        let rect = box_rect(counter, view_w, view_h);
        let pan = 2 * counter as usize;
        let box_d = self.disparity(f64::from(BOX_MM));
        for &(x0, y0, right) in views {
            for row in 0..view_h {
                let wall_d = if right {
                    self.disparity(wall_mm(row, view_h))
                } else {
                    0
                };
                let shift = if right { box_d } else { 0 };
                let line = &mut frame.y[(y0 + row) * self.width + x0..][..view_w];
                let tile_row = &self.tile[(row % TILE) * TILE..][..TILE];
                let noise_base = (row * 131 + counter as usize * 977) % NOISE;
                let in_rows = (row as i64) >= rect.1 && (row as i64) < rect.3;
                for (col, pixel) in line.iter_mut().enumerate() {
                    let scene_x = col as i64 + shift;
                    let base = if in_rows && scene_x >= rect.0 && scene_x < rect.2 {
                        // Box: a checkerboard over its own texture, moving with the box.
                        let (bx, by) =
                            ((scene_x - rect.0) as usize, (row as i64 - rect.1) as usize);
                        let check = if ((bx / 24) + (by / 24)) % 2 == 0 {
                            60
                        } else {
                            0
                        };
                        tile_row_at(&self.tile, bx * 3, by * 3) / 2 + check + 50
                    } else {
                        let wall_x = (col as i64 + if right { wall_d } else { 0 }) as usize + pan;
                        u32::from(tile_row[wall_x % TILE])
                    };
                    let noisy = base as i32 + i32::from(self.noise[(noise_base + col) % NOISE]);
                    *pixel = noisy.clamp(16, 235) as u8;
                }
            }
            // Chroma: a bluish wall with a gentle gradient, a reddish box.
            let (chroma_w, frame_cw) = (view_w / 2, self.width / 2);
            for row in 0..view_h / 2 {
                let luma_row = row * 2;
                let shift = if right { box_d } else { 0 };
                let in_rows = (luma_row as i64) >= rect.1 && (luma_row as i64) < rect.3;
                let start = (y0 / 2 + row) * frame_cw + x0 / 2;
                let (u_line, v_line) = (
                    &mut frame.u[start..start + chroma_w],
                    &mut frame.v[start..start + chroma_w],
                );
                for (col, (u, v)) in u_line.iter_mut().zip(v_line.iter_mut()).enumerate() {
                    let scene_x = (col * 2) as i64 + shift;
                    if in_rows && scene_x >= rect.0 && scene_x < rect.2 {
                        *u = 100;
                        *v = 190;
                    } else {
                        *u = 150 - (row * 40 / (view_h / 2).max(1)) as u8;
                        *v = 110 + (col * 20 / chroma_w.max(1)) as u8;
                    }
                }
            }
        }
        frame.embed_stamp(view_w);
    }

    /// The depth of the left view at half its size (each sample the centre of a 2×2 block).
    pub fn depth(&self, counter: u32, stamp_us: u64) -> DepthFrame {
        let (view_w, view_h) = self.view();
        let (width, height) = (view_w / 2, view_h / 2);
        let rect = box_rect(counter, view_w, view_h);
        let mut mm = Vec::with_capacity(width * height);
        for row in 0..height {
            let (y, wall) = ((row * 2) as i64, wall_mm(row * 2, view_h).round() as u16);
            for col in 0..width {
                let x = (col * 2) as i64;
                let inside = y >= rect.1 && y < rect.3 && x >= rect.0 && x < rect.2;
                mm.push(if inside { BOX_MM } else { wall });
            }
        }
        DepthFrame {
            width,
            height,
            mm,
            stamp_us,
        }
    }
}

fn tile_row_at(tile: &[u8], x: usize, y: usize) -> u32 {
    u32::from(tile[(y % TILE) * TILE + x % TILE])
}
