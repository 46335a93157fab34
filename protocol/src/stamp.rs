//! The frame stamp embedded in the pixels of every video frame: capture time and frame counter as
//! a block code that survives H.264 compression, so any decoder reads the latency back from the
//! decoded picture (docs/media.md "Frame stamp").
//!
//! ```text
//! 112 bits, MSB first: stamp_us u64 big-endian | counter u32 big-endian | CRC-16/CCITT-FALSE
//!                      (poly 0x1021, init 0xFFFF) over those 12 bytes
//! each bit is one 16×16 block of the luma plane, row-major from pixel (0, 0) of the left view,
//! at most 80 blocks per row (1280 px): 1 = luma 235, 0 = luma 16
//! the chroma under the strip is 128 (grey)
//! reading: mean of the inner 8×8 pixels of each block, threshold 125.5, accept only a matching CRC
//! ```
//!
//! Pure functions over plane slices; no I/O.

/// Side of one bit's block, pixels (one H.264 macroblock).
pub const BLOCK: usize = 16;
/// Bits in a stamp.
pub const BITS: usize = 112;
/// Most blocks per row (a 1280-pixel-wide view).
pub const MAX_BLOCKS_PER_ROW: usize = 80;
/// Luma of a 1 bit.
pub const ONE: u8 = 235;
/// Luma of a 0 bit.
pub const ZERO: u8 = 16;

/// What a stamp carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameStamp {
    /// Capture time, µs since the Unix epoch (sender clock).
    pub stamp_us: u64,
    /// Frame counter of the camera.
    pub counter: u32,
}

/// A luma plane (row `r` starts at `r * stride`).
#[derive(Debug, Clone, Copy)]
pub struct Luma<'a> {
    /// Samples.
    pub data: &'a [u8],
    /// Bytes per row.
    pub stride: usize,
    /// Width of the region the stamp lives in (the left view), pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
}

/// The strip a stamp covers in a view `width` pixels wide: `(blocks per row, rows of blocks)`,
/// or `None` if the view is too small to hold one.
pub fn layout(width: usize, height: usize) -> Option<(usize, usize)> {
    let per_row = (width / BLOCK).min(MAX_BLOCKS_PER_ROW);
    if per_row == 0 {
        return None;
    }
    let rows = BITS.div_ceil(per_row);
    (rows * BLOCK <= height).then_some((per_row, rows))
}

/// Height of the stamp strip, pixels, in a view of this size (0 if it does not fit).
pub fn strip_height(width: usize, height: usize) -> usize {
    layout(width, height).map_or(0, |(_, rows)| rows * BLOCK)
}

/// CRC-16/CCITT-FALSE.
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &byte in bytes {
        crc ^= u16::from(byte) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

fn payload(stamp: FrameStamp) -> [u8; 14] {
    let mut bytes = [0u8; 14];
    bytes[0..8].copy_from_slice(&stamp.stamp_us.to_be_bytes());
    bytes[8..12].copy_from_slice(&stamp.counter.to_be_bytes());
    let crc = crc16(&bytes[0..12]);
    bytes[12..14].copy_from_slice(&crc.to_be_bytes());
    bytes
}

fn bit(bytes: &[u8; 14], idx: usize) -> bool {
    bytes[idx / 8] & (0x80 >> (idx % 8)) != 0
}

/// Writes `stamp` into the luma plane `y` (row stride `stride`) of a view `width × height`;
/// returns `false` (and writes nothing) if the view is too small or the plane too short.
/// The caller greys the chroma under the strip ([`strip_height`] rows).
pub fn embed(y: &mut [u8], stride: usize, width: usize, height: usize, stamp: FrameStamp) -> bool {
    let Some((per_row, rows)) = layout(width, height) else {
        return false;
    };
    let strip_w = per_row * BLOCK;
    if stride < strip_w || y.len() < (rows * BLOCK - 1) * stride + strip_w {
        return false;
    }
    let bytes = payload(stamp);
    for row in 0..rows * BLOCK {
        y[row * stride..row * stride + strip_w].fill(ZERO);
    }
    for idx in 0..BITS {
        if !bit(&bytes, idx) {
            continue;
        }
        let (block_row, block_col) = (idx / per_row, idx % per_row);
        for row in block_row * BLOCK..(block_row + 1) * BLOCK {
            let start = row * stride + block_col * BLOCK;
            y[start..start + BLOCK].fill(ONE);
        }
    }
    true
}

/// Reads a stamp back from a (decoded) luma plane; `None` if it does not fit or the CRC fails.
pub fn read(luma: Luma<'_>) -> Option<FrameStamp> {
    let (per_row, rows) = layout(luma.width, luma.height)?;
    let strip_w = per_row * BLOCK;
    if luma.stride < strip_w || luma.data.len() < (rows * BLOCK - 1) * luma.stride + strip_w {
        return None;
    }
    let mut bytes = [0u8; 14];
    let inner = BLOCK / 4..BLOCK - BLOCK / 4;
    for idx in 0..BITS {
        let (block_row, block_col) = (idx / per_row, idx % per_row);
        let mut sum = 0u32;
        for row in inner.clone() {
            let start = (block_row * BLOCK + row) * luma.stride + block_col * BLOCK;
            sum += luma.data[start + inner.start..start + inner.end]
                .iter()
                .map(|&value| u32::from(value))
                .sum::<u32>();
        }
        let n = (inner.len() * inner.len()) as u32;
        // Threshold 125.5: sum / n > 125.5  <=>  2 * sum > 251 * n.
        if 2 * sum > 251 * n {
            bytes[idx / 8] |= 0x80 >> (idx % 8);
        }
    }
    let crc = u16::from_be_bytes([bytes[12], bytes[13]]);
    if crc16(&bytes[0..12]) != crc {
        return None;
    }
    let mut stamp_us = [0u8; 8];
    stamp_us.copy_from_slice(&bytes[0..8]);
    let mut counter = [0u8; 4];
    counter.copy_from_slice(&bytes[8..12]);
    Some(FrameStamp {
        stamp_us: u64::from_be_bytes(stamp_us),
        counter: u32::from_be_bytes(counter),
    })
}

#[cfg(test)]
mod tests;
