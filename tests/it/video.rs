//! The robot's camera end to end: `asha-server demo --no-operator` publishes the pattern camera
//! on `robot/video/head_stereo`; Zenoh clients on loopback join late and must see a keyframe
//! (SPS/PPS + IDR) within a second: the first through the publisher's matching listener, a
//! second one (while the first still watches) through `request_keyframe`.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use asha_protocol::media::{StereoLayout, VideoCodec, VideoFrame};
use asha_protocol::operator_to_robot::Command;
use asha_protocol::robot_to_operator::{CommandOutcome, Status};
use asha_tests::Client;

const CAMERA: &str = "head_stereo";
const WAIT: Duration = Duration::from_secs(30);

async fn connect(endpoint: &str, client_id: &str) -> Client {
    let deadline = Instant::now() + WAIT;
    loop {
        if let Ok(client) = Client::connect(endpoint, client_id).await {
            return client;
        }
        assert!(Instant::now() < deadline, "robot did not come up");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// Subscribes to the camera; every decoded frame arrives with its arrival time.
async fn watch(
    client: &Client,
) -> (
    zenoh::pubsub::Subscriber<()>,
    mpsc::Receiver<(Instant, VideoFrame)>,
) {
    let (tx, rx) = mpsc::channel();
    let subscriber = client
        .session
        .declare_subscriber(client.keys.video(CAMERA).unwrap())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let frame = VideoFrame::decode(&bytes).expect("valid media frame");
            let _ = tx.send((Instant::now(), frame));
        })
        .await
        .unwrap();
    (subscriber, rx)
}

fn first_keyframe(frames: &mpsc::Receiver<(Instant, VideoFrame)>, since: Instant) -> Duration {
    loop {
        let (at, frame) = frames
            .recv_timeout(Duration::from_secs(5))
            .expect("video frames arrive");
        assert_eq!(frame.codec, VideoCodec::H264);
        assert_eq!((frame.width, frame.height), (2560, 720));
        assert_eq!(frame.layout, StereoLayout::SideBySide);
        if frame.keyframe {
            assert_eq!(
                &frame.payload[..5],
                &[0, 0, 0, 1, 0x67],
                "a keyframe starts with its SPS"
            );
            return at - since;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn late_joiners_see_a_keyframe_within_one_second() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot_with(90, &[]);
    let mut first = connect(&endpoint, "viewer-1").await;
    // The camera has been running with nobody watching for a while (past any startup keyframe).
    let status = first.subscribe::<Status>().await.unwrap();
    let streaming = status.wait_for(WAIT, |status| {
        status
            .cameras
            .iter()
            .any(|camera| camera.name == CAMERA && camera.published > 60)
    });
    assert!(streaming.is_some(), "the camera never published 60 frames");

    let since = Instant::now();
    let (_first_video, first_frames) = watch(&first).await;
    let waited = first_keyframe(&first_frames, since);
    assert!(
        waited < Duration::from_secs(1),
        "first viewer waited {waited:?} for a keyframe"
    );

    // A second viewer joins while the first still watches: no matching change, so it asks.
    let mut second = connect(&endpoint, "viewer-2").await;
    tokio::time::sleep(Duration::from_millis(400)).await;
    let since = Instant::now();
    let (_second_video, second_frames) = watch(&second).await;
    let reply = second
        .command(Command::RequestKeyframe {
            camera: CAMERA.to_owned(),
        })
        .await
        .unwrap();
    assert_eq!(reply.outcome, CommandOutcome::Accepted);
    let waited = first_keyframe(&second_frames, since);
    assert!(
        waited < Duration::from_secs(1),
        "second viewer waited {waited:?} for a keyframe"
    );

    // The media side answers with the real outcome: no such camera.
    let reply = first
        .command(Command::RequestKeyframe {
            camera: "no_such_camera".to_owned(),
        })
        .await
        .unwrap();
    match reply.outcome {
        CommandOutcome::Rejected { code, reason } => {
            assert_eq!(code, "invalid");
            assert!(reason.contains("no_such_camera"), "{reason}");
        }
        other => panic!("unknown camera accepted: {other:?}"),
    }
}
