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
    assert!(hits.get("head_link").copied().unwrap_or(0) > 0, "{hits:?}");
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
    let mut rng = crate::ik::Rng::new(11);
    for _ in 0..20_000 {
        if checked == 5 {
            break;
        }
        let mut q = JointVector::zeros();
        for (joint, limits) in chain.limits().iter().enumerate() {
            q[joint] = rng.uniform(limits.lower, limits.upper);
        }
        // Postures with a pair inside the barrier's reach but not overlapping.
        if !arm
            .closest(&chain, &q)
            .is_some_and(|pair| pair.distance_m > 0.0)
        {
            continue;
        }
        let mut gradient = JointVector::zeros();
        let mut hessian =
            nalgebra::SMatrix::<f64, { crate::ik::MAX_DOF }, { crate::ik::MAX_DOF }>::zeros();
        let (active, _) = arm.barrier(&chain, &q, &mut gradient, &mut hessian);
        if !active {
            continue;
        }
        checked += 1;
        for joint in 0..7 {
            let h = 1e-5;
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

/// Both Open Arms arms as tracking solvers with their collision views, and their base frames
/// in the torso frame.
struct TwoArms {
    model: CollisionModel,
    solvers: [crate::ik::TrackingSolver; 2],
    base_in_torso: [nalgebra::Isometry3<f64>; 2],
    q: [Vec<f64>; 2],
}

impl TwoArms {
    fn new(avoid: bool) -> TwoArms {
        let model = open_arms_model();
        let neutral: Vec<f64> = NEUTRAL_DEG.iter().map(|deg| deg.to_radians()).collect();
        let make = |arm: usize, base: &str, tip: &str| {
            let chain = Chain::from_urdf_str(OPEN_ARMS, base, tip).unwrap();
            let mut solver =
                crate::ik::TrackingSolver::new(chain, crate::ik::TrackingConfig::default())
                    .unwrap();
            // The collision view is always there for checking; without avoidance its margin
            // and barrier are not applied (see `step`).
            solver.set_collision(Some(model.arm(arm).unwrap()));
            solver
        };
        let base = |name: &str| {
            let chain = Chain::from_urdf_str(OPEN_ARMS, "torso_link", name).unwrap();
            chain.fk(&vec![0.0; chain.dof()]).unwrap()
        };
        let mut arms = TwoArms {
            model: model.clone(),
            solvers: [
                make(0, "L_clavicle_link", "L_hand_palm_link"),
                make(1, "R_clavicle_link", "R_hand_palm_link"),
            ],
            base_in_torso: [base("L_clavicle_link"), base("R_clavicle_link")],
            q: [neutral.clone(), neutral],
        };
        if !avoid {
            for solver in &mut arms.solvers {
                solver.set_collision(None);
            }
        }
        arms
    }

    fn hand_in_torso(&self, arm: usize) -> nalgebra::Isometry3<f64> {
        self.base_in_torso[arm] * self.solvers[arm].chain().fk(&self.q[arm]).unwrap()
    }

    /// One step of arm `arm` towards `target` (torso frame), against the other arm's latest
    /// solution; returns the largest joint change.
    fn step(&mut self, arm: usize, target: &nalgebra::Isometry3<f64>) -> f64 {
        let other = 1 - arm;
        let mut posed = [Capsule::sphere(Vector3::zeros(), 0.0); MAX_ARM_SHAPES];
        let view = self.model.arm(other).unwrap();
        view.posed_in_root(self.solvers[other].chain(), &self.q[other], &mut posed);
        if let Some(collision) = self.solvers[arm].collision_mut() {
            collision.set_other_arms(&posed[..view.shape_count()]);
        }
        let target = self.base_in_torso[arm].inv_mul(target);
        let mut out = vec![0.0; 7];
        self.solvers[arm]
            .solve(&target, &self.q[arm], &mut out, &crate::ik::NoClock)
            .unwrap();
        let jump = out
            .iter()
            .zip(&self.q[arm])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        self.q[arm] = out;
        jump
    }

    /// The closest checked pair of arm `arm` against the body, itself and the other arm, by an
    /// independent view of the model.
    fn clearance(&self, arm: usize) -> f64 {
        let mut view = self.model.arm(arm).unwrap();
        let other = self.model.arm(1 - arm).unwrap();
        let mut posed = [Capsule::sphere(Vector3::zeros(), 0.0); MAX_ARM_SHAPES];
        other.posed_in_root(self.solvers[1 - arm].chain(), &self.q[1 - arm], &mut posed);
        view.set_other_arms(&posed[..other.shape_count()]);
        let mut poses = ChainPoses::new();
        view.contacts(
            self.solvers[arm].chain(),
            &vector(&self.q[arm]),
            f64::INFINITY,
            &mut poses,
            |_| {},
        )
        .map_or(f64::INFINITY, |pair| pair.distance_m)
    }
}

/// Minimum-jerk interpolation from `from` to `to` (positions; the orientation of `from`).
fn min_jerk(
    from: &nalgebra::Isometry3<f64>,
    to: &Vector3<f64>,
    fraction: f64,
) -> nalgebra::Isometry3<f64> {
    let s = fraction.clamp(0.0, 1.0);
    let blend = 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
    let position = from.translation.vector + (to - from.translation.vector) * blend;
    nalgebra::Isometry3::from_parts(nalgebra::Translation3::from(position), from.rotation)
}

/// Runs `steps` samples of both arms towards `goals` (torso frame; None keeps an arm still);
/// returns (smallest clearance, largest joint step) over the run.
fn run(arms: &mut TwoArms, goals: [Option<Vector3<f64>>; 2], steps: usize) -> (f64, f64) {
    let starts = [arms.hand_in_torso(0), arms.hand_in_torso(1)];
    let mut clearance = f64::INFINITY;
    let mut jump: f64 = 0.0;
    for step in 0..steps {
        for arm in 0..2 {
            let Some(goal) = goals[arm] else { continue };
            let target = min_jerk(
                &starts[arm],
                &goal,
                (step + 1) as f64 / (0.8 * steps as f64),
            );
            jump = jump.max(arms.step(arm, &target));
        }
        clearance = clearance.min(arms.clearance(0)).min(arms.clearance(1));
    }
    (clearance, jump)
}

#[test]
fn a_hand_reaching_to_the_other_shoulder_never_collides_or_jumps() {
    // The right hand goes to the left shoulder (torso frame: shoulders at z = 0.38 m).
    let goal = Vector3::new(0.06, 0.17, 0.36);
    let (free_clearance, _) = run(&mut TwoArms::new(false), [None, Some(goal)], 120);
    assert!(
        free_clearance < 0.0,
        "the path must cross the body without avoidance"
    );
    let mut arms = TwoArms::new(true);
    let (clearance, jump) = run(&mut arms, [None, Some(goal)], 120);
    assert!(clearance >= 0.01 - 1e-9, "clearance {clearance}");
    assert!(jump <= 0.1 + 1e-9, "jump {jump}");
    // It got as near as the body lets it: within 15 cm of the shoulder.
    let reached = (arms.hand_in_torso(1).translation.vector - goal).norm();
    assert!(reached < 0.15, "hand {reached} m from the goal");
}

#[test]
fn both_hands_meeting_in_front_of_the_chest_never_collide_or_jump() {
    let goal = Vector3::new(0.25, 0.0, 0.2);
    let (free_clearance, _) = run(&mut TwoArms::new(false), [Some(goal), Some(goal)], 120);
    assert!(
        free_clearance < 0.0,
        "the hands must meet without avoidance"
    );
    let mut arms = TwoArms::new(true);
    let (clearance, jump) = run(&mut arms, [Some(goal), Some(goal)], 120);
    assert!(clearance >= 0.01 - 1e-9, "clearance {clearance}");
    assert!(jump <= 0.1 + 1e-9, "jump {jump}");
    // The hands end up side by side, close to the meeting point.
    for arm in 0..2 {
        let reached = (arms.hand_in_torso(arm).translation.vector - goal).norm();
        assert!(reached < 0.12, "arm {arm}: hand {reached} m from the goal");
    }
}
