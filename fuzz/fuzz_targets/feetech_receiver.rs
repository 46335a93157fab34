//! The Feetech frame receiver, both directions: bytes arrive in arbitrary chunks (the first
//! input byte seeds the chunk sizes), every complete frame is parsed as an instruction, and
//! nothing may panic, loop or lose count.
#![no_main]

use asha_server::devices::servo::packet::{Direction, Instruction, Receiver};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&seed, bytes)) = data.split_first() else {
        return;
    };
    for direction in [Direction::FromHost, Direction::FromServos] {
        let mut receiver = Receiver::new(direction);
        let mut rest = bytes;
        let mut chunk = usize::from(seed % 17) + 1;
        while !rest.is_empty() {
            let (head, tail) = rest.split_at(chunk.min(rest.len()));
            receiver.push(head);
            rest = tail;
            chunk = chunk % 23 + 1;
            while let Some(result) = receiver.next_frame() {
                if let Ok(frame) = result {
                    let _ = frame.params();
                    let _ = frame.error();
                    assert!(frame.wire_len() >= 6);
                    if direction == Direction::FromHost {
                        let _ = Instruction::parse(&frame);
                    }
                }
            }
        }
        while let Some(result) = receiver.next_frame_final() {
            if let Ok(frame) = result
                && direction == Direction::FromHost
            {
                let _ = Instruction::parse(&frame);
            }
        }
        assert!(receiver.pending() <= bytes.len());
    }
});
