//! Tests for the law bench and the demo joint set.

use super::*;

#[test]
fn demo_settings_are_valid() {
    let config = LawConfig::new(demo_settings()).unwrap();
    assert_eq!(config.n_joints(), 43);
    assert!(config.joint_idx("R_elbow_pitch_joint").is_some());
    assert_eq!(config.ik_len(Side::Left), 9);
}

#[test]
fn bench_runs_and_reports() {
    let report = run_law_bench(50).unwrap();
    assert_eq!(report.n_steps, 50);
    assert_eq!(report.n_joints, 43);
    assert!(report.max >= report.p99 && report.p99 > Duration::ZERO);
}

#[test]
fn bench_rejects_zero_steps() {
    assert_eq!(run_law_bench(0), Err(LawBenchError::NoSteps));
}
