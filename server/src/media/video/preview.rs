//! The JPEG preview: the left view at half size, converted from limited-range BT.709 I420 to RGB
//! first (JPEG/JFIF means full-range BT.601, so the planes cannot go in as they are), then
//! encoded with `jpeg-encoder` (4:2:0).

use super::frame::I420Frame;

/// Why a preview could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PreviewError {
    /// The JPEG encoder failed.
    #[error("jpeg: {0}")]
    Jpeg(String),
    /// The view is empty or larger than the frame.
    #[error("bad view {width}x{height}")]
    BadView {
        /// View width.
        width: usize,
        /// View height.
        height: usize,
    },
}

/// An encoded preview.
#[derive(Debug, Clone)]
pub struct Preview {
    /// Width, pixels.
    pub width: u16,
    /// Height, pixels.
    pub height: u16,
    /// The JPEG file.
    pub jpeg: Vec<u8>,
}

fn clamp_u8(value: f32) -> u8 {
    value.round().clamp(0.0, 255.0) as u8
}

/// The left `view_w × view_h` view of `frame`, 2×2 box-downscaled, as packed RGB.
pub fn half_size_rgb(frame: &I420Frame, view_w: usize, view_h: usize) -> (usize, usize, Vec<u8>) {
    let (out_w, out_h) = (view_w / 2, view_h / 2);
    let mut rgb = Vec::with_capacity(out_w * out_h * 3);
    let (stride, chroma_stride) = (frame.width, frame.width / 2);
    for row in 0..out_h {
        let top = &frame.y[row * 2 * stride..][..view_w];
        let bottom = &frame.y[(row * 2 + 1) * stride..][..view_w];
        let u_line = &frame.u[row * chroma_stride..][..out_w];
        let v_line = &frame.v[row * chroma_stride..][..out_w];
        for (col, ((pair_top, pair_bottom), (u, v))) in top
            .chunks_exact(2)
            .zip(bottom.chunks_exact(2))
            .zip(u_line.iter().zip(v_line))
            .enumerate()
        {
            let _ = col;
            let luma = (u32::from(pair_top[0])
                + u32::from(pair_top[1])
                + u32::from(pair_bottom[0])
                + u32::from(pair_bottom[1])) as f32
                / 4.0;
            let y = (luma - 16.0) * (255.0 / 219.0);
            let cb = (f32::from(*u) - 128.0) * (255.0 / 224.0);
            let cr = (f32::from(*v) - 128.0) * (255.0 / 224.0);
            rgb.push(clamp_u8(y + 1.5748 * cr));
            rgb.push(clamp_u8(y - 0.1873 * cb - 0.4681 * cr));
            rgb.push(clamp_u8(y + 1.8556 * cb));
        }
    }
    (out_w, out_h, rgb)
}

/// Encodes the half-size preview of the left view.
pub fn encode_preview(
    frame: &I420Frame,
    view_w: usize,
    view_h: usize,
    quality: u8,
) -> Result<Preview, PreviewError> {
    if view_w < 2 || view_h < 2 || view_w > frame.width || view_h > frame.height {
        return Err(PreviewError::BadView {
            width: view_w,
            height: view_h,
        });
    }
    let (width, height, rgb) = half_size_rgb(frame, view_w, view_h);
    let mut jpeg = Vec::with_capacity(width * height / 4);
    let mut encoder = jpeg_encoder::Encoder::new(&mut jpeg, quality);
    encoder.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
    encoder
        .encode(
            &rgb,
            width as u16,
            height as u16,
            jpeg_encoder::ColorType::Rgb,
        )
        .map_err(|error| PreviewError::Jpeg(error.to_string()))?;
    Ok(Preview {
        width: width as u16,
        height: height as u16,
        jpeg,
    })
}
