//! asha-server: the robot-side teleoperation server.
//!
//! Data flow: Zenoh samples ([`transport`]) → latest-value slots → the control thread
//! ([`control`]) → IK ([`ik`]) and the safety law ([`control::law`]) → the devices
//! ([`devices`]: servo and Maestro drivers through transmissions) → telemetry
//! ([`telemetry`]) back out through [`transport`].
//! [`config`] is the one home of configuration; [`app`] assembles the process (and the demo);
//! [`media`] holds audio and lip sync (and video).
//! [`sim`] provides byte-exact emulators of the buses; [`tools`] holds the benchmarks.

pub mod app;
pub mod clock;
pub mod config;
pub mod control;
pub mod devices;
pub mod ik;
pub mod media;
pub mod sim;
pub mod telemetry;
pub mod tools;
pub mod transport;
