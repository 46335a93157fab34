//! The pure parts of a V4L2 camera: YUYV (4:2:2 packed, what a ZED mini and most UVC cameras
//! give) → the I420 (4:2:0 planar) the encoder takes, choosing the device mode that matches the
//! configuration, and mapping a driver's buffer timestamp to our wall clock. No I/O, no clock.

use super::frame::I420Frame;

/// A four-character code as V4L2 packs it (little-endian).
pub const fn fourcc(code: &[u8; 4]) -> u32 {
    (code[0] as u32) | ((code[1] as u32) << 8) | ((code[2] as u32) << 16) | ((code[3] as u32) << 24)
}

/// `YUYV`: Y0 U Y1 V per two pixels.
pub const YUYV: u32 = fourcc(b"YUYV");

/// A four-character code as text (`"YUYV"`, `"MJPG"`); unprintable bytes become `?`.
pub fn fourcc_text(code: u32) -> String {
    code.to_le_bytes()
        .iter()
        .map(|&byte| {
            if byte.is_ascii_graphic() {
                char::from(byte)
            } else {
                '?'
            }
        })
        .collect()
}

/// Why a YUYV buffer cannot be converted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ConvertError {
    /// The frame's size is odd (4:2:0 needs even sizes) or differs from the buffer's.
    #[error("frame {width}x{height} does not fit: {reason}")]
    Geometry {
        /// Width, pixels.
        width: usize,
        /// Height, pixels.
        height: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// The buffer holds fewer bytes than `stride × height`.
    #[error("buffer of {got} bytes is shorter than {needed} (stride {stride} × {height} rows)")]
    Short {
        /// Bytes needed.
        needed: usize,
        /// Bytes there.
        got: usize,
        /// Bytes per row.
        stride: usize,
        /// Rows.
        height: usize,
    },
}

/// Converts one YUYV picture (`stride` bytes per row, at least `2 × width`) into `frame`
/// (whose `width` and `height` say the size): luma copied, chroma of each pair of rows
/// averaged (rounding half up). The colour matrix and range are kept as the camera gives them
/// (UVC cameras send BT.601 or BT.709 limited range; the encoder's VUI says BT.709).
pub fn yuyv_to_i420(src: &[u8], stride: usize, frame: &mut I420Frame) -> Result<(), ConvertError> {
    let (width, height) = (frame.width, frame.height);
    let geometry = |reason| ConvertError::Geometry {
        width,
        height,
        reason,
    };
    if width == 0 || height == 0 || width % 2 != 0 || height % 2 != 0 {
        return Err(geometry("width and height must be even and non-zero"));
    }
    if stride < 2 * width {
        return Err(geometry("stride is shorter than 2 bytes per pixel"));
    }
    let chroma_width = width / 2;
    if frame.y.len() != width * height
        || frame.u.len() != chroma_width * (height / 2)
        || frame.v.len() != chroma_width * (height / 2)
    {
        return Err(geometry("the frame's planes have other sizes"));
    }
    // The last row need not be padded to the full stride.
    let needed = stride * (height - 1) + 2 * width;
    if src.len() < needed {
        return Err(ConvertError::Short {
            needed,
            got: src.len(),
            stride,
            height,
        });
    }
    for pair in 0..height / 2 {
        let top_row = 2 * pair;
        let top = &src[top_row * stride..top_row * stride + 2 * width];
        let bottom = &src[(top_row + 1) * stride..(top_row + 1) * stride + 2 * width];
        let (luma_top, luma_bottom) =
            frame.y[top_row * width..(top_row + 2) * width].split_at_mut(width);
        let u = &mut frame.u[pair * chroma_width..(pair + 1) * chroma_width];
        let v = &mut frame.v[pair * chroma_width..(pair + 1) * chroma_width];
        for (idx, (a, b)) in top.chunks_exact(4).zip(bottom.chunks_exact(4)).enumerate() {
            luma_top[2 * idx] = a[0];
            luma_top[2 * idx + 1] = a[2];
            luma_bottom[2 * idx] = b[0];
            luma_bottom[2 * idx + 1] = b[2];
            u[idx] = ((u16::from(a[1]) + u16::from(b[1]) + 1) >> 1) as u8;
            v[idx] = ((u16::from(a[3]) + u16::from(b[3]) + 1) >> 1) as u8;
        }
    }
    Ok(())
}

/// A frame interval as V4L2 gives it: `numerator / denominator` seconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interval {
    /// Numerator.
    pub numerator: u32,
    /// Denominator.
    pub denominator: u32,
}

impl Interval {
    /// Frames per second (0 for a zero numerator).
    pub fn fps(self) -> f64 {
        if self.numerator == 0 {
            0.0
        } else {
            f64::from(self.denominator) / f64::from(self.numerator)
        }
    }
}

/// One size a device offers for a pixel format, and its frame rates.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceMode {
    /// Pixel format (fourcc).
    pub pixel_format: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Frame intervals offered (discrete; for a stepwise range, its ends).
    pub intervals: Vec<Interval>,
}

impl std::fmt::Display for DeviceMode {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            out,
            "{} {}x{}",
            fourcc_text(self.pixel_format),
            self.width,
            self.height
        )?;
        let rates: Vec<String> = self
            .intervals
            .iter()
            .map(|interval| format!("{:.4}", interval.fps()))
            .map(|text| text.trim_end_matches('0').trim_end_matches('.').to_owned())
            .collect();
        if !rates.is_empty() {
            write!(out, " @ {} fps", rates.join("/"))?;
        }
        Ok(())
    }
}

/// The configured mode is not among the device's.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no mode YUYV {width}x{height} @ {fps} fps; the device offers: {offered}")]
pub struct NoSuchMode {
    /// Width asked for.
    pub width: u32,
    /// Height asked for.
    pub height: u32,
    /// Frame rate asked for.
    pub fps: f64,
    /// The device's modes, `; `-separated (or `nothing`).
    pub offered: String,
}

/// Picks the interval for YUYV `width × height` at `fps` among `modes`: the offered rate
/// nearest to `fps`, accepted within 2 %. The error lists every mode the device offers.
pub fn select_mode(
    modes: &[DeviceMode],
    width: u32,
    height: u32,
    fps: f64,
) -> Result<Interval, NoSuchMode> {
    let best = modes
        .iter()
        .filter(|mode| mode.pixel_format == YUYV && mode.width == width && mode.height == height)
        .flat_map(|mode| mode.intervals.iter().copied())
        .filter(|interval| interval.fps() > 0.0)
        .min_by(|a, b| (a.fps() - fps).abs().total_cmp(&(b.fps() - fps).abs()));
    match best {
        Some(interval) if (interval.fps() - fps).abs() <= 0.02 * fps => Ok(interval),
        _ => Err(NoSuchMode {
            width,
            height,
            fps,
            offered: if modes.is_empty() {
                "nothing".to_owned()
            } else {
                modes
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join("; ")
            },
        }),
    }
}

/// The capture time on our wall clock (µs since the Unix epoch) of a buffer the driver stamped
/// `buffer_monotonic_us` on `CLOCK_MONOTONIC`, read when the monotonic clock said
/// `now_monotonic_us` and the wall clock `now_wall_us`. A stamp from the future or more than a
/// second old (a driver without timestamps, another clock) falls back to `now_wall_us`.
pub fn driver_stamp_to_wall(
    buffer_monotonic_us: u64,
    now_monotonic_us: u64,
    now_wall_us: u64,
) -> u64 {
    match now_monotonic_us.checked_sub(buffer_monotonic_us) {
        Some(age_us) if age_us <= 1_000_000 && buffer_monotonic_us > 0 => {
            now_wall_us.saturating_sub(age_us)
        }
        _ => now_wall_us,
    }
}

#[cfg(test)]
mod tests;
