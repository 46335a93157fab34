//! Tests of the `packet` module.

use super::*;
use crate::devices::servo::packet::tests::hex;
use proptest::prelude::*;

const COMPACT: Encoding = Encoding {
    framing: Framing::Compact,
    crc: false,
};

/// Encodes in compact form (and with CRC), compares both with the vector, and parses back.
fn check(command: Command, vector: &str, crc: &str) {
    let mut out = Vec::new();
    command.encode_into(COMPACT, &mut out).unwrap();
    assert_eq!(out, hex(vector), "{command:?}");
    let mut with_crc = Vec::new();
    command
        .encode_into(
            Encoding {
                crc: true,
                ..COMPACT
            },
            &mut with_crc,
        )
        .unwrap();
    let mut expected = hex(vector);
    expected.extend(hex(crc));
    assert_eq!(with_crc, expected, "crc of {command:?}");
    for (bytes, crc_enabled) in [(out, false), (with_crc, true)] {
        let mut parser = CommandParser::new(DEFAULT_DEVICE_NUMBER, crc_enabled);
        let mut parsed = Vec::new();
        for byte in bytes {
            parser.push(byte, &mut parsed);
        }
        assert_eq!(parsed, vec![Parsed::Command(command.clone())]);
    }
}

fn pololu(command: &Command, device: u8) -> Vec<u8> {
    let mut out = Vec::new();
    command
        .encode_into(
            Encoding {
                framing: Framing::Pololu { device },
                crc: false,
            },
            &mut out,
        )
        .unwrap();
    out
}

#[test]
fn crc7_matches_pololu_vectors() {
    assert_eq!(crc7(&hex("83 01")), 0x17);
    assert_eq!(crc7(&hex("D1 01 64 00")), 0x68);
}

#[test]
fn guide_set_target_vectors() {
    check(
        Command::SetTarget {
            channel: 0,
            target: 6000,
        },
        "84 00 70 2E",
        "2B",
    );
    check(
        Command::SetTarget {
            channel: 2,
            target: 6000,
        },
        "84 02 70 2E",
        "18",
    );
}

#[test]
fn guide_set_multiple_targets() {
    check(
        Command::SetMultipleTargets {
            first_channel: 3,
            targets: vec![0, 6000],
        },
        "9F 02 03 00 00 70 2E",
        "24",
    );
}

#[test]
fn speed_and_acceleration() {
    check(
        Command::SetSpeed {
            channel: 5,
            speed: 140,
        },
        "87 05 0C 01",
        "59",
    );
    check(
        Command::SetAcceleration {
            channel: 5,
            acceleration: 4,
        },
        "89 05 04 00",
        "1A",
    );
}

#[test]
fn queries_and_go_home() {
    check(Command::GetPosition { channel: 5 }, "90 05", "02");
    check(Command::GetErrors, "A1", "1B");
    check(Command::GoHome, "A2", "49");
    check(Command::GetMovingState, "93", "13");
}

#[test]
fn l12_end_stops() {
    check(
        Command::SetTarget {
            channel: 12,
            target: 4000,
        },
        "84 0C 20 1F",
        "73",
    );
    check(
        Command::SetTarget {
            channel: 12,
            target: 8000,
        },
        "84 0C 40 3E",
        "0E",
    );
}

#[test]
fn pololu_protocol_vectors() {
    let set = Command::SetTarget {
        channel: 0,
        target: 6000,
    };
    assert_eq!(pololu(&set, 12), hex("AA 0C 04 00 70 2E"));
    assert_eq!(crc7(&hex("AA 0C 04 00 70 2E")), 0x22);
    let get = Command::GetPosition { channel: 5 };
    assert_eq!(pololu(&get, 12), hex("AA 0C 10 05"));
    assert_eq!(crc7(&hex("AA 0C 10 05")), 0x66);
}

#[test]
fn parser_ignores_other_device_numbers() {
    let mut parser = CommandParser::new(12, false);
    let mut parsed = Vec::new();
    for byte in pololu(&Command::GoHome, 13)
        .into_iter()
        .chain(pololu(&Command::GoHome, 12))
    {
        parser.push(byte, &mut parsed);
    }
    assert_eq!(parsed, vec![Parsed::Command(Command::GoHome)]);
}

#[test]
fn get_position_reply_is_plain_little_endian() {
    assert_eq!(decode_u16_reply([0xFF, 0x01]), 511);
}

#[test]
fn parser_flags_protocol_and_crc_errors() {
    let mut parser = CommandParser::new(12, true);
    let mut parsed = Vec::new();
    for byte in hex("05 84 00 A1 1B 84 00 70 2E 00") {
        parser.push(byte, &mut parsed);
    }
    assert_eq!(
        parsed,
        vec![
            Parsed::Error(error_bit::SERIAL_PROTOCOL),
            Parsed::Error(error_bit::SERIAL_PROTOCOL),
            Parsed::Command(Command::GetErrors),
            Parsed::Error(error_bit::SERIAL_CRC),
        ]
    );
}

#[test]
fn encoder_rejects_out_of_range_values() {
    let mut out = Vec::new();
    assert!(
        Command::SetTarget {
            channel: 0,
            target: 0x4000
        }
        .encode_into(COMPACT, &mut out)
        .is_err()
    );
    assert!(
        Command::GetPosition { channel: 0x80 }
            .encode_into(COMPACT, &mut out)
            .is_err()
    );
    assert!(
        Command::SetMultipleTargets {
            first_channel: 0,
            targets: vec![]
        }
        .encode_into(COMPACT, &mut out)
        .is_err()
    );
}

fn arb_command() -> impl Strategy<Value = Command> {
    prop_oneof![
        (0u8..24, 0u16..0x4000)
            .prop_map(|(channel, target)| Command::SetTarget { channel, target }),
        (0u8..24, 0u16..0x4000).prop_map(|(channel, speed)| Command::SetSpeed { channel, speed }),
        (0u8..24, 0u16..256).prop_map(|(channel, acceleration)| Command::SetAcceleration {
            channel,
            acceleration
        }),
        (0u8..24, prop::collection::vec(0u16..0x4000, 1..24)).prop_map(
            |(first_channel, targets)| Command::SetMultipleTargets {
                first_channel,
                targets
            }
        ),
        (0u8..24).prop_map(|channel| Command::GetPosition { channel }),
        Just(Command::GetErrors),
        Just(Command::GoHome),
        Just(Command::GetMovingState),
    ]
}

proptest! {
    #[test]
    fn commands_round_trip(command in arb_command(), crc in any::<bool>(), use_pololu in any::<bool>()) {
        let framing = if use_pololu { Framing::Pololu { device: 12 } } else { Framing::Compact };
        let mut bytes = Vec::new();
        command.encode_into(Encoding { framing, crc }, &mut bytes).unwrap();
        let mut parser = CommandParser::new(12, crc);
        let mut parsed = Vec::new();
        for byte in bytes {
            parser.push(byte, &mut parsed);
        }
        prop_assert_eq!(parsed, vec![Parsed::Command(command)]);
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..300), crc in any::<bool>()) {
        let mut parser = CommandParser::new(12, crc);
        let mut parsed = Vec::new();
        for byte in bytes {
            parser.push(byte, &mut parsed);
        }
    }
}
