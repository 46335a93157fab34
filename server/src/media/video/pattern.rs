//! The synthetic camera: a stereo table-top scene with real motion, rendered as I420, and its
//! depth.
//!
//! The camera looks straight down at a textured table [`TABLE_MM`] below it, with
//! [`TABLE_OBJECTS`] on it (two of them turning slowly) and [`SLIDING_BOX`] circling around them
//! (about 5 px per frame at 1280×720), and ±3 luma of sensor noise. Video and depth show the same
//! scene through the same pinhole (focal length 0.8 × view width in pixels, principal point at the
//! centre; the depth image is half the left view's size, its focal length halved with it), so a
//! grasp found in the depth lies on the object in the left view. The right view of a stereo pair
//! is seen from a camera [`BASELINE_MM`] to the right (as on a ZED mini), so every surface shows
//! the disparity of its distance. Object tops only (no sides). The frame stamp (capture time and
//! counter, [`asha_protocol::stamp`]) goes into the top-left of the left view.
//! Pure: the caller passes the counter and the capture time.

use asha_protocol::media::StereoLayout;

use super::frame::{DepthFrame, I420Frame};

const TILE: usize = 512;
const NOISE: usize = 4096;
/// Stereo baseline, millimetres.
pub const BASELINE_MM: f64 = 63.0;
/// Texture pixels per metre of an object's top.
const OBJECT_TEXELS_PER_M: f64 = 2400.0;
/// Side of a checker square on an object's top, metres.
const CHECK_M: f64 = 0.015;

/// The scene and its pre-computed textures.
#[derive(Debug, Clone)]
pub struct PatternScene {
    width: usize,
    height: usize,
    layout: StereoLayout,
    tile: Vec<u8>,
    noise: Vec<i8>,
}

/// One object where it is at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedObject {
    /// Centre on the table, metres in the camera's x (right) and y (down).
    pub x_m: f64,
    /// See `x_m`.
    pub y_m: f64,
    /// Orientation (counter-clockwise on screen, from the camera's x).
    pub angle_rad: f64,
    /// Footprint.
    pub shape: Footprint,
    /// Distance of its top from the camera, millimetres.
    pub top_mm: f64,
    /// Luma added to its texture, and its chroma `(u, v)`.
    pub tint: (u8, u8, u8),
}

impl PlacedObject {
    /// Whether the point `(x_m, y_m)` of the plane of its top is on it, and where in its own frame
    /// (`along`, `across`, metres).
    fn hit(&self, (cos, sin): (f64, f64), x_m: f64, y_m: f64) -> Option<(f64, f64)> {
        let (dx, dy) = (x_m - self.x_m, y_m - self.y_m);
        let (along, across) = (cos * dx + sin * dy, -sin * dx + cos * dy);
        self.shape
            .contains(along, across)
            .then_some((along, across))
    }
}

/// Where the scene's objects are at frame `counter` (30 frames a second), farthest top first, so
/// that painting them in order leaves the nearest top visible.
pub fn objects_at(counter: u32) -> Vec<PlacedObject> {
    const TINTS: [(u8, u8, u8); 3] = [(30, 100, 190), (10, 90, 90), (45, 180, 110)];
    let t = f64::from(counter) / 30.0;
    let mut objects: Vec<PlacedObject> = TABLE_OBJECTS
        .iter()
        .zip(TINTS)
        .map(|(object, tint)| PlacedObject {
            x_m: object.x_m,
            y_m: object.y_m,
            angle_rad: object.angle_rad + object.turn_rad_s * t,
            shape: object.shape,
            top_mm: f64::from(TABLE_MM) - object.height_mm,
            tint,
        })
        .collect();
    let orbit = SLIDING_BOX;
    let phase = orbit.rate_rad_s * t;
    objects.push(PlacedObject {
        x_m: orbit.radius_x_m * phase.cos(),
        y_m: orbit.radius_y_m * phase.sin(),
        angle_rad: phase,
        shape: orbit.shape,
        top_mm: f64::from(TABLE_MM) - orbit.height_mm,
        tint: (20, 60, 150),
    });
    objects.sort_by(|a, b| b.top_mm.total_cmp(&a.top_mm));
    objects
}

/// A pinhole view of the scene: `width × height` pixels, focal length `focal` pixels, principal
/// point at the centre, the camera `offset_m` to the right of the left camera.
#[derive(Debug, Clone, Copy)]
struct View {
    width: usize,
    height: usize,
    focal: f64,
    offset_m: f64,
}

impl View {
    /// The plane point at `depth_m` that pixel `(col, row)` sees, metres in the left camera's x, y.
    fn ray(&self, col: usize, row: usize, depth_m: f64) -> (f64, f64) {
        let (cx, cy) = (self.width as f64 / 2.0, self.height as f64 / 2.0);
        (
            (col as f64 + 0.5 - cx) / self.focal * depth_m + self.offset_m,
            (row as f64 + 0.5 - cy) / self.focal * depth_m,
        )
    }

    /// Disparity of the table in this view relative to the left one, pixels.
    fn table_shift(&self) -> usize {
        (self.focal * self.offset_m / (f64::from(TABLE_MM) / 1000.0)).round() as usize
    }

    /// Calls `paint(col, row, object, along, across)` for every pixel that sees the top of
    /// `object` (only the pixels of its bounding square are tested).
    fn for_each_pixel(&self, object: &PlacedObject, mut paint: impl FnMut(usize, usize, f64, f64)) {
        let depth_m = object.top_mm / 1000.0;
        let turn = (object.angle_rad.cos(), object.angle_rad.sin());
        let (cx, cy) = (self.width as f64 / 2.0, self.height as f64 / 2.0);
        let centre_col = self.focal * (object.x_m - self.offset_m) / depth_m + cx;
        let centre_row = self.focal * object.y_m / depth_m + cy;
        let reach = self.focal * object.shape.bounding_radius_m() / depth_m + 1.0;
        let span = |centre: f64, size: usize| {
            let low = (centre - reach).floor().max(0.0) as usize;
            let high = ((centre + reach).ceil().max(0.0) as usize).min(size);
            low..high
        };
        for row in span(centre_row, self.height) {
            for col in span(centre_col, self.width) {
                let (x_m, y_m) = self.ray(col, row, depth_m);
                if let Some((along, across)) = object.hit(turn, x_m, y_m) {
                    paint(col, row, along, across);
                }
            }
        }
    }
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
        let objects = objects_at(counter);
        let frame_w = self.width;
        for &(x0, y0, right) in views {
            let offset_m = if right { BASELINE_MM / 1000.0 } else { 0.0 };
            let luma_view = View {
                width: view_w,
                height: view_h,
                focal: self.focal_px(),
                offset_m,
            };
            // The table: its texture, shifted by the table's disparity in the right view, with
            // the sensor noise; then the objects' tops with the same noise (every pixel gets the
            // noise of its place once, whoever painted it last).
            let shift = luma_view.table_shift();
            for row in 0..view_h {
                let tile_row = &self.tile[(row % TILE) * TILE..][..TILE];
                let noise_base = noise_start(row, counter);
                let line = &mut frame.y[(y0 + row) * frame_w + x0..][..view_w];
                let mut col = 0;
                while col < view_w {
                    // A run where neither the texture nor the noise wraps.
                    let (tile_at, noise_at) = ((col + shift) % TILE, (noise_base + col) % NOISE);
                    let run = (TILE - tile_at).min(NOISE - noise_at).min(view_w - col);
                    let texture = &tile_row[tile_at..tile_at + run];
                    let noise = &self.noise[noise_at..noise_at + run];
                    for ((pixel, &value), &grain) in
                        line[col..col + run].iter_mut().zip(texture).zip(noise)
                    {
                        *pixel = with_noise(value, grain);
                    }
                    col += run;
                }
            }
            // The objects' tops: a checkerboard over their own texture, moving with them.
            for object in &objects {
                let (lift, _, _) = object.tint;
                luma_view.for_each_pixel(object, |col, row, along, across| {
                    let (tx, ty) = (
                        (along + 1.0) * OBJECT_TEXELS_PER_M,
                        (across + 1.0) * OBJECT_TEXELS_PER_M,
                    );
                    let texel = tile_at(&self.tile, tx as usize, ty as usize) / 2;
                    let check =
                        ((along + 1.0) / CHECK_M) as i64 + ((across + 1.0) / CHECK_M) as i64;
                    let value = texel + if check % 2 == 0 { 50 } else { 0 } + u32::from(lift) + 40;
                    let grain = self.noise[(noise_start(row, counter) + col) % NOISE];
                    frame.y[(y0 + row) * frame_w + x0 + col] =
                        with_noise(value.min(255) as u8, grain);
                });
            }
            // Chroma at half size: a warm table with a gentle gradient, each object its colour.
            let chroma_view = View {
                width: view_w / 2,
                height: view_h / 2,
                focal: self.focal_px() / 2.0,
                offset_m,
            };
            let (chroma_w, chroma_h, frame_cw) = (view_w / 2, view_h / 2, frame_w / 2);
            // U varies along a row only (computed once, copied), V down the rows only.
            let first = y0 / 2 * frame_cw + x0 / 2;
            for (col, u) in frame.u[first..first + chroma_w].iter_mut().enumerate() {
                *u = 110 - (col * 12 / chroma_w.max(1)) as u8;
            }
            for row in 0..chroma_h {
                let start = first + row * frame_cw;
                if row > 0 {
                    frame.u.copy_within(first..first + chroma_w, start);
                }
                frame.v[start..start + chroma_w].fill(150 - (row * 16 / chroma_h.max(1)) as u8);
            }
            for object in &objects {
                let (_, u, v) = object.tint;
                chroma_view.for_each_pixel(object, |col, row, _, _| {
                    let at = (y0 / 2 + row) * frame_cw + x0 / 2 + col;
                    frame.u[at] = u;
                    frame.v[at] = v;
                });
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

    /// The depth image of the left view at half its size: the table and the objects' tops
    /// (registered with the left view: pixel `(c, r)` is the left view's `(2c, 2r)` block).
    pub fn depth(&self, counter: u32, stamp_us: u64) -> DepthFrame {
        let (width, height) = self.depth_size();
        let view = View {
            width,
            height,
            focal: self.focal_px() / 2.0,
            offset_m: 0.0,
        };
        let mut mm = vec![TABLE_MM; width * height];
        for object in objects_at(counter) {
            let top = object.top_mm.round() as u16;
            view.for_each_pixel(&object, |col, row, _, _| mm[row * width + col] = top);
        }
        DepthFrame {
            width,
            height,
            mm,
            stamp_us,
        }
    }
}

/// Distance of the table from the camera (looking straight down), millimetres.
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

    /// The radius of a circle around the centre that holds the whole footprint, metres.
    pub fn bounding_radius_m(self) -> f64 {
        match self {
            Footprint::Block { length_m, width_m } => 0.5 * length_m.hypot(width_m),
            Footprint::Disc { radius_m } => radius_m,
        }
    }
}

/// One object standing on the table.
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

/// The standing objects: a block, a can and a bar, inside the central 300-pixel square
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

/// Where row `row` of frame `counter` starts in the noise table.
fn noise_start(row: usize, counter: u32) -> usize {
    (row * 131 + counter as usize * 977) % NOISE
}

/// A luma value with sensor noise, kept in video range.
fn with_noise(value: u8, grain: i8) -> u8 {
    (i16::from(value) + i16::from(grain)).clamp(16, 235) as u8
}

fn tile_at(tile: &[u8], x: usize, y: usize) -> u32 {
    u32::from(tile[(y % TILE) * TILE + x % TILE])
}

/// An object that circles the others on an ellipse centred under the camera, turning with its
/// path: the scene's fast motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    /// Half-axis along the camera's x, metres.
    pub radius_x_m: f64,
    /// Half-axis along the camera's y, metres.
    pub radius_y_m: f64,
    /// Angular rate along the ellipse.
    pub rate_rad_s: f64,
    /// Footprint.
    pub shape: Footprint,
    /// Height above the table, millimetres.
    pub height_mm: f64,
}

/// The sliding box: 60 × 40 × 40 mm on a 0.25 × 0.16 m ellipse, once every 15.7 s (up to
/// 0.1 m/s, about 5 px per frame at 1280×720).
pub const SLIDING_BOX: Orbit = Orbit {
    radius_x_m: 0.25,
    radius_y_m: 0.16,
    rate_rad_s: 0.4,
    shape: Footprint::Block {
        length_m: 0.06,
        width_m: 0.04,
    },
    height_mm: 40.0,
};
