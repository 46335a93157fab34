//! asha-audio: the audio both ends speak, shared by the robot server and the operator station.
//!
//! Opus 20 ms frames at 48 kHz mono in the protocol's audio packets ([`codec`]), a jitter buffer
//! with loss concealment ([`jitter`], pure), the sources and sinks they run between (synthetic,
//! WAV file, and sound cards through cpal with the `device` feature: [`source`]), and the
//! capture and playback threads ([`pipeline`]).

#[cfg(feature = "codec")]
pub mod codec;
#[cfg(feature = "device")]
pub mod device;
pub mod jitter;
#[cfg(feature = "codec")]
pub mod pipeline;
#[cfg(feature = "codec")]
pub mod source;
