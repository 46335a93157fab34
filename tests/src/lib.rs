//! Test-support library for the end-to-end crate (binary location, temp configs).
