//! Media on the robot: cameras, H.264, depth, preview (video work), audio and lip sync.
//!
//! [`lips`] is pure (viseme estimation from decoded speech); [`audio`] (feature `media`) runs the
//! robot's microphone → Opus → `robot/audio` and `operator/audio` → jitter buffer → speaker, and
//! feeds lip sync into the control thread's latest-value slot.

#[cfg(feature = "media")]
pub mod audio;
pub mod lips;
