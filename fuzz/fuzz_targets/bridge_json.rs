//! The operator bridge's UDP JSON datagrams, in both pose conventions.
#![no_main]

use asha_operator::bridge::schema::{ParseContext, parse_datagram};
use asha_operator::config::BridgeFrame;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for frame in [BridgeFrame::Rep103, BridgeFrame::Openxr] {
        let context = ParseContext {
            frame,
            now_us: 1_700_000_000_000_000,
            max_skew_us: 1_000_000,
        };
        let _ = parse_datagram(data, &context);
    }
});
