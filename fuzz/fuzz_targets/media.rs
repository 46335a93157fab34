//! The binary media messages: the 40-byte header of `VideoFrame` (every codec, Depth16
//! included) and `AudioPacket`, and the frame stamp reader over arbitrary luma. What decodes
//! must re-encode to the same bytes.
#![no_main]

use asha_protocol::media::{AudioPacket, VideoFrame};
use asha_protocol::stamp::{self, Luma};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(frame) = VideoFrame::decode(data) {
        let bytes = frame.encode().expect("a decoded video frame re-encodes");
        assert_eq!(VideoFrame::decode(&bytes).ok().as_ref(), Some(&frame));
    }
    if let Ok(packet) = AudioPacket::decode(data) {
        let bytes = packet.encode().expect("a decoded audio packet re-encodes");
        assert_eq!(AudioPacket::decode(&bytes).ok().as_ref(), Some(&packet));
    }
    if let Some((&shape, pixels)) = data.split_first() {
        let width = usize::from(shape & 0x0F) * 8 + 1;
        let height = usize::from(shape >> 4) * 4 + 1;
        let stride = width + usize::from(shape & 3);
        let _ = stamp::read(Luma {
            data: pixels,
            stride,
            width,
            height,
        });
    }
});
