//! Tests of `ik::model`.
use super::*;
