//! asha-server: the robot-side teleoperation server (IK, servo buses, control loop, transport).

pub mod config;
pub mod hardware;
pub mod maestro;
pub mod servo;
pub mod sim;
pub mod transmission;
