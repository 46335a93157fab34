//! Tests of the YUYV → I420 conversion with known pixels, of mode selection and of the
//! timestamp mapping.

use super::*;

/// A YUYV picture from per-pixel (Y, U, V): U and V of a pixel pair are those of its left pixel.
fn yuyv(
    width: usize,
    height: usize,
    stride: usize,
    pixel: impl Fn(usize, usize) -> (u8, u8, u8),
) -> Vec<u8> {
    let mut bytes = vec![0xAA; stride * height];
    for row in 0..height {
        for pair in 0..width / 2 {
            let (y0, u, v) = pixel(2 * pair, row);
            let (y1, _, _) = pixel(2 * pair + 1, row);
            bytes[row * stride + 4 * pair..row * stride + 4 * pair + 4]
                .copy_from_slice(&[y0, u, y1, v]);
        }
    }
    bytes
}

fn check(
    width: usize,
    height: usize,
    stride: usize,
    expected_y: &[u8],
    expected_u: &[u8],
    expected_v: &[u8],
    pixel: impl Fn(usize, usize) -> (u8, u8, u8),
) {
    let src = yuyv(width, height, stride, pixel);
    let mut frame = I420Frame::new(width, height);
    yuyv_to_i420(&src, stride, &mut frame).unwrap();
    assert_eq!(frame.y, expected_y, "luma");
    assert_eq!(frame.u, expected_u, "cb");
    assert_eq!(frame.v, expected_v, "cr");
}

#[test]
fn luma_is_copied_and_chroma_of_two_rows_is_averaged() {
    // 4×2: luma counts up; chroma differs between the rows (rounded half up).
    check(
        4,
        2,
        8,
        &[10, 11, 12, 13, 20, 21, 22, 23],
        &[101, 111],
        &[151, 161],
        |x, y| {
            let luma = (10 * (y + 1) + x) as u8;
            let (u, v) = if y == 0 {
                (100 + 10 * x as u8 / 2, 150 + 10 * x as u8 / 2)
            } else {
                (101 + 10 * x as u8 / 2, 151 + 10 * x as u8 / 2)
            };
            (luma, u, v)
        },
    );
}

#[test]
fn padded_rows_are_skipped() {
    // Stride 12 for a 4-pixel row (8 bytes): the 4 padding bytes (0xAA) must not leak in.
    check(
        4,
        2,
        12,
        &[16, 17, 18, 19, 16, 17, 18, 19],
        &[128, 128],
        &[128, 128],
        |x, _| (16 + x as u8, 128, 128),
    );
}

#[test]
fn side_by_side_views_keep_their_halves() {
    // A 2 × 4-pixel side-by-side frame: left view black, right view white, grey chroma.
    let src = yuyv(8, 4, 16, |x, _| {
        if x < 4 {
            (16, 128, 128)
        } else {
            (235, 128, 128)
        }
    });
    let mut frame = I420Frame::new(8, 4);
    yuyv_to_i420(&src, 16, &mut frame).unwrap();
    for row in frame.y.chunks_exact(8) {
        assert_eq!(row, [16, 16, 16, 16, 235, 235, 235, 235]);
    }
    assert!(frame.u.iter().chain(&frame.v).all(|&c| c == 128));
}

#[test]
fn short_buffers_and_bad_geometry_are_refused() {
    let mut frame = I420Frame::new(4, 2);
    let err = yuyv_to_i420(&[0; 15], 8, &mut frame).unwrap_err();
    assert_eq!(
        err,
        ConvertError::Short {
            needed: 16,
            got: 15,
            stride: 8,
            height: 2
        }
    );
    assert!(matches!(
        yuyv_to_i420(&[0; 64], 6, &mut frame),
        Err(ConvertError::Geometry { .. })
    ));
    let mut odd = I420Frame::new(4, 2);
    odd.width = 3;
    assert!(matches!(
        yuyv_to_i420(&[0; 64], 8, &mut odd),
        Err(ConvertError::Geometry { .. })
    ));
    // The last row need not carry padding.
    assert!(yuyv_to_i420(&[0; 12 + 8], 12, &mut frame).is_ok());
}

fn zed_modes() -> Vec<DeviceMode> {
    // What a ZED mini offers over UVC (side-by-side YUYV).
    let at = |fps: &[u32]| {
        fps.iter()
            .map(|&fps| Interval {
                numerator: 1,
                denominator: fps,
            })
            .collect()
    };
    vec![
        DeviceMode {
            pixel_format: YUYV,
            width: 4416,
            height: 1242,
            intervals: at(&[15]),
        },
        DeviceMode {
            pixel_format: YUYV,
            width: 3840,
            height: 1080,
            intervals: at(&[30, 15]),
        },
        DeviceMode {
            pixel_format: YUYV,
            width: 2560,
            height: 720,
            intervals: at(&[60, 30, 15]),
        },
        DeviceMode {
            pixel_format: YUYV,
            width: 1344,
            height: 376,
            intervals: at(&[100, 60, 30, 15]),
        },
    ]
}

#[test]
fn the_configured_mode_is_selected() {
    assert_eq!(
        select_mode(&zed_modes(), 2560, 720, 30.0),
        Ok(Interval {
            numerator: 1,
            denominator: 30
        })
    );
    // NTSC-style intervals count as the nominal rate.
    let ntsc = vec![DeviceMode {
        pixel_format: YUYV,
        width: 1280,
        height: 720,
        intervals: vec![Interval {
            numerator: 1001,
            denominator: 30000,
        }],
    }];
    assert_eq!(
        select_mode(&ntsc, 1280, 720, 30.0)
            .map(Interval::fps)
            .map(|fps| (fps * 100.0).round()),
        Ok(2997.0)
    );
}

#[test]
fn a_missing_mode_names_every_offered_mode() {
    let err = select_mode(&zed_modes(), 2560, 720, 100.0).unwrap_err();
    assert_eq!(
        err.to_string(),
        "no mode YUYV 2560x720 @ 100 fps; the device offers: YUYV 4416x1242 @ 15 fps; \
         YUYV 3840x1080 @ 30/15 fps; YUYV 2560x720 @ 60/30/15 fps; YUYV 1344x376 @ 100/60/30/15 fps"
    );
    let mjpeg_only = vec![DeviceMode {
        pixel_format: fourcc(b"MJPG"),
        width: 2560,
        height: 720,
        intervals: vec![Interval {
            numerator: 1,
            denominator: 30,
        }],
    }];
    assert!(
        select_mode(&mjpeg_only, 2560, 720, 30.0)
            .unwrap_err()
            .offered
            .starts_with("MJPG 2560x720")
    );
    assert_eq!(
        select_mode(&[], 2560, 720, 30.0).unwrap_err().offered,
        "nothing"
    );
}

#[test]
fn fourcc_round_trips_as_text() {
    assert_eq!(fourcc_text(YUYV), "YUYV");
    assert_eq!(fourcc_text(0x0000_0001), "????");
}

#[test]
fn driver_stamps_map_to_the_wall_clock() {
    // A buffer stamped 12 ms before now on the monotonic clock was captured 12 ms before now.
    assert_eq!(
        driver_stamp_to_wall(5_000_000, 5_012_000, 1_700_000_000_000_000),
        1_699_999_999_988_000
    );
    // From the future, too old, or zero: the read time.
    assert_eq!(
        driver_stamp_to_wall(5_100_000, 5_000_000, 42_000_000),
        42_000_000
    );
    assert_eq!(
        driver_stamp_to_wall(1_000_000, 5_000_000, 42_000_000),
        42_000_000
    );
    assert_eq!(driver_stamp_to_wall(0, 500_000, 42_000_000), 42_000_000);
}
