//! Tests of the grasp worker: detections filtered and posed in the camera and robot frames, the
//! committed detector on the pattern's depth, and the worker taking the newest frame.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use asha_grasp::{GgrCnn, Grasp, GraspDetector};
use asha_protocol::media::StereoLayout;
use asha_protocol::robot_to_operator::{GraspDetections, JointSample, JointState};
use asha_protocol::{Header, decode};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::detections::{CameraPose, Selection, depth_image, detections};
use super::*;
use crate::config::robot::DEFAULT_URDF;
use crate::grasp::settings::GraspWeights;
use crate::media::video::frame::DepthFrame;
use crate::media::video::pattern::{PatternScene, TABLE_MM};

const STAMP: u64 = 1_765_000_000_000_000;
const INTRINSICS: [f64; 4] = [500.0, 500.0, 100.0, 80.0];

fn grasp(x: f32, y: f32, quality: f32) -> Grasp {
    Grasp {
        x,
        y,
        angle_rad: 0.0,
        length_px: 40.0,
        width_px: 20.0,
        quality,
    }
}

fn flat(mm: u16) -> asha_grasp::preprocess::DepthImage {
    depth_image(200, 160, &vec![mm; 200 * 160])
}

const ALL: Selection = Selection {
    max_grasps: 32,
    min_quality: 0.0,
};

#[test]
fn detections_keep_the_best_above_the_quality_floor_up_to_the_cap() {
    let grasps = [
        grasp(100.0, 80.0, 0.9),
        grasp(50.0, 50.0, 0.5),
        grasp(150.0, 50.0, 0.1),
    ];
    let selection = Selection {
        max_grasps: 1,
        min_quality: 0.2,
    };
    let out = detections(&grasps, &flat(500), INTRINSICS, None, selection);
    assert_eq!(out.len(), 1);
    assert!((out[0].quality - 0.9).abs() < 1e-6);
    let floor = Selection {
        max_grasps: 5,
        min_quality: 0.2,
    };
    assert_eq!(
        detections(&grasps, &flat(500), INTRINSICS, None, floor).len(),
        2
    );
    let mut broken = grasp(100.0, 80.0, 0.9);
    broken.angle_rad = f32::NAN;
    assert!(detections(&[broken], &flat(500), INTRINSICS, None, ALL).is_empty());
}

#[test]
fn a_grasp_at_the_principal_point_back_projects_along_the_optical_axis() {
    let out = detections(
        &[grasp(100.0, 80.0, 0.9)],
        &flat(500),
        INTRINSICS,
        None,
        ALL,
    );
    let pose = out[0].grasp_3d.as_ref().expect("depth under the centre");
    assert_eq!(pose.frame, "camera");
    for (got, want) in pose.position_m.iter().zip([0.0, 0.0, 0.5]) {
        assert!((got - want).abs() < 1e-4, "{:?}", pose.position_m);
    }
    // 40 px at 500 px focal length and 0.5 m: 4 cm, closing along x, approaching along z.
    assert!((pose.opening_m - 0.04).abs() < 1e-3, "{}", pose.opening_m);
    assert!((pose.closing_axis[0].abs() - 1.0).abs() < 1e-3);
    assert!((pose.approach_axis[2] - 1.0).abs() < 1e-9);
    // The corners are the rectangle: first edge along the closing direction, 40 px long.
    let [p0, p1, p2, _] = out[0].corners;
    assert!(((p1[0] - p0[0]).hypot(p1[1] - p0[1]) - 40.0).abs() < 1e-3);
    assert!(((p2[0] - p1[0]).hypot(p2[1] - p1[1]) - 20.0).abs() < 1e-3);
    assert!(out[0].grasp_robot.is_none());
}

#[test]
fn an_off_axis_grasp_uses_the_depth_as_distance_along_the_axis() {
    let out = detections(
        &[grasp(180.0, 80.0, 0.9)],
        &flat(500),
        INTRINSICS,
        None,
        ALL,
    );
    let pose = out[0].grasp_3d.as_ref().unwrap();
    assert!(
        (pose.position_m[2] - 0.5).abs() < 1e-4,
        "{:?}",
        pose.position_m
    );
    assert!(
        (pose.position_m[0] - 0.08).abs() < 1e-4,
        "{:?}",
        pose.position_m
    );
    let dot: f64 = (0..3)
        .map(|i| pose.closing_axis[i] * pose.approach_axis[i])
        .sum();
    assert!(dot.abs() < 1e-9, "closing ⟂ approach");
}

#[test]
fn missing_depth_gives_no_3d_grasp() {
    let out = detections(&[grasp(100.0, 80.0, 0.9)], &flat(0), INTRINSICS, None, ALL);
    assert_eq!(out.len(), 1);
    assert!(out[0].grasp_3d.is_none() && out[0].grasp_robot.is_none());
}

#[test]
fn the_robot_frame_pose_applies_the_camera_pose() {
    let pose = CameraPose {
        frame: "base_link".into(),
        camera_to_robot: Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        ),
    };
    let out = detections(
        &[grasp(100.0, 80.0, 0.9)],
        &flat(500),
        INTRINSICS,
        Some(&pose),
        ALL,
    );
    let robot = out[0].grasp_robot.as_ref().unwrap();
    assert_eq!(robot.frame, "base_link");
    // Camera z (0.5 m ahead) turned 90° about y is robot +x.
    for (got, want) in robot.position_m.iter().zip([1.5, 2.0, 3.0]) {
        assert!((got - want).abs() < 1e-4, "{:?}", robot.position_m);
    }
    assert!((robot.approach_axis[0] - 1.0).abs() < 1e-9);
    assert_eq!(robot.opening_m, out[0].grasp_3d.as_ref().unwrap().opening_m);
}

fn neck_state(yaw: f64) -> JointState {
    let joint = |name: &str, position: f64| JointSample {
        name: name.into(),
        position,
        velocity: 0.0,
        effort: 0.0,
        temperature_c: 30.0,
        health: vec![],
        commanded: position,
    };
    JointState {
        header: Header::new(0, STAMP),
        joints: vec![
            joint("neck_yaw_joint", yaw),
            joint("neck_pitch_joint", 0.0),
            joint("neck_roll_joint", 0.0),
        ],
    }
}

#[test]
fn the_camera_pose_follows_the_measured_neck_joints() {
    let chain = Chain::from_urdf_str(DEFAULT_URDF, "base_link", "camera_optical_frame").unwrap();
    let ahead = camera_pose(&chain, &neck_state(0.0), "base_link").unwrap();
    let turned = camera_pose(&chain, &neck_state(0.5), "base_link").unwrap();
    // The optical axis (z) points forward (+x of the robot) with the head straight.
    let axis = ahead.camera_to_robot.rotation * Vector3::z();
    assert!(axis.x > 0.99, "{axis:?}");
    let turned_axis = turned.camera_to_robot.rotation * Vector3::z();
    assert!((turned_axis.y.atan2(turned_axis.x) - 0.5).abs() < 1e-6);
    // A joint state without the neck gives no pose.
    let empty = JointState {
        header: Header::new(0, STAMP),
        joints: vec![],
    };
    assert!(camera_pose(&chain, &empty, "base_link").is_none());
}

fn committed_detector() -> GraspDetector {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../config/grasp/ggrcnn-small-synth.safetensors");
    let bytes = GraspWeights::File(path).read().unwrap();
    GraspDetector::new(GgrCnn::from_bytes(&bytes).unwrap())
}

#[test]
fn the_committed_detector_puts_its_best_grasp_on_an_object_of_the_pattern_depth() {
    let scene = PatternScene::new(2560, 720, StereoLayout::SideBySide);
    let detector = committed_detector();
    for counter in [0, 150, 600] {
        let frame = scene.depth(counter, STAMP);
        let image = depth_image(frame.width, frame.height, &frame.mm);
        let grasps = detector.detect(&image, None).unwrap();
        let out = detections(&grasps, &image, scene.depth_intrinsics(), None, ALL);
        let best = out.first().expect("a grasp");
        let [x, y] = best.center.map(|v| v.round() as usize);
        assert!(
            frame.mm[y * frame.width + x] < TABLE_MM,
            "frame {counter}: best grasp at {x},{y} (quality {}) is on the table",
            best.quality
        );
        let pose = best.grasp_3d.as_ref().unwrap();
        assert!(
            pose.position_m[2] < 0.65 && pose.position_m[2] > 0.5,
            "{pose:?}"
        );
    }
}

struct Collect(Arc<Mutex<Vec<Vec<u8>>>>);

impl GraspSink for Collect {
    fn publish(&mut self, bytes: Vec<u8>) -> anyhow::Result<()> {
        self.0.lock().unwrap().push(bytes);
        Ok(())
    }
}

#[test]
fn the_worker_publishes_the_newest_frame_and_counts_the_dropped_ones() {
    let scene = PatternScene::new(2560, 720, StereoLayout::SideBySide);
    let tap = Arc::new(DepthTap::default());
    let published = Arc::new(Mutex::new(Vec::new()));
    let offer = |seq: u64| {
        let frame: DepthFrame = scene.depth(seq as u32, STAMP + seq);
        tap.offer(TappedDepth {
            seq,
            frame,
            intrinsics: scene.depth_intrinsics(),
        });
    };
    // Three frames before the worker runs: it sees only the last.
    (0..3).for_each(offer);
    let chain = Chain::from_urdf_str(DEFAULT_URDF, "base_link", "camera_optical_frame").ok();
    let mut worker = GraspWorker::spawn(GraspWorkerParts {
        settings: crate::grasp::settings::GraspSettings {
            weights: GraspWeights::Builtin {
                name: "test.safetensors",
                bytes: &[],
            },
            camera: "head_stereo".into(),
            rate_hz: 50.0,
            max_grasps: 3,
            min_quality: 0.0,
            robot_frame: "base_link".into(),
            camera_link: "camera_optical_frame".into(),
        },
        detector: committed_detector(),
        weights_name: "test.safetensors".into(),
        tap: tap.clone(),
        chain,
        joint_state: Box::new(|| Some(neck_state(0.0))),
        sink: Box::new(Collect(published.clone())),
        clock: Arc::new(crate::clock::SystemClock::new()),
        counters: Arc::new(GraspCounters::default()),
    })
    .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while published.lock().unwrap().is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    worker.stop();
    let messages = published.lock().unwrap();
    let first: GraspDetections = decode(&messages[0]).unwrap();
    assert_eq!((first.frame_seq, first.frame_stamp_us), (2, STAMP + 2));
    assert_eq!(first.camera, "head_stereo");
    assert_eq!((first.image.width, first.image.height), (640, 360));
    assert!(!first.grasps.is_empty() && first.grasps.len() <= 3);
    assert!(first.grasps[0].grasp_robot.is_some());
    assert!(first.detector.inference_ms > 0.0);
    assert_eq!(tap.counts(), (3, 2));
    assert!(
        worker
            .counters
            .inferences
            .load(std::sync::atomic::Ordering::Relaxed)
            >= 1
    );
}
