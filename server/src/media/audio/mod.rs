//! Audio on the robot: its microphone → Opus → `robot/audio`, and the pilot's `operator/audio`
//! → jitter buffer → Opus decode (FEC, PLC) → speaker, with lip sync from the decoded speech.
//!
//! [`settings`] (the `[audio]` table, built by `config`) is always compiled; the threads in
//! [`robot`] need the `media` feature. The codec, jitter buffer, sources and sinks are the
//! station's (`asha_audio`), so both ends speak exactly the same audio.

#[cfg(feature = "media")]
pub mod robot;
pub mod settings;
