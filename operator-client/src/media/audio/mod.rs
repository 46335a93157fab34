//! Audio: Opus 20 ms frames at 48 kHz mono in the protocol's audio packets, a jitter buffer with
//! loss concealment, and the sources and sinks they run between (synthetic, WAV file, sound card).
//!
//! [`jitter`] is pure; [`codec`] wraps libopus; [`source`] holds the I/O; [`pipeline`] runs
//! capture → encode and jitter buffer → decode → sink on their own threads.

pub mod codec;
#[cfg(feature = "audio-device")]
pub mod device;
pub mod jitter;
pub mod pipeline;
pub mod source;
