//! Tests of `ik::retarget`.
use super::*;
