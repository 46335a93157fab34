//! The procedural objects of the synthetic scenes as signed distance functions in an object
//! frame (x, y on the table, z up, resting on z = 0), with a bounding radius for ray culling.

/// One object's shape, dimensions in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Box of length (x), width (y) and height.
    Box {
        length: f32,
        width: f32,
        height: f32,
    },
    /// Standing cylinder.
    Cylinder { radius: f32, height: f32 },
    /// Cylinder lying along x.
    LyingCylinder { radius: f32, length: f32 },
    /// Ellipsoid with semi-axes a (x), b (y), c (z).
    Ellipsoid { a: f32, b: f32, c: f32 },
    /// Capsule lying along x: segment length plus two hemispheres.
    Capsule { radius: f32, length: f32 },
    /// Torus lying flat (a ring).
    Torus { major: f32, minor: f32 },
    /// Bottle lying along x: body cylinder, conical shoulder, neck.
    Bottle {
        body_radius: f32,
        body_length: f32,
        shoulder: f32,
        neck_radius: f32,
        neck_length: f32,
    },
}

fn length2(x: f32, y: f32) -> f32 {
    (x * x + y * y).sqrt()
}

fn length3(x: f32, y: f32, z: f32) -> f32 {
    (x * x + y * y + z * z).sqrt()
}

/// Capped cylinder with its axis along z, centred at the origin.
fn capped_cylinder(radial: f32, axial: f32, radius: f32, half_height: f32) -> f32 {
    let dx = radial - radius;
    let dy = axial.abs() - half_height;
    dx.max(dy).min(0.0) + length2(dx.max(0.0), dy.max(0.0))
}

/// Capped cone along an axis from `-half` (radius r1) to `+half` (radius r2) (Quilez).
fn capped_cone(radial: f32, axial: f32, half: f32, r1: f32, r2: f32) -> f32 {
    let (qx, qy) = (radial, axial);
    let (k1x, k1y) = (r2, half);
    let (k2x, k2y) = (r2 - r1, 2.0 * half);
    let cax = qx - qx.min(if qy < 0.0 { r1 } else { r2 });
    let cay = qy.abs() - half;
    let dot_k2 = k2x * k2x + k2y * k2y;
    let t = (((k1x - qx) * k2x + (k1y - qy) * k2y) / dot_k2).clamp(0.0, 1.0);
    let cbx = qx - k1x + k2x * t;
    let cby = qy - k1y + k2y * t;
    let sign = if cbx < 0.0 && cay < 0.0 { -1.0 } else { 1.0 };
    sign * (cax * cax + cay * cay).min(cbx * cbx + cby * cby).sqrt()
}

impl Shape {
    /// Signed distance from a point in the object frame (metres).
    pub fn distance(&self, x: f32, y: f32, z: f32) -> f32 {
        match *self {
            Shape::Box {
                length,
                width,
                height,
            } => {
                let qx = x.abs() - length / 2.0;
                let qy = y.abs() - width / 2.0;
                let qz = (z - height / 2.0).abs() - height / 2.0;
                length3(qx.max(0.0), qy.max(0.0), qz.max(0.0)) + qx.max(qy).max(qz).min(0.0)
            }
            Shape::Cylinder { radius, height } => {
                capped_cylinder(length2(x, y), z - height / 2.0, radius, height / 2.0)
            }
            Shape::LyingCylinder { radius, length } => {
                capped_cylinder(length2(y, z - radius), x, radius, length / 2.0)
            }
            Shape::Ellipsoid { a, b, c } => {
                let (px, py, pz) = (x / a, y / b, (z - c) / c);
                let k0 = length3(px, py, pz);
                let k1 = length3(x / (a * a), y / (b * b), (z - c) / (c * c));
                if k1 <= 1e-9 {
                    -a.min(b).min(c)
                } else {
                    k0 * (k0 - 1.0) / k1
                }
            }
            Shape::Capsule { radius, length } => {
                let along = x.clamp(-length / 2.0, length / 2.0);
                length3(x - along, y, z - radius) - radius
            }
            Shape::Torus { major, minor } => length2(length2(x, y) - major, z - minor) - minor,
            Shape::Bottle {
                body_radius,
                body_length,
                shoulder,
                neck_radius,
                neck_length,
            } => {
                let radial = length2(y, z - body_radius);
                let body =
                    capped_cylinder(radial, x + shoulder / 2.0, body_radius, body_length / 2.0);
                let shoulder_center = body_length / 2.0;
                let cone = capped_cone(
                    radial,
                    x - shoulder_center,
                    shoulder / 2.0,
                    body_radius,
                    neck_radius,
                );
                let neck_center = body_length / 2.0 + shoulder / 2.0 + neck_length / 2.0;
                let neck = capped_cylinder(radial, x - neck_center, neck_radius, neck_length / 2.0);
                body.min(cone).min(neck)
            }
        }
    }

    /// Centre of the bounding sphere in the object frame.
    pub fn bounds_center(&self) -> [f32; 3] {
        let (cx, cz) = match *self {
            Shape::Box { height, .. } | Shape::Cylinder { height, .. } => (0.0, height / 2.0),
            Shape::LyingCylinder { radius, .. } | Shape::Capsule { radius, .. } => (0.0, radius),
            Shape::Ellipsoid { c, .. } => (0.0, c),
            Shape::Torus { minor, .. } => (0.0, minor),
            Shape::Bottle {
                body_radius,
                shoulder,
                neck_length,
                ..
            } => (shoulder / 4.0 + neck_length / 2.0, body_radius),
        };
        [cx, 0.0, cz]
    }

    /// Half extents of the shape's box about `bounds_center`.
    fn half_extents(&self) -> [f32; 3] {
        match *self {
            Shape::Box {
                length,
                width,
                height,
            } => [length / 2.0, width / 2.0, height / 2.0],
            Shape::Cylinder { radius, height } => [radius, radius, height / 2.0],
            Shape::LyingCylinder { radius, length } => [length / 2.0, radius, radius],
            Shape::Ellipsoid { a, b, c } => [a, b, c],
            Shape::Capsule { radius, length } => [length / 2.0 + radius, radius, radius],
            Shape::Torus { major, minor } => [major + minor, major + minor, minor],
            Shape::Bottle {
                body_radius,
                body_length,
                shoulder,
                neck_length,
                ..
            } => [
                (body_length + shoulder + neck_length) / 2.0,
                body_radius,
                body_radius,
            ],
        }
    }

    /// Radius of a sphere about `bounds_center` that holds the whole shape.
    pub fn bounds_radius(&self) -> f32 {
        let half = self.half_extents();
        length3(half[0], half[1], half[2]) * 1.02 + 1e-3
    }

    /// Radius of a circle about the object frame's origin that holds its footprint.
    pub fn footprint_radius(&self) -> f32 {
        let half = self.half_extents();
        length2(half[0] + self.bounds_center()[0].abs(), half[1])
    }

    /// Highest point above the table.
    pub fn height(&self) -> f32 {
        match *self {
            Shape::Box { height, .. } | Shape::Cylinder { height, .. } => height,
            Shape::LyingCylinder { radius, .. } | Shape::Capsule { radius, .. } => 2.0 * radius,
            Shape::Ellipsoid { c, .. } => 2.0 * c,
            Shape::Torus { minor, .. } => 2.0 * minor,
            Shape::Bottle { body_radius, .. } => 2.0 * body_radius,
        }
    }
}
