//! Tests for the simulated base.
