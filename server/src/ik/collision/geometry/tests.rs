//! Tests of `ik::collision::geometry`: hand-computed cases, and property tests of every query
//! against a brute-force search over sampled points of both shapes.

use super::*;
use proptest::prelude::*;

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// Brute force: the smallest distance between sampled points of two segments.
fn brute_segments(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> f64 {
    const N: usize = 400;
    let mut best = f64::INFINITY;
    for i in 0..=N {
        let a = p1 + (q1 - p1) * (i as f64 / N as f64);
        for j in 0..=N {
            let b = p2 + (q2 - p2) * (j as f64 / N as f64);
            best = best.min((a - b).norm());
        }
    }
    best
}

/// Brute force: the smallest signed distance from sampled points of a segment to a box.
fn brute_segment_box(p: &Vector3<f64>, q: &Vector3<f64>, cuboid: &Cuboid) -> f64 {
    const N: usize = 4000;
    (0..=N)
        .map(|i| cuboid.signed_distance(&(p + (q - p) * (i as f64 / N as f64))))
        .fold(f64::INFINITY, f64::min)
}

fn point() -> impl Strategy<Value = Vector3<f64>> {
    (-0.3..0.3f64, -0.3..0.3f64, -0.3..0.3f64).prop_map(|(x, y, z)| v(x, y, z))
}

#[test]
fn parallel_capsules_are_their_gap_apart() {
    let first = Capsule {
        a: v(0.0, 0.0, 0.0),
        b: v(1.0, 0.0, 0.0),
        radius: 0.1,
    };
    let second = Capsule {
        a: v(0.5, 0.5, 0.0),
        b: v(1.5, 0.5, 0.0),
        radius: 0.2,
    };
    let closest = capsule_capsule(&first, &second);
    assert!((closest.distance - 0.2).abs() < 1e-12);
    assert!((closest.on_a.y - 0.1).abs() < 1e-12);
    assert!((closest.on_b.y - 0.3).abs() < 1e-12);
}

#[test]
fn crossing_capsules_overlap_by_the_sum_of_radii() {
    let first = Capsule {
        a: v(-1.0, 0.0, 0.0),
        b: v(1.0, 0.0, 0.0),
        radius: 0.1,
    };
    let second = Capsule {
        a: v(0.0, -1.0, 0.0),
        b: v(0.0, 1.0, 0.0),
        radius: 0.05,
    };
    assert!((capsule_capsule(&first, &second).distance + 0.15).abs() < 1e-12);
}

#[test]
fn a_sphere_above_a_box_face_is_its_height_minus_radius_away() {
    let cuboid = Cuboid {
        center: v(0.0, 0.0, 0.0),
        rotation: Matrix3::identity(),
        half_extents: v(0.1, 0.2, 0.3),
    };
    let closest = capsule_cuboid(&Capsule::sphere(v(0.05, 0.0, 0.5), 0.1), &cuboid);
    assert!((closest.distance - 0.1).abs() < 1e-9);
    assert!((closest.on_b - v(0.05, 0.0, 0.3)).norm() < 1e-9);
    // A capsule whose core passes through the box: negative, at least its radius deep.
    let through = Capsule {
        a: v(-1.0, 0.0, 0.0),
        b: v(1.0, 0.0, 0.0),
        radius: 0.02,
    };
    let closest = capsule_cuboid(&through, &cuboid);
    assert!((closest.distance + 0.12).abs() < 1e-7, "{closest:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn capsule_distance_matches_brute_force(
        p1 in point(), q1 in point(), p2 in point(), q2 in point(),
        r1 in 0.0..0.05f64, r2 in 0.0..0.05f64,
    ) {
        let first = Capsule { a: p1, b: q1, radius: r1 };
        let second = Capsule { a: p2, b: q2, radius: r2 };
        let closest = capsule_capsule(&first, &second);
        let brute = brute_segments(&p1, &q1, &p2, &q2) - r1 - r2;
        // The sampled points are at most 0.6·√3/400 m from the true ones.
        prop_assert!(closest.distance <= brute + 1e-9);
        prop_assert!(closest.distance >= brute - 3e-3);
        // The reported points realise the reported distance.
        let (s, t) = segment_segment(&p1, &q1, &p2, &q2);
        let core = ((p1 + (q1 - p1) * s) - (p2 + (q2 - p2) * t)).norm();
        prop_assert!((core - r1 - r2 - closest.distance).abs() < 1e-9);
        // Symmetric.
        prop_assert!((capsule_capsule(&second, &first).distance - closest.distance).abs() < 1e-9);
    }

    #[test]
    fn capsule_box_distance_matches_brute_force(
        p in point(), q in point(), r in 0.0..0.05f64,
        center in point(),
        (hx, hy, hz) in (0.01..0.2f64, 0.01..0.2f64, 0.01..0.2f64),
        (roll, pitch, yaw) in (-3.0..3.0f64, -1.5..1.5f64, -3.0..3.0f64),
    ) {
        let rotation = *nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw).matrix();
        let cuboid = Cuboid { center, rotation, half_extents: v(hx, hy, hz) };
        let capsule = Capsule { a: p, b: q, radius: r };
        let closest = capsule_cuboid(&capsule, &cuboid);
        let brute = brute_segment_box(&p, &q, &cuboid) - r;
        prop_assert!(closest.distance <= brute + 1e-9, "{closest:?} vs {brute}");
        prop_assert!(closest.distance >= brute - 3e-4, "{closest:?} vs {brute}");
        if closest.distance > 0.0 {
            // Separated: the points lie on the shapes and realise the distance.
            prop_assert!(((closest.on_b - closest.on_a).norm() - closest.distance).abs() < 1e-6);
            prop_assert!(cuboid.signed_distance(&closest.on_b).abs() < 1e-9);
        }
    }
}
