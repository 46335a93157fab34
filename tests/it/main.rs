//! End-to-end tests: spawn the real binaries on loopback, plus the tidy checks.
