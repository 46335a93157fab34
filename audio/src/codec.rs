//! Opus at 48 kHz mono in 20 ms frames, wrapped in the protocol's audio packets.
//!
//! Settings follow the measured reference setup: `Voip`, voice signal, constrained VBR, no DTX;
//! in-band FEC when asked for, which libopus only produces when the expected loss is above 0
//! (and which needs ≥ 32 kbit/s to stay fullband). The decoder conceals a missing frame with
//! FEC from the following packet when it is here, otherwise with packet-loss concealment.
//! Every received packet is checked before it is decoded: codec, channels, rate and duration must
//! be those of one 20 ms mono Opus frame, so a hostile packet can never ask for more output than
//! the 960-sample buffer.

use asha_protocol::media::{AudioCodec, AudioPacket};

use super::jitter::Playout;

/// Sample rate of every audio stream, Hz.
pub const SAMPLE_RATE_HZ: u32 = 48_000;
/// Samples in one 20 ms frame.
pub const FRAME_SAMPLES: usize = 960;
/// One frame, µs.
pub const FRAME_US: u64 = 20_000;
/// Largest encoded frame the encoder may write, bytes.
const MAX_PACKET: usize = 1500;

/// How the encoder runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderSettings {
    /// Target bitrate, bit/s (6000..=510000).
    pub bitrate_bps: u32,
    /// In-band forward error correction.
    pub fec: bool,
    /// Expected packet loss, percent (0..=100); FEC is produced only when this is above 0.
    pub expected_loss_pct: u8,
    /// Encoder complexity 0..=10.
    pub complexity: u8,
}

impl Default for EncoderSettings {
    fn default() -> Self {
        Self {
            bitrate_bps: 32_000,
            fec: true,
            expected_loss_pct: 10,
            complexity: 5,
        }
    }
}

/// An Opus failure.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CodecError {
    /// libopus refused a setting or a frame.
    #[error("opus: {0}")]
    Opus(#[from] opus::Error),
    /// A frame of the wrong length was handed to the encoder.
    #[error("an audio frame has {got} samples, {FRAME_SAMPLES} expected")]
    FrameLength {
        /// Samples given.
        got: usize,
    },
    /// An audio thread could not be started.
    #[error("cannot start an audio thread: {0}")]
    Thread(String),
}

/// Why a received audio packet was refused before decoding.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PacketRejection {
    /// Not Opus.
    #[error("audio codec {0:?} is not opus")]
    Codec(AudioCodec),
    /// Not mono 48 kHz 960 samples in the header.
    #[error(
        "audio header says {channels} ch, {sample_rate_hz} Hz, {samples} samples; 1 ch, 48000 Hz, 960 expected"
    )]
    Format {
        /// Channels.
        channels: u16,
        /// Rate.
        sample_rate_hz: u32,
        /// Samples.
        samples: u16,
    },
    /// The Opus payload is empty, unparsable or not 20 ms long.
    #[error("opus payload is not one 20 ms frame")]
    Payload,
}

/// Checks that `packet` is one 20 ms mono 48 kHz Opus frame (header and payload agree).
pub fn check_packet(packet: &AudioPacket) -> Result<(), PacketRejection> {
    if packet.codec != AudioCodec::Opus {
        return Err(PacketRejection::Codec(packet.codec));
    }
    if packet.channels != 1
        || packet.sample_rate_hz != SAMPLE_RATE_HZ
        || usize::from(packet.samples) != FRAME_SAMPLES
    {
        return Err(PacketRejection::Format {
            channels: packet.channels,
            sample_rate_hz: packet.sample_rate_hz,
            samples: packet.samples,
        });
    }
    if packet.payload.is_empty() {
        return Err(PacketRejection::Payload);
    }
    match opus::packet::get_nb_samples(&packet.payload, SAMPLE_RATE_HZ) {
        Ok(FRAME_SAMPLES) => Ok(()),
        _ => Err(PacketRejection::Payload),
    }
}

/// Encodes 20 ms frames into audio packets with consecutive sequence numbers.
pub struct AudioEncoder {
    encoder: opus::Encoder,
    buffer: Vec<u8>,
    seq: u64,
}

impl std::fmt::Debug for AudioEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AudioEncoder")
            .field("seq", &self.seq)
            .finish()
    }
}

impl AudioEncoder {
    /// An encoder with `settings`.
    pub fn new(settings: &EncoderSettings) -> Result<Self, CodecError> {
        let mut encoder = opus::Encoder::new(
            SAMPLE_RATE_HZ,
            opus::Channels::Mono,
            opus::Application::Voip,
        )?;
        encoder.set_bitrate(opus::Bitrate::Bits(settings.bitrate_bps as i32))?;
        encoder.set_inband_fec(settings.fec)?;
        encoder.set_packet_loss_perc(i32::from(settings.expected_loss_pct.min(100)))?;
        encoder.set_vbr(true)?;
        encoder.set_vbr_constraint(true)?;
        encoder.set_dtx(false)?;
        encoder.set_complexity(i32::from(settings.complexity.min(10)))?;
        encoder.set_signal(opus::Signal::Voice)?;
        Ok(Self {
            encoder,
            buffer: vec![0; MAX_PACKET],
            seq: 0,
        })
    }

    /// The codec's algorithmic delay, samples (312 for `Voip`: 6.5 ms).
    pub fn lookahead_samples(&mut self) -> Result<u32, CodecError> {
        Ok(self.encoder.get_lookahead()?.max(0) as u32)
    }

    /// Encodes one frame (`FRAME_SAMPLES` samples in −1..1) captured at `stamp_us` (wall µs).
    pub fn encode(&mut self, frame: &[f32], stamp_us: u64) -> Result<AudioPacket, CodecError> {
        if frame.len() != FRAME_SAMPLES {
            return Err(CodecError::FrameLength { got: frame.len() });
        }
        let len = self.encoder.encode_float(frame, &mut self.buffer)?;
        let packet = AudioPacket {
            seq: self.seq,
            stamp_us,
            codec: AudioCodec::Opus,
            channels: 1,
            samples: FRAME_SAMPLES as u16,
            sample_rate_hz: SAMPLE_RATE_HZ,
            payload: self.buffer[..len].to_vec(),
        };
        self.seq += 1;
        Ok(packet)
    }
}

/// What the decoder did, since it was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Frames decoded from their packet.
    pub decoded: u64,
    /// Lost frames rebuilt from the next packet's FEC.
    pub fec: u64,
    /// Lost frames concealed (PLC).
    pub concealed: u64,
    /// Packets libopus refused (concealed instead).
    pub undecodable: u64,
}

/// Decodes the jitter buffer's playout into 20 ms frames.
pub struct AudioDecoder {
    decoder: opus::Decoder,
    frame: Vec<f32>,
    stats: DecodeStats,
}

impl std::fmt::Debug for AudioDecoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AudioDecoder")
            .field("stats", &self.stats)
            .finish()
    }
}

impl AudioDecoder {
    /// A decoder for 48 kHz mono.
    pub fn new() -> Result<Self, CodecError> {
        Ok(Self {
            decoder: opus::Decoder::new(SAMPLE_RATE_HZ, opus::Channels::Mono)?,
            frame: vec![0.0; FRAME_SAMPLES],
            stats: DecodeStats::default(),
        })
    }

    /// The counters.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    fn conceal(&mut self) {
        self.stats.concealed += 1;
        if self
            .decoder
            .decode_float(&[], &mut self.frame[..FRAME_SAMPLES], false)
            .is_err()
        {
            self.frame.fill(0.0);
        }
    }

    /// The 20 ms frame for `playout`, or `None` when idle. Never fails: a packet libopus refuses
    /// is counted and concealed.
    pub fn decode<P: AsRef<[u8]>>(&mut self, playout: &Playout<P>) -> Option<&[f32]> {
        match playout {
            Playout::Idle => return None,
            Playout::Packet(payload) => {
                match self.decoder.decode_float(
                    payload.as_ref(),
                    &mut self.frame[..FRAME_SAMPLES],
                    false,
                ) {
                    Ok(FRAME_SAMPLES) => self.stats.decoded += 1,
                    _ => {
                        self.stats.undecodable += 1;
                        self.conceal();
                    }
                }
            }
            Playout::Lost { next: Some(next) } => {
                match self.decoder.decode_float(
                    next.as_ref(),
                    &mut self.frame[..FRAME_SAMPLES],
                    true,
                ) {
                    Ok(FRAME_SAMPLES) => self.stats.fec += 1,
                    _ => self.conceal(),
                }
            }
            Playout::Lost { next: None } => self.conceal(),
        }
        Some(&self.frame)
    }
}

#[cfg(test)]
mod tests;
