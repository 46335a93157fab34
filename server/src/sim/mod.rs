//! Device emulators (part of the product: the demo robot runs on them and the tests use them).
//!
//! - [`feetech`]: a byte-exact Feetech bus with per-servo register images and simulated motion.
//! - [`maestro`]: a Pololu Mini Maestro 24 command port whose analog inputs come from [`world`].
//! - [`clock`]: the injectable simulated clock that paces wire time.
//! - [`pty`]: serving an emulator on a pseudo-terminal for the `sim-bus`/`sim-maestro` commands.
//!
//! The same emulator code runs in-process (through an in-memory link implementing
//! [`crate::devices::servo::bus::SerialLink`]) and behind a pty.

pub mod clock;
pub mod feetech;
pub mod maestro;
pub mod pty;
pub mod world;
