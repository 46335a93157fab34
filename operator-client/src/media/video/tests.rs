//! The decoder thread with bad input: it counts and carries on.

use std::time::{Duration, Instant};

use asha_protocol::media::{StereoLayout, VideoCodec, VideoFrame};

use super::VideoReceiver;

const STAMP: u64 = 1_765_000_000_000_000;

fn wait_for(receiver: &VideoReceiver, done: impl Fn(&super::stats::VideoStats) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if done(&receiver.stats()) {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("timed out: {:?}", *receiver.stats());
}

fn h264(keyframe: bool, payload: Vec<u8>) -> Vec<u8> {
    VideoFrame {
        seq: 1,
        stamp_us: STAMP,
        codec: VideoCodec::H264,
        keyframe,
        layout: StereoLayout::Mono,
        width: 64,
        height: 64,
        payload,
    }
    .encode()
    .unwrap()
}

/// One real 64×64 IDR from OpenH264 with a stamp in its pixels (a 640-wide view is needed for a
/// full stamp, so this one carries none: latency is then simply not measured).
fn keyframe() -> Vec<u8> {
    use openh264::encoder::Encoder;
    use openh264::formats::YUVBuffer;
    let mut encoder = Encoder::new().unwrap();
    let yuv = YUVBuffer::new(64, 64);
    let unit = encoder.encode(&yuv).unwrap().to_vec();
    h264(true, unit)
}

#[test]
fn bad_frames_are_counted_and_the_decoder_carries_on() {
    let receiver = VideoReceiver::start("head_stereo", None).unwrap();
    let good = keyframe();
    // Truncated header, truncated payload, oversized length, garbage, then H.264 garbage.
    receiver.push(good[..20].to_vec());
    receiver.push(good[..good.len() - 3].to_vec());
    let mut oversized = good.clone();
    oversized[36..40].copy_from_slice(&u32::MAX.to_le_bytes());
    receiver.push(oversized);
    wait_for(&receiver, |stats| stats.received == 3);
    receiver.push(vec![0xAB; 3000]);
    receiver.push(h264(true, vec![0, 0, 0, 1, 0x65, 0xff, 0x00, 0x13, 0x37]));
    wait_for(&receiver, |stats| stats.received == 5);
    receiver.push(good.clone());
    wait_for(&receiver, |stats| stats.decoded == 1);
    let stats = receiver.stats();
    assert_eq!(stats.bad_frames, 4, "{stats:?}");
    assert!(stats.decode_errors <= 1, "{stats:?}");
    assert_eq!(stats.size, Some((64, 64)));
}

#[test]
fn a_p_frame_before_any_keyframe_asks_for_one() {
    let receiver = VideoReceiver::start("head_stereo", None).unwrap();
    receiver.push(h264(false, vec![0, 0, 0, 1, 0x41, 0x9a]));
    wait_for(&receiver, |stats| stats.received == 1);
    assert!(receiver.take_keyframe_request());
    assert!(!receiver.take_keyframe_request());
    assert_eq!(receiver.stats().decoded, 0);
}

#[test]
fn a_gap_in_seq_waits_for_the_next_keyframe_instead_of_decoding_a_broken_stream() {
    use openh264::encoder::{Encoder, FrameType};
    use openh264::formats::YUVBuffer;
    // One IDR and five P frames of a changing 64×64 picture, numbered 0..=5.
    let mut encoder = Encoder::new().unwrap();
    let units: Vec<Vec<u8>> = (0..6u64)
        .map(|seq| {
            let mut yuv = vec![128u8; 64 * 64 * 3 / 2];
            yuv[..64 * 64].fill(40 + 30 * seq as u8);
            let unit = encoder.encode(&YUVBuffer::from_vec(yuv, 64, 64)).unwrap();
            let keyframe = matches!(unit.frame_type(), FrameType::IDR | FrameType::I);
            assert_eq!(keyframe, seq == 0, "frame {seq}");
            VideoFrame {
                seq,
                ..VideoFrame::decode(&h264(keyframe, unit.to_vec())).unwrap()
            }
            .encode()
            .unwrap()
        })
        .collect();
    let receiver = VideoReceiver::start("head_stereo", None).unwrap();
    // Frame 3 is lost: 4 and 5 must not reach the decoder.
    for (pushed, seq) in [0, 1, 2, 4, 5].into_iter().enumerate() {
        receiver.push(units[seq].clone());
        wait_for(&receiver, |stats| stats.received == pushed as u64 + 1);
    }
    let stats = receiver.stats().clone();
    assert_eq!(
        (stats.decoded, stats.gaps, stats.decode_errors),
        (3, 1, 0),
        "{stats:?}"
    );
    assert!(receiver.take_keyframe_request());
    // The next keyframe decodes again.
    receiver.push(keyframe());
    wait_for(&receiver, |stats| stats.decoded == 4);
}
