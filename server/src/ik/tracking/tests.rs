//! Tests of `ik::tracking`.
use super::*;
