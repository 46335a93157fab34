//! The media subsystem's resolved settings: one entry per `[[camera]]` of `robot.toml`.
//! [`crate::config`] reads and validates them; [`super::Media`] runs them.

use std::path::PathBuf;

use asha_protocol::media::StereoLayout;

/// Where a camera's frames come from.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum CameraSource {
    /// The synthetic stereo scene with the frame stamp (docs/media.md), and its depth.
    Pattern,
    /// A V4L2 (UVC) device giving YUYV, e.g. a ZED mini's side-by-side stream.
    V4l2 {
        /// The device node, e.g. `/dev/video0`.
        device: PathBuf,
    },
}

/// One camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSettings {
    /// Name (an identifier): the last segment of `robot/video/<camera>`.
    pub name: String,
    /// Frame source.
    pub source: CameraSource,
    /// Width of the whole frame as sent (both views for side-by-side), pixels; even.
    pub width: u16,
    /// Height of the whole frame, pixels; even.
    pub height: u16,
    /// Frames per second.
    pub fps: f64,
    /// How the stereo pair is packed.
    pub layout: StereoLayout,
    /// H.264 target bitrate, bits per second.
    pub bitrate_bps: u32,
    /// A keyframe at least this often, seconds (besides the ones on request).
    pub keyframe_interval_s: f64,
    /// H.264 encoder threads, 1–4.
    pub encoder_threads: u16,
    /// Largest H.264 slice, bytes (0: one slice per picture).
    pub slice_max_bytes: u32,
    /// Depth frames per second on `robot/depth/<camera>` (0 = none).
    pub depth_hz: f64,
    /// JPEG previews per second on `robot/preview/<camera>` (0 = none).
    pub preview_hz: f64,
    /// JPEG quality of the preview, 1–100.
    pub preview_quality: u8,
}

impl CameraSettings {
    /// The view the stamp, the preview and the depth refer to: the left view of a stereo pair,
    /// `(width, height)`.
    pub fn left_view(&self) -> (usize, usize) {
        let (width, height) = (usize::from(self.width), usize::from(self.height));
        match self.layout {
            StereoLayout::SideBySide => (width / 2, height),
            StereoLayout::TopBottom => (width, height / 2),
            _ => (width, height),
        }
    }
}

/// Every camera of the robot.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MediaSettings {
    /// The cameras, in file order.
    pub cameras: Vec<CameraSettings>,
    /// Cores the camera threads run on (`[media] cpus`; empty: any).
    pub cpus: Vec<usize>,
}
