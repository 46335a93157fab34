//! Tests for the control step.
