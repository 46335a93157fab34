//! Tests of the `reg` module.

use super::*;
use proptest::prelude::*;

fn check_sign(value: i32, bit: u8, raw: u16) {
    assert_eq!(to_sign_magnitude(value, bit), raw);
    assert_eq!(from_sign_magnitude(raw, bit), value);
}

#[test]
fn sign_magnitude_matches_sdk_examples() {
    check_sign(-100, 15, 0x8064);
    check_sign(-50, 15, 0x8032);
    check_sign(250, 10, 0x00FA);
    check_sign(-250, 10, 0x04FA);
    check_sign(0, 15, 0);
}

#[test]
fn sts_words_are_little_endian_and_scs_big_endian() {
    assert_eq!(STS_MAP.position_bytes(2048), [0x00, 0x08]);
    assert_eq!(SCS_MAP.position_bytes(512), [0x02, 0x00]);
    assert_eq!(STS_MAP.position_bytes(-100), [0x64, 0x80]);
    assert_eq!(SCS_MAP.position_bytes(-5), [0x00, 0x00]);
    assert_eq!(SCS_MAP.position_bytes(5000), [0x03, 0xFF]);
}

#[test]
fn smcl_differs_from_sts_at_lock_mode_offset() {
    assert_eq!(SMCL_MAP.lock, 48);
    assert_eq!(STS_MAP.lock, 55);
    assert_eq!(SMCL_MAP.mode, Some(35));
    assert_eq!(STS_MAP.mode, Some(33));
    assert_eq!(SMCL_MAP.position_offset, Some(33));
    assert_eq!(STS_MAP.position_offset, Some(31));
}

#[test]
fn baud_codes_follow_feetech_sdk() {
    assert_eq!(baud_from_code(0), Some(1_000_000));
    assert_eq!(baud_from_code(5), Some(76_800));
    assert_eq!(baud_from_code(7), Some(38_400));
    assert_eq!(baud_from_code(8), None);
    assert_eq!(code_from_baud(57_600), Some(6));
    assert_eq!(code_from_baud(9_600), None);
}

#[test]
fn state_block_covers_position_through_moving() {
    assert_eq!((STATE_BLOCK_START, STATE_BLOCK_LEN), (56, 11));
}

proptest! {
    #[test]
    fn sign_magnitude_round_trips(value in -32767i32..=32767) {
        prop_assert_eq!(from_sign_magnitude(to_sign_magnitude(value, 15), 15), value);
    }

    #[test]
    fn position_round_trips_per_series(value in 0i32..=1023) {
        for map in [&SCS_MAP, &STS_MAP, &SMCL_MAP] {
            prop_assert_eq!(map.position_from(map.position_bytes(value)), value);
        }
    }
}

#[test]
fn factory_model_bytes_identify_their_series() {
    for map in [&SCS_MAP, &STS_MAP, &SMCL_MAP] {
        let (_, series) = identify_model(map.default_model).expect("known model");
        assert_eq!(series, map.series);
    }
    assert_eq!(identify_model([0x08, 0x28]), Some(("SM40BL", Series::Sts)));
    assert_eq!(model_bytes("sm60cl"), Some([0x06, 0x08]));
    assert_eq!(identify_model([0xAB, 0xCD]), None);
}

#[test]
fn registers_are_found_by_name_and_by_address() {
    let lock = find_register(Series::Sts, "lock").expect("lock");
    assert_eq!((lock.addr, lock.len), (55, 1));
    assert_eq!(
        find_register(Series::Smcl, "lock").map(|r| r.addr),
        Some(48)
    );
    assert_eq!(
        find_register(Series::Sts, "0x2A").map(|r| r.name),
        Some("goal_position")
    );
    assert_eq!(
        find_register(Series::Sts, "200").map(|r| r.name),
        Some("raw")
    );
    assert!(find_register(Series::Scs, "torque_limit").is_none());
    assert!(find_register(Series::Sts, "nonsense").is_none());
    assert!(find_register(Series::Sts, "id").is_some_and(|r| r.is_eeprom()));
}

#[test]
fn named_values_round_trip_in_each_word_order() {
    check_named(&STS_MAP, Encoding::Position, -100);
    check_named(&SCS_MAP, Encoding::Word, 1000);
    check_named(&STS_MAP, Encoding::Signed(OFFSET_SIGN_BIT), -300);
    assert_eq!(SCS_MAP.encode(Encoding::Position, -1), None);
    assert_eq!(STS_MAP.encode(Encoding::Byte, 256), None);
}

fn check_named(map: &RegisterMap, encoding: Encoding, value: i64) {
    let bytes = map.encode(encoding, value).expect("fits");
    assert_eq!(i64::from(map.decode(encoding, &bytes)), value);
}
