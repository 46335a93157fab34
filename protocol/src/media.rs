//! Binary framing of video and audio: a fixed 40-byte little-endian header, then the payload.
//!
//! ```text
//! offset size field
//!  0     4    magic  b"ASHM"
//!  4     1    major version
//!  5     1    minor version
//!  6     1    kind   1 = video, 2 = audio
//!  7     1    codec  video: 1 = H.264 Annex B, 2 = JPEG, 3 = raw I420, 4 = raw depth u16le mm;
//!                     audio: 1 = Opus, 2 = PCM s16le
//!  8     1    flags  bit 0 keyframe; bits 1-2 stereo layout (video: 0 mono, 1 side-by-side, 2 top-bottom)
//!  9     3    reserved, zero
//! 12     8    seq       u64
//! 20     8    stamp_us  u64, capture time, µs since the Unix epoch (sender clock)
//! 28     2    video: width px     | audio: channels
//! 30     2    video: height px    | audio: samples per channel in this packet
//! 32     4    video: 0            | audio: sample rate Hz
//! 36     4    payload length u32
//! 40     n    payload
//! ```

use crate::validate::{MAX_STAMP_US, MIN_STAMP_US};
use crate::version::{ProtocolVersion, VERSION};

/// The four magic bytes at the start of every media frame.
pub const MAGIC: [u8; 4] = *b"ASHM";
/// Header length, bytes.
pub const HEADER_LEN: usize = 40;
/// Largest accepted video payload, bytes (a 4K keyframe fits).
pub const MAX_VIDEO_PAYLOAD: usize = 8 * 1024 * 1024;
/// Largest accepted audio payload, bytes (120 ms of 48 kHz stereo PCM fits).
pub const MAX_AUDIO_PAYLOAD: usize = 32 * 1024;

const KIND_VIDEO: u8 = 1;
const KIND_AUDIO: u8 = 2;

/// Video codecs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum VideoCodec {
    /// H.264 Annex B byte stream.
    H264,
    /// One JPEG image.
    Jpeg,
    /// Raw planar I420.
    RawI420,
    /// Raw depth: `width × height` little-endian u16 millimetres, row-major, 0 = no reading
    /// (lossless; the payload is exactly `2 × width × height` bytes).
    Depth16,
}

/// How a stereo pair is packed in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StereoLayout {
    /// One view.
    Mono,
    /// Left view in the left half.
    SideBySide,
    /// Left view in the top half.
    TopBottom,
}

/// Audio codecs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum AudioCodec {
    /// Opus packet.
    Opus,
    /// Interleaved signed 16-bit little-endian PCM.
    PcmS16le,
}

/// One encoded video frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VideoFrame {
    /// Sequence number per camera.
    pub seq: u64,
    /// Capture time, µs since the epoch.
    pub stamp_us: u64,
    /// Codec.
    pub codec: VideoCodec,
    /// Whether the frame decodes on its own.
    pub keyframe: bool,
    /// Stereo packing.
    pub layout: StereoLayout,
    /// Width, pixels (1..=8192).
    pub width: u16,
    /// Height, pixels (1..=8192).
    pub height: u16,
    /// Encoded data.
    pub payload: Vec<u8>,
}

/// One audio packet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AudioPacket {
    /// Sequence number.
    pub seq: u64,
    /// Capture time of the first sample, µs since the epoch.
    pub stamp_us: u64,
    /// Codec.
    pub codec: AudioCodec,
    /// Channels (1 or 2).
    pub channels: u16,
    /// Samples per channel (1..=5760, i.e. up to 120 ms at 48 kHz).
    pub samples: u16,
    /// Sample rate: 8000, 12000, 16000, 24000 or 48000 Hz.
    pub sample_rate_hz: u32,
    /// Encoded data.
    pub payload: Vec<u8>,
}

/// Why a media frame was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum MediaError {
    /// Shorter than the header or than the length it declares.
    #[error("media frame truncated: {len} bytes, {needed} needed")]
    Truncated {
        /// Bytes received.
        len: usize,
        /// Bytes needed.
        needed: usize,
    },
    /// Bytes follow the declared payload.
    #[error("media frame has {extra} bytes after its payload")]
    TrailingBytes {
        /// Extra bytes.
        extra: usize,
    },
    /// Does not start with `ASHM`.
    #[error("not a media frame (bad magic)")]
    BadMagic,
    /// Another major version.
    #[error("unsupported media version {got} (this side speaks {VERSION})")]
    UnsupportedVersion {
        /// Version received.
        got: ProtocolVersion,
    },
    /// Video where audio was expected or the reverse, or an unknown kind.
    #[error("unexpected media kind {kind}")]
    WrongKind {
        /// The kind byte.
        kind: u8,
    },
    /// Unknown codec byte.
    #[error("unknown codec {codec}")]
    UnknownCodec {
        /// The codec byte.
        codec: u8,
    },
    /// Unknown stereo layout or reserved bits set.
    #[error("bad flags or reserved bytes")]
    BadFlags,
    /// Payload too large.
    #[error("payload of {len} bytes exceeds the limit of {max}")]
    Oversized {
        /// Payload length.
        len: usize,
        /// Limit.
        max: usize,
    },
    /// A format field is out of range.
    #[error("bad format: {what}")]
    BadFormat {
        /// Which field.
        what: &'static str,
    },
    /// Timestamp outside 2001–2100.
    #[error("timestamp {stamp_us} us is not between 2001 and 2100")]
    AbsurdTimestamp {
        /// Timestamp received.
        stamp_us: u64,
    },
}

struct RawHeader {
    kind: u8,
    codec: u8,
    flags: u8,
    seq: u64,
    stamp_us: u64,
    word_a: u16,
    word_b: u16,
    dword: u32,
}

fn write_frame(header: &RawHeader, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&MAGIC);
    out.push(VERSION.major as u8);
    out.push(VERSION.minor as u8);
    out.push(header.kind);
    out.push(header.codec);
    out.push(header.flags);
    out.extend_from_slice(&[0, 0, 0]);
    out.extend_from_slice(&header.seq.to_le_bytes());
    out.extend_from_slice(&header.stamp_us.to_le_bytes());
    out.extend_from_slice(&header.word_a.to_le_bytes());
    out.extend_from_slice(&header.word_b.to_le_bytes());
    out.extend_from_slice(&header.dword.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn le_u16(bytes: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([bytes[at], bytes[at + 1]])
}
fn le_u32(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
}
fn le_u64(bytes: &[u8], at: usize) -> u64 {
    let mut word = [0u8; 8];
    word.copy_from_slice(&bytes[at..at + 8]);
    u64::from_le_bytes(word)
}

/// Parses the header and returns it with the payload slice. Every index is bounds-checked first.
fn read_frame(
    bytes: &[u8],
    kind: u8,
    max_payload: usize,
) -> Result<(RawHeader, &[u8]), MediaError> {
    if bytes.len() < HEADER_LEN {
        return Err(MediaError::Truncated {
            len: bytes.len(),
            needed: HEADER_LEN,
        });
    }
    if bytes[0..4] != MAGIC {
        return Err(MediaError::BadMagic);
    }
    let version = ProtocolVersion {
        major: u16::from(bytes[4]),
        minor: u16::from(bytes[5]),
    };
    if !VERSION.accepts(version) {
        return Err(MediaError::UnsupportedVersion { got: version });
    }
    if bytes[6] != kind {
        return Err(MediaError::WrongKind { kind: bytes[6] });
    }
    if bytes[9..12] != [0, 0, 0] {
        return Err(MediaError::BadFlags);
    }
    let header = RawHeader {
        kind,
        codec: bytes[7],
        flags: bytes[8],
        seq: le_u64(bytes, 12),
        stamp_us: le_u64(bytes, 20),
        word_a: le_u16(bytes, 28),
        word_b: le_u16(bytes, 30),
        dword: le_u32(bytes, 32),
    };
    if !(MIN_STAMP_US..=MAX_STAMP_US).contains(&header.stamp_us) {
        return Err(MediaError::AbsurdTimestamp {
            stamp_us: header.stamp_us,
        });
    }
    let len = le_u32(bytes, 36) as usize;
    if len > max_payload {
        return Err(MediaError::Oversized {
            len,
            max: max_payload,
        });
    }
    let needed = HEADER_LEN + len;
    if bytes.len() < needed {
        return Err(MediaError::Truncated {
            len: bytes.len(),
            needed,
        });
    }
    if bytes.len() > needed {
        return Err(MediaError::TrailingBytes {
            extra: bytes.len() - needed,
        });
    }
    Ok((header, &bytes[HEADER_LEN..]))
}

impl VideoFrame {
    /// Encodes the frame; fails only on values a receiver would reject.
    pub fn encode(&self) -> Result<Vec<u8>, MediaError> {
        self.check()?;
        let codec = match self.codec {
            VideoCodec::H264 => 1,
            VideoCodec::Jpeg => 2,
            VideoCodec::RawI420 => 3,
            VideoCodec::Depth16 => 4,
        };
        let layout = match self.layout {
            StereoLayout::Mono => 0,
            StereoLayout::SideBySide => 1,
            StereoLayout::TopBottom => 2,
        };
        let flags = u8::from(self.keyframe) | (layout << 1);
        let header = RawHeader {
            kind: KIND_VIDEO,
            codec,
            flags,
            seq: self.seq,
            stamp_us: self.stamp_us,
            word_a: self.width,
            word_b: self.height,
            dword: 0,
        };
        Ok(write_frame(&header, &self.payload))
    }

    /// Decodes and checks a frame.
    pub fn decode(bytes: &[u8]) -> Result<Self, MediaError> {
        let (header, payload) = read_frame(bytes, KIND_VIDEO, MAX_VIDEO_PAYLOAD)?;
        let codec = match header.codec {
            1 => VideoCodec::H264,
            2 => VideoCodec::Jpeg,
            3 => VideoCodec::RawI420,
            4 => VideoCodec::Depth16,
            codec => return Err(MediaError::UnknownCodec { codec }),
        };
        if header.flags & !0b111 != 0 || header.dword != 0 {
            return Err(MediaError::BadFlags);
        }
        let layout = match (header.flags >> 1) & 0b11 {
            0 => StereoLayout::Mono,
            1 => StereoLayout::SideBySide,
            2 => StereoLayout::TopBottom,
            _ => return Err(MediaError::BadFlags),
        };
        let frame = VideoFrame {
            seq: header.seq,
            stamp_us: header.stamp_us,
            codec,
            keyframe: header.flags & 1 == 1,
            layout,
            width: header.word_a,
            height: header.word_b,
            payload: payload.to_vec(),
        };
        frame.check()?;
        Ok(frame)
    }

    fn check(&self) -> Result<(), MediaError> {
        if !(1..=8192).contains(&self.width) {
            return Err(MediaError::BadFormat { what: "width" });
        }
        if !(1..=8192).contains(&self.height) {
            return Err(MediaError::BadFormat { what: "height" });
        }
        if self.payload.len() > MAX_VIDEO_PAYLOAD {
            return Err(MediaError::Oversized {
                len: self.payload.len(),
                max: MAX_VIDEO_PAYLOAD,
            });
        }
        if self.codec == VideoCodec::Depth16
            && (self.layout != StereoLayout::Mono
                || self.payload.len() != usize::from(self.width) * usize::from(self.height) * 2)
        {
            return Err(MediaError::BadFormat {
                what: "depth payload length or layout",
            });
        }
        if !(MIN_STAMP_US..=MAX_STAMP_US).contains(&self.stamp_us) {
            return Err(MediaError::AbsurdTimestamp {
                stamp_us: self.stamp_us,
            });
        }
        Ok(())
    }
}

impl AudioPacket {
    /// Encodes the packet; fails only on values a receiver would reject.
    pub fn encode(&self) -> Result<Vec<u8>, MediaError> {
        self.check()?;
        let codec = match self.codec {
            AudioCodec::Opus => 1,
            AudioCodec::PcmS16le => 2,
        };
        let header = RawHeader {
            kind: KIND_AUDIO,
            codec,
            flags: 0,
            seq: self.seq,
            stamp_us: self.stamp_us,
            word_a: self.channels,
            word_b: self.samples,
            dword: self.sample_rate_hz,
        };
        Ok(write_frame(&header, &self.payload))
    }

    /// Decodes and checks a packet.
    pub fn decode(bytes: &[u8]) -> Result<Self, MediaError> {
        let (header, payload) = read_frame(bytes, KIND_AUDIO, MAX_AUDIO_PAYLOAD)?;
        let codec = match header.codec {
            1 => AudioCodec::Opus,
            2 => AudioCodec::PcmS16le,
            codec => return Err(MediaError::UnknownCodec { codec }),
        };
        if header.flags != 0 {
            return Err(MediaError::BadFlags);
        }
        let packet = AudioPacket {
            seq: header.seq,
            stamp_us: header.stamp_us,
            codec,
            channels: header.word_a,
            samples: header.word_b,
            sample_rate_hz: header.dword,
            payload: payload.to_vec(),
        };
        packet.check()?;
        Ok(packet)
    }

    fn check(&self) -> Result<(), MediaError> {
        if !(1..=2).contains(&self.channels) {
            return Err(MediaError::BadFormat { what: "channels" });
        }
        if !(1..=5760).contains(&self.samples) {
            return Err(MediaError::BadFormat { what: "samples" });
        }
        if ![8000, 12000, 16000, 24000, 48000].contains(&self.sample_rate_hz) {
            return Err(MediaError::BadFormat {
                what: "sample_rate_hz",
            });
        }
        if self.codec == AudioCodec::PcmS16le
            && self.payload.len() != usize::from(self.channels) * usize::from(self.samples) * 2
        {
            return Err(MediaError::BadFormat {
                what: "pcm payload length",
            });
        }
        if self.payload.len() > MAX_AUDIO_PAYLOAD {
            return Err(MediaError::Oversized {
                len: self.payload.len(),
                max: MAX_AUDIO_PAYLOAD,
            });
        }
        if !(MIN_STAMP_US..=MAX_STAMP_US).contains(&self.stamp_us) {
            return Err(MediaError::AbsurdTimestamp {
                stamp_us: self.stamp_us,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
