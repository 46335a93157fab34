//! The robot file (`config/robot.toml`) resolved against the shipped hardware file and URDF
//! (the whole first and second config stage but opening devices).
#![no_main]

use std::path::Path;

use asha_server::config::ConfigError;
use asha_server::config::robot::RobotConfig;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = RobotConfig::from_parts(Path::new("robot.toml"), text, |name| {
        Ok::<String, ConfigError>(match name.to_str() {
            Some("hardware.toml") => include_str!("../../config/hardware.toml").to_owned(),
            Some("open_arms.urdf") => include_str!("../../config/open_arms.urdf").to_owned(),
            _ => String::new(),
        })
    });
});
