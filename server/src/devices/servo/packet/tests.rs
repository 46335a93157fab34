//! Tests of the `packet` module.

use super::*;
use proptest::prelude::*;

pub(crate) fn hex(text: &str) -> Vec<u8> {
    text.split_whitespace()
        .map(|byte| u8::from_str_radix(byte, 16).expect("hex byte"))
        .collect()
}

fn encoded(instruction: Instruction<'_>) -> Vec<u8> {
    let mut out = Vec::new();
    instruction.encode_into(&mut out).expect("encodes");
    out
}

/// Encodes `instruction`, compares with the vector, then parses the vector back.
fn check(instruction: Instruction<'_>, vector: &str) {
    let bytes = hex(vector);
    assert_eq!(encoded(instruction), bytes, "encoding of {instruction:?}");
    let mut receiver = Receiver::new(Direction::FromHost);
    receiver.push(&bytes);
    let frame = receiver.next_frame().expect("a frame").expect("valid");
    assert_eq!(Instruction::parse(&frame).expect("parses"), instruction);
    assert_eq!(receiver.pending(), 0);
}

fn status(id: u8, error: u8, data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    encode_status_into(&mut out, id, ErrorFlags::from_bits(error), data).expect("encodes");
    out
}

fn check_status(id: u8, error: u8, data: &[u8], vector: &str) {
    let bytes = hex(vector);
    assert_eq!(status(id, error, data), bytes);
    let mut receiver = Receiver::new(Direction::FromServos);
    receiver.push(&bytes);
    let frame = receiver.next_frame().expect("a frame").expect("valid");
    assert_eq!((frame.id, frame.code, frame.params()), (id, error, data));
}

#[test]
fn e1_ping() {
    check(Instruction::Ping { id: 1 }, "FF FF 01 02 01 FB");
}

#[test]
fn e2_e10r_e23_empty_status() {
    check_status(1, 0, &[], "FF FF 01 02 00 FC");
}

#[test]
fn e3_broadcast_ping() {
    check(Instruction::Ping { id: 0xFE }, "FF FF FE 02 01 FE");
}

#[test]
fn e4_read_present_position() {
    check(
        Instruction::Read {
            id: 1,
            addr: 0x38,
            len: 2,
        },
        "FF FF 01 04 02 38 02 BE",
    );
}

#[test]
fn e4r_e4e_e9_read_replies() {
    check_status(1, 0, &[0x00, 0x08], "FF FF 01 04 00 00 08 F2");
    check_status(1, 0x24, &[0x00, 0x08], "FF FF 01 04 24 00 08 CE");
    check_status(3, 0, &[0x02, 0x00], "FF FF 03 04 00 02 00 F6");
}

#[test]
fn e8_read_state_and_reply() {
    check(
        Instruction::Read {
            id: 1,
            addr: 0x38,
            len: 8,
        },
        "FF FF 01 04 02 38 08 B8",
    );
    check_status(
        1,
        0,
        &hex("FF 07 64 80 FA 00 79 23"),
        "FF FF 01 0A 00 FF 07 64 80 FA 00 79 23 74",
    );
}

#[test]
fn e10_write_torque_enable() {
    check(
        Instruction::Write {
            id: 1,
            addr: 0x28,
            data: &[1],
        },
        "FF FF 01 04 03 28 01 CE",
    );
}

#[test]
fn e11_e12_sts_write_pos_ex() {
    check(
        Instruction::Write {
            id: 1,
            addr: 0x29,
            data: &hex("32 00 08 00 00 60 09"),
        },
        "FF FF 01 0A 03 29 32 00 08 00 00 60 09 25",
    );
    check(
        Instruction::Write {
            id: 1,
            addr: 0x29,
            data: &hex("00 64 80 00 00 00 00"),
        },
        "FF FF 01 0A 03 29 00 64 80 00 00 00 00 E4",
    );
}

#[test]
fn e13_scs_write_pos_big_endian() {
    check(
        Instruction::Write {
            id: 3,
            addr: 0x2A,
            data: &hex("02 00 00 00 03 E8"),
        },
        "FF FF 03 09 03 2A 02 00 00 00 03 E8 D9",
    );
}

#[test]
fn e5_manual_reg_write() {
    check(
        Instruction::RegWrite {
            id: 1,
            addr: 0x2A,
            data: &hex("00 08 00 00 E8 03"),
        },
        "FF FF 01 09 04 2A 00 08 00 00 E8 03 D4",
    );
}

#[test]
fn e6_manual_action() {
    check(Instruction::Action { id: 0xFE }, "FF FF FE 02 05 FA");
}

#[test]
fn e7_manual_sync_write() {
    let entries =
        hex("01 00 08 00 00 E8 03 02 00 08 00 00 E8 03 03 00 08 00 00 E8 03 04 00 08 00 00 E8 03");
    check(
        Instruction::SyncWrite {
            addr: 0x2A,
            len: 6,
            entries: &entries,
        },
        "FF FF FE 20 83 2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 E8 03 03 00 08 00 00 E8 03 04 00 08 00 00 E8 03 58",
    );
}

#[test]
fn e19_e20_sync_write_builder() {
    let mut out = Vec::new();
    let mut builder = SyncWriteBuilder::new(&mut out, 0x2A, 2);
    builder.push(1, &[0xE8, 0x03]).unwrap();
    builder.push(2, &[0xB8, 0x0B]).unwrap();
    assert_eq!(builder.finish(), 2);
    assert_eq!(out, hex("FF FF FE 0A 83 2A 02 01 E8 03 02 B8 0B 97"));

    let mut out = Vec::new();
    let mut builder = SyncWriteBuilder::new(&mut out, 0x2A, 2);
    builder
        .push(1, &crate::devices::servo::reg::STS_MAP.position_bytes(2048))
        .unwrap();
    builder
        .push(3, &crate::devices::servo::reg::SCS_MAP.position_bytes(512))
        .unwrap();
    builder.finish();
    assert_eq!(out, hex("FF FF FE 0A 83 2A 02 01 00 08 03 02 00 3A"));
}

#[test]
fn sync_write_builder_rejects_wrong_data_len() {
    let mut out = Vec::new();
    let mut builder = SyncWriteBuilder::new(&mut out, 0x2A, 2);
    assert!(builder.push(1, &[1, 2, 3]).is_err());
}

#[test]
fn e21_sync_read_and_replies() {
    check(
        Instruction::SyncRead {
            addr: 0x38,
            len: 4,
            ids: &[1, 2],
        },
        "FF FF FE 06 82 38 04 01 02 3A",
    );
    check_status(1, 0, &hex("00 08 00 00"), "FF FF 01 06 00 00 08 00 00 F0");
    check_status(2, 0, &hex("E8 03 32 80"), "FF FF 02 06 00 E8 03 32 80 5A");
}

#[test]
fn e22_e24_resets() {
    check(Instruction::Reset { id: 0 }, "FF FF 00 02 06 F7");
    check(Instruction::ResetState { id: 1 }, "FF FF 01 02 0A F2");
}

#[test]
fn e25_to_e30_eeprom_writes() {
    let cases: [(u8, u8, u8, &str); 6] = [
        (1, 0x37, 0, "FF FF 01 04 03 37 00 C0"),
        (1, 0x05, 2, "FF FF 01 04 03 05 02 F0"),
        (2, 0x37, 1, "FF FF 02 04 03 37 01 BE"),
        (1, 0x30, 0, "FF FF 01 04 03 30 00 C7"),
        (1, 0x07, 0, "FF FF 01 04 03 07 00 F0"),
        (1, 0x28, 0x80, "FF FF 01 04 03 28 80 4F"),
    ];
    for (id, addr, value, vector) in cases {
        check(
            Instruction::Write {
                id,
                addr,
                data: &[value],
            },
            vector,
        );
    }
}

#[test]
fn snapshot_sync_read_of_state_block() {
    let bytes = encoded(Instruction::SyncRead {
        addr: crate::devices::servo::reg::STATE_BLOCK_START,
        len: crate::devices::servo::reg::STATE_BLOCK_LEN,
        ids: &[1, 2, 3],
    });
    expect_test::expect![[r#"
        [
            255,
            255,
            254,
            7,
            130,
            56,
            11,
            1,
            2,
            3,
            47,
        ]
    "#]]
    .assert_debug_eq(&bytes);
}

#[test]
fn receiver_resyncs_after_garbage() {
    let mut receiver = Receiver::new(Direction::FromServos);
    let mut bytes = hex("00 13 FF 7F FF FF FF");
    bytes.extend(hex("FF FF 01 04 00 00 08 F2"));
    receiver.push(&bytes);
    let frame = receiver.next_frame().unwrap().unwrap();
    assert_eq!((frame.id, frame.params()), (1, &[0x00, 0x08][..]));
    assert!(receiver.next_frame().is_none());
}

#[test]
fn receiver_rejects_bad_checksum_then_finds_next_packet() {
    let mut receiver = Receiver::new(Direction::FromServos);
    let mut bytes = hex("FF FF 01 04 00 00 08 F3");
    bytes.extend(hex("FF FF 02 02 00 FB"));
    receiver.push(&bytes);
    assert_eq!(
        receiver.next_frame(),
        Some(Err(RxError::ChecksumMismatch {
            id: 1,
            expected: 0xF2,
            got: 0xF3
        }))
    );
    let frame = receiver.next_frame().unwrap().unwrap();
    assert_eq!(frame.id, 2);
}

#[test]
fn receiver_rejects_bad_lengths() {
    let mut receiver = Receiver::new(Direction::FromServos);
    receiver.push(&hex("FF FF 01 01 00"));
    assert_eq!(
        receiver.next_frame(),
        Some(Err(RxError::BadLength { id: 1, length: 1 }))
    );
    receiver.push(&hex("FF FF 01 FB 00"));
    assert_eq!(
        receiver.next_frame(),
        Some(Err(RxError::BadLength {
            id: 1,
            length: 0xFB
        }))
    );
}

#[test]
fn receiver_waits_for_split_packets() {
    let mut receiver = Receiver::new(Direction::FromServos);
    let bytes = hex("FF FF 01 04 00 00 08 F2");
    for chunk in bytes.chunks(3) {
        assert!(receiver.next_frame().is_none());
        receiver.push(chunk);
    }
    assert!(receiver.next_frame().unwrap().is_ok());
}

#[test]
fn receiver_final_skips_truncated_frame_with_inflated_length() {
    let mut receiver = Receiver::new(Direction::FromServos);
    // First packet's LENGTH was corrupted to 0x40; the second packet is intact.
    let mut bytes = hex("FF FF 01 40 00 00 08 F2");
    bytes.extend(hex("FF FF 02 02 00 FB"));
    receiver.push(&bytes);
    assert!(receiver.next_frame().is_none());
    let frame = receiver.next_frame_final().unwrap().unwrap();
    assert_eq!(frame.id, 2);
}

#[test]
fn status_receiver_drops_error_bytes_above_0x7f() {
    let mut receiver = Receiver::new(Direction::FromServos);
    let mut bytes = status(1, 0x80, &[]);
    bytes.extend(status(1, 0x00, &[]));
    receiver.push(&bytes);
    let frame = receiver.next_frame().unwrap().unwrap();
    assert_eq!(frame.code, 0);
}

#[test]
fn error_flags_display_names_bits() {
    assert_eq!(ErrorFlags::from_bits(0x24).to_string(), "overheat+overload");
    assert_eq!(ErrorFlags::NONE.to_string(), "none");
    assert_eq!(ErrorFlags::from_bits(0x11).to_string(), "voltage+0x10");
}

#[test]
fn parse_rejects_malformed_params() {
    let mut receiver = Receiver::new(Direction::FromHost);
    let mut bytes = Vec::new();
    encode_instruction_into(&mut bytes, 1, instr::READ, &[0x38]).unwrap();
    encode_instruction_into(&mut bytes, 0xFE, instr::SYNC_WRITE, &[0x2A, 2, 1, 0]).unwrap();
    encode_instruction_into(&mut bytes, 1, 0x55, &[]).unwrap();
    receiver.push(&bytes);
    for _ in 0..3 {
        let frame = receiver.next_frame().unwrap().unwrap();
        assert!(Instruction::parse(&frame).is_err());
    }
}

fn arb_instruction() -> impl Strategy<Value = (u8, u8, Vec<u8>)> {
    (
        0u8..=0xFE,
        prop::collection::vec(any::<u8>(), 0..40),
        0usize..10,
    )
        .prop_map(|(id, data, kind)| {
            let code = [
                instr::PING,
                instr::READ,
                instr::WRITE,
                instr::REG_WRITE,
                instr::ACTION,
                instr::RESET,
                instr::RESET_STATE,
                instr::OFFSET_CALIBRATION,
                instr::SYNC_READ,
                instr::SYNC_WRITE,
            ][kind];
            (id, code, data)
        })
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        for direction in [Direction::FromServos, Direction::FromHost] {
            let mut receiver = Receiver::new(direction);
            receiver.push(&bytes);
            let mut n_results = 0;
            while let Some(result) = receiver.next_frame_final() {
                if let Ok(frame) = result {
                    let _ = Instruction::parse(&frame);
                }
                n_results += 1;
                prop_assert!(n_results <= bytes.len());
            }
            prop_assert_eq!(receiver.pending(), 0);
        }
    }

    #[test]
    fn instruction_round_trips((id, code, data) in arb_instruction()) {
        let mut bytes = Vec::new();
        encode_instruction_into(&mut bytes, id, code, &data).unwrap();
        let mut receiver = Receiver::new(Direction::FromHost);
        receiver.push(&bytes);
        let frame = receiver.next_frame().unwrap().unwrap();
        if let Ok(instruction) = Instruction::parse(&frame) {
            let mut again = Vec::new();
            instruction.encode_into(&mut again).unwrap();
            // SYNC_* are always addressed to broadcast; everything else keeps its ID.
            if instruction.id() == id {
                prop_assert_eq!(again, bytes);
            }
        }
    }

    #[test]
    fn status_round_trips_with_garbage_prefix(
        garbage in prop::collection::vec(0u8..0xFF, 0..20),
        id in 0u8..=0xFD,
        error in 0u8..=0x7F,
        data in prop::collection::vec(any::<u8>(), 0..30),
    ) {
        let mut bytes = garbage.clone();
        bytes.extend(status(id, error, &data));
        let mut receiver = Receiver::new(Direction::FromServos);
        receiver.push(&bytes);
        let mut found = false;
        while let Some(result) = receiver.next_frame_final() {
            if let Ok(frame) = result
                && frame.id == id && frame.code == error && frame.params() == &data[..] {
                found = true;
            }
        }
        prop_assert!(found);
    }
}
