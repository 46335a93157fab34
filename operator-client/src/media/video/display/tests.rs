//! Tests of the window's picture path: colour conversion of known values, the half-size views,
//! the latest-value slot and the title.

use super::*;

#[test]
fn limited_range_black_white_and_primaries_convert() {
    assert_eq!(rgb(16, 128, 128), 0x000000);
    assert_eq!(rgb(235, 128, 128), 0xffffff);
    // BT.709 limited-range red, green and blue (Y, Cb, Cr) within one step of full colour.
    let near = |got: u32, want: u32| {
        (0..3).all(|shift| {
            let (a, b) = ((got >> (8 * shift)) & 0xff, (want >> (8 * shift)) & 0xff);
            a.abs_diff(b) <= 2
        })
    };
    assert!(
        near(rgb(63, 102, 240), 0xff0000),
        "{:06x}",
        rgb(63, 102, 240)
    );
    assert!(near(rgb(173, 42, 26), 0x00ff00), "{:06x}", rgb(173, 42, 26));
    assert!(
        near(rgb(32, 240, 118), 0x0000ff),
        "{:06x}",
        rgb(32, 240, 118)
    );
}

fn stereo_picture() -> Picture {
    // 8×4 side by side: left eye black, right eye white, grey chroma.
    let mut picture = Picture {
        width: 8,
        height: 4,
        y: Vec::new(),
        u: vec![128; 8],
        v: vec![128; 8],
        side_by_side: true,
    };
    for _ in 0..4 {
        picture
            .y
            .extend_from_slice(&[16, 16, 16, 16, 235, 235, 235, 235]);
    }
    picture
}

#[test]
fn side_by_side_and_left_eye_views_are_half_size() {
    let mut pixels = Vec::new();
    let size = to_window_pixels(&stereo_picture(), WindowView::SideBySide, &mut pixels);
    assert_eq!(size, (4, 2));
    assert_eq!(pixels, [0, 0, 0xffffff, 0xffffff, 0, 0, 0xffffff, 0xffffff]);
    let size = to_window_pixels(&stereo_picture(), WindowView::LeftEye, &mut pixels);
    assert_eq!(size, (2, 2));
    assert_eq!(pixels, [0; 4]);
}

#[test]
fn the_slot_keeps_the_newest_picture_and_copies_strided_planes() {
    let slot = PictureSlot::default();
    assert!(slot.take().is_none());
    // A 4×2 picture in planes padded to stride 6 (luma) and 3 (chroma).
    let y = [1, 2, 3, 4, 99, 99, 5, 6, 7, 8, 99, 99];
    let (u, v) = ([10, 11, 99], [20, 21, 99]);
    slot.put((&y, &u, &v), (6, 3, 3), (4, 2), false);
    slot.put((&y, &u, &v), (6, 3, 3), (4, 2), true);
    let picture = slot.take().expect("a picture");
    assert_eq!(picture.y, [1, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(
        (picture.u.as_slice(), picture.v.as_slice()),
        (&[10, 11][..], &[20, 21][..])
    );
    assert!(picture.side_by_side, "the newest one");
    assert!(slot.take().is_none(), "taken once");
    slot.recycle(picture);
    // Planes shorter than their strides say are padded, not indexed out of bounds.
    slot.put((&y[..5], &u, &v), (6, 3, 3), (4, 2), false);
    assert_eq!(slot.take().unwrap().y, [1, 2, 3, 4, 128, 128, 128, 128]);
}

#[test]
fn views_parse_and_the_title_names_the_numbers() {
    assert_eq!("left".parse(), Ok(WindowView::LeftEye));
    assert_eq!("side_by_side".parse(), Ok(WindowView::SideBySide));
    assert!("both".parse::<WindowView>().is_err());
    assert_eq!(
        title("head_stereo", 30.0, 6.64, Some((26.4, 45.1))),
        "asha head_stereo — 30 fps, decode 6.6 ms, glass-to-glass 26 ms (p99 45)"
    );
    assert_eq!(
        title("head_stereo", 0.0, 0.0, None),
        "asha head_stereo — 0 fps, decode 0.0 ms, glass-to-glass –"
    );
}
