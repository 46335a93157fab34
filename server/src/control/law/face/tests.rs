//! Tests for the face weight → motor mapping.

use super::*;

fn check(weights: &[f64], terms: &[FaceTerm], offset_rad: f64, expected: f64) {
    let got = face_target(weights, terms, offset_rad);
    assert!(
        (got - expected).abs() < 1e-12,
        "got {got}, expected {expected}"
    );
}

const JAW: [FaceTerm; 1] = [FaceTerm {
    weight_idx: 0,
    gain_rad: 0.5,
}];

const SMILE: [FaceTerm; 2] = [
    FaceTerm {
        weight_idx: 1,
        gain_rad: 0.4,
    },
    FaceTerm {
        weight_idx: 3,
        gain_rad: -0.2,
    },
];

#[test]
fn single_weight_with_offset() {
    check(&[0.5, 0.0, 0.0, 0.0], &JAW, 0.1, 0.35);
}

#[test]
fn linear_combination() {
    check(&[0.0, 1.0, 0.0, 0.5], &SMILE, 0.0, 0.3);
}

#[test]
fn weights_clamped_to_unit_range() {
    check(&[7.0], &JAW, 0.0, 0.5);
}

#[test]
fn missing_weight_counts_as_zero() {
    check(&[0.0, 1.0], &SMILE, 0.0, 0.4);
}

#[test]
fn no_terms_is_the_offset() {
    check(&[1.0], &[], -0.2, -0.2);
}

#[test]
fn validity_rejects_nan() {
    assert!(face_weights_valid(&[0.0, 1.0]));
    assert!(!face_weights_valid(&[0.0, f64::NAN]));
}
