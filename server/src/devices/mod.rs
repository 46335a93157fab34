//! The robot's devices: drivers, transmissions and the map from the law's joints onto them.
//!
//! [`servo`] (Feetech buses) and [`maestro`] (Pololu Maestro boards) are the drivers, each with a
//! pure packet codec and a narrow link trait; [`transmission`] converts joint angles to actuator
//! units (pure); [`base`] drives the differential-drive base; [`open`] opens the configured ports
//! or wires in the emulators; [`robot`] maps the law's flat joint list onto all of them and runs
//! one worker thread per bus.
//! Only [`servo::bus`] and [`maestro::driver`] touch serial ports.

pub mod base;
pub mod maestro;
pub mod open;
pub mod robot;
pub mod servo;
pub mod transmission;
