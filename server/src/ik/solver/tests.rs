//! Tests of `ik::solver`.
use super::*;
