//! The robot's video at the station: frames from `robot/video/<camera>` go through a bounded
//! queue to a decoder thread (OpenH264), which reads the frame stamp from the decoded pixels for
//! the glass-to-glass latency and hands the encoded access units on to the VR app
//! ([`forward`], docs/operator-bridge.md).
//!
//! Bad input (truncated, oversized, bad header, undecodable H.264) is counted and skipped; the
//! decoder thread never stops for it. A decoder without a keyframe to start from (a late joiner,
//! or after an error) asks for one.
//!
//! With the `window` feature and `[video] window` (or `--window`), the first camera is also
//! shown in a desktop window ([`display`], `window`).

pub mod display;
pub mod stats;

#[cfg(all(feature = "window", feature = "media"))]
pub mod window;

#[cfg(feature = "media")]
pub mod forward;
#[cfg(feature = "media")]
pub mod receiver;
#[cfg(feature = "media")]
pub use receiver::VideoReceiver;

#[cfg(all(test, feature = "media"))]
mod tests;
