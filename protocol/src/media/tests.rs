//! Golden vectors and property tests of the binary media framing.

use proptest::prelude::*;

use super::*;

const STAMP: u64 = 1_765_000_000_000_000;

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn video() -> VideoFrame {
    VideoFrame {
        seq: 7,
        stamp_us: STAMP,
        codec: VideoCodec::H264,
        keyframe: true,
        layout: StereoLayout::SideBySide,
        width: 2560,
        height: 720,
        payload: vec![0, 0, 0, 1, 0x67],
    }
}

fn audio() -> AudioPacket {
    AudioPacket {
        seq: 3,
        stamp_us: STAMP,
        codec: AudioCodec::Opus,
        channels: 1,
        samples: 960,
        sample_rate_hz: 48_000,
        payload: vec![0xfc, 0xff, 0xfe],
    }
}

#[test]
fn golden_video_frame() {
    let bytes = video().encode().unwrap();
    expect_test::expect!["41 53 48 4d 01 02 01 01 03 00 00 00 07 00 00 00 00 00 00 00 00 50 07 16 42 45 06 00 00 0a d0 02 00 00 00 00 05 00 00 00 00 00 00 01 67"].assert_eq(&hex(&bytes));
    assert_eq!(VideoFrame::decode(&bytes).unwrap(), video());
}

#[test]
fn golden_audio_packet() {
    let bytes = audio().encode().unwrap();
    expect_test::expect!["41 53 48 4d 01 02 02 01 00 00 00 00 03 00 00 00 00 00 00 00 00 50 07 16 42 45 06 00 01 00 c0 03 80 bb 00 00 03 00 00 00 fc ff fe"].assert_eq(&hex(&bytes));
    assert_eq!(AudioPacket::decode(&bytes).unwrap(), audio());
}

/// The media golden vectors of protocol 1.0, byte for byte: a 1.1 receiver still reads them.
#[test]
fn protocol_1_0_media_vectors_still_decode() {
    fn bytes(hex: &str) -> Vec<u8> {
        hex.split(' ')
            .map(|byte| u8::from_str_radix(byte, 16).unwrap())
            .collect()
    }
    let video = VideoFrame::decode(&bytes("41 53 48 4d 01 00 01 01 03 00 00 00 07 00 00 00 00 00 00 00 00 50 07 16 42 45 06 00 00 0a d0 02 00 00 00 00 05 00 00 00 00 00 00 01 67")).unwrap();
    assert_eq!(video, self::video());
    let audio = AudioPacket::decode(&bytes("41 53 48 4d 01 00 02 01 00 00 00 00 03 00 00 00 00 00 00 00 00 50 07 16 42 45 06 00 01 00 c0 03 80 bb 00 00 03 00 00 00 fc ff fe")).unwrap();
    assert_eq!(audio, self::audio());
}

#[test]
fn decode_rejects_truncated_and_trailing() {
    let bytes = video().encode().unwrap();
    assert!(matches!(
        VideoFrame::decode(&bytes[..bytes.len() - 1]),
        Err(MediaError::Truncated { .. })
    ));
    assert!(matches!(
        VideoFrame::decode(&bytes[..10]),
        Err(MediaError::Truncated { .. })
    ));
    let mut longer = bytes.clone();
    longer.push(0);
    assert_eq!(
        VideoFrame::decode(&longer),
        Err(MediaError::TrailingBytes { extra: 1 })
    );
}

#[test]
fn decode_rejects_wrong_kind_magic_and_version() {
    let bytes = audio().encode().unwrap();
    assert_eq!(
        VideoFrame::decode(&bytes),
        Err(MediaError::WrongKind { kind: 2 })
    );
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert_eq!(AudioPacket::decode(&bad), Err(MediaError::BadMagic));
    let mut bad = bytes.clone();
    bad[4] = 9;
    assert!(matches!(
        AudioPacket::decode(&bad),
        Err(MediaError::UnsupportedVersion { .. })
    ));
}

#[test]
fn decode_rejects_oversized_declared_length() {
    let mut bytes = audio().encode().unwrap();
    bytes[36..40].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        AudioPacket::decode(&bytes),
        Err(MediaError::Oversized { .. })
    ));
}

#[test]
fn encode_rejects_bad_formats() {
    assert!(
        AudioPacket {
            sample_rate_hz: 44_100,
            ..audio()
        }
        .encode()
        .is_err()
    );
    assert!(
        AudioPacket {
            channels: 3,
            ..audio()
        }
        .encode()
        .is_err()
    );
    assert!(
        VideoFrame {
            width: 0,
            ..video()
        }
        .encode()
        .is_err()
    );
    assert!(
        VideoFrame {
            stamp_us: 0,
            ..video()
        }
        .encode()
        .is_err()
    );
    let pcm = AudioPacket {
        codec: AudioCodec::PcmS16le,
        samples: 2,
        payload: vec![0; 4],
        ..audio()
    };
    assert!(pcm.encode().is_ok());
    assert!(
        AudioPacket {
            payload: vec![0; 3],
            ..pcm
        }
        .encode()
        .is_err()
    );
}

proptest! {
    #[test]
    fn video_round_trips(seq: u64, keyframe: bool, width in 1u16..=8192, height in 1u16..=8192,
                         payload in proptest::collection::vec(any::<u8>(), 0..300)) {
        let frame = VideoFrame { seq, keyframe, width, height, payload, ..video() };
        prop_assert_eq!(VideoFrame::decode(&frame.encode().unwrap()).unwrap(), frame);
    }

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let _ = VideoFrame::decode(&bytes);
        let _ = AudioPacket::decode(&bytes);
    }

    #[test]
    fn random_headers_never_panic(mut bytes in proptest::collection::vec(any::<u8>(), 40..120)) {
        bytes[..4].copy_from_slice(&MAGIC);
        bytes[4] = 1;
        let _ = VideoFrame::decode(&bytes);
        let _ = AudioPacket::decode(&bytes);
    }
}

fn depth() -> VideoFrame {
    VideoFrame {
        seq: 2,
        stamp_us: STAMP,
        codec: VideoCodec::Depth16,
        keyframe: true,
        layout: StereoLayout::Mono,
        width: 2,
        height: 1,
        payload: vec![0xe8, 0x03, 0x00, 0x00],
    }
}

#[test]
fn golden_depth_frame() {
    let bytes = depth().encode().unwrap();
    expect_test::expect!["41 53 48 4d 01 02 01 04 01 00 00 00 02 00 00 00 00 00 00 00 00 50 07 16 42 45 06 00 02 00 01 00 00 00 00 00 04 00 00 00 e8 03 00 00"].assert_eq(&hex(&bytes));
    assert_eq!(VideoFrame::decode(&bytes).unwrap(), depth());
}

#[test]
fn depth_frames_must_hold_two_bytes_per_pixel_in_one_view() {
    let mut short = depth();
    short.payload.pop();
    assert!(matches!(short.encode(), Err(MediaError::BadFormat { .. })));
    let mut stereo = depth();
    stereo.layout = StereoLayout::SideBySide;
    assert!(matches!(stereo.encode(), Err(MediaError::BadFormat { .. })));
    // What the encoder refuses, the decoder rejects: patch the length out of a good frame.
    let mut bytes = depth().encode().unwrap();
    bytes.pop();
    bytes[36] = 3;
    assert!(matches!(
        VideoFrame::decode(&bytes),
        Err(MediaError::BadFormat { .. })
    ));
}
