//! The control loop's pure core.
//!
//! [`law`] is the one decision step the control thread calls per tick; the thread itself
//! (timing, drivers, transport) lives elsewhere and owns all I/O.

pub mod law;
