//! A synthetic table-top scene and its depth camera: a pinhole camera looking straight down at a
//! slightly tilted table with objects on it, ray-cast by sphere tracing the objects' distance
//! functions (each culled by its bounding sphere), then a Kinect-like noise model: depth-dependent
//! Gaussian noise (σ = 1.2 mm + 1.9 mm·(z − 0.4 m)², Nguyen et al. 2012), 1 mm quantisation, and
//! holes (0 = missing) at steep depth edges and in random blobs.

use super::shape::Shape;

/// Pinhole intrinsics of a depth camera (pixels).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f32,
    /// Focal length along y.
    pub fy: f32,
    /// Principal point x.
    pub cx: f32,
    /// Principal point y.
    pub cy: f32,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
}

impl Intrinsics {
    /// A Kinect-like 640×480 camera (the Cornell frame size).
    pub fn cornell() -> Intrinsics {
        Intrinsics {
            fx: 580.0,
            fy: 580.0,
            cx: 319.5,
            cy: 239.5,
            width: 640,
            height: 480,
        }
    }

    /// Projects a camera-frame point (x right, y down, z forward; metres) to pixels.
    pub fn project(&self, point: [f32; 3]) -> [f32; 2] {
        [
            self.cx + self.fx * point[0] / point[2],
            self.cy + self.fy * point[1] / point[2],
        ]
    }

    /// The unit ray through pixel (u, v).
    pub fn ray(&self, u: f32, v: f32) -> [f32; 3] {
        let x = (u - self.cx) / self.fx;
        let y = (v - self.cy) / self.fy;
        let norm = (x * x + y * y + 1.0).sqrt();
        [x / norm, y / norm, 1.0 / norm]
    }
}

/// An object placed on the table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedObject {
    /// Its shape in the object frame.
    pub shape: Shape,
    /// Camera-frame point of the object frame's origin (on the table).
    pub origin: [f32; 3],
    /// Rotation about the table normal (radians).
    pub yaw_rad: f32,
}

impl PlacedObject {
    /// Camera frame → object frame (x, y on the table, z up). The map is a reflection (the
    /// camera looks down), which preserves distances.
    pub fn to_local(&self, point: [f32; 3]) -> [f32; 3] {
        let (sin, cos) = self.yaw_rad.sin_cos();
        let rel = [
            point[0] - self.origin[0],
            point[1] - self.origin[1],
            point[2] - self.origin[2],
        ];
        [
            cos * rel[0] + sin * rel[1],
            -sin * rel[0] + cos * rel[1],
            -rel[2],
        ]
    }

    /// Object frame → camera frame.
    pub fn to_camera(&self, local: [f32; 3]) -> [f32; 3] {
        let (sin, cos) = self.yaw_rad.sin_cos();
        [
            self.origin[0] + cos * local[0] - sin * local[1],
            self.origin[1] + sin * local[0] + cos * local[1],
            self.origin[2] - local[2],
        ]
    }

    fn bounds(&self) -> ([f32; 3], f32) {
        (
            self.to_camera(self.shape.bounds_center()),
            self.shape.bounds_radius(),
        )
    }
}

/// The table plane: camera-frame z = distance + tilt_x·x + tilt_y·y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    /// Distance from the camera along its axis (metres).
    pub distance: f32,
    /// Slope along x.
    pub tilt_x: f32,
    /// Slope along y.
    pub tilt_y: f32,
}

impl Table {
    /// Table z under a camera-frame (x, y).
    pub fn z_at(&self, x: f32, y: f32) -> f32 {
        self.distance + self.tilt_x * x + self.tilt_y * y
    }
}

/// The depth camera's noise and holes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseModel {
    /// Scale of the depth-dependent Gaussian noise (1 = the Kinect model).
    pub noise_scale: f32,
    /// Quantisation step (metres).
    pub quantum_m: f32,
    /// Depth step between neighbours that counts as an edge (metres).
    pub edge_step_m: f32,
    /// Probability that an edge pixel is missing.
    pub edge_dropout: f32,
    /// Largest number of random hole blobs.
    pub max_blobs: u32,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            noise_scale: 1.0,
            quantum_m: 0.001,
            edge_step_m: 0.008,
            edge_dropout: 0.5,
            max_blobs: 3,
        }
    }
}

/// A scene: camera, table and objects.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The camera.
    pub intrinsics: Intrinsics,
    /// The table.
    pub table: Table,
    /// The objects.
    pub objects: Vec<PlacedObject>,
}

/// A pixel window of the camera image, sampled every `step` pixels from (`x0`, `y0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

const MAX_STEPS: usize = 96;
const HIT_EPS: f32 = 2e-4;

impl Scene {
    /// Range (metres along the ray) of the first surface through pixel (u, v).
    pub fn range_at(&self, u: f32, v: f32) -> f32 {
        let ray = self.intrinsics.ray(u, v);
        let table = &self.table;
        let denom = ray[2] - table.tilt_x * ray[0] - table.tilt_y * ray[1];
        let mut best = if denom > 1e-6 {
            table.distance / denom
        } else {
            f32::INFINITY
        };
        for object in &self.objects {
            let (center, radius) = object.bounds();
            // Ray–sphere interval.
            let b = ray[0] * center[0] + ray[1] * center[1] + ray[2] * center[2];
            let c = center[0] * center[0] + center[1] * center[1] + center[2] * center[2]
                - radius * radius;
            let disc = b * b - c;
            if disc <= 0.0 {
                continue;
            }
            let root = disc.sqrt();
            let (mut t, t_end) = ((b - root).max(0.0), (b + root).min(best));
            for _ in 0..MAX_STEPS {
                if t >= t_end {
                    break;
                }
                let local = object.to_local([ray[0] * t, ray[1] * t, ray[2] * t]);
                let distance = object.shape.distance(local[0], local[1], local[2]);
                if distance < HIT_EPS {
                    best = best.min(t);
                    break;
                }
                t += distance;
            }
        }
        best
    }

    /// Noise-free range image of a window (row-major).
    pub fn render(&self, window: Window) -> Vec<f32> {
        let mut depth = Vec::with_capacity(window.width * window.height);
        for row in 0..window.height {
            for col in 0..window.width {
                depth.push(self.range_at((window.x0 + col) as f32, (window.y0 + row) as f32));
            }
        }
        depth
    }

    /// Height above the table of the highest surface at a camera-frame (x, y) (a vertical probe:
    /// the objects' tops, for the jaw-collision check).
    pub fn height_at(&self, x: f32, y: f32) -> f32 {
        let mut best = 0.0f32;
        for object in &self.objects {
            let local_xy = object.to_local([x, y, object.origin[2]]);
            let (center, radius) = (object.shape.bounds_center(), object.shape.bounds_radius());
            let dx = local_xy[0] - center[0];
            let dy = local_xy[1] - center[1];
            if dx * dx + dy * dy > radius * radius {
                continue;
            }
            // March down from above the object.
            let mut z = object.shape.height() + 0.01;
            for _ in 0..MAX_STEPS {
                if z <= 0.0 {
                    break;
                }
                let distance = object.shape.distance(local_xy[0], local_xy[1], z);
                if distance < HIT_EPS {
                    best = best.max(z);
                    break;
                }
                z -= distance;
            }
        }
        best
    }
}

/// A standard normal sample (Box–Muller).
pub fn gaussian(rng: &mut fastrand::Rng) -> f32 {
    let u1 = rng.f32().max(1e-7);
    let u2 = rng.f32();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// Applies the camera's noise and holes in place to a range image of `width` columns.
pub fn add_noise(depth: &mut [f32], width: usize, noise: &NoiseModel, rng: &mut fastrand::Rng) {
    let height = depth.len() / width.max(1);
    let clean = depth.to_vec();
    for (idx, value) in depth.iter_mut().enumerate() {
        if !value.is_finite() {
            *value = 0.0;
            continue;
        }
        let z = *value;
        let sigma = noise.noise_scale * (0.0012 + 0.0019 * (z - 0.4) * (z - 0.4));
        let noisy = z + sigma * gaussian(rng);
        *value = if noise.quantum_m > 0.0 {
            (noisy / noise.quantum_m).round() * noise.quantum_m
        } else {
            noisy
        };
        let (row, col) = (idx / width, idx % width);
        let mut step = 0.0f32;
        if col + 1 < width {
            step = step.max((clean[idx + 1] - clean[idx]).abs());
        }
        if row + 1 < height {
            step = step.max((clean[idx + width] - clean[idx]).abs());
        }
        if step > noise.edge_step_m && rng.f32() < noise.edge_dropout {
            *value = 0.0;
        }
    }
    let n_blobs = rng.u32(0..=noise.max_blobs);
    for _ in 0..n_blobs {
        let cx = rng.f32() * width as f32;
        let cy = rng.f32() * height as f32;
        let rx = 1.0 + rng.f32() * 6.0;
        let ry = 1.0 + rng.f32() * 6.0;
        let (x0, x1) = (
            (cx - rx).max(0.0) as usize,
            ((cx + rx) as usize).min(width.saturating_sub(1)),
        );
        let (y0, y1) = (
            (cy - ry).max(0.0) as usize,
            ((cy + ry) as usize).min(height.saturating_sub(1)),
        );
        for row in y0..=y1 {
            for col in x0..=x1 {
                let dx = (col as f32 - cx) / rx;
                let dy = (row as f32 - cy) / ry;
                if dx * dx + dy * dy <= 1.0 {
                    depth[row * width + col] = 0.0;
                }
            }
        }
    }
}
