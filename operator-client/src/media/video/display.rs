//! What the desktop window shows, without the window: the newest decoded picture handed over
//! by the decoder thread (a latest-value slot: the window never holds the decoder up), and its
//! conversion to the window's 0RGB pixels at half size, both views side by side or the left
//! eye only. The conversion is pure; the window itself is `super::window` (feature `window`).

use std::sync::Mutex;

pub use crate::config::WindowView;

/// One decoded I420 picture, tightly packed.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Picture {
    /// Width, pixels (even).
    pub width: usize,
    /// Height, pixels (even).
    pub height: usize,
    /// Luma, `width × height`.
    pub y: Vec<u8>,
    /// Cb, `width/2 × height/2`.
    pub u: Vec<u8>,
    /// Cr, `width/2 × height/2`.
    pub v: Vec<u8>,
    /// Whether the frame is a side-by-side stereo pair.
    pub side_by_side: bool,
}

impl Picture {
    /// Copies a decoded picture out of the decoder's (strided) planes.
    pub fn copy_from(
        planes: (&[u8], &[u8], &[u8]),
        strides: (usize, usize, usize),
        size: (usize, usize),
        side_by_side: bool,
        into: &mut Picture,
    ) {
        let (width, height) = (size.0 & !1, size.1 & !1);
        let copy = |src: &[u8], stride: usize, w: usize, h: usize, dst: &mut Vec<u8>| {
            dst.clear();
            for row in 0..h {
                let start = row * stride;
                match src.get(start..start + w) {
                    Some(line) => dst.extend_from_slice(line),
                    None => dst.resize(dst.len() + w, 128),
                }
            }
        };
        into.width = width;
        into.height = height;
        into.side_by_side = side_by_side;
        copy(planes.0, strides.0, width, height, &mut into.y);
        copy(planes.1, strides.1, width / 2, height / 2, &mut into.u);
        copy(planes.2, strides.2, width / 2, height / 2, &mut into.v);
    }
}

/// The decoder puts the newest picture here; the window takes it.
#[derive(Debug, Default)]
pub struct PictureSlot {
    slot: Mutex<(Option<Picture>, Option<Picture>)>,
}

impl PictureSlot {
    /// Stores a picture (replacing one the window has not taken), copying into a recycled
    /// buffer.
    pub fn put(
        &self,
        planes: (&[u8], &[u8], &[u8]),
        strides: (usize, usize, usize),
        size: (usize, usize),
        side_by_side: bool,
    ) {
        let mut slot = self
            .slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let (newest, spare) = &mut *slot;
        let mut picture = newest.take().or_else(|| spare.take()).unwrap_or_default();
        Picture::copy_from(planes, strides, size, side_by_side, &mut picture);
        *newest = Some(picture);
    }

    /// The newest picture, if one came since the previous call.
    pub fn take(&self) -> Option<Picture> {
        self.slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .0
            .take()
    }

    /// Hands a shown picture's buffers back for reuse.
    pub fn recycle(&self, picture: Picture) {
        self.slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .1 = Some(picture);
    }
}

fn clamp(value: i32) -> u32 {
    value.clamp(0, 255) as u32
}

/// BT.709 limited-range Y'CbCr → 0RGB (full range), fixed point.
pub fn rgb(y: u8, u: u8, v: u8) -> u32 {
    let c = (i32::from(y) - 16) * 298;
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    let r = clamp((c + 459 * e + 128) >> 8);
    let g = clamp((c - 55 * d - 136 * e + 128) >> 8);
    let b = clamp((c + 541 * d + 128) >> 8);
    (r << 16) | (g << 8) | b
}

/// The window's pixels for `picture`: every second pixel of every second row (half size) of
/// the view asked for, as 0RGB. Returns `(width, height, pixels)`.
pub fn to_window_pixels(
    picture: &Picture,
    view: WindowView,
    pixels: &mut Vec<u32>,
) -> (usize, usize) {
    let source_width = match view {
        WindowView::LeftEye if picture.side_by_side => picture.width / 2,
        _ => picture.width,
    };
    let (out_w, out_h) = (source_width / 2, picture.height / 2);
    pixels.clear();
    pixels.reserve(out_w * out_h);
    let chroma_width = picture.width / 2;
    for row in 0..out_h {
        let luma_row = &picture.y[2 * row * picture.width..];
        let chroma_row = row * chroma_width;
        for col in 0..out_w {
            let y = luma_row[2 * col];
            let (u, v) = (picture.u[chroma_row + col], picture.v[chroma_row + col]);
            pixels.push(rgb(y, u, v));
        }
    }
    (out_w, out_h)
}

/// The window's title: camera, frame rate, decode time, glass-to-glass latency.
pub fn title(
    camera: &str,
    fps: f64,
    decode_ms: f64,
    glass_to_glass_ms: Option<(f64, f64)>,
) -> String {
    let latency = glass_to_glass_ms.map_or_else(
        || "–".to_owned(),
        |(p50, p99)| format!("{p50:.0} ms (p99 {p99:.0})"),
    );
    format!("asha {camera} — {fps:.0} fps, decode {decode_ms:.1} ms, glass-to-glass {latency}")
}

#[cfg(test)]
mod tests;
