//! Issue 17 ("[grasp]", runtime): `asha-server demo --no-operator` detects grasps on its pattern
//! camera's depth and publishes `robot/grasp`; the best rectangle of a message lies on an object
//! of the depth frame it names (the table-top scene: the table is at 650 mm, objects are nearer).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use asha_protocol::key::Stream;
use asha_protocol::media::{VideoCodec, VideoFrame};
use asha_protocol::robot_to_operator::GraspDetections;
use asha_tests::Client;

const CAMERA: &str = "head_stereo";
const TABLE_MM: u16 = 650;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_demo_publishes_grasps_on_the_objects_of_its_depth_frames() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot_with(90, &[]);
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    let client = loop {
        if let Ok(client) = Client::connect(&endpoint, "grasp-viewer").await {
            break client;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "robot did not come up"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    // Keep the recent depth frames by sequence number.
    let depths: Arc<Mutex<HashMap<u64, VideoFrame>>> = Arc::default();
    let _depth = client
        .session
        .declare_subscriber(client.keys.camera(Stream::Depth, CAMERA).unwrap())
        .callback({
            let depths = depths.clone();
            move |sample| {
                if let Ok(frame) = VideoFrame::decode(&sample.payload().to_bytes()) {
                    let mut depths = depths.lock().unwrap();
                    depths.retain(|seq, _| seq + 50 > frame.seq);
                    depths.insert(frame.seq, frame);
                }
            }
        })
        .await
        .unwrap();
    let grasps = client.subscribe::<GraspDetections>().await.unwrap();
    let mut checked = 0;
    while checked < 3 {
        let message = grasps
            // The first detections may run before the first joint state (no robot-frame pose).
            .wait_for(Duration::from_secs(60), |message| {
                message
                    .grasps
                    .first()
                    .is_some_and(|best| best.grasp_robot.is_some())
            })
            .expect("robot/grasp with grasps in the robot frame");
        assert_eq!(message.camera, CAMERA);
        assert_eq!((message.image.width, message.image.height), (640, 360));
        let Some(frame) = depths.lock().unwrap().get(&message.frame_seq).cloned() else {
            continue;
        };
        assert_eq!(frame.codec, VideoCodec::Depth16);
        assert_eq!(frame.stamp_us, message.frame_stamp_us);
        let best = &message.grasps[0];
        let [x, y] = best.center.map(|v| v.round() as usize);
        let idx = 2 * (y * usize::from(frame.width) + x);
        let mm = u16::from_le_bytes([frame.payload[idx], frame.payload[idx + 1]]);
        assert!(
            mm < TABLE_MM,
            "best grasp at {x},{y} (quality {:.2}) is on the table ({mm} mm)",
            best.quality
        );
        let camera = best.grasp_3d.as_ref().expect("depth under the centre");
        // The 3D grasp uses the median depth of 5×5 around the centre: an object top.
        assert!(
            camera.position_m[2] > 0.5 && camera.position_m[2] < 0.65,
            "{camera:?}"
        );
        let robot = best
            .grasp_robot
            .as_ref()
            .expect("the demo measures the neck joints");
        assert_eq!(robot.frame, "base_link");
        assert!(message.detector.inference_ms > 0.0);
        checked += 1;
    }
}

/// Runs `asha-server ARGS` to completion in the project root, where the default weights path
/// points: (success, stdout, stderr).
fn grasp_cli(args: &[&str]) -> (bool, String, String) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let output = std::process::Command::new(asha_tests::binary("asha-server"))
        .args(args)
        .current_dir(root)
        .output()
        .expect("running asha-server");
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[test]
fn the_grasp_commands_generate_evaluate_detect_and_train_as_documented() {
    let _serial = asha_tests::serial_blocking();
    let dir = std::env::temp_dir().join(format!("asha-it-grasp-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let data = dir.join("synth");
    let data_arg = data.display().to_string();
    let (ok, out, err) = grasp_cli(&[
        "grasp",
        "gen-synth",
        "--out",
        &data_arg,
        "--n",
        "6",
        "--seed",
        "1000",
    ]);
    assert!(ok, "{out}{err}");
    assert!(out.starts_with("wrote 6 scenes"), "{out}");

    // docs/grasp.md §6: `correct/total = percent` by the rectangle metric.
    let (ok, out, err) = grasp_cli(&["grasp", "eval", "--data", &data_arg]);
    assert!(ok, "{out}{err}");
    let counts = out
        .strip_prefix("all images: ")
        .and_then(|rest| rest.split(' ').next())
        .and_then(|fraction| fraction.split_once('/'))
        .map(|(c, t)| (c.parse::<usize>().unwrap(), t.parse::<usize>().unwrap()));
    let (correct, total) = counts.unwrap_or_else(|| panic!("no correct/total in {out:?}"));
    assert_eq!(total, 6, "{out}");
    assert!(correct >= 4, "the committed weights: {out}");
    assert!(out.contains("(Cornell layout)"), "{out}");
    // The same scenes in the Jacquard layout give the same score.
    let jacquard = dir.join("jacquard").display().to_string();
    let (ok, out, err) = grasp_cli(&[
        "grasp",
        "gen-synth",
        "--out",
        &jacquard,
        "--n",
        "6",
        "--seed",
        "1000",
        "--layout",
        "jacquard",
    ]);
    assert!(ok, "{out}{err}");
    let (ok, out, err) = grasp_cli(&["grasp", "eval", "--data", &jacquard]);
    assert!(ok, "{out}{err}");
    assert!(
        out.starts_with(&format!("all images: {correct}/6 ")) && out.contains("(Jacquard layout)"),
        "{out}"
    );

    // `detect --json`: corners in Cornell order, the first edge the opening, best first.
    let depth = std::fs::read_dir(data.join("01"))
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .find(|path| path.to_string_lossy().ends_with("d.tiff"))
        .expect("a pcdNNNNd.tiff");
    let depth_arg = depth.display().to_string();
    let (ok, out, err) = grasp_cli(&[
        "grasp",
        "detect",
        "--depth",
        &depth_arg,
        "--json",
        "--n",
        "3",
        "--intrinsics",
        "580,580,319.5,239.5",
    ]);
    assert!(ok, "{out}{err}");
    let report: serde_json::Value = serde_json::from_str(&out).expect("detect prints JSON");
    assert_eq!(report["image"]["width"], 640);
    assert_eq!(report["image"]["height"], 480);
    let grasps = report["grasps"].as_array().expect("a grasps array");
    assert!(!grasps.is_empty() && grasps.len() <= 3, "{out}");
    let number = |value: &serde_json::Value| value.as_f64().expect("a number");
    let mut previous_quality = f64::INFINITY;
    for grasp in grasps {
        let corners: Vec<[f64; 2]> = grasp["corners"]
            .as_array()
            .expect("corners")
            .iter()
            .map(|p| [number(&p[0]), number(&p[1])])
            .collect();
        assert_eq!(corners.len(), 4, "{grasp}");
        let edge = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        assert!((edge(corners[0], corners[1]) - number(&grasp["length_px"])).abs() < 0.01);
        assert!((edge(corners[1], corners[2]) - number(&grasp["width_px"])).abs() < 0.01);
        let mean_x = corners.iter().map(|p| p[0]).sum::<f64>() / 4.0;
        assert!(
            (mean_x - number(&grasp["center"][0])).abs() < 0.01,
            "{grasp}"
        );
        let closing = (-(corners[1][1] - corners[0][1])).atan2(corners[1][0] - corners[0][0]);
        let angle = number(&grasp["angle_rad"]);
        let turn = (closing - angle).rem_euclid(std::f64::consts::PI);
        assert!(
            !(1e-3..=std::f64::consts::PI - 1e-3).contains(&turn),
            "{grasp}"
        );
        assert!((-std::f64::consts::FRAC_PI_2..std::f64::consts::FRAC_PI_2).contains(&angle));
        let quality = number(&grasp["quality"]);
        assert!(quality <= previous_quality, "best first: {out}");
        previous_quality = quality;
        // The scene's table is 0.6–0.7 m from the camera; a grasp sits on it or nearer.
        let z = number(&grasp["grasp_3d"]["position_m"][2]);
        assert!((0.3..0.75).contains(&z), "{grasp}");
    }

    // Malformed depth files and weights are refused, naming the file.
    let junk = dir.join("junk.tiff");
    std::fs::write(&junk, b"not a tiff").unwrap();
    let junk_arg = junk.display().to_string();
    let (ok, _, err) = grasp_cli(&["grasp", "detect", "--depth", &junk_arg, "--json"]);
    assert!(!ok && err.contains("junk.tiff"), "{err}");
    let (ok, _, err) = grasp_cli(&[
        "grasp",
        "detect",
        "--depth",
        &depth_arg,
        "--weights",
        &junk_arg,
        "--json",
    ]);
    assert!(!ok && err.contains("junk.tiff"), "{err}");

    // `train` at a chosen input size writes weights whose sidecar records that size, and
    // `detect` runs them; a size the network cannot take is refused before training.
    let weights = dir.join("tiny.safetensors");
    let weights_arg = weights.display().to_string();
    let (ok, out, err) = grasp_cli(&[
        "grasp",
        "train",
        "--out",
        &weights_arg,
        "--steps",
        "4",
        "--eval-every",
        "2",
        "--validation",
        "2",
        "--input-size",
        "32",
        "--crop-px",
        "200",
    ]);
    assert!(ok, "{out}{err}");
    assert!(out.contains("best: step"), "{out}");
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(weights.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(sidecar["model"]["input_size"], 32, "{sidecar}");
    assert_eq!(sidecar["model"]["crop_px"], 200, "{sidecar}");
    let (ok, out, err) = grasp_cli(&[
        "grasp",
        "detect",
        "--depth",
        &depth_arg,
        "--weights",
        &weights_arg,
    ]);
    assert!(ok, "{out}{err}");
    let (ok, _, err) = grasp_cli(&[
        "grasp",
        "train",
        "--out",
        &weights_arg,
        "--steps",
        "4",
        "--input-size",
        "30",
    ]);
    assert!(!ok && err.contains("multiple of 8"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
