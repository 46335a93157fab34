//! The control loop's pure core.
//!
//! [`law`] is the one decision step the control thread calls per tick; the thread itself
//! (timing, drivers, transport) lives elsewhere and owns all I/O.
//! [`mod@bench`] times the law (`asha-server law-bench`).

pub mod arm;
pub mod bench;
pub mod law;
pub mod runner;
