//! Media on the operator station: audio (microphone → Opus → `operator/audio`, `robot/audio` →
//! jitter buffer → speaker) and, from the video work, the robot's cameras.
//!
//! The audio core here (codec wrapper, jitter buffer, WAV and synthetic sources and sinks) is also
//! what the robot server plays and captures with (`asha_server::media::audio`).

pub mod audio;
