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
