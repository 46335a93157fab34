//! Grasp geometry in image pixels: the oriented grasp (`Grasp`: centre, angle, opening, jaw size)
//! and its four-corner rectangle (`GraspRect`, Cornell corner order), the angle wrap modulo π,
//! and the exact intersection-over-union of two convex quadrilaterals (Sutherland–Hodgman
//! clipping and the shoelace area), plus the rasterised IoU the reference code uses.
//!
//! Conventions (Cornell, `cpos.txt`): points are `[x, y]` with x to the right and y down; the
//! edge p0→p1 is the closing direction of the gripper (its length is the opening), p1→p2 is the
//! jaw size. The angle is the direction of p0→p1 measured counter-clockwise on screen
//! (`atan2(-dy, dx)`), wrapped to [−π/2, π/2): a grasp and its 180° turn are the same grasp.

use std::f32::consts::{FRAC_PI_2, PI};

/// A planar grasp in image pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp {
    /// Centre x (pixels, to the right).
    pub x: f32,
    /// Centre y (pixels, down).
    pub y: f32,
    /// Closing direction, counter-clockwise on screen, wrapped to [−π/2, π/2).
    pub angle_rad: f32,
    /// Gripper opening along the closing direction (pixels): the Cornell rectangle's first edge.
    pub length_px: f32,
    /// Jaw size across the closing direction (pixels): the rectangle's second edge.
    pub width_px: f32,
    /// Predicted grasp quality (1 for labels).
    pub quality: f32,
}

/// A grasp rectangle: four corners in Cornell order (p0→p1 is the closing direction).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspRect {
    /// Corners `[x, y]` in pixels.
    pub corners: [[f32; 2]; 4],
}

/// Wraps an angle to [−π/2, π/2) (grasp angles are defined modulo π).
pub fn wrap_half_turn(angle_rad: f32) -> f32 {
    let wrapped = (angle_rad + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
    if wrapped >= FRAC_PI_2 {
        wrapped - PI
    } else {
        wrapped
    }
}

/// The absolute difference of two grasp angles modulo π, in [0, π/2].
pub fn angle_difference(a_rad: f32, b_rad: f32) -> f32 {
    wrap_half_turn(a_rad - b_rad).abs()
}

impl Grasp {
    /// The rectangle of this grasp (corners in Cornell order).
    pub fn rect(&self) -> GraspRect {
        let (sin, cos) = self.angle_rad.sin_cos();
        // Closing direction on screen: angle counter-clockwise, y down.
        let closing = [cos, -sin];
        let jaw = [sin, cos];
        let half_len = self.length_px / 2.0;
        let half_jaw = self.width_px / 2.0;
        let corner = |a: f32, b: f32| {
            [
                self.x + a * half_len * closing[0] + b * half_jaw * jaw[0],
                self.y + a * half_len * closing[1] + b * half_jaw * jaw[1],
            ]
        };
        GraspRect {
            corners: [
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ],
        }
    }
}

impl GraspRect {
    /// The centre (mean of the corners).
    pub fn center(&self) -> [f32; 2] {
        let mut center = [0.0f32; 2];
        for corner in &self.corners {
            center[0] += corner[0] / 4.0;
            center[1] += corner[1] / 4.0;
        }
        center
    }

    /// The closing angle of edge p0→p1, wrapped to [−π/2, π/2).
    pub fn angle_rad(&self) -> f32 {
        let [p0, p1, ..] = self.corners;
        wrap_half_turn((-(p1[1] - p0[1])).atan2(p1[0] - p0[0]))
    }

    /// The opening: the length of p0→p1.
    pub fn length_px(&self) -> f32 {
        distance(self.corners[0], self.corners[1])
    }

    /// The jaw size: the length of p1→p2.
    pub fn width_px(&self) -> f32 {
        distance(self.corners[1], self.corners[2])
    }

    /// The grasp this rectangle describes (quality 1).
    pub fn grasp(&self) -> Grasp {
        let [x, y] = self.center();
        Grasp {
            x,
            y,
            angle_rad: self.angle_rad(),
            length_px: self.length_px(),
            width_px: self.width_px(),
            quality: 1.0,
        }
    }

    /// Maps every corner through `f` (crops, scales).
    pub fn map(&self, f: impl Fn([f32; 2]) -> [f32; 2]) -> GraspRect {
        GraspRect {
            corners: self.corners.map(f),
        }
    }

    /// Area (shoelace), always non-negative.
    pub fn area(&self) -> f32 {
        polygon_area(&self.corners).abs()
    }

    /// Whether every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.corners.iter().flatten().all(|value| value.is_finite())
    }

    /// Exact IoU with another rectangle (both convex).
    pub fn iou(&self, other: &GraspRect) -> f32 {
        convex_iou(&self.corners, &other.corners)
    }

    /// IoU of the two rectangles rasterised on a pixel grid (pixel centres inside the polygon),
    /// as the reference code computes it with `skimage.draw.polygon`.
    pub fn raster_iou(&self, other: &GraspRect) -> f32 {
        let bounds = |rect: &GraspRect| {
            let xs = rect.corners.map(|c| c[0]);
            let ys = rect.corners.map(|c| c[1]);
            (
                xs.iter().cloned().fold(f32::INFINITY, f32::min),
                xs.iter().cloned().fold(f32::NEG_INFINITY, f32::max),
                ys.iter().cloned().fold(f32::INFINITY, f32::min),
                ys.iter().cloned().fold(f32::NEG_INFINITY, f32::max),
            )
        };
        let (ax0, ax1, ay0, ay1) = bounds(self);
        let (bx0, bx1, by0, by1) = bounds(other);
        let (x0, x1) = (ax0.min(bx0).floor() as i64, ax1.max(bx1).ceil() as i64);
        let (y0, y1) = (ay0.min(by0).floor() as i64, ay1.max(by1).ceil() as i64);
        if x1 - x0 > 4096 || y1 - y0 > 4096 {
            return self.iou(other);
        }
        let (mut inter, mut union) = (0u32, 0u32);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let point = [x as f32, y as f32];
                let in_a = contains(&self.corners, point);
                let in_b = contains(&other.corners, point);
                inter += u32::from(in_a && in_b);
                union += u32::from(in_a || in_b);
            }
        }
        if union == 0 {
            0.0
        } else {
            inter as f32 / union as f32
        }
    }
}

fn distance(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn polygon_area(points: &[[f32; 2]]) -> f32 {
    let n_points = points.len();
    let mut twice = 0.0f64;
    for idx in 0..n_points {
        let a = points[idx];
        let b = points[(idx + 1) % n_points];
        twice += f64::from(a[0]) * f64::from(b[1]) - f64::from(b[0]) * f64::from(a[1]);
    }
    (twice / 2.0) as f32
}

fn contains(polygon: &[[f32; 2]; 4], point: [f32; 2]) -> bool {
    let mut sign = 0i8;
    for idx in 0..4 {
        let a = polygon[idx];
        let b = polygon[(idx + 1) % 4];
        let cross = (b[0] - a[0]) * (point[1] - a[1]) - (b[1] - a[1]) * (point[0] - a[0]);
        let side = if cross > 0.0 {
            1
        } else if cross < 0.0 {
            -1
        } else {
            0
        };
        if side != 0 {
            if sign != 0 && side != sign {
                return false;
            }
            sign = side;
        }
    }
    true
}

/// Makes a convex polygon counter-clockwise (positive shoelace area in a y-up sense).
fn counter_clockwise(points: &[[f32; 2]]) -> Vec<[f32; 2]> {
    let mut points = points.to_vec();
    if polygon_area(&points) < 0.0 {
        points.reverse();
    }
    points
}

/// Exact IoU of two convex polygons by Sutherland–Hodgman clipping.
pub fn convex_iou(a: &[[f32; 2]], b: &[[f32; 2]]) -> f32 {
    let area_a = polygon_area(a).abs();
    let area_b = polygon_area(b).abs();
    if !(area_a > 0.0 && area_b > 0.0) {
        return 0.0;
    }
    let subject = counter_clockwise(a);
    let clip = counter_clockwise(b);
    let mut output = subject;
    for idx in 0..clip.len() {
        if output.is_empty() {
            break;
        }
        let edge_a = clip[idx];
        let edge_b = clip[(idx + 1) % clip.len()];
        let inside = |p: [f32; 2]| {
            (edge_b[0] - edge_a[0]) * (p[1] - edge_a[1])
                - (edge_b[1] - edge_a[1]) * (p[0] - edge_a[0])
                >= 0.0
        };
        let intersect = |p: [f32; 2], q: [f32; 2]| {
            let (x1, y1, x2, y2) = (p[0], p[1], q[0], q[1]);
            let (x3, y3, x4, y4) = (edge_a[0], edge_a[1], edge_b[0], edge_b[1]);
            let denom = (x1 - x2) * (y3 - y4) - (y1 - y2) * (x3 - x4);
            if denom.abs() < 1e-12 {
                return p;
            }
            let t = ((x1 - x3) * (y3 - y4) - (y1 - y3) * (x3 - x4)) / denom;
            [x1 + t * (x2 - x1), y1 + t * (y2 - y1)]
        };
        let input = std::mem::take(&mut output);
        for point_idx in 0..input.len() {
            let current = input[point_idx];
            let previous = input[(point_idx + input.len() - 1) % input.len()];
            match (inside(current), inside(previous)) {
                (true, true) => output.push(current),
                (true, false) => {
                    output.push(intersect(previous, current));
                    output.push(current);
                }
                (false, true) => output.push(intersect(previous, current)),
                (false, false) => {}
            }
        }
    }
    let intersection = if output.len() >= 3 {
        polygon_area(&output).abs()
    } else {
        0.0
    };
    let union = area_a + area_b - intersection;
    if union <= 0.0 {
        0.0
    } else {
        (intersection / union).clamp(0.0, 1.0)
    }
}
