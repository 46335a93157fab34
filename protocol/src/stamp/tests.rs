//! Frame stamp round trips, golden bits and rejection of damaged stamps.

use proptest::prelude::*;

use super::*;

const STAMP: FrameStamp = FrameStamp {
    stamp_us: 1_765_000_000_123_456,
    counter: 42,
};

#[test]
fn crc_matches_the_ccitt_false_check_value() {
    assert_eq!(crc16(b"123456789"), 0x29B1);
}

#[test]
fn layout_of_a_1280_view_is_two_rows_of_80_blocks() {
    assert_eq!(layout(1280, 720), Some((80, 2)));
    assert_eq!(strip_height(1280, 720), 32);
    assert_eq!(layout(640, 360), Some((40, 3)));
    assert_eq!(layout(8, 720), None);
    assert_eq!(layout(1280, 16), None);
}

#[test]
fn golden_first_row_of_blocks() {
    let (width, height) = (1280, 64);
    let mut y = vec![128u8; width * height];
    assert!(embed(&mut y, width, width, height, STAMP));
    let bits: String = (0..80)
        .map(|block| {
            if y[8 * width + block * 16 + 8] == ONE {
                '1'
            } else {
                '0'
            }
        })
        .collect();
    expect_test::expect![
        "00000000000001100100010101000010000101100000100100110010010000000000000000000000"
    ]
    .assert_eq(&bits);
    // Below the strip nothing changed.
    assert!(y[32 * width..].iter().all(|&value| value == 128));
}

#[test]
fn a_damaged_stamp_is_refused() {
    let (width, height) = (1280, 64);
    let mut y = vec![0u8; width * height];
    assert!(embed(&mut y, width, width, height, STAMP));
    // Flip one block.
    for row in 0..16 {
        let start = row * width + 5 * 16;
        let value = if y[start] == ONE { ZERO } else { ONE };
        y[start..start + 16].fill(value);
    }
    let luma = Luma {
        data: &y,
        stride: width,
        width,
        height,
    };
    assert_eq!(read(luma), None);
    assert_eq!(
        read(Luma {
            data: &y[..100],
            ..luma
        }),
        None
    );
}

proptest! {
    #[test]
    fn stamps_round_trip_through_noise(
        stamp_us in any::<u64>(),
        counter in any::<u32>(),
        noise in proptest::collection::vec(-60i16..=60, 64),
        width in prop_oneof![Just(640usize), Just(1280), Just(2560)],
    ) {
        let height = 64;
        let stride = width + 32;
        let mut y = vec![90u8; stride * height];
        let stamp = FrameStamp { stamp_us, counter };
        prop_assert!(embed(&mut y, stride, width, height, stamp));
        for (idx, value) in y.iter_mut().enumerate() {
            *value = (i16::from(*value) + noise[idx % noise.len()]).clamp(0, 255) as u8;
        }
        prop_assert_eq!(read(Luma { data: &y, stride, width, height }), Some(stamp));
    }

    #[test]
    fn read_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..4096), width in 0usize..300, stride in 0usize..300) {
        let _ = read(Luma { data: &bytes, stride, width, height: 64 });
    }
}
