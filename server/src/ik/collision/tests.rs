//! Tests of `ik::collision`: the Open Arms model (shapes per arm, rest poses free, a hand in the
//! torso detected), and the barrier's gradient against finite differences.

use super::*;
use crate::ik::model::tests::OPEN_ARMS;

pub(crate) const COLLISION: &str = include_str!("../../../../config/open_arms_collision.toml");

pub(crate) fn open_arms_model() -> CollisionModel {
    let config =
        crate::config::collision::parse(std::path::Path::new("collision.toml"), COLLISION).unwrap();
    CollisionModel::new(
        OPEN_ARMS,
        "torso_link",
        &[
            ("L_clavicle_link", "L_hand_palm_link"),
            ("R_clavicle_link", "R_hand_palm_link"),
        ],
        config,
    )
    .unwrap()
}

fn vector(values: &[f64]) -> JointVector {
    let mut vector = JointVector::zeros();
    for (slot, value) in vector.iter_mut().zip(values) {
        *slot = *value;
    }
    vector
}

fn name(model: &CollisionModel, pair: &ClosestPair) -> String {
    format!(
        "{} / {} at {:.4} m",
        model.link_names()[pair.links[0] as usize],
        model.link_names()[pair.links[1] as usize],
        pair.distance_m
    )
}

/// The neutral posture of `config/robot.toml` (elbows bent, forearms forward).
const NEUTRAL_DEG: [f64; 7] = [30.0, 10.0, 0.0, 60.0, 0.0, 0.0, 0.0];

#[test]
fn the_open_arms_model_has_the_arm_shapes_and_free_rest_poses() {
    let model = open_arms_model();
    let arm = model.arm(1).unwrap();
    // Shoulder pitch sphere, shoulder roll, upper arm, elbow sphere + cylinder, forearm, hand.
    assert_eq!(arm.shape_count(), 7, "{:?}", arm.own);
    assert_eq!(arm.other_shape_count(), 7);
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    let neutral: Vec<f64> = NEUTRAL_DEG.iter().map(|deg| deg.to_radians()).collect();
    for q in [vec![0.0; 7], neutral] {
        let mut arm = model.arm(1).unwrap();
        let left = model.arm(0).unwrap();
        let left_chain =
            Chain::from_urdf_str(OPEN_ARMS, "L_clavicle_link", "L_hand_palm_link").unwrap();
        let mut posed = [Capsule::sphere(Vector3::zeros(), 0.0); MAX_ARM_SHAPES];
        left.posed_in_root(&left_chain, &q, &mut posed);
        arm.set_other_arms(&posed[..left.shape_count()]);
        let mut poses = ChainPoses::new();
        let closest = arm.contacts(&chain, &vector(&q), f64::INFINITY, &mut poses, |_| {});
        let closest = closest.unwrap();
        assert!(
            closest.distance_m > model.config().margin_m,
            "{}",
            name(&model, &closest)
        );
    }
}

#[test]
fn arms_reaching_into_the_body_are_found() {
    let model = open_arms_model();
    let arm = model.arm(1).unwrap();
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    let mut rng = crate::ik::Rng::new(7);
    let mut hits = std::collections::BTreeMap::<String, usize>::new();
    for _ in 0..2000 {
        let mut q = JointVector::zeros();
        for (joint, limits) in chain.limits().iter().enumerate() {
            q[joint] = rng.uniform(limits.lower, limits.upper);
        }
        let mut poses = ChainPoses::new();
        arm.contacts(&chain, &q, 0.0, &mut poses, |contact| {
            *hits
                .entry(model.link_names()[contact.links[1] as usize].clone())
                .or_default() += 1;
        });
    }
    // Within Open Arms' limits (shoulder roll >= -10°, yaw <= 65°) one arm alone reaches the
    // head (hand over the shoulder), not the torso: that takes the other arm in the way.
    for body in ["head_link"] {
        assert!(hits.get(body).copied().unwrap_or(0) > 0, "{hits:?}");
    }
}

#[test]
fn the_barrier_gradient_matches_finite_differences() {
    let model = open_arms_model();
    let arm = model.arm(1).unwrap();
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    let cost = |q: &JointVector| {
        let mut poses = ChainPoses::new();
        let span = arm.activation_m() - arm.margin_m();
        let mut total = 0.0;
        arm.contacts(&chain, q, arm.activation_m(), &mut poses, |contact| {
            let excess = (arm.activation_m() - contact.closest.distance) / span;
            total += arm.barrier_weight() * excess * excess;
        });
        total
    };
    let mut checked = 0;
    for q in [
        [0.0, -0.1, 1.0, 1.6, 0.0, 0.0, 0.0],
        [0.3, -0.1, 0.9, 1.9, 0.5, 0.1, 0.1],
        [0.6, 0.05, 1.1, 2.0, -0.4, 0.0, 0.2],
    ] {
        let q = vector(&q);
        let mut gradient = JointVector::zeros();
        let mut hessian =
            nalgebra::SMatrix::<f64, { crate::ik::MAX_DOF }, { crate::ik::MAX_DOF }>::zeros();
        let (active, _) = arm.barrier(&chain, &q, &mut gradient, &mut hessian);
        if !active {
            continue;
        }
        checked += 1;
        for joint in 0..7 {
            let h = 1e-6;
            let mut plus = q;
            plus[joint] += h;
            let mut minus = q;
            minus[joint] -= h;
            let numeric = (cost(&plus) - cost(&minus)) / (2.0 * h);
            assert!(
                (numeric - gradient[joint]).abs() < 1e-3 * (1.0 + numeric.abs()),
                "joint {joint}: {numeric} vs {}",
                gradient[joint]
            );
        }
    }
    assert!(checked > 0, "no test posture is near a collision");
}
