//! Tests of the classifier: schemas, Foxglove types, link transforms, unknown keys.

use asha_protocol::media::{AudioCodec, AudioPacket, StereoLayout, VideoCodec, VideoFrame};
use asha_protocol::robot_to_operator::{JointSample, JointState};
use asha_protocol::{Header, KeySpace, RobotId};
use foxglove::Decode;
use foxglove::messages::{CompressedAudio, CompressedVideo, FrameTransforms};

use super::*;

const STAMP_US: u64 = 1_765_000_000_123_456;

fn classifier() -> Classifier {
    Classifier::new(
        KeySpace::new(RobotId::new("r1").unwrap()),
        Some(crate::config::robot::DEFAULT_URDF),
    )
}

fn one(classifier: &mut Classifier, key: &str, payload: &[u8]) -> Vec<Entry> {
    let mut out = Vec::new();
    classifier.classify(key, payload, 42, &mut out);
    out
}

#[test]
fn json_streams_keep_their_bytes_and_get_the_protocol_schema() {
    let mut classifier = classifier();
    let state = JointState {
        header: Header::new(7, STAMP_US),
        joints: vec![JointSample {
            name: "R_elbow_pitch_joint".into(),
            position: 0.5,
            velocity: 0.0,
            effort: 0.0,
            temperature_c: 30.0,
            health: Vec::new(),
            commanded: 0.5,
        }],
    };
    let bytes = asha_protocol::encode(&state).unwrap();
    let entries = one(&mut classifier, "asha/r1/robot/joint_state", &bytes);
    assert_eq!(entries.len(), 2, "the state and its link transforms");
    let json = &entries[0];
    assert_eq!(json.data, bytes);
    assert_eq!(json.sequence, 7);
    assert_eq!(json.log_time_ns, 42);
    assert_eq!(json.publish_time_ns, STAMP_US * 1000);
    let spec = classifier.channel(json.channel);
    assert_eq!(spec.topic, "robot/joint_state");
    assert_eq!(spec.message_encoding, "json");
    let schema = spec.schema.as_ref().unwrap();
    assert_eq!(schema.name, "asha.JointState");
    assert_eq!(schema.encoding, "jsonschema");

    let tf = &entries[1];
    let spec = classifier.channel(tf.channel);
    assert_eq!(spec.topic, TF_TOPIC);
    assert_eq!(
        spec.schema.as_ref().unwrap().name,
        "foxglove.FrameTransforms"
    );
    let transforms = FrameTransforms::decode(tf.data.as_slice()).unwrap();
    assert!(transforms.transforms.len() > 10);
    assert!(
        transforms
            .transforms
            .iter()
            .any(|t| t.child_frame_id.contains("elbow") || t.parent_frame_id.contains("elbow"))
    );
}

#[test]
fn h264_video_becomes_compressed_video() {
    let mut classifier = classifier();
    let frame = VideoFrame {
        seq: 3,
        stamp_us: STAMP_US,
        codec: VideoCodec::H264,
        keyframe: true,
        layout: StereoLayout::SideBySide,
        width: 2560,
        height: 720,
        payload: vec![0, 0, 0, 1, 0x67, 1, 2, 3],
    };
    let entries = one(
        &mut classifier,
        "asha/r1/robot/video/head_stereo",
        &frame.encode().unwrap(),
    );
    assert_eq!(entries.len(), 1);
    let spec = classifier.channel(entries[0].channel);
    assert_eq!(spec.topic, "robot/video/head_stereo");
    assert_eq!(spec.message_encoding, "protobuf");
    assert_eq!(
        spec.schema.as_ref().unwrap().name,
        "foxglove.CompressedVideo"
    );
    assert_eq!(spec.metadata["asha.width"], "2560");
    let video = CompressedVideo::decode(entries[0].data.as_slice()).unwrap();
    assert_eq!(video.format, "h264");
    assert_eq!(video.frame_id, "head_stereo");
    assert_eq!(&video.data[..], &frame.payload[..]);
    assert_eq!(entries[0].publish_time_ns, STAMP_US * 1000);
    assert_eq!(entries[0].sequence, 3);
}

#[test]
fn opus_audio_becomes_compressed_audio() {
    let mut classifier = classifier();
    let packet = AudioPacket {
        seq: 9,
        stamp_us: STAMP_US,
        codec: AudioCodec::Opus,
        channels: 1,
        samples: 960,
        sample_rate_hz: 48_000,
        payload: vec![0xf8, 1, 2],
    };
    let entries = one(
        &mut classifier,
        "asha/r1/operator/audio",
        &packet.encode().unwrap(),
    );
    let spec = classifier.channel(entries[0].channel);
    assert_eq!(
        spec.schema.as_ref().unwrap().name,
        "foxglove.CompressedAudio"
    );
    let audio = CompressedAudio::decode(entries[0].data.as_slice()).unwrap();
    assert_eq!(audio.format, "opus");
    assert_eq!(&audio.data[..], &[0xf8, 1, 2]);
}

#[test]
fn unknown_keys_and_undecodable_media_are_kept_as_received() {
    let mut classifier = classifier();
    // A stream this build does not know (depth from a newer server): kept byte for byte.
    let mut depth = b"ASHM".to_vec();
    depth.extend_from_slice(&[1, 1, 1, 9, 0, 0, 0, 0]);
    depth.extend_from_slice(&5u64.to_le_bytes());
    depth.extend_from_slice(&STAMP_US.to_le_bytes());
    depth.extend_from_slice(&[0; 12]);
    let entries = one(&mut classifier, "asha/r1/robot/depth/head_stereo", &depth);
    let spec = classifier.channel(entries[0].channel);
    assert_eq!(spec.topic, "robot/depth/head_stereo");
    assert_eq!(spec.message_encoding, MEDIA_ENCODING);
    assert_eq!(entries[0].data, depth);
    assert_eq!(entries[0].sequence, 5);
    assert_eq!(entries[0].publish_time_ns, STAMP_US * 1000);
    assert_eq!(classifier.counts().undecoded_media, 1);

    let entries = one(&mut classifier, "asha/r1/robot/new_thing", br#"{"a":1}"#);
    let spec = classifier.channel(entries[0].channel);
    assert_eq!(spec.message_encoding, "json");
    assert!(spec.schema.is_none());
    assert_eq!(entries[0].publish_time_ns, 42);

    let entries = one(&mut classifier, "asha/r1/robot/blob", &[0xff, 0x00]);
    assert_eq!(
        classifier.channel(entries[0].channel).message_encoding,
        BINARY_ENCODING
    );

    assert!(one(&mut classifier, "asha/r2/robot/status", b"{}").is_empty());
    assert_eq!(classifier.counts().foreign_keys, 1);
}

#[test]
fn one_channel_per_key() {
    let mut classifier = classifier();
    for _ in 0..3 {
        one(&mut classifier, "asha/r1/robot/events", br#"{"x":1}"#);
        one(&mut classifier, "asha/r1/robot/status", br#"{"x":1}"#);
    }
    assert_eq!(classifier.channels().len(), 2);
}
