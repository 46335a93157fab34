//! The pattern camera through the real OpenH264 encoder and decoder: the pictures match the
//! source and the stamp reads back; keyframes carry SPS/PPS and come on request.

use asha_protocol::media::StereoLayout;
use openh264::decoder::Decoder;
use openh264::formats::YUVSource;

use super::encoder::{EncoderSettings, H264Encoder};
use super::frame::I420Frame;
use super::pattern::{PatternScene, TABLE_MM, TABLE_OBJECTS, objects_at};
use super::preview::encode_preview;

const STAMP0: u64 = 1_765_000_000_000_000;

fn settings() -> EncoderSettings {
    EncoderSettings {
        width: 2560,
        height: 720,
        fps: 30.0,
        bitrate_bps: 6_000_000,
        keyframe_every: 60,
        threads: 2,
        slice_max_bytes: 20_000,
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

/// The NAL units of an Annex B access unit with 4-byte start codes: (type, bytes).
fn nal_units(unit: &[u8]) -> Vec<(u8, usize)> {
    let starts: Vec<usize> = (0..unit.len().saturating_sub(4))
        .filter(|&idx| unit[idx..idx + 4] == [0, 0, 0, 1])
        .collect();
    starts
        .iter()
        .enumerate()
        .map(|(i, &start)| {
            let end = starts.get(i + 1).copied().unwrap_or(unit.len());
            (unit[start + 4] & 0x1f, end - start - 4)
        })
        .collect()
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
        let nals = nal_units(&unit.bytes);
        let types: Vec<u8> = nals.iter().map(|&(kind, _)| kind).collect();
        if counter == 1 || counter == 30 {
            assert!(unit.keyframe, "frame {counter} should be a keyframe");
            assert_eq!(&types[..3], &[7, 8, 5], "keyframe NALs: {types:?}");
            // Slices of at most `slice_max_bytes`, so a keyframe is several (encoded in
            // parallel).
            let slices = &nals[2..];
            assert!(slices.len() >= 2, "one keyframe slice: {slices:?}");
            assert!(
                slices
                    .iter()
                    .all(|&(kind, bytes)| kind == 5 && bytes <= 20_000),
                "{slices:?}"
            );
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
    // The table at the corners, every object's top somewhere (the sliding box too), nothing else.
    assert_eq!(depth.mm[0], TABLE_MM);
    assert_eq!(depth.mm[359 * 640 + 639], TABLE_MM);
    let objects = objects_at(10);
    assert_eq!(objects.len(), TABLE_OBJECTS.len() + 1);
    let heights: Vec<u16> = objects
        .iter()
        .map(|object| object.top_mm as u16)
        .chain([TABLE_MM])
        .collect();
    for top in &heights {
        assert!(depth.mm.contains(top), "no pixel at {top} mm");
    }
    assert!(depth.mm.iter().all(|mm| heights.contains(mm)));
    // The can (a disc of 30 mm radius at 570 mm) projects to a disc of 512 × 0.03 / 0.57 px.
    let can = TABLE_OBJECTS[1];
    let (col, row) = (
        (320.0 + 512.0 * can.x_m / 0.57) as usize,
        (180.0 + 512.0 * can.y_m / 0.57) as usize,
    );
    assert_eq!(depth.mm[row * 640 + col], 570);
    assert_eq!(depth.mm[row * 640 + col + 30], TABLE_MM);
    // The block and the bar turn and the box slides: a later frame differs.
    assert_ne!(scene.depth(100, STAMP0).mm, depth.mm);
}

/// Mean luma of the `size × size` square of `frame` at `(x, y)`.
fn mean_luma(frame: &I420Frame, x: usize, y: usize, size: usize) -> f64 {
    let mut sum = 0u64;
    for row in y..y + size {
        sum += frame.y[row * frame.width + x..][..size]
            .iter()
            .map(|&value| u64::from(value))
            .sum::<u64>();
    }
    sum as f64 / (size * size) as f64
}

#[test]
fn video_and_depth_show_the_same_scene_and_the_right_view_its_disparity() {
    let scene = PatternScene::new(2560, 720, StereoLayout::SideBySide);
    let mut frame = I420Frame::new(2560, 720);
    scene.render(10, STAMP0, &mut frame);
    let depth = scene.depth(10, STAMP0);
    // The can's centre: on the can in the depth and in the can's colour in the left view's
    // chroma (the table is warm, the can greenish).
    let can = TABLE_OBJECTS[1];
    let (col, row) = (
        (640.0 + 1024.0 * can.x_m / 0.57) as usize,
        (360.0 + 1024.0 * can.y_m / 0.57) as usize,
    );
    assert_eq!(depth.mm[(row / 2) * 640 + col / 2], 570);
    let chroma = |x: usize, y: usize| {
        let at = (y / 2) * 1280 + x / 2;
        (frame.u[at], frame.v[at])
    };
    assert_eq!(chroma(col, row), (90, 90));
    assert_ne!(chroma(col + 80, row), (90, 90), "the table beside it");
    // The right view sees the can shifted left by its disparity (1024 × 63 / 570 = 113 px) and
    // the table by the table's (1024 × 63 / 650 = 99 px).
    assert_eq!(chroma(1280 + col - 113, row), (90, 90));
    let left = mean_luma(&frame, 100, 600, 16);
    let right = mean_luma(&frame, 1280 + 100 - 99, 600, 16);
    assert!(
        (left - right).abs() < 3.0,
        "table texture: {left} vs {right}"
    );
    // Motion: the sliding box moves a few pixels a frame.
    let mut later = I420Frame::new(2560, 720);
    scene.render(11, STAMP0, &mut later);
    assert_ne!(later.y, frame.y);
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
