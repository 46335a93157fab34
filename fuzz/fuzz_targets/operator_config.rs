//! The operator station's file (`config/operator.toml`): parse, then resolve with no overrides.
#![no_main]

use std::path::Path;

use asha_operator::config::{Overrides, RawConfig};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(raw) = RawConfig::parse(text, Path::new("operator.toml")) {
        let _ = raw.resolve(Path::new("operator.toml"), &Overrides::default(), None);
    }
});
