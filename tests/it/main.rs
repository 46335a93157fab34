//! End-to-end tests: spawn the real binaries on loopback, plus the tidy checks.
//!
//! Build the binaries first: `cargo build --workspace --bins` (./test.sh does).

mod audio;
mod bringup;
mod contract;
mod dashboard;
mod faults;
mod firstrun;
mod foxglove;
mod grasp;
mod operator;
mod record;
mod replay;
mod robot_record;
mod routing;
mod runtime;
mod security;
mod shutdown;
mod tidy;
mod video;
