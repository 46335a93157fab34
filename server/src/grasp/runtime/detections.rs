//! The pure part of live grasp detection: a depth frame in millimetres → the detector's input,
//! and the detector's image grasps → the wire's [`GraspDetection`]s (filtered by quality, at most
//! `max_grasps`, with their camera-frame and robot-frame 3D poses). No I/O, no clock.

use asha_grasp::Grasp;
use asha_grasp::postprocess::grasp_3d;
use asha_grasp::preprocess::DepthImage;
use asha_protocol::robot_to_operator::{Grasp3d, GraspDetection};
use nalgebra::{Isometry3, Point3, Vector3};

/// The frame name of camera-frame poses.
pub const CAMERA_FRAME: &str = "camera";

/// Which grasps are published.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// At most this many, best first.
    pub max_grasps: usize,
    /// None below this quality.
    pub min_quality: f64,
}

/// The camera's pose in the robot frame at the frame's time.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraPose {
    /// The robot frame's name (the URDF root link).
    pub frame: String,
    /// Optical frame → robot frame.
    pub camera_to_robot: Isometry3<f64>,
}

/// A depth frame in millimetres (0 = no reading) as the detector's metres (0 stays missing).
pub fn depth_image(width: usize, height: usize, mm: &[u16]) -> DepthImage {
    DepthImage {
        width,
        height,
        data: mm
            .iter()
            .map(|&sample| f32::from(sample) / 1000.0)
            .collect(),
    }
}

/// The published grasps of one frame: best first, finite, at least `min_quality`, at most
/// `max_grasps`; each with its pose in the optical frame (pinhole `intrinsics` `[fx, fy, cx,
/// cy]` in depth pixels; null where the depth under the centre is missing) and, given the
/// camera's pose, in the robot frame.
pub fn detections(
    grasps: &[Grasp],
    depth: &DepthImage,
    intrinsics: [f64; 4],
    camera_pose: Option<&CameraPose>,
    selection: Selection,
) -> Vec<GraspDetection> {
    grasps
        .iter()
        .filter(|grasp| {
            [
                grasp.x,
                grasp.y,
                grasp.angle_rad,
                grasp.length_px,
                grasp.width_px,
                grasp.quality,
            ]
            .iter()
            .all(|value| value.is_finite())
                && f64::from(grasp.quality) >= selection.min_quality
        })
        .take(selection.max_grasps)
        .map(|grasp| {
            let rect = grasp.rect();
            let camera = camera_grasp(grasp, depth, intrinsics);
            let robot = camera
                .as_ref()
                .zip(camera_pose)
                .map(|(camera, pose)| to_robot(camera, pose));
            GraspDetection {
                corners: rect.corners.map(|[x, y]| [f64::from(x), f64::from(y)]),
                center: [f64::from(grasp.x), f64::from(grasp.y)],
                angle_rad: f64::from(grasp.angle_rad),
                width_px: f64::from(grasp.width_px),
                length_px: f64::from(grasp.length_px),
                quality: f64::from(grasp.quality),
                grasp_3d: camera,
                grasp_robot: robot,
            }
        })
        .collect()
}

/// The grasp in the optical frame: the depth image holds distance along the optical axis, so
/// the range along the centre's ray is that times the ray's length at z = 1; the approach axis is
/// that ray, the closing axis is made perpendicular to it.
fn camera_grasp(grasp: &Grasp, depth: &DepthImage, intrinsics: [f64; 4]) -> Option<Grasp3d> {
    let z_m = f64::from(depth.depth_near(grasp.x, grasp.y)?);
    let [fx, fy, cx, cy] = intrinsics;
    let ray = Vector3::new(
        (f64::from(grasp.x) - cx) / fx,
        (f64::from(grasp.y) - cy) / fy,
        1.0,
    );
    let range_m = z_m * ray.norm();
    let pose = grasp_3d(grasp, range_m as f32, intrinsics.map(|value| value as f32));
    let approach = ray.normalize();
    let closing = Vector3::from(pose.closing_axis.map(f64::from));
    let closing = (closing - approach * closing.dot(&approach)).try_normalize(1e-9)?;
    let position = Vector3::from(pose.position_m.map(f64::from));
    let grasp = Grasp3d {
        frame: CAMERA_FRAME.to_owned(),
        position_m: position.into(),
        closing_axis: closing.into(),
        approach_axis: approach.into(),
        opening_m: f64::from(pose.opening_m),
    };
    grasp_is_sane(&grasp).then_some(grasp)
}

fn grasp_is_sane(grasp: &Grasp3d) -> bool {
    grasp
        .position_m
        .iter()
        .chain(&grasp.closing_axis)
        .chain(&grasp.approach_axis)
        .chain([&grasp.opening_m])
        .all(|value| value.is_finite())
        && grasp.position_m.iter().all(|value| value.abs() <= 100.0)
        && (0.0..=10.0).contains(&grasp.opening_m)
}

/// A camera-frame grasp in the robot frame.
pub fn to_robot(camera: &Grasp3d, pose: &CameraPose) -> Grasp3d {
    let transform = &pose.camera_to_robot;
    let point = transform * Point3::from(camera.position_m);
    let axis = |axis: [f64; 3]| -> [f64; 3] { (transform.rotation * Vector3::from(axis)).into() };
    Grasp3d {
        frame: pose.frame.clone(),
        position_m: point.coords.into(),
        closing_axis: axis(camera.closing_axis),
        approach_axis: axis(camera.approach_axis),
        opening_m: camera.opening_m,
    }
}
