//! asha-server: the robot-side teleoperation server.
//!
//! Data flow: Zenoh samples ([`transport`]) → latest-value slots → the control thread
//! ([`control`]) → IK and the safety law ([`control::law`]) → servo drivers → telemetry back out
//! through [`transport`].

pub mod base;
pub mod clock;
pub mod config;
pub mod control;
pub mod ik;
pub mod ik_bench;
pub mod latency;
pub mod transport;
