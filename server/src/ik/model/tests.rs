//! Tests of `ik::model`: chain extraction, limits, mimic joints, FK against hand-computed
//! poses and against an independent isometry-based evaluation, Jacobian against finite
//! differences, and bad inputs.

use super::*;
use expect_test::expect;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

pub(crate) const OPEN_ARMS: &str = include_str!("../../../../config/open_arms.urdf");
pub(crate) const IIWA: &str = include_str!("../testdata/iiwa_like.urdf");
pub(crate) const UR5: &str = include_str!("../testdata/ur5_like.urdf");
pub(crate) const PANDA: &str = include_str!("../testdata/panda_like.urdf");
pub(crate) const GEN3: &str = include_str!("../testdata/gen3_like.urdf");

const PLANAR: &str = r#"<robot name="planar">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/><axis xyz="0 0 2"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
</robot>"#;

fn check_position(chain: &Chain, q: &[f64], expected: [f64; 3]) {
    let pose = chain.fk(q).unwrap();
    let position = pose.translation.vector;
    for axis in 0..3 {
        assert!(
            (position[axis] - expected[axis]).abs() < 1e-4,
            "axis {axis}: got {position:?}, expected {expected:?}"
        );
    }
}

#[test]
fn planar_fk_matches_hand_computation() {
    let chain = Chain::from_urdf_str(PLANAR, "base", "tip").unwrap();
    check_position(&chain, &[0.0, 0.0, 0.0], [1.5, 0.0, 0.5]);
    // Elbow up at 90°, forearm back to horizontal: (0 + 0.5, 1, 0.5).
    check_position(
        &chain,
        &[
            std::f64::consts::FRAC_PI_2,
            -std::f64::consts::FRAC_PI_2,
            0.0,
        ],
        [0.5, 1.0, 0.5],
    );
    // The prismatic joint extends along the forearm.
    check_position(
        &chain,
        &[std::f64::consts::FRAC_PI_2, 0.0, 0.2],
        [0.0, 1.7, 0.5],
    );
    let pose = chain.fk(&[0.3, 0.4, 0.0]).unwrap();
    assert!((pose.rotation.angle() - 0.7).abs() < 1e-12);
}

#[test]
fn open_arms_zero_pose_matches_reference_positions() {
    // Reference values from kinematics.md §5 (yourdfpy), 0.1 mm precision.
    let model = RobotModel::from_urdf_str(OPEN_ARMS).unwrap();
    let zeros = [0.0; 9];
    check_position(
        &model.chain("base_link", "R_hand_palm_link").unwrap(),
        &zeros,
        [0.0168, -0.1655, 0.7277],
    );
    check_position(
        &model.chain("base_link", "R_wrist_center").unwrap(),
        &zeros,
        [0.0058, -0.1728, 0.8064],
    );
    check_position(
        &model.chain("base_link", "L_wrist_center").unwrap(),
        &zeros,
        [0.0058, 0.1728, 0.8064],
    );
    // Through the index mimic joints (girdle 2 + arm 7 + index proximal 1 = 10 DoF).
    check_position(
        &model.chain("base_link", "R_middle_tip").unwrap(),
        &[0.0; 10],
        [0.0125, -0.1628, 0.6356],
    );
}

#[test]
fn right_arm_chain_has_the_seven_arm_joints() {
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    expect![[r#"
        [
            "R_shoulder_pitch_joint",
            "R_shoulder_roll_joint",
            "R_shoulder_yaw_joint",
            "R_elbow_pitch_joint",
            "R_wrist_yaw_joint",
            "R_wrist_roll_joint",
            "R_wrist_pitch_joint",
        ]
    "#]]
    .assert_debug_eq(&chain.joint_names());
    assert_eq!(
        chain.limits()[3],
        JointLimits {
            lower: 0.0,
            upper: 2.216568
        }
    );
    assert!(chain.mimic_relations().is_empty());
}

/// Independent FK: walks the URDF joints with nalgebra isometries, mimic values from the
/// relations.
fn reference_fk(
    urdf: &str,
    base: &str,
    tip: &str,
    values: &HashMap<String, f64>,
) -> Isometry3<f64> {
    let robot = urdf_rs::read_from_string(urdf).unwrap();
    let mut link = tip.to_owned();
    let mut transforms = Vec::new();
    while link != base {
        let joint = robot
            .joints
            .iter()
            .find(|joint| joint.child.link == link)
            .unwrap();
        let [x, y, z] = joint.origin.xyz.0;
        let [roll, pitch, yaw] = joint.origin.rpy.0;
        let origin = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        let value = values.get(&joint.name).copied().unwrap_or(0.0);
        let axis = nalgebra::Unit::new_normalize(Vector3::from(joint.axis.xyz.0));
        let motion = match joint.joint_type {
            urdf_rs::JointType::Prismatic => {
                Isometry3::translation(axis.x * value, axis.y * value, axis.z * value)
            }
            urdf_rs::JointType::Fixed => Isometry3::identity(),
            _ => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&axis, value),
            ),
        };
        transforms.push(origin * motion);
        link = joint.parent.link.clone();
    }
    transforms
        .iter()
        .rev()
        .fold(Isometry3::identity(), |acc, transform| acc * transform)
}

fn check_against_reference(urdf: &str, base: &str, tip: &str, q: &[f64]) {
    let chain = Chain::from_urdf_str(urdf, base, tip).unwrap();
    let mut values: HashMap<String, f64> = chain
        .joint_names()
        .iter()
        .cloned()
        .zip(q.iter().copied())
        .collect();
    for mimic in chain.mimic_relations() {
        values.insert(mimic.joint.clone(), mimic.value(values[&mimic.master]));
    }
    let expected = reference_fk(urdf, base, tip, &values);
    let actual = chain.fk(q).unwrap();
    assert!((actual.translation.vector - expected.translation.vector).norm() < 1e-12);
    assert!(actual.rotation.angle_to(&expected.rotation) < 1e-9);
}

#[test]
fn fingertip_chain_through_mimic_joints_matches_reference() {
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_index_tip").unwrap();
    assert_eq!(chain.dof(), 8);
    expect![[r#"
        [
            MimicRelation {
                joint: "R_index_intermediate_joint",
                master: "R_index_proximal_joint",
                multiplier: 0.84,
                offset: 0.0,
            },
            MimicRelation {
                joint: "R_index_distal_joint",
                master: "R_index_proximal_joint",
                multiplier: 0.53,
                offset: 0.0,
            },
        ]
    "#]]
    .assert_debug_eq(&chain.mimic_relations());
    check_against_reference(
        OPEN_ARMS,
        "R_clavicle_link",
        "R_index_tip",
        &[0.3, 0.5, -0.2, 1.0, 0.4, 0.1, -0.2, 0.9],
    );
    check_against_reference(
        OPEN_ARMS,
        "R_clavicle_link",
        "R_thumb_tip",
        &[0.3, 0.5, -0.2, 1.0, 0.4, 0.1, -0.2, 0.9, 0.7],
    );
}

#[test]
fn generic_arms_match_reference() {
    check_against_reference(
        IIWA,
        "world",
        "tool0",
        &[0.1, -0.5, 0.7, 1.2, -0.3, 0.9, 2.0],
    );
    check_against_reference(
        UR5,
        "base_link",
        "ee_link",
        &[0.1, -1.5, 0.7, 1.2, -0.3, 0.9],
    );
    check_against_reference(PLANAR, "base", "tip", &[0.4, -0.2, 0.1]);
}

#[test]
fn panda_and_gen3_like_arms_reach_their_published_poses() {
    // Written from published DH tables (testdata comments); these are the poses the makers
    // publish: the Panda's flange at its "ready" posture, the Gen3 standing straight up.
    let panda = Chain::from_urdf_str(PANDA, "base", "tool0").unwrap();
    check_position(&panda, &[0.0; 7], [0.088, 0.0, 0.926]);
    let ready = [
        0.0,
        -FRAC_PI_4,
        0.0,
        -3.0 * FRAC_PI_4,
        0.0,
        FRAC_PI_2,
        FRAC_PI_4,
    ];
    check_position(&panda, &ready, [0.30690, 0.0, 0.59025]);
    let gen3 = Chain::from_urdf_str(GEN3, "base", "tool0").unwrap();
    check_position(&gen3, &[0.0; 7], [0.0, -0.0246, 1.1873]);
    let upright = gen3.fk(&[0.0; 7]).unwrap().rotation;
    assert!(upright.angle() < 1e-5, "{upright:?}");
    check_against_reference(
        PANDA,
        "base",
        "tool0",
        &[0.1, -0.5, 0.7, -1.2, -0.3, 0.9, 2.0],
    );
    check_against_reference(
        GEN3,
        "base",
        "tool0",
        &[0.1, -0.5, 0.7, 1.2, -0.3, 0.9, 2.0],
    );
}

#[test]
fn robot_lists_all_mimic_relations() {
    let model = RobotModel::from_urdf_str(OPEN_ARMS).unwrap();
    let relations = model.mimic_relations();
    assert_eq!(relations.len(), 20);
    let thumb = relations
        .iter()
        .find(|relation| relation.joint == "R_thumb_distal_joint")
        .unwrap();
    assert_eq!(thumb.master, "R_thumb_proximal_joint");
    assert!((thumb.value(0.5) - 0.7285).abs() < 1e-12);
}

#[test]
fn soft_limits_narrow_hard_limits() {
    let chain = Chain::from_urdf_str(IIWA, "world", "tool0").unwrap();
    assert_eq!(
        chain.limits()[0],
        JointLimits {
            lower: -2.93215,
            upper: 2.93215
        }
    );
    assert_eq!(
        chain.limits()[1],
        JointLimits {
            lower: -2.094395,
            upper: 2.094395
        }
    );
}

fn check_jacobian(chain: &Chain, q: &[f64]) {
    let mut jacobian = Jacobian::zeros();
    let pose = chain.fk_with_jacobian(q, &mut jacobian).unwrap();
    let h = 1e-7;
    for joint_idx in 0..chain.dof() {
        let mut shifted = q.to_vec();
        shifted[joint_idx] += h;
        let moved = chain.fk(&shifted).unwrap();
        let linear = (moved.translation.vector - pose.translation.vector) / h;
        let angular = (moved.rotation * pose.rotation.inverse()).scaled_axis() / h;
        for row in 0..3 {
            assert!(
                (jacobian[(row, joint_idx)] - linear[row]).abs() < 1e-5,
                "linear {row},{joint_idx}"
            );
            assert!(
                (jacobian[(row + 3, joint_idx)] - angular[row]).abs() < 1e-5,
                "angular {row},{joint_idx}"
            );
        }
    }
    for joint_idx in chain.dof()..MAX_DOF {
        assert!(jacobian.column(joint_idx).iter().all(|value| *value == 0.0));
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let arm = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    check_jacobian(&arm, &[0.3, 0.5, -0.2, 1.0, 0.4, 0.1, -0.2]);
    let finger = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_index_tip").unwrap();
    check_jacobian(&finger, &[0.3, 0.5, -0.2, 1.0, 0.4, 0.1, -0.2, 0.6]);
    let planar = Chain::from_urdf_str(PLANAR, "base", "tip").unwrap();
    check_jacobian(&planar, &[0.3, 0.5, 0.1]);
    check_jacobian(
        &Chain::from_urdf_str(UR5, "base_link", "ee_link").unwrap(),
        &[0.1, -1.5, 0.7, 1.2, -0.3, 0.9],
    );
}

fn check_error(result: Result<Chain, ModelError>, expected: expect_test::Expect) {
    expected.assert_eq(&result.unwrap_err().to_string());
}

#[test]
fn bad_chains_give_clear_errors() {
    check_error(
        Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand"),
        expect!["unknown link `R_hand`"],
    );
    check_error(
        Chain::from_urdf_str(OPEN_ARMS, "R_hand_palm_link", "R_clavicle_link"),
        expect![
            "link `R_clavicle_link` is not below link `R_hand_palm_link` in the kinematic tree"
        ],
    );
    check_error(
        Chain::from_urdf_str(OPEN_ARMS, "R_wrist_pitch_link", "R_hand_palm_link"),
        expect!["chain from `R_wrist_pitch_link` to `R_hand_palm_link` has no movable joint"],
    );
    check_error(
        Chain::from_urdf_str(OPEN_ARMS, "R_index_proximal_link", "R_index_tip"),
        expect![
            "mimic joint `R_index_intermediate_joint` follows `R_index_proximal_joint`, which is not a movable joint of this chain"
        ],
    );
    assert!(matches!(
        Chain::from_urdf_str("<robot", "a", "b"),
        Err(ModelError::Parse(_))
    ));
    let zero_axis = PLANAR.replace("0 0 2", "0 0 0");
    check_error(
        Chain::from_urdf_str(&zero_axis, "base", "tip"),
        expect!["joint `j2` has an invalid axis"],
    );
    let inverted = PLANAR.replace(r#"lower="0" upper="0.2""#, r#"lower="0.3" upper="0.2""#);
    check_error(
        Chain::from_urdf_str(&inverted, "base", "tip"),
        expect!["joint `slide` has invalid limits [0.3, 0.2]"],
    );
}

#[test]
fn bad_joint_vectors_give_clear_errors() {
    let chain = Chain::from_urdf_str(PLANAR, "base", "tip").unwrap();
    expect!["expected 3 joint values, got 2"]
        .assert_eq(&chain.fk(&[0.0, 0.0]).unwrap_err().to_string());
    expect!["joint value 1 is not finite"]
        .assert_eq(&chain.fk(&[0.0, f64::NAN, 0.0]).unwrap_err().to_string());
}
