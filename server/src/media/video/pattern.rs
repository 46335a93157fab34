//! The synthetic camera: a stereo scene with real motion, rendered as I420, with its depth.
//!
//! A textured wall (value noise, panning 2 px per frame) whose distance grows from 2 m at the
//! bottom of the view to 3.5 m at the top, and a textured box at 1.2 m moving on a Lissajous
//! path (about 6 px per frame at 1280×720), with ±3 luma of sensor noise. The right view of a
//! stereo pair sees the same scene shifted by the disparity of each point (focal length
//! 0.8 × view width in pixels, a 63 mm baseline, as on a ZED mini), so stereo and depth agree.
//! The frame stamp (capture time and counter, [`asha_protocol::stamp`]) goes into the top-left
//! of the left view. The depth stream is a different scene, a table top seen from above with
//! three objects on it (so a grasp detector has something to find; [`PatternScene::depth`]).
//! Pure: the caller passes the counter and the capture time.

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

    /// The pinhole intrinsics of the depth image, `[fx, fy, cx, cy]` in depth pixels (the
    /// stated focal length 0.8 × view width, halved with the image; principal point at the
    /// centre).
    pub fn depth_intrinsics(&self) -> [f64; 4] {
        let (width, height) = self.depth_size();
        let focal = self.focal_px() / 2.0;
        [focal, focal, width as f64 / 2.0, height as f64 / 2.0]
    }

    fn depth_size(&self) -> (usize, usize) {
        let (view_w, view_h) = self.view();
        (view_w / 2, view_h / 2)
    }

    /// The depth image at half the left view's size: the table-top scene ([`TABLE_MM`],
    /// [`TABLE_OBJECTS`], slowly turning), not the stereo pair's wall and box (docs/media.md).
    pub fn depth(&self, counter: u32, stamp_us: u64) -> DepthFrame {
        let (width, height) = self.depth_size();
        let [fx, fy, cx, cy] = self.depth_intrinsics();
        let t = f64::from(counter) / 30.0;
        let objects: Vec<(f64, f64, f64, f64, &TableObject)> = TABLE_OBJECTS
            .iter()
            .map(|object| {
                let angle = object.angle_rad + object.turn_rad_s * t;
                let top_mm = f64::from(TABLE_MM) - object.height_mm;
                (angle.cos(), angle.sin(), top_mm, top_mm / 1000.0, object)
            })
            .collect();
        let mut mm = Vec::with_capacity(width * height);
        for row in 0..height {
            let ray_y = (row as f64 + 0.5 - cy) / fy;
            for col in 0..width {
                let ray_x = (col as f64 + 0.5 - cx) / fx;
                // The nearest object top the pixel's ray meets (sides are not drawn).
                let mut depth = f64::from(TABLE_MM);
                for &(cos, sin, top_mm, top_m, object) in &objects {
                    let (dx, dy) = (ray_x * top_m - object.x_m, ray_y * top_m - object.y_m);
                    let (along, across) = (cos * dx + sin * dy, -sin * dx + cos * dy);
                    if top_mm < depth && object.shape.contains(along, across) {
                        depth = top_mm;
                    }
                }
                mm.push(depth.round() as u16);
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

/// Distance of the depth scene's table from the camera (looking straight down), millimetres.
pub const TABLE_MM: u16 = 650;

/// An object's footprint in its own frame (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Footprint {
    /// A rectangle, `length × width`, along × across.
    Block {
        /// Along its axis.
        length_m: f64,
        /// Across it.
        width_m: f64,
    },
    /// A disc.
    Disc {
        /// Radius.
        radius_m: f64,
    },
}

impl Footprint {
    /// Whether the point `(along, across)` of the object's frame is on it.
    pub fn contains(self, along: f64, across: f64) -> bool {
        match self {
            Footprint::Block { length_m, width_m } => {
                along.abs() <= length_m / 2.0 && across.abs() <= width_m / 2.0
            }
            Footprint::Disc { radius_m } => along * along + across * across <= radius_m * radius_m,
        }
    }
}

/// One object on the depth scene's table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableObject {
    /// Centre on the table, metres in the camera's x (right) and y (down).
    pub x_m: f64,
    /// See `x_m`.
    pub y_m: f64,
    /// Footprint.
    pub shape: Footprint,
    /// Height above the table, millimetres.
    pub height_mm: f64,
    /// Orientation at frame 0.
    pub angle_rad: f64,
    /// Turning rate.
    pub turn_rad_s: f64,
}

/// The objects of the depth scene: a block, a can and a bar, inside the central 300-pixel square
/// that the grasp detector crops.
pub const TABLE_OBJECTS: [TableObject; 3] = [
    TableObject {
        x_m: -0.09,
        y_m: 0.03,
        shape: Footprint::Block {
            length_m: 0.09,
            width_m: 0.045,
        },
        height_mm: 50.0,
        angle_rad: 0.4,
        turn_rad_s: 0.2,
    },
    TableObject {
        x_m: 0.02,
        y_m: -0.06,
        shape: Footprint::Disc { radius_m: 0.03 },
        height_mm: 80.0,
        angle_rad: 0.0,
        turn_rad_s: 0.0,
    },
    TableObject {
        x_m: 0.09,
        y_m: 0.06,
        shape: Footprint::Block {
            length_m: 0.14,
            width_m: 0.03,
        },
        height_mm: 35.0,
        angle_rad: -0.9,
        turn_rad_s: -0.15,
    },
];

fn tile_row_at(tile: &[u8], x: usize, y: usize) -> u32 {
    u32::from(tile[(y % TILE) * TILE + x % TILE])
}
