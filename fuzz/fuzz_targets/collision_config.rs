//! The self-collision file (`config/open_arms_collision.toml`): parsed, then, when it parses,
//! built into the collision model of the shipped URDF's two arms, as the robot file's loader
//! does: any text gets a config or model error, never a panic.
#![no_main]

use std::path::Path;
use std::sync::OnceLock;

use asha_server::config::collision;
use asha_server::ik::{CollisionModel, RobotModel};
use libfuzzer_sys::fuzz_target;

fn urdf() -> &'static RobotModel {
    static MODEL: OnceLock<RobotModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        RobotModel::from_urdf_str(include_str!("../../config/open_arms.urdf"))
            .expect("the shipped URDF parses")
    })
}

/// The arms of the shipped robot.toml, as `(base, tip)`.
const ARMS: [(&str, &str); 2] = [
    ("R_clavicle_link", "R_hand_palm_link"),
    ("L_clavicle_link", "L_hand_palm_link"),
];

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(config) = collision::parse(Path::new("open_arms_collision.toml"), text) {
        let _ = CollisionModel::of_model(urdf(), "torso_link", &ARMS, config);
    }
});
