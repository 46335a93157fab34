//! Video: camera sources, the synthetic pattern camera with its frame stamp and depth, H.264
//! encoding, the JPEG preview, and the threads that run one camera (docs/media.md).

pub mod depth_tap;
pub mod frame;
pub mod handoff;
pub mod pattern;
pub mod source;
pub mod yuyv;

#[cfg(all(feature = "v4l2", target_os = "linux"))]
pub mod v4l2;

#[cfg(feature = "media")]
pub mod encoder;
#[cfg(feature = "media")]
pub mod pipeline;
#[cfg(feature = "media")]
pub mod preview;

#[cfg(all(test, feature = "media"))]
mod tests;
