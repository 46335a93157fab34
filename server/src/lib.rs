//! asha-server: the robot-side teleoperation server (IK, servo buses, control loop, transport).

pub mod servo;
pub mod sim;
pub mod maestro;
pub mod transmission;
pub mod config;
pub mod hardware;
