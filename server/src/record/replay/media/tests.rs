//! Tests of rebuilding media frames: what the classifier wrote for a frame rebuilds into the
//! frame the robot published, with the header fields the Foxglove messages do not carry.

use std::collections::BTreeMap;

use asha_protocol::media::{AudioCodec, AudioPacket, StereoLayout, VideoCodec, VideoFrame};
use asha_protocol::{KeySpace, RobotId};

use super::super::super::classify::Classifier;
use super::super::super::reader::ChannelInfo;
use super::*;

const STAMP_US: u64 = 1_765_000_000_123_456;

/// Classifies `payload` on `key` and gives the channel as a reader would see it, with the entry.
fn recorded(key: &str, payload: &[u8]) -> (ChannelInfo, super::super::super::classify::Entry) {
    let mut classifier = Classifier::new(KeySpace::new(RobotId::new("r1").unwrap()), None);
    let mut out = Vec::new();
    classifier.classify(key, payload, 42, &mut out);
    let entry = out.remove(0);
    let spec = classifier.channel(entry.channel);
    let channel = ChannelInfo {
        id: 1,
        topic: spec.topic.clone(),
        message_encoding: spec.message_encoding.clone(),
        schema_name: spec.schema.as_ref().map(|schema| schema.name.clone()),
        schema_encoding: spec.schema.as_ref().map(|schema| schema.encoding.clone()),
        schema_bytes: 1,
        metadata: spec.metadata.clone(),
    };
    (channel, entry)
}

fn restored(key: &str, published: &[u8]) -> Vec<u8> {
    let (channel, entry) = recorded(key, published);
    Restore::for_channel(&channel)
        .expect("republishable")
        .payload(&entry.data, entry.sequence, entry.publish_time_ns)
        .expect("rebuilds")
}

fn h264(keyframe: bool, payload: Vec<u8>) -> VideoFrame {
    VideoFrame {
        seq: 3,
        stamp_us: STAMP_US,
        codec: VideoCodec::H264,
        keyframe,
        layout: StereoLayout::SideBySide,
        width: 2560,
        height: 720,
        payload,
    }
}

#[test]
fn h264_key_and_delta_frames_rebuild_byte_for_byte() {
    // SPS, PPS, IDR slice: a key frame; a lone non-IDR slice (type 1): a delta frame.
    let key = h264(
        true,
        vec![
            0, 0, 0, 1, 0x67, 9, 9, 0, 0, 0, 1, 0x68, 8, 0, 0, 1, 0x65, 7, 7,
        ],
    );
    let delta = h264(false, vec![0, 0, 0, 1, 0x41, 5, 5, 5]);
    for frame in [key, delta] {
        let published = frame.encode().unwrap();
        assert_eq!(
            restored("asha/r1/robot/video/head_stereo", &published),
            published
        );
    }
}

#[test]
fn jpeg_previews_rebuild() {
    let frame = VideoFrame {
        codec: VideoCodec::Jpeg,
        keyframe: true,
        layout: StereoLayout::Mono,
        width: 640,
        height: 360,
        ..h264(true, vec![0xff, 0xd8, 0xff, 0xd9])
    };
    let published = frame.encode().unwrap();
    assert_eq!(
        restored("asha/r1/robot/preview/head_stereo", &published),
        published
    );
}

#[test]
fn opus_and_pcm_audio_rebuild() {
    let opus = AudioPacket {
        seq: 9,
        stamp_us: STAMP_US,
        codec: AudioCodec::Opus,
        channels: 1,
        samples: 960,
        sample_rate_hz: 48_000,
        // TOC: configuration 31 (CELT fullband, 20 ms), code 0 (one frame).
        payload: vec![0xf8, 1, 2],
    };
    let pcm = AudioPacket {
        codec: AudioCodec::PcmS16le,
        channels: 2,
        samples: 3,
        payload: vec![0; 12],
        ..opus.clone()
    };
    for packet in [opus, pcm] {
        let published = packet.encode().unwrap();
        assert_eq!(restored("asha/r1/robot/audio", &published), published);
    }
}

#[cfg(feature = "media")]
#[test]
fn real_opus_packets_give_their_sample_count() {
    let mut encoder =
        asha_audio::codec::AudioEncoder::new(&asha_audio::codec::EncoderSettings::default())
            .unwrap();
    let tone: Vec<f32> = (0..960).map(|n| (n as f32 * 0.05).sin() * 0.3).collect();
    for _ in 0..5 {
        let packet = encoder.encode(&tone, STAMP_US).unwrap();
        assert_eq!(opus_samples(&packet.payload, 48_000), Some(960));
        assert_eq!(opus_samples(&packet.payload, 16_000), Some(320));
    }
}

#[test]
fn opus_toc_durations_and_counts() {
    // SILK 10/20/40/60 ms, hybrid 10/20 ms, CELT 2.5/5/10/20 ms at 48 kHz, one frame each.
    for (config, samples) in [
        (0u8, 480),
        (1, 960),
        (2, 1920),
        (3, 2880),
        (12, 480),
        (13, 960),
        (16, 120),
        (17, 240),
        (18, 480),
        (19, 960),
    ] {
        assert_eq!(
            opus_samples(&[config << 3], 48_000),
            Some(samples),
            "{config}"
        );
    }
    // Code 1 and 2: two frames; code 3: the count byte's low six bits.
    assert_eq!(opus_samples(&[(19 << 3) | 1], 48_000), Some(1920));
    assert_eq!(opus_samples(&[(19 << 3) | 2], 48_000), Some(1920));
    assert_eq!(opus_samples(&[(16 << 3) | 3, 0x83], 48_000), Some(360));
    assert_eq!(opus_samples(&[(16 << 3) | 3], 48_000), None);
    assert_eq!(opus_samples(&[], 48_000), None);
}

#[test]
fn key_frames_are_found_by_their_nal_units() {
    assert!(h264_decodes_alone(&[0, 0, 1, 0x65, 1]));
    assert!(h264_decodes_alone(&[0, 0, 0, 1, 0x67, 1]));
    assert!(!h264_decodes_alone(&[0, 0, 0, 1, 0x41, 0x65]));
    assert!(!h264_decodes_alone(&[0x65, 0x67]));
    assert!(!h264_decodes_alone(&[]));
}

#[test]
fn channels_without_geometry_or_derived_are_not_republished() {
    let published = h264(true, vec![0, 0, 1, 0x65]).encode().unwrap();
    let (mut channel, _) = recorded("asha/r1/robot/video/head_stereo", &published);
    channel.metadata.remove("asha.width");
    assert_eq!(Restore::for_channel(&channel), None);
    let derived = ChannelInfo {
        topic: "derived/tf".into(),
        message_encoding: "protobuf".into(),
        schema_name: Some("foxglove.FrameTransforms".into()),
        metadata: BTreeMap::new(),
        ..channel
    };
    assert_eq!(Restore::for_channel(&derived), None);
}

#[test]
fn corrupt_recorded_media_is_an_error_not_a_panic() {
    let published = h264(true, vec![0, 0, 1, 0x65]).encode().unwrap();
    let (channel, entry) = recorded("asha/r1/robot/video/head_stereo", &published);
    let restore = Restore::for_channel(&channel).unwrap();
    for cut in 0..entry.data.len() {
        let _ = restore.payload(&entry.data[..cut], 1, 0);
    }
    assert!(restore.payload(&[0xff; 7], 1, 0).is_err());
    // An empty CompressedVideo (no data) rebuilds into a frame a receiver refuses.
    assert!(restore.payload(&[], 1, 0).is_err());
}
