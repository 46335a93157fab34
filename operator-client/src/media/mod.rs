//! Media at the operator station: the robot's cameras (decode, latency from the frame stamp,
//! hand-off to the VR app) and, in its own module, audio.

pub mod video;
