//! The pattern camera through the real OpenH264 encoder and decoder: the pictures match the
//! source and the stamp reads back; keyframes carry SPS/PPS and come on request.

use asha_protocol::media::StereoLayout;
use openh264::decoder::Decoder;
use openh264::formats::YUVSource;

use super::encoder::{EncoderSettings, H264Encoder};
use super::frame::I420Frame;
use super::pattern::{PatternScene, TABLE_MM, TABLE_OBJECTS};
use super::preview::encode_preview;

const STAMP0: u64 = 1_765_000_000_000_000;

fn settings() -> EncoderSettings {
    EncoderSettings {
        width: 2560,
        height: 720,
        fps: 30.0,
        bitrate_bps: 6_000_000,
        keyframe_every: 60,
    }
}

/// Luma PSNR of a decoded picture against the source, dB.
fn psnr(source: &I420Frame, decoded: &openh264::decoder::DecodedYUV<'_>) -> f64 {
    let (stride, _, _) = decoded.strides();
    let luma = decoded.y();
    let mut squared = 0f64;
    for row in 0..source.height {
        let a = &source.y[row * source.width..][..source.width];
        let b = &luma[row * stride..][..source.width];
        for (x, y) in a.iter().zip(b) {
            let diff = f64::from(*x) - f64::from(*y);
            squared += diff * diff;
        }
    }
    let mse = squared / (source.width * source.height) as f64;
    10.0 * (255.0f64 * 255.0 / mse.max(1e-9)).log10()
}

fn nal_types(unit: &[u8]) -> Vec<u8> {
    let mut types = Vec::new();
    let mut idx = 0;
    while idx + 4 < unit.len() {
        if unit[idx..idx + 4] == [0, 0, 0, 1] {
            types.push(unit[idx + 4] & 0x1f);
            idx += 4;
        } else {
            idx += 1;
        }
    }
    types
}

#[test]
fn decoded_pattern_frames_match_the_source_and_carry_their_stamp() {
    let scene = PatternScene::new(2560, 720, StereoLayout::SideBySide);
    let mut encoder = H264Encoder::new(settings()).unwrap();
    let mut decoder = Decoder::new().unwrap();
    let mut frame = I420Frame::new(2560, 720);
    let mut worst = f64::INFINITY;
    for counter in 1..=45u32 {
        let stamp_us = STAMP0 + u64::from(counter) * 33_333;
        scene.render(counter, stamp_us, &mut frame);
        assert_eq!(
            frame.read_stamp(1280).map(|stamp| stamp.counter),
            Some(counter)
        );
        if counter == 30 {
            encoder.force_keyframe();
        }
        let unit = encoder.encode(&frame).unwrap();
        assert!(!unit.bytes.is_empty(), "frame {counter} was skipped");
        let types = nal_types(&unit.bytes);
        if counter == 1 || counter == 30 {
            assert!(unit.keyframe, "frame {counter} should be a keyframe");
            assert_eq!(&types[..3], &[7, 8, 5], "keyframe NALs: {types:?}");
        } else {
            assert!(!unit.keyframe, "frame {counter} should be a P frame");
            assert!(types.iter().all(|&nal| nal == 1), "{types:?}");
        }
        let decoded = decoder
            .decode(&unit.bytes)
            .unwrap()
            .expect("a picture per access unit");
        assert_eq!(decoded.dimensions(), (2560, 720));
        worst = worst.min(psnr(&frame, &decoded));
        let (stride, _, _) = decoded.strides();
        let stamp = asha_protocol::stamp::read(asha_protocol::stamp::Luma {
            data: decoded.y(),
            stride,
            width: 1280,
            height: 720,
        })
        .expect("the stamp survives compression");
        assert_eq!(stamp.counter, counter);
        assert_eq!(stamp.stamp_us, stamp_us);
    }
    assert!(worst >= 30.0, "worst luma PSNR {worst:.1} dB");
}

#[test]
fn a_decoder_that_joins_late_decodes_from_the_next_keyframe() {
    let scene = PatternScene::new(1280, 720, StereoLayout::Mono);
    let mut encoder = H264Encoder::new(EncoderSettings {
        width: 1280,
        height: 720,
        bitrate_bps: 3_000_000,
        ..settings()
    })
    .unwrap();
    let mut frame = I420Frame::new(1280, 720);
    let mut late = Decoder::new().unwrap();
    let mut pictures = 0;
    for counter in 1..=12u32 {
        scene.render(counter, STAMP0, &mut frame);
        if counter == 8 {
            encoder.force_keyframe();
        }
        let unit = encoder.encode(&frame).unwrap();
        if counter < 5 {
            continue; // not subscribed yet
        }
        // P frames without a reference are errors or no picture, never a panic.
        if let Ok(Some(_)) = late.decode(&unit.bytes)
            && counter >= 8
        {
            pictures += 1;
        }
    }
    assert_eq!(pictures, 5, "frames 8..=12 decode after the keyframe");
}

#[test]
fn depth_of_the_pattern_is_the_table_top_scene() {
    let scene = PatternScene::new(2560, 720, StereoLayout::SideBySide);
    let depth = scene.depth(10, STAMP0);
    assert_eq!((depth.width, depth.height), (640, 360));
    assert_eq!(depth.mm.len(), 640 * 360);
    assert_eq!(scene.depth_intrinsics(), [512.0, 512.0, 320.0, 180.0]);
    // The table at the corners, every object's top somewhere, nothing else.
    assert_eq!(depth.mm[0], TABLE_MM);
    assert_eq!(depth.mm[359 * 640 + 639], TABLE_MM);
    for object in TABLE_OBJECTS {
        let top = TABLE_MM - object.height_mm as u16;
        assert!(depth.mm.contains(&top), "no pixel at {top} mm");
    }
    let heights: Vec<u16> = TABLE_OBJECTS
        .iter()
        .map(|object| TABLE_MM - object.height_mm as u16)
        .chain([TABLE_MM])
        .collect();
    assert!(depth.mm.iter().all(|mm| heights.contains(mm)));
    // The can (a disc of 30 mm radius at 570 mm) projects to a disc of 512 × 0.03 / 0.57 px.
    let can = TABLE_OBJECTS[1];
    let (col, row) = (
        (320.0 + 512.0 * can.x_m / 0.57) as usize,
        (180.0 + 512.0 * can.y_m / 0.57) as usize,
    );
    assert_eq!(depth.mm[row * 640 + col], 570);
    assert_eq!(depth.mm[row * 640 + col + 30], TABLE_MM);
    // The block and the bar turn: a later frame differs.
    assert_ne!(scene.depth(100, STAMP0).mm, depth.mm);
}

#[test]
fn the_preview_is_a_half_size_jpeg_of_the_left_view() {
    let scene = PatternScene::new(2560, 720, StereoLayout::SideBySide);
    let mut frame = I420Frame::new(2560, 720);
    scene.render(3, STAMP0, &mut frame);
    let preview = encode_preview(&frame, 1280, 720, 70).unwrap();
    assert_eq!((preview.width, preview.height), (640, 360));
    assert_eq!(&preview.jpeg[..2], &[0xff, 0xd8]);
    assert_eq!(&preview.jpeg[preview.jpeg.len() - 2..], &[0xff, 0xd9]);
}
