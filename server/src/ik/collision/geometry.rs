//! Distance queries between the convex shapes of the collision model: capsules (a segment swept
//! by a sphere; spheres are capsules of zero length) and boxes (oriented cuboids).
//!
//! Pure and allocation-free. Every query returns the distance between the surfaces (negative
//! when the shapes overlap: minus the overlap depth along the closest-point direction, exact for
//! capsule/capsule, a lower bound of the penetration for capsule/box) and the closest points.

use nalgebra::{Matrix3, Vector3};

/// A capsule: the points within `radius` of the segment `a`–`b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the core segment.
    pub a: Vector3<f64>,
    /// The other end (equal to `a` for a sphere).
    pub b: Vector3<f64>,
    /// Radius (m).
    pub radius: f64,
}

/// An oriented box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cuboid {
    /// Centre.
    pub center: Vector3<f64>,
    /// Columns: the box's axes.
    pub rotation: Matrix3<f64>,
    /// Half the side lengths along the box's axes (m).
    pub half_extents: Vector3<f64>,
}

/// A convex shape of the collision model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A capsule (or sphere).
    Capsule(Capsule),
    /// A box.
    Cuboid(Cuboid),
}

/// The result of a distance query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// Surface distance (m); negative when the shapes overlap.
    pub distance: f64,
    /// The point of the first shape nearest to the second (on its surface, or on its core
    /// segment when the capsule's core is inside the other shape).
    pub on_a: Vector3<f64>,
    /// The point of the second shape nearest to the first.
    pub on_b: Vector3<f64>,
    /// Unit direction in which moving the first shape increases the distance fastest (from the
    /// second towards the first; zero when the core points coincide).
    pub normal: Vector3<f64>,
}

impl Capsule {
    /// A sphere.
    pub fn sphere(center: Vector3<f64>, radius: f64) -> Capsule {
        Capsule {
            a: center,
            b: center,
            radius,
        }
    }

    /// The capsule moved by `rotation` then `translation`.
    pub fn transformed(&self, rotation: &Matrix3<f64>, translation: &Vector3<f64>) -> Capsule {
        Capsule {
            a: rotation * self.a + translation,
            b: rotation * self.b + translation,
            radius: self.radius,
        }
    }

    /// Centre and radius of a sphere that contains the capsule.
    pub fn bounding_sphere(&self) -> (Vector3<f64>, f64) {
        (
            0.5 * (self.a + self.b),
            0.5 * (self.b - self.a).norm() + self.radius,
        )
    }
}

impl Cuboid {
    /// The box moved by `rotation` then `translation`.
    pub fn transformed(&self, rotation: &Matrix3<f64>, translation: &Vector3<f64>) -> Cuboid {
        Cuboid {
            center: rotation * self.center + translation,
            rotation: rotation * self.rotation,
            half_extents: self.half_extents,
        }
    }

    /// Centre and radius of a sphere that contains the box.
    pub fn bounding_sphere(&self) -> (Vector3<f64>, f64) {
        (self.center, self.half_extents.norm())
    }

    /// The point of the box nearest to `point`, and whether `point` is inside it.
    pub fn nearest_point(&self, point: &Vector3<f64>) -> (Vector3<f64>, bool) {
        let local = self.rotation.tr_mul(&(point - self.center));
        let mut clamped = local;
        let mut inside = true;
        for axis in 0..3 {
            let half = self.half_extents[axis];
            if local[axis] > half {
                clamped[axis] = half;
                inside = false;
            } else if local[axis] < -half {
                clamped[axis] = -half;
                inside = false;
            }
        }
        (self.center + self.rotation * clamped, inside)
    }

    /// Signed distance from `point` to the box surface (negative inside: minus the depth to
    /// the nearest face).
    pub fn signed_distance(&self, point: &Vector3<f64>) -> f64 {
        let local = self.rotation.tr_mul(&(point - self.center));
        let outside = Vector3::new(
            (local.x.abs() - self.half_extents.x).max(0.0),
            (local.y.abs() - self.half_extents.y).max(0.0),
            (local.z.abs() - self.half_extents.z).max(0.0),
        );
        let outside_norm = outside.norm();
        if outside_norm > 0.0 {
            return outside_norm;
        }
        let mut depth = f64::INFINITY;
        for axis in 0..3 {
            depth = depth.min(self.half_extents[axis] - local[axis].abs());
        }
        -depth
    }
}

impl Shape {
    /// Centre and radius of a sphere that contains the shape.
    pub fn bounding_sphere(&self) -> (Vector3<f64>, f64) {
        match self {
            Shape::Capsule(capsule) => capsule.bounding_sphere(),
            Shape::Cuboid(cuboid) => cuboid.bounding_sphere(),
        }
    }

    /// The shape moved by `rotation` then `translation`.
    pub fn transformed(&self, rotation: &Matrix3<f64>, translation: &Vector3<f64>) -> Shape {
        match self {
            Shape::Capsule(capsule) => Shape::Capsule(capsule.transformed(rotation, translation)),
            Shape::Cuboid(cuboid) => Shape::Cuboid(cuboid.transformed(rotation, translation)),
        }
    }
}

/// Parameters `(s, t)` in [0, 1]² of the closest points `p1 + s (q1 − p1)` and
/// `p2 + t (q2 − p2)` of two segments (Ericson, *Real-Time Collision Detection*, §5.1.9).
pub fn segment_segment(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> (f64, f64) {
    const EPS: f64 = 1e-12;
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    if a <= EPS && e <= EPS {
        return (0.0, 0.0);
    }
    if a <= EPS {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= EPS {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let mut s = if denom > EPS * a * e {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// Moves the core points `on_a`, `on_b` (at distance `core`) out to the surfaces of radii
/// `radius_a`, `radius_b`.
fn inflate(
    on_a: Vector3<f64>,
    on_b: Vector3<f64>,
    core: f64,
    radius_a: f64,
    radius_b: f64,
) -> Closest {
    let direction = if core > 1e-12 {
        (on_b - on_a) / core
    } else {
        Vector3::zeros()
    };
    Closest {
        distance: core - radius_a - radius_b,
        on_a: on_a + direction * radius_a,
        on_b: on_b - direction * radius_b,
        normal: -direction,
    }
}

/// Distance between two capsules (exact).
pub fn capsule_capsule(first: &Capsule, second: &Capsule) -> Closest {
    let (s, t) = segment_segment(&first.a, &first.b, &second.a, &second.b);
    let on_a = first.a + (first.b - first.a) * s;
    let on_b = second.a + (second.b - second.a) * t;
    inflate(
        on_a,
        on_b,
        (on_b - on_a).norm(),
        first.radius,
        second.radius,
    )
}

/// Iterations of the golden-section search in [`capsule_cuboid`]: the bracket shrinks to
/// 0.618^40 ≈ 4e-9 of the segment.
const GOLDEN_ITERATIONS: usize = 40;

/// Distance between a capsule and a box. The signed distance from a point of the core segment
/// to the box is a convex function of the point's position on the segment, so a golden-section
/// search finds its minimum; the result is exact to about 1e-9 of the segment length.
pub fn capsule_cuboid(capsule: &Capsule, cuboid: &Cuboid) -> Closest {
    let point = |t: f64| capsule.a + (capsule.b - capsule.a) * t;
    let value = |t: f64| cuboid.signed_distance(&point(t));
    let mut best_t = if capsule.a == capsule.b {
        0.0
    } else {
        const INV_PHI: f64 = 0.618_033_988_749_894_9;
        let (mut low, mut high) = (0.0_f64, 1.0_f64);
        let mut x1 = high - INV_PHI * (high - low);
        let mut x2 = low + INV_PHI * (high - low);
        let mut f1 = value(x1);
        let mut f2 = value(x2);
        for _ in 0..GOLDEN_ITERATIONS {
            if f1 <= f2 {
                high = x2;
                x2 = x1;
                f2 = f1;
                x1 = high - INV_PHI * (high - low);
                f1 = value(x1);
            } else {
                low = x1;
                x1 = x2;
                f1 = f2;
                x2 = low + INV_PHI * (high - low);
                f2 = value(x2);
            }
        }
        0.5 * (low + high)
    };
    // The ends, in case the minimum sits on one (the search brackets them only to 4e-9).
    for end in [0.0, 1.0] {
        if value(end) < value(best_t) {
            best_t = end;
        }
    }
    let core_point = point(best_t);
    let (on_box, inside) = cuboid.nearest_point(&core_point);
    if inside {
        // The way out is through the nearest face.
        let local = cuboid.rotation.tr_mul(&(core_point - cuboid.center));
        let mut axis = 0;
        for candidate in 1..3 {
            if cuboid.half_extents[candidate] - local[candidate].abs()
                < cuboid.half_extents[axis] - local[axis].abs()
            {
                axis = candidate;
            }
        }
        let sign = if local[axis] >= 0.0 { 1.0 } else { -1.0 };
        return Closest {
            distance: cuboid.signed_distance(&core_point) - capsule.radius,
            on_a: core_point,
            on_b: core_point,
            normal: cuboid.rotation.column(axis) * sign,
        };
    }
    let core = (on_box - core_point).norm();
    let direction = (on_box - core_point) / core;
    Closest {
        distance: core - capsule.radius,
        on_a: core_point + direction * capsule.radius,
        on_b: on_box,
        normal: -direction,
    }
}

/// Distance between a capsule and any shape (moving links are capsules, so box/box is never
/// asked).
pub fn capsule_shape(capsule: &Capsule, shape: &Shape) -> Closest {
    match shape {
        Shape::Capsule(other) => capsule_capsule(capsule, other),
        Shape::Cuboid(cuboid) => capsule_cuboid(capsule, cuboid),
    }
}

#[cfg(test)]
mod tests;
