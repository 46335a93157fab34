//! Depth image files: the Cornell `pcdNNNNd.tiff` variant (one float32 channel, metres; the
//! reference's `generate_cornell_depth.py` output) and 16-bit grey PNGs in millimetres (0 =
//! missing). Decoding works on bytes and checks sizes and values; malformed files give errors
//! that say what is wrong.

use std::io::Cursor;
use std::path::Path;

use crate::GraspError;
use crate::preprocess::DepthImage;

/// Largest accepted image side (pixels).
pub const MAX_SIDE: u32 = 8192;

fn bad(path: &str, message: impl Into<String>) -> GraspError {
    GraspError::BadFile {
        path: path.to_owned(),
        message: message.into(),
    }
}

/// Reads a depth file, choosing the format by its first bytes (TIFF or PNG).
pub fn read(path: &Path) -> Result<DepthImage, GraspError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| GraspError::Io {
        path: name.clone(),
        source,
    })?;
    decode(&bytes, &name)
}

/// Decodes a depth file's bytes (`name` is for messages).
pub fn decode(bytes: &[u8], name: &str) -> Result<DepthImage, GraspError> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        decode_png(bytes, name)
    } else if bytes.starts_with(b"II*\0") || bytes.starts_with(b"MM\0*") {
        decode_tiff(bytes, name)
    } else {
        Err(bad(
            name,
            "not a depth image (expected a float32 TIFF in metres or a 16-bit PNG in millimetres)",
        ))
    }
}

fn check_size(width: u32, height: u32, name: &str) -> Result<(), GraspError> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(bad(
            name,
            format!("image of {width}×{height} pixels (each side must be 1 to {MAX_SIDE})"),
        ));
    }
    Ok(())
}

fn decode_tiff(bytes: &[u8], name: &str) -> Result<DepthImage, GraspError> {
    let tiff_error = |error: tiff::TiffError| bad(name, format!("unreadable TIFF: {error}"));
    let mut decoder = tiff::decoder::Decoder::new(Cursor::new(bytes)).map_err(tiff_error)?;
    let (width, height) = decoder.dimensions().map_err(tiff_error)?;
    check_size(width, height, name)?;
    let values: Vec<f32> = match decoder.read_image().map_err(tiff_error)? {
        tiff::decoder::DecodingResult::F32(values) => values,
        tiff::decoder::DecodingResult::F64(values) => {
            values.into_iter().map(|v| v as f32).collect()
        }
        tiff::decoder::DecodingResult::U16(values) => {
            values.into_iter().map(|v| f32::from(v) / 1000.0).collect()
        }
        _ => {
            return Err(bad(
                name,
                "TIFF samples are not float32 metres (or 16-bit millimetres)",
            ));
        }
    };
    if values.len() != (width * height) as usize {
        return Err(bad(
            name,
            format!(
                "TIFF has {} samples for {width}×{height} pixels (one channel expected)",
                values.len()
            ),
        ));
    }
    let data = values
        .into_iter()
        .map(|v| {
            if v.is_finite() && v > 0.0 && v < 100.0 {
                v
            } else {
                0.0
            }
        })
        .collect();
    Ok(DepthImage {
        width: width as usize,
        height: height as usize,
        data,
    })
}

fn decode_png(bytes: &[u8], name: &str) -> Result<DepthImage, GraspError> {
    let png_error = |error: png::DecodingError| bad(name, format!("unreadable PNG: {error}"));
    let decoder = png::Decoder::new(Cursor::new(bytes));
    let mut reader = decoder.read_info().map_err(png_error)?;
    let info = reader.info();
    let (width, height) = (info.width, info.height);
    check_size(width, height, name)?;
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen {
        return Err(bad(
            name,
            format!(
                "PNG is {:?} {:?}-bit (a 16-bit greyscale PNG in millimetres is expected)",
                info.color_type, info.bit_depth as u8
            ),
        ));
    }
    let mut buffer = vec![
        0u8;
        reader
            .output_buffer_size()
            .ok_or_else(|| bad(name, "PNG too large"))?
    ];
    reader.next_frame(&mut buffer).map_err(png_error)?;
    let n_pixels = (width * height) as usize;
    if buffer.len() < 2 * n_pixels {
        return Err(bad(name, "PNG data is truncated"));
    }
    let data = buffer
        .chunks_exact(2)
        .take(n_pixels)
        .map(|pair| f32::from(u16::from_be_bytes([pair[0], pair[1]])) / 1000.0)
        .collect();
    Ok(DepthImage {
        width: width as usize,
        height: height as usize,
        data,
    })
}

/// Encodes a depth image as a float32 TIFF (metres; missing = 0).
pub fn encode_tiff(image: &DepthImage) -> Result<Vec<u8>, GraspError> {
    let mut out = Cursor::new(Vec::new());
    let tiff_error =
        |error: tiff::TiffError| GraspError::BadInput(format!("cannot encode TIFF: {error}"));
    let mut encoder = tiff::encoder::TiffEncoder::new(&mut out).map_err(tiff_error)?;
    encoder
        .write_image::<tiff::encoder::colortype::Gray32Float>(
            image.width as u32,
            image.height as u32,
            &image.data,
        )
        .map_err(tiff_error)?;
    Ok(out.into_inner())
}

/// Encodes a depth image as a 16-bit greyscale PNG in millimetres (missing = 0).
pub fn encode_png_mm(image: &DepthImage) -> Result<Vec<u8>, GraspError> {
    let mut out = Vec::new();
    let png_error =
        |error: png::EncodingError| GraspError::BadInput(format!("cannot encode PNG: {error}"));
    let mut encoder = png::Encoder::new(&mut out, image.width as u32, image.height as u32);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Sixteen);
    let mut writer = encoder.write_header().map_err(png_error)?;
    let bytes: Vec<u8> = image
        .data
        .iter()
        .flat_map(|&v| ((v * 1000.0).round().clamp(0.0, 65535.0) as u16).to_be_bytes())
        .collect();
    writer.write_image_data(&bytes).map_err(png_error)?;
    writer.finish().map_err(png_error)?;
    Ok(out)
}
