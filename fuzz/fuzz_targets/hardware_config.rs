//! The hardware file (`config/hardware.toml`) and the calibration file applied to the shipped
//! hardware: any text gets a config error naming the file, never a panic.
#![no_main]

use std::path::Path;
use std::sync::OnceLock;

use asha_server::config::hardware::{HardwareConfig, apply_calibration_text};
use libfuzzer_sys::fuzz_target;

fn shipped() -> &'static HardwareConfig {
    static SHIPPED: OnceLock<HardwareConfig> = OnceLock::new();
    SHIPPED.get_or_init(|| {
        HardwareConfig::parse(
            include_str!("../../config/hardware.toml"),
            Path::new("hardware.toml"),
        )
        .expect("the shipped hardware file parses")
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = HardwareConfig::parse(text, Path::new("hardware.toml"));
    let _ = apply_calibration_text(shipped(), text, Path::new("calibration.toml"));
});
