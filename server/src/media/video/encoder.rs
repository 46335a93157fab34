//! H.264 encoding with OpenH264 (the `openh264` crate, built from source with its nasm
//! assembly): constrained baseline, no B-frames, bitrate rate control, slices of a bounded size
//! encoded on a few threads, a periodic keyframe and one on request; every keyframe carries SPS
//! and PPS (docs/media.md).

use openh264::OpenH264API;
use openh264::encoder::{
    BitRate, Complexity, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, Profile,
    RateControlMode, SpsPpsStrategy, UsageType, VuiConfig,
};
use openh264::formats::YUVSlices;

use super::frame::I420Frame;

/// Why encoding failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// OpenH264 refused the configuration or the frame.
    #[error("openh264: {0}")]
    OpenH264(String),
    /// The frame does not have the configured size.
    #[error("frame is {got_w}x{got_h}, the encoder was configured for {want_w}x{want_h}")]
    WrongSize {
        /// Frame width.
        got_w: usize,
        /// Frame height.
        got_h: usize,
        /// Encoder width.
        want_w: usize,
        /// Encoder height.
        want_h: usize,
    },
}

/// What the encoder needs.
#[derive(Debug, Clone, Copy)]
pub struct EncoderSettings {
    /// Frame width, pixels.
    pub width: usize,
    /// Frame height, pixels.
    pub height: usize,
    /// Frames per second.
    pub fps: f64,
    /// Target bitrate, bits per second.
    pub bitrate_bps: u32,
    /// Frames between periodic keyframes.
    pub keyframe_every: u32,
    /// Encoder threads (OpenH264 encodes slices in parallel), 1–4.
    pub threads: u16,
    /// Largest slice, bytes; 0: one slice per picture (then one thread is all that works).
    pub slice_max_bytes: u32,
}

/// One encoded access unit (Annex B, 4-byte start codes).
#[derive(Debug, Clone)]
pub struct AccessUnit {
    /// The bytes; empty if the encoder skipped the frame.
    pub bytes: Vec<u8>,
    /// An IDR (with SPS and PPS in front).
    pub keyframe: bool,
}

/// An H.264 encoder for one camera.
pub struct H264Encoder {
    encoder: Encoder,
    settings: EncoderSettings,
}

impl std::fmt::Debug for H264Encoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("H264Encoder")
            .field("settings", &self.settings)
            .finish_non_exhaustive()
    }
}

impl H264Encoder {
    /// An encoder with the settings of docs/media.md.
    pub fn new(settings: EncoderSettings) -> Result<Self, EncodeError> {
        let config = EncoderConfig::new()
            .bitrate(BitRate::from_bps(settings.bitrate_bps))
            .max_frame_rate(FrameRate::from_hz(settings.fps as f32))
            .rate_control_mode(RateControlMode::Bitrate)
            .usage_type(UsageType::CameraVideoRealTime)
            .skip_frames(false)
            .intra_frame_period(IntraFramePeriod::from_num_frames(settings.keyframe_every))
            .complexity(Complexity::Low)
            .num_threads(settings.threads)
            .sps_pps_strategy(SpsPpsStrategy::ConstantId)
            .scene_change_detect(false)
            .profile(Profile::Baseline)
            .vui(VuiConfig::bt709());
        // Slices of a bounded size are what OpenH264 spreads over its threads: a keyframe (four
        // to six times the bytes of a P frame) then becomes several slices encoded at once.
        let config = match settings.slice_max_bytes {
            0 => config,
            bytes => config.max_slice_len(bytes),
        };
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|error| EncodeError::OpenH264(error.to_string()))?;
        Ok(Self { encoder, settings })
    }

    /// Makes the next frame a keyframe.
    pub fn force_keyframe(&mut self) {
        self.encoder.force_intra_frame();
    }

    /// Encodes one frame.
    pub fn encode(&mut self, frame: &I420Frame) -> Result<AccessUnit, EncodeError> {
        if frame.width != self.settings.width || frame.height != self.settings.height {
            return Err(EncodeError::WrongSize {
                got_w: frame.width,
                got_h: frame.height,
                want_w: self.settings.width,
                want_h: self.settings.height,
            });
        }
        let (w, h) = (frame.width, frame.height);
        let source = YUVSlices::new((&frame.y, &frame.u, &frame.v), (w, h), (w, w / 2, w / 2));
        let timestamp = openh264::Timestamp::from_millis(frame.stamp_us / 1000);
        let stream = self
            .encoder
            .encode_at(&source, timestamp)
            .map_err(|error| EncodeError::OpenH264(error.to_string()))?;
        let keyframe = matches!(stream.frame_type(), FrameType::IDR | FrameType::I);
        let mut bytes = Vec::new();
        stream.write_vec(&mut bytes);
        Ok(AccessUnit { bytes, keyframe })
    }
}
