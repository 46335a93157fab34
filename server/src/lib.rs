//! asha-server: the robot-side teleoperation server.
//!
//! Data flow: Zenoh samples ([`transport`]) → latest-value slots → the control thread
//! ([`control`]) → IK ([`ik`]) and the safety law ([`control::law`]) → the devices
//! ([`devices`]: servo and Maestro drivers through transmissions) → telemetry
//! ([`telemetry`]) back out through [`transport`]. [`media`] runs the cameras (H.264, depth,
//! preview), audio and lip sync on their own threads, beside the control path.
//! [`config`] is the one home of configuration; [`app`] assembles the process (and the demo);
//! [`sim`] provides byte-exact emulators of the buses; [`tools`] holds the benchmarks;
//! `record` (feature `record`) writes and reads MCAP recordings; [`foxglove`] serves the same
//! channels live to the Foxglove app (feature `foxglove`).
//! [`dashboard`] serves the web dashboard (HTTP and WebSocket) from the telemetry in-process.
//! [`grasp`] runs the GGR-CNN grasp detector's commands (`asha-server grasp`, feature `grasp`).
//! [`placement`] pins threads to cores and gives the control thread a real-time priority.

pub mod app;
pub mod bringup;
pub mod clock;
pub mod config;
pub mod control;
pub mod dashboard;
pub mod devices;
pub mod foxglove;
pub mod grasp;
pub mod ik;
pub mod media;
pub mod placement;
#[cfg(feature = "record")]
pub mod record;
pub mod sim;
pub mod telemetry;
pub mod tools;
pub mod transport;
