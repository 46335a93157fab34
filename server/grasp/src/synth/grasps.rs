//! Analytic antipodal grasps of the synthetic objects: for each shape family, the closing
//! directions across its cross-sections (several positions along elongated shapes, six angles
//! for round ones), kept only when the opening fits the gripper and neither jaw pad lands on
//! anything higher than the grasp height (the jaw-collision check against the scene's height
//! probe), then projected into image rectangles (Cornell order, jaw size = opening / 2).

use super::scene::{PlacedObject, Scene};
use super::shape::Shape;
use crate::geometry::{Grasp, GraspRect};

/// The gripper the labels are made for (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gripper {
    /// Widest opening.
    pub max_opening_m: f32,
    /// Clearance added on each side of the object.
    pub clearance_m: f32,
    /// Thickness of a jaw pad along the closing direction.
    pub pad_thickness_m: f32,
    /// How far the fingertips reach below the object's top.
    pub finger_depth_m: f32,
}

impl Default for Gripper {
    fn default() -> Self {
        Gripper {
            max_opening_m: 0.11,
            clearance_m: 0.008,
            pad_thickness_m: 0.01,
            finger_depth_m: 0.03,
        }
    }
}

/// A grasp in the object frame.
#[derive(Clone, Copy, Debug)]
struct LocalGrasp {
    x: f32,
    y: f32,
    /// Closing direction in the object's table plane.
    angle_rad: f32,
    /// Object extent across the closing direction at this place.
    extent_m: f32,
    /// Height at which the jaws close.
    z_m: f32,
}

fn candidates(shape: &Shape, gripper: &Gripper) -> Vec<LocalGrasp> {
    use std::f32::consts::FRAC_PI_2;
    let mut grasps = Vec::new();
    let standing_z = |height: f32| (height - gripper.finger_depth_m).max(height / 2.0);
    let along = |half_length: f32| -> Vec<f32> {
        if half_length > 0.04 {
            vec![-0.6 * half_length, 0.0, 0.6 * half_length]
        } else {
            vec![0.0]
        }
    };
    let round = |extent_m: f32, z_m: f32, grasps: &mut Vec<LocalGrasp>| {
        for k in 0..6 {
            grasps.push(LocalGrasp {
                x: 0.0,
                y: 0.0,
                angle_rad: k as f32 * std::f32::consts::PI / 6.0,
                extent_m,
                z_m,
            });
        }
    };
    match *shape {
        Shape::Box {
            length,
            width,
            height,
        } => {
            let z_m = standing_z(height);
            for x in along(length / 2.0) {
                grasps.push(LocalGrasp {
                    x,
                    y: 0.0,
                    angle_rad: FRAC_PI_2,
                    extent_m: width,
                    z_m,
                });
            }
            grasps.push(LocalGrasp {
                x: 0.0,
                y: 0.0,
                angle_rad: 0.0,
                extent_m: length,
                z_m,
            });
        }
        Shape::Cylinder { radius, height } => round(2.0 * radius, standing_z(height), &mut grasps),
        Shape::LyingCylinder { radius, length } => {
            for x in along(length / 2.0) {
                grasps.push(LocalGrasp {
                    x,
                    y: 0.0,
                    angle_rad: FRAC_PI_2,
                    extent_m: 2.0 * radius,
                    z_m: radius,
                });
            }
        }
        Shape::Ellipsoid { a, b, c } => {
            for fraction in [-0.35f32, 0.0, 0.35] {
                let extent_m = 2.0 * b * (1.0 - fraction * fraction).sqrt();
                grasps.push(LocalGrasp {
                    x: fraction * a,
                    y: 0.0,
                    angle_rad: FRAC_PI_2,
                    extent_m,
                    z_m: c,
                });
            }
            grasps.push(LocalGrasp {
                x: 0.0,
                y: 0.0,
                angle_rad: 0.0,
                extent_m: 2.0 * a,
                z_m: c,
            });
        }
        Shape::Capsule { radius, length } => {
            for x in along(length / 2.0 + radius) {
                let x = x.clamp(-length / 2.0, length / 2.0);
                grasps.push(LocalGrasp {
                    x,
                    y: 0.0,
                    angle_rad: FRAC_PI_2,
                    extent_m: 2.0 * radius,
                    z_m: radius,
                });
            }
            grasps.push(LocalGrasp {
                x: 0.0,
                y: 0.0,
                angle_rad: 0.0,
                extent_m: length + 2.0 * radius,
                z_m: radius,
            });
        }
        Shape::Torus { major, minor } => round(2.0 * (major + minor), minor, &mut grasps),
        Shape::Bottle {
            body_radius,
            body_length,
            shoulder,
            neck_radius,
            neck_length,
        } => {
            let body_center = -shoulder / 2.0;
            for fraction in [-0.3f32, 0.0, 0.3] {
                grasps.push(LocalGrasp {
                    x: body_center + fraction * body_length,
                    y: 0.0,
                    angle_rad: FRAC_PI_2,
                    extent_m: 2.0 * body_radius,
                    z_m: body_radius,
                });
            }
            let neck_center = body_length / 2.0 + shoulder / 2.0 + neck_length / 2.0;
            grasps.push(LocalGrasp {
                x: neck_center,
                y: 0.0,
                angle_rad: FRAC_PI_2,
                extent_m: 2.0 * neck_radius,
                z_m: body_radius,
            });
        }
    }
    grasps
}

/// Whether both jaw pads of a grasp (camera-frame centre, unit closing direction in the table
/// plane) have room: everything under their footprints is lower than the grasp height.
fn jaws_free(
    scene: &Scene,
    center: [f32; 3],
    direction: [f32; 2],
    opening_m: f32,
    z_m: f32,
    gripper: &Gripper,
) -> bool {
    let across = [-direction[1], direction[0]];
    let jaw_half = opening_m / 4.0;
    for side in [-1.0f32, 1.0] {
        for along_step in [0.0f32, 0.5, 1.0] {
            let offset = side * (opening_m / 2.0 + along_step * gripper.pad_thickness_m);
            for across_step in [-1.0f32, 0.0, 1.0] {
                let x = center[0] + offset * direction[0] + across_step * jaw_half * across[0];
                let y = center[1] + offset * direction[1] + across_step * jaw_half * across[1];
                if scene.height_at(x, y) >= z_m {
                    return false;
                }
            }
        }
    }
    true
}

/// The labelled grasp rectangles of one object of a scene (image pixels).
pub fn object_grasps(scene: &Scene, object: &PlacedObject, gripper: &Gripper) -> Vec<GraspRect> {
    let mut rects = Vec::new();
    for local in candidates(&object.shape, gripper) {
        let opening_m = local.extent_m + 2.0 * gripper.clearance_m;
        if opening_m > gripper.max_opening_m {
            continue;
        }
        let center = object.to_camera([local.x, local.y, local.z_m]);
        let world_angle = local.angle_rad + object.yaw_rad;
        let direction = [world_angle.cos(), world_angle.sin()];
        if !jaws_free(scene, center, direction, opening_m, local.z_m, gripper) {
            continue;
        }
        let half = opening_m / 2.0;
        let p0 = scene.intrinsics.project([
            center[0] - half * direction[0],
            center[1] - half * direction[1],
            center[2],
        ]);
        let p1 = scene.intrinsics.project([
            center[0] + half * direction[0],
            center[1] + half * direction[1],
            center[2],
        ]);
        let mid = scene.intrinsics.project(center);
        let length_px = ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2)).sqrt();
        let angle_rad = crate::geometry::wrap_half_turn((-(p1[1] - p0[1])).atan2(p1[0] - p0[0]));
        let grasp = Grasp {
            x: mid[0],
            y: mid[1],
            angle_rad,
            length_px,
            width_px: length_px / 2.0,
            quality: 1.0,
        };
        rects.push(grasp.rect());
    }
    rects
}
