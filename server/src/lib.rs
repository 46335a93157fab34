//! asha-server: the robot-side teleoperation server.
//!
//! Data flow: Zenoh samples ([`transport`]) → latest-value slots → the control thread
//! ([`control`]) → IK ([`ik`]) and the safety law → servo drivers ([`servo`]) → telemetry back out
//! through [`transport`].

pub mod clock;
pub mod config;
pub mod latency;
pub mod transport;
