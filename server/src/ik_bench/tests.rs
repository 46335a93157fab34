//! Tests of `ik_bench`.
use super::*;
