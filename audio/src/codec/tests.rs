//! Tests of the Opus wrapper: a tone keeps its frequency, loss is concealed, bad packets are refused.

use super::*;
use crate::jitter::{JitterBuffer, JitterSettings};

const STAMP_US: u64 = 1_700_000_000_000_000;

fn tone(frequency_hz: f64, n_frames: usize) -> Vec<f32> {
    (0..n_frames * FRAME_SAMPLES)
        .map(|i| {
            (0.5 * (2.0 * std::f64::consts::PI * frequency_hz * i as f64
                / f64::from(SAMPLE_RATE_HZ))
            .sin()) as f32
        })
        .collect()
}

/// Frequency from upward zero crossings, Hz.
fn zero_crossing_hz(samples: &[f32]) -> f64 {
    let crossings = samples
        .windows(2)
        .filter(|pair| pair[0] < 0.0 && pair[1] >= 0.0)
        .count();
    crossings as f64 * f64::from(SAMPLE_RATE_HZ) / samples.len() as f64
}

fn rms(samples: &[f32]) -> f64 {
    (samples.iter().map(|s| f64::from(*s).powi(2)).sum::<f64>() / samples.len().max(1) as f64)
        .sqrt()
}

/// Encodes `signal`, drops every packet for which `drop(seq)` holds, plays it through a jitter
/// buffer and returns the decoded signal and the decoder's counters.
fn round_trip(signal: &[f32], drop: impl Fn(u64) -> bool) -> (Vec<f32>, DecodeStats) {
    round_trip_at_depth(signal, drop, 2)
}

/// [`round_trip`] with a jitter buffer pre-buffering `depth_packets`.
fn round_trip_at_depth(
    signal: &[f32],
    drop: impl Fn(u64) -> bool,
    depth_packets: usize,
) -> (Vec<f32>, DecodeStats) {
    let mut encoder = AudioEncoder::new(&EncoderSettings::default()).unwrap();
    let mut decoder = AudioDecoder::new().unwrap();
    let mut jitter = JitterBuffer::new(JitterSettings {
        depth_packets,
        max_packets: 6,
        ..JitterSettings::default()
    });
    let mut out = Vec::new();
    for (idx, frame) in signal.chunks_exact(FRAME_SAMPLES).enumerate() {
        let packet = encoder
            .encode(frame, STAMP_US + idx as u64 * FRAME_US)
            .unwrap();
        check_packet(&packet).unwrap();
        let wire = packet.encode().unwrap();
        let packet = AudioPacket::decode(&wire).unwrap();
        if !drop(packet.seq) {
            jitter.push(packet.seq, packet.payload);
        }
        if let Some(frame) = decoder.decode(&jitter.pop()) {
            out.extend_from_slice(frame);
        }
    }
    (out, decoder.stats())
}

#[test]
fn tone_round_trip_keeps_its_frequency() {
    let (out, stats) = round_trip(&tone(440.0, 100), |_| false);
    assert!(out.len() >= 98 * FRAME_SAMPLES);
    // Skip the codec's start-up (lookahead and the first frames).
    let measured = zero_crossing_hz(&out[10 * FRAME_SAMPLES..]);
    assert!((measured - 440.0).abs() < 5.0, "measured {measured} Hz");
    assert!(rms(&out[10 * FRAME_SAMPLES..]) > 0.2);
    assert_eq!(stats.concealed, 0);
}

#[test]
fn ten_percent_loss_keeps_the_stream_going() {
    let (out, stats) = round_trip(&tone(440.0, 200), |seq| seq % 10 == 5);
    // Every frame is played: lost ones are rebuilt by FEC or concealed.
    assert!(out.len() >= 198 * FRAME_SAMPLES, "{} samples", out.len());
    assert!(stats.fec + stats.concealed >= 19, "{stats:?}");
    let measured = zero_crossing_hz(&out[10 * FRAME_SAMPLES..]);
    assert!((measured - 440.0).abs() < 10.0, "measured {measured} Hz");
    // The lost frames are not silent.
    for lost in (15..200).step_by(10) {
        let at = (lost - 1) * FRAME_SAMPLES; // the jitter buffer delays playout by one frame
        assert!(
            rms(&out[at..at + FRAME_SAMPLES]) > 0.05,
            "frame {lost} silent"
        );
    }
}

#[test]
fn ten_percent_loss_keeps_the_stream_going_at_the_default_depth_of_one_packet() {
    let depth = JitterSettings::default().depth_packets;
    assert_eq!(depth, 1);
    let (out, stats) = round_trip_at_depth(&tone(440.0, 200), |seq| seq % 10 == 5, depth);
    // Every frame is played: with nothing buffered behind a lost packet there is no FEC, so
    // each lost frame is concealed, and the buffer restarts on the next packet.
    assert!(out.len() >= 199 * FRAME_SAMPLES, "{} samples", out.len());
    assert!(stats.concealed >= 19, "{stats:?}");
    let measured = zero_crossing_hz(&out[10 * FRAME_SAMPLES..]);
    assert!((measured - 440.0).abs() < 10.0, "measured {measured} Hz");
    for lost in (15..200).step_by(10) {
        let at = lost * FRAME_SAMPLES; // no pre-buffer delay at depth 1
        assert!(
            rms(&out[at..at + FRAME_SAMPLES]) > 0.05,
            "frame {lost} silent"
        );
    }
}

fn opus_packet() -> AudioPacket {
    let mut encoder = AudioEncoder::new(&EncoderSettings::default()).unwrap();
    encoder.encode(&tone(300.0, 1), STAMP_US).unwrap()
}

#[test]
fn check_rejects_wrong_header_fields() {
    let good = opus_packet();
    for (what, packet) in [
        (
            "channels",
            AudioPacket {
                channels: 2,
                ..good.clone()
            },
        ),
        (
            "rate",
            AudioPacket {
                sample_rate_hz: 16_000,
                ..good.clone()
            },
        ),
        (
            "samples",
            AudioPacket {
                samples: 480,
                ..good.clone()
            },
        ),
    ] {
        assert!(
            matches!(check_packet(&packet), Err(PacketRejection::Format { .. })),
            "{what}"
        );
    }
    let pcm = AudioPacket {
        codec: AudioCodec::PcmS16le,
        ..good.clone()
    };
    assert!(matches!(check_packet(&pcm), Err(PacketRejection::Codec(_))));
}

#[test]
fn check_rejects_garbage_and_long_opus_payloads() {
    let good = opus_packet();
    for payload in [vec![], vec![0xff, 0xff, 0xff], {
        // TOC 0xfb: CELT fullband 20 ms, code 3 (several frames); 6 frames = 120 ms.
        vec![0xfb, 0x06, 0, 0, 0, 0, 0, 0]
    }] {
        let packet = AudioPacket {
            payload,
            ..good.clone()
        };
        assert_eq!(check_packet(&packet), Err(PacketRejection::Payload));
    }
}

#[test]
fn undecodable_packet_is_concealed_and_counted() {
    let mut decoder = AudioDecoder::new().unwrap();
    let frame = decoder
        .decode(&Playout::Packet(vec![0xff; 3]))
        .map(<[f32]>::len);
    assert_eq!(frame, Some(FRAME_SAMPLES));
    assert_eq!(decoder.stats().undecodable, 1);
    assert!(decoder.decode(&Playout::<Vec<u8>>::Idle).is_none());
}

#[test]
fn encoder_refuses_a_short_frame() {
    let mut encoder = AudioEncoder::new(&EncoderSettings::default()).unwrap();
    assert!(matches!(
        encoder.encode(&[0.0; 480], STAMP_US),
        Err(CodecError::FrameLength { got: 480 })
    ));
}
