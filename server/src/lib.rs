//! asha-server: the robot-side teleoperation server.
//!
//! Data flow: Zenoh samples ([`transport`]) → latest-value slots → the control thread
//! ([`control`]) → IK ([`ik`]) and the safety law ([`control::law`]) → servo drivers ([`servo`],
//! [`maestro`], through [`transmission`]) → telemetry back out through [`transport`].
//! Without hardware, [`sim`] provides byte-exact emulators of the buses.

pub mod app;
pub mod base;
pub mod bench_runtime;
pub mod clock;
pub mod config;
pub mod control;
pub mod demo;
pub mod hardware;
pub mod ik;
pub mod ik_bench;
pub mod latency;
pub mod maestro;
pub mod robot;
pub mod servo;
pub mod sim;
pub mod telemetry;
pub mod transmission;
pub mod transport;
