//! IK benchmarks (placeholder until written).
fn main() {}
