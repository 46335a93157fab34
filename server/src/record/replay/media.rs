//! Media frames back from their recorded form (pure): what a replay publishes on a video,
//! preview or audio key is the 40-byte ASHM frame the robot published (docs/protocol.md §8), so
//! operator stations and dashboards decode a replay as they decode a live robot.
//!
//! A recording keeps H.264 video as `foxglove.CompressedVideo`, JPEG previews as
//! `foxglove.CompressedImage`, Opus as `foxglove.CompressedAudio` and PCM as `foxglove.RawAudio`
//! (`record::classify`), with the stream's width, height and layout (video) or sample rate and
//! channels (audio) in the channel metadata. The header fields the Foxglove messages do not carry
//! are rebuilt from the payload: the key-frame flag from the H.264 NAL unit types (an IDR slice
//! or a parameter set), the samples of an Opus packet from its TOC byte (RFC 6716 §3.1), those of
//! PCM from its length; the sequence number is the MCAP message's (the low 32 bits of the
//! original), the stamp the Foxglove timestamp.

use asha_protocol::media::{AudioCodec, AudioPacket, StereoLayout, VideoCodec, VideoFrame};
use foxglove::Decode;
use foxglove::messages::{CompressedAudio, CompressedImage, CompressedVideo, RawAudio, Timestamp};

use super::super::classify::{BINARY_ENCODING, MEDIA_ENCODING, layout_from_name};
use super::super::reader::ChannelInfo;

/// How a channel's recorded bytes become the published payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restore {
    /// The bytes are the payload (JSON, media kept raw, unknown bytes).
    AsRecorded,
    /// A Foxglove `CompressedVideo` (H.264) or `CompressedImage` (JPEG) back into a video frame.
    Video {
        /// H.264 or JPEG.
        codec: VideoCodec,
        /// Frame width, pixels.
        width: u16,
        /// Frame height, pixels.
        height: u16,
        /// Stereo packing.
        layout: StereoLayout,
    },
    /// A Foxglove `CompressedAudio` (Opus) or `RawAudio` (PCM) back into an audio packet.
    Audio {
        /// Opus or PCM.
        codec: AudioCodec,
        /// Sample rate, Hz.
        sample_rate_hz: u32,
        /// Channels.
        channels: u16,
    },
}

/// Why a recorded media message could not be rebuilt.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RestoreError {
    /// The protobuf message does not decode.
    #[error("the recorded {schema} message does not decode: {reason}")]
    Protobuf {
        /// Schema name.
        schema: &'static str,
        /// The decoder's reason.
        reason: String,
    },
    /// An Opus packet whose TOC byte gives no sample count.
    #[error("an Opus packet with no frame count (empty or code-3 packet without its count byte)")]
    OpusToc,
    /// The rebuilt frame is one a receiver would refuse.
    #[error("the rebuilt frame is invalid: {0}")]
    Invalid(#[from] asha_protocol::media::MediaError),
}

impl Restore {
    /// How `channel` is republished, or `None` when it cannot be (derived channels, a Foxglove
    /// channel whose metadata lacks the stream's geometry or format).
    pub fn for_channel(channel: &ChannelInfo) -> Option<Self> {
        if channel.topic.starts_with("derived/") {
            return None;
        }
        let meta = |key: &str| channel.metadata.get(key).map(String::as_str);
        let number = |key: &str| meta(key).and_then(|value| value.parse::<u32>().ok());
        let video = |codec| {
            Some(Restore::Video {
                codec,
                width: u16::try_from(number("asha.width")?).ok()?,
                height: u16::try_from(number("asha.height")?).ok()?,
                layout: layout_from_name(meta("asha.layout")?)?,
            })
        };
        let audio = |codec| {
            Some(Restore::Audio {
                codec,
                sample_rate_hz: number("asha.sample_rate_hz")?,
                channels: u16::try_from(number("asha.channels")?).ok()?,
            })
        };
        match (
            channel.message_encoding.as_str(),
            channel.schema_name.as_deref(),
        ) {
            (encoding, _)
                if encoding == "json"
                    || encoding == MEDIA_ENCODING
                    || encoding == BINARY_ENCODING =>
            {
                Some(Restore::AsRecorded)
            }
            ("protobuf", Some("foxglove.CompressedVideo")) => video(VideoCodec::H264),
            ("protobuf", Some("foxglove.CompressedImage")) => video(VideoCodec::Jpeg),
            ("protobuf", Some("foxglove.CompressedAudio")) => audio(AudioCodec::Opus),
            ("protobuf", Some("foxglove.RawAudio")) => audio(AudioCodec::PcmS16le),
            _ => None,
        }
    }

    /// The payload to publish for one recorded message (`sequence` and `publish_time_ns` as
    /// recorded).
    pub fn payload(
        self,
        data: &[u8],
        sequence: u32,
        publish_time_ns: u64,
    ) -> Result<Vec<u8>, RestoreError> {
        match self {
            Restore::AsRecorded => Ok(data.to_vec()),
            Restore::Video {
                codec,
                width,
                height,
                layout,
            } => {
                let (stamp, payload) = match codec {
                    VideoCodec::Jpeg => {
                        let image = decode::<CompressedImage>(data, "foxglove.CompressedImage")?;
                        (image.timestamp, image.data)
                    }
                    _ => {
                        let video = decode::<CompressedVideo>(data, "foxglove.CompressedVideo")?;
                        (video.timestamp, video.data)
                    }
                };
                let keyframe = match codec {
                    VideoCodec::H264 => h264_decodes_alone(&payload),
                    _ => true,
                };
                Ok(VideoFrame {
                    seq: u64::from(sequence),
                    stamp_us: stamp_us(stamp, publish_time_ns),
                    codec,
                    keyframe,
                    layout,
                    width,
                    height,
                    payload: payload.to_vec(),
                }
                .encode()?)
            }
            Restore::Audio {
                codec,
                sample_rate_hz,
                channels,
            } => {
                let (stamp, payload) = match codec {
                    AudioCodec::Opus => {
                        let audio = decode::<CompressedAudio>(data, "foxglove.CompressedAudio")?;
                        (audio.timestamp, audio.data)
                    }
                    _ => {
                        let audio = decode::<RawAudio>(data, "foxglove.RawAudio")?;
                        (audio.timestamp, audio.data)
                    }
                };
                let samples = match codec {
                    AudioCodec::Opus => {
                        opus_samples(&payload, sample_rate_hz).ok_or(RestoreError::OpusToc)?
                    }
                    _ => payload.len() / (2 * usize::from(channels.max(1))),
                };
                Ok(AudioPacket {
                    seq: u64::from(sequence),
                    stamp_us: stamp_us(stamp, publish_time_ns),
                    codec,
                    channels,
                    samples: u16::try_from(samples).unwrap_or(u16::MAX),
                    sample_rate_hz,
                    payload: payload.to_vec(),
                }
                .encode()?)
            }
        }
    }
}

fn decode<M: Decode>(data: &[u8], schema: &'static str) -> Result<M, RestoreError> {
    M::decode(data).map_err(|error| RestoreError::Protobuf {
        schema,
        reason: error.to_string(),
    })
}

/// The Foxglove timestamp in µs since the epoch, or the message's publish time when absent.
fn stamp_us(stamp: Option<Timestamp>, publish_time_ns: u64) -> u64 {
    match stamp {
        Some(stamp) => u64::from(stamp.sec()) * 1_000_000 + u64::from(stamp.nsec() / 1000),
        None => publish_time_ns / 1000,
    }
}

/// Whether an H.264 Annex-B access unit decodes on its own: it holds an IDR slice (NAL type 5)
/// or a sequence parameter set (7), as the robot's encoder puts before every key frame.
pub fn h264_decodes_alone(access_unit: &[u8]) -> bool {
    let mut zeros = 0usize;
    let mut bytes = access_unit.iter();
    while let Some(&byte) = bytes.next() {
        if byte == 1 && zeros >= 2 {
            if let Some(&header) = bytes.next()
                && matches!(header & 0x1f, 5 | 7)
            {
                return true;
            }
            zeros = 0;
        } else if byte == 0 {
            zeros += 1;
        } else {
            zeros = 0;
        }
    }
    false
}

/// Samples per channel of one Opus packet at `sample_rate_hz`, from its TOC byte (RFC 6716
/// §3.1): the configuration gives the frame duration, the code the frame count.
pub fn opus_samples(packet: &[u8], sample_rate_hz: u32) -> Option<usize> {
    let toc = *packet.first()?;
    let config = toc >> 3;
    // Frame duration in units of 2.5 ms (120 samples at 48 kHz).
    let quarter_units: usize = match config {
        0..=11 => [4, 8, 16, 24][usize::from(config % 4)],
        12..=15 => [4, 8][usize::from(config % 2)],
        _ => [1, 2, 4, 8][usize::from(config % 4)],
    };
    let frames = match toc & 0x03 {
        0 => 1,
        1 | 2 => 2,
        _ => usize::from(*packet.get(1)? & 0x3f),
    };
    let samples_48k = frames * quarter_units * 120;
    Some(samples_48k * sample_rate_hz as usize / 48_000)
}

#[cfg(test)]
mod tests;
