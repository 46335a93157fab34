//! Control: the safety law, the per-arm teleoperation IK and the control thread that runs them.
//!
//! [`law`] is the one pure decision step the control thread calls per tick; [`arm`] retargets
//! and solves one arm (pure); [`commands`] decides which operator commands apply (pure);
//! [`runner`] is the thread itself (timing, device hand-off, telemetry out), the only part here
//! with side effects; [`settings`] holds the settings types the configuration builds for them.

pub mod arm;
pub mod assembly;
pub mod commands;
pub mod law;
pub mod runner;
pub mod settings;
