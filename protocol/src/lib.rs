//! asha wire protocol: every message, key expression, encoding and version.
//!
//! This crate does no I/O, knows nothing of tokio or sessions and never reads a clock.
#![warn(missing_docs)]
