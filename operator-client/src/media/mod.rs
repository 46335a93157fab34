//! Media at the operator station: the robot's cameras (decode, latency from the frame stamp,
//! hand-off to the VR app) and audio (microphone → Opus → `operator/audio`, `robot/audio` →
//! jitter buffer → speaker; the codec core is the shared `asha-audio` crate).

pub mod audio;
pub mod video;
