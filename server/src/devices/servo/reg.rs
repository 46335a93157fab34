//! Feetech register maps per series, named as in the datasheets, plus the pure value encodings
//! (word order and sign-magnitude) that differ between series.
//!
//! Addresses shared by every series live at the top level (`reg::GOAL_POSITION`); the
//! series-specific ones are in [`RegisterMap`] (e.g. the EEPROM lock is at 55 on STS but at 48
//! on SCS and SMCL). Source: the Feetech C++ and Python SDK headers (docs/hardware.md).

use super::Series;

/// Firmware major version (1 byte, read-only).
pub const FIRMWARE_MAJOR: u8 = 0;
/// Firmware minor version (1 byte, read-only).
pub const FIRMWARE_MINOR: u8 = 1;
/// Model number (2 bytes, read-only; byte order per series).
pub const MODEL_NUMBER: u8 = 3;
/// Servo ID (1 byte, EEPROM).
pub const ID: u8 = 5;
/// Baud-rate code (1 byte, EEPROM), see [`baud_from_code`].
pub const BAUD_RATE: u8 = 6;
/// Return delay time (1 byte, EEPROM), unit 2 µs.
pub const RETURN_DELAY_TIME: u8 = 7;
/// Response status level (1 byte): 0 = reply to READ/PING only, 1 = reply to everything.
pub const RESPONSE_STATUS_LEVEL: u8 = 8;
/// Minimum angle limit (2 bytes, EEPROM); 0 together with max 0 selects multi-turn.
pub const MIN_ANGLE_LIMIT: u8 = 9;
/// Maximum angle limit (2 bytes, EEPROM).
pub const MAX_ANGLE_LIMIT: u8 = 11;
/// Maximum temperature (1 byte, °C, EEPROM); above it the overheat bit is set.
pub const MAX_TEMPERATURE: u8 = 13;
/// Maximum input voltage (1 byte, 0.1 V).
pub const MAX_INPUT_VOLTAGE: u8 = 14;
/// Minimum input voltage (1 byte, 0.1 V).
pub const MIN_INPUT_VOLTAGE: u8 = 15;
/// Maximum torque (2 bytes, 0.1 %).
pub const MAX_TORQUE: u8 = 16;
/// Torque enable (1 byte): 0 off, 1 on, 128 (STS) = take the present position as centre.
pub const TORQUE_ENABLE: u8 = 40;
/// Acceleration (1 byte, STS/SMCL), unit 100 steps/s².
pub const ACCELERATION: u8 = 41;
/// Goal position (2 bytes).
pub const GOAL_POSITION: u8 = 42;
/// Goal time (2 bytes); written as 0 by the SDK's position commands.
pub const GOAL_TIME: u8 = 44;
/// Goal speed (2 bytes), steps/s; 0 = maximum.
pub const GOAL_SPEED: u8 = 46;
/// Present position (2 bytes, read-only).
pub const PRESENT_POSITION: u8 = 56;
/// Present speed (2 bytes, steps/s, sign bit 15).
pub const PRESENT_SPEED: u8 = 58;
/// Present load (2 bytes, 0.1 % of max drive, sign bit 10).
pub const PRESENT_LOAD: u8 = 60;
/// Present input voltage (1 byte, 0.1 V).
pub const PRESENT_VOLTAGE: u8 = 62;
/// Present temperature (1 byte, °C).
pub const PRESENT_TEMPERATURE: u8 = 63;
/// REG_WRITE pending flag (1 byte).
pub const REGISTERED_INSTRUCTION: u8 = 64;
/// Servo status (1 byte), same bits as the status packet's error byte.
pub const SERVO_STATUS: u8 = 65;
/// Moving flag (1 byte): 1 while the servo is moving.
pub const MOVING: u8 = 66;
/// Present current (2 bytes, sign bit 15).
pub const PRESENT_CURRENT: u8 = 69;

/// First address of SRAM; addresses below are EEPROM.
pub const EEPROM_END: u8 = 40;

/// The state block the driver reads every cycle: present position through moving flag.
pub const STATE_BLOCK_START: u8 = PRESENT_POSITION;
/// Length of the state block (56..=66).
pub const STATE_BLOCK_LEN: u8 = MOVING - PRESENT_POSITION + 1;

/// Sign bit of the present-load register on every series.
pub const LOAD_SIGN_BIT: u8 = 10;
/// Sign bit of position and speed words on STS/SMCL.
pub const WORD_SIGN_BIT: u8 = 15;

/// Byte order of 16-bit registers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WordOrder {
    /// Low byte at the lower address (STS/SMS/SMBL/SMCL, `End = 0`).
    Little,
    /// High byte at the lower address (SCS, `End = 1`).
    Big,
}

/// Where the series-specific registers are and how values are encoded.
#[derive(Debug, Clone, PartialEq)]
pub struct RegisterMap {
    /// The series this map describes.
    pub series: Series,
    /// Word order of 2-byte registers.
    pub word_order: WordOrder,
    /// EEPROM lock register (0 = writes persist, 1 = locked).
    pub lock: u8,
    /// Operating-mode register, if the series has one.
    pub mode: Option<u8>,
    /// Position-offset (homing) register, if any.
    pub position_offset: Option<u8>,
    /// Highest single-turn position.
    pub position_max: u16,
    /// Sign bit of goal/present position words, if positions can be negative (multi-turn).
    pub position_sign_bit: Option<u8>,
    /// Encoder steps per output revolution of the servo horn.
    pub ticks_per_turn: f64,
    /// Factory model number bytes at [`MODEL_NUMBER`] (raw, as stored in the image).
    pub default_model: [u8; 2],
    /// Factory maximum temperature (°C).
    pub default_max_temperature: u8,
}

/// SCS / SCSCL map (SCS40). The 0–1023 span is assumed to cover 300° (SCS40 span is unconfirmed).
pub const SCS_MAP: RegisterMap = RegisterMap {
    series: Series::Scs,
    word_order: WordOrder::Big,
    lock: 48,
    mode: None,
    position_offset: None,
    position_max: 1023,
    position_sign_bit: None,
    ticks_per_turn: 1024.0 * 360.0 / 300.0,
    default_model: [0x05, 0x28],
    default_max_temperature: 80,
};

/// STS / SMS / SMBL map (STS3032, SM40BL).
pub const STS_MAP: RegisterMap = RegisterMap {
    series: Series::Sts,
    word_order: WordOrder::Little,
    lock: 55,
    mode: Some(33),
    position_offset: Some(31),
    position_max: 4095,
    position_sign_bit: Some(WORD_SIGN_BIT),
    ticks_per_turn: 4096.0,
    default_model: [0x09, 0x02],
    default_max_temperature: 70,
};

/// SMCL map (SM60CL), from the SDK's `SMSCL.h`.
pub const SMCL_MAP: RegisterMap = RegisterMap {
    series: Series::Smcl,
    word_order: WordOrder::Little,
    lock: 48,
    mode: Some(35),
    position_offset: Some(33),
    position_max: 4095,
    position_sign_bit: Some(WORD_SIGN_BIT),
    ticks_per_turn: 4096.0,
    default_model: [0x06, 0x08],
    default_max_temperature: 70,
};

impl RegisterMap {
    /// Encodes a 16-bit register value in this series' word order.
    pub fn word_bytes(&self, raw: u16) -> [u8; 2] {
        match self.word_order {
            WordOrder::Little => raw.to_le_bytes(),
            WordOrder::Big => raw.to_be_bytes(),
        }
    }

    /// Decodes a 16-bit register value in this series' word order.
    pub fn word_from(&self, bytes: [u8; 2]) -> u16 {
        match self.word_order {
            WordOrder::Little => u16::from_le_bytes(bytes),
            WordOrder::Big => u16::from_be_bytes(bytes),
        }
    }

    /// Encodes a goal position (sign-magnitude where the series allows negatives, otherwise
    /// clamped to `0..=position_max`).
    pub fn position_bytes(&self, ticks: i32) -> [u8; 2] {
        let raw = match self.position_sign_bit {
            Some(bit) => to_sign_magnitude(ticks, bit),
            None => ticks.clamp(0, i32::from(self.position_max)) as u16,
        };
        self.word_bytes(raw)
    }

    /// Decodes a position word.
    pub fn position_from(&self, bytes: [u8; 2]) -> i32 {
        let raw = self.word_from(bytes);
        match self.position_sign_bit {
            Some(bit) => from_sign_magnitude(raw, bit),
            None => i32::from(raw),
        }
    }

    /// Decodes a signed word (speed, current) with its sign bit.
    pub fn signed_from(&self, bytes: [u8; 2], sign_bit: u8) -> i32 {
        from_sign_magnitude(self.word_from(bytes), sign_bit)
    }

    /// Encodes a signed word with its sign bit.
    pub fn signed_bytes(&self, value: i32, sign_bit: u8) -> [u8; 2] {
        self.word_bytes(to_sign_magnitude(value, sign_bit))
    }
}

/// Feetech sign-magnitude encoding (`SCS_TOSCS`): negative `v` becomes `|v| | (1 << bit)`.
/// The magnitude saturates at the bits below `bit`.
pub fn to_sign_magnitude(value: i32, bit: u8) -> u16 {
    let bit = bit.min(15);
    let max_magnitude = (1u32 << bit) - 1;
    let magnitude = value.unsigned_abs().min(max_magnitude) as u16;
    if value < 0 {
        magnitude | (1 << bit)
    } else {
        magnitude
    }
}

/// Inverse of [`to_sign_magnitude`] (`SCS_TOHOST`); bits above `bit` are ignored.
pub fn from_sign_magnitude(raw: u16, bit: u8) -> i32 {
    let bit = bit.min(15);
    let magnitude = i32::from(raw & ((1u16 << bit) - 1));
    if raw & (1 << bit) != 0 {
        -magnitude
    } else {
        magnitude
    }
}

/// Baud rate for a register-6 code, following Feetech's SDK (not LeRobot's table).
pub fn baud_from_code(code: u8) -> Option<u32> {
    Some(match code {
        0 => 1_000_000,
        1 => 500_000,
        2 => 250_000,
        3 => 128_000,
        4 => 115_200,
        5 => 76_800,
        6 => 57_600,
        7 => 38_400,
        _ => return None,
    })
}

/// Register-6 code for a baud rate, if Feetech defines one.
pub fn code_from_baud(baud: u32) -> Option<u8> {
    (0..8).find(|&code| baud_from_code(code) == Some(baud))
}

/// Known Feetech models, keyed on the raw bytes at [`MODEL_NUMBER`] (`byte[3], byte[4]`, as the
/// FD tool's model table lists them; docs/bringup.md).
pub const MODELS: &[(&str, Series, [u8; 2])] = &[
    ("STS3032", Series::Sts, [0x09, 0x02]),
    ("STS3215", Series::Sts, [0x09, 0x03]),
    ("SM40BL", Series::Sts, [0x08, 0x28]),
    ("SM8512BL", Series::Sts, [0x08, 0x2C]),
    ("SCS40", Series::Scs, [0x05, 0x28]),
    ("SCS0009", Series::Scs, [0x05, 0x04]),
    ("SM60CL", Series::Smcl, [0x06, 0x08]),
    ("SM60CL", Series::Smcl, [0x06, 0x1A]),
];

/// The model name and series of the raw model bytes, if known.
pub fn identify_model(raw: [u8; 2]) -> Option<(&'static str, Series)> {
    MODELS
        .iter()
        .find(|(_, _, bytes)| *bytes == raw)
        .map(|(name, series, _)| (*name, *series))
}

/// The raw model bytes of a model name (case-insensitive), if known.
pub fn model_bytes(name: &str) -> Option<[u8; 2]> {
    MODELS
        .iter()
        .find(|(model, _, _)| model.eq_ignore_ascii_case(name))
        .map(|(_, _, bytes)| *bytes)
}

/// How a named register's bytes read as a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// One byte, unsigned.
    Byte,
    /// A word in the series' byte order, unsigned.
    Word,
    /// A position word (sign-magnitude where the series allows negatives).
    Position,
    /// A word with a sign bit.
    Signed(u8),
}

/// A register by name, as the datasheets call it (lowercase, `_` between words).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NamedRegister {
    /// Name (`goal_position`).
    pub name: &'static str,
    /// Address.
    pub addr: u8,
    /// Width, 1 or 2 bytes.
    pub len: u8,
    /// Value encoding.
    pub encoding: Encoding,
    /// Whether writes are allowed (false for read-only registers).
    pub writable: bool,
}

impl NamedRegister {
    const fn new(name: &'static str, addr: u8, encoding: Encoding, writable: bool) -> Self {
        let len = match encoding {
            Encoding::Byte => 1,
            _ => 2,
        };
        Self {
            name,
            addr,
            len,
            encoding,
            writable,
        }
    }

    /// Whether the register lives in EEPROM (persisted; writes need the lock open).
    pub fn is_eeprom(&self) -> bool {
        self.addr < EEPROM_END
    }
}

/// The named registers of `series`, in address order.
pub fn named_registers(series: Series) -> Vec<NamedRegister> {
    use Encoding::{Byte, Position, Signed, Word};
    let map = series.map();
    let mut list = vec![
        NamedRegister::new("firmware_major", FIRMWARE_MAJOR, Byte, false),
        NamedRegister::new("firmware_minor", FIRMWARE_MINOR, Byte, false),
        NamedRegister::new("model", MODEL_NUMBER, Word, false),
        NamedRegister::new("id", ID, Byte, true),
        NamedRegister::new("baud_rate", BAUD_RATE, Byte, true),
        NamedRegister::new("return_delay", RETURN_DELAY_TIME, Byte, true),
        NamedRegister::new("status_level", RESPONSE_STATUS_LEVEL, Byte, true),
        NamedRegister::new("min_angle_limit", MIN_ANGLE_LIMIT, Word, true),
        NamedRegister::new("max_angle_limit", MAX_ANGLE_LIMIT, Word, true),
        NamedRegister::new("max_temperature", MAX_TEMPERATURE, Byte, true),
        NamedRegister::new("max_voltage", MAX_INPUT_VOLTAGE, Byte, true),
        NamedRegister::new("min_voltage", MIN_INPUT_VOLTAGE, Byte, true),
        NamedRegister::new("max_torque", MAX_TORQUE, Word, true),
        NamedRegister::new("unloading_condition", 19, Byte, true),
        NamedRegister::new("torque_enable", TORQUE_ENABLE, Byte, true),
        NamedRegister::new("goal_position", GOAL_POSITION, Position, true),
        NamedRegister::new("goal_time", GOAL_TIME, Word, true),
        NamedRegister::new("goal_speed", GOAL_SPEED, Word, true),
        NamedRegister::new("lock", map.lock, Byte, true),
        NamedRegister::new("present_position", PRESENT_POSITION, Position, false),
        NamedRegister::new("present_speed", PRESENT_SPEED, Signed(WORD_SIGN_BIT), false),
        NamedRegister::new("present_load", PRESENT_LOAD, Signed(LOAD_SIGN_BIT), false),
        NamedRegister::new("present_voltage", PRESENT_VOLTAGE, Byte, false),
        NamedRegister::new("present_temperature", PRESENT_TEMPERATURE, Byte, false),
        NamedRegister::new("status", SERVO_STATUS, Byte, false),
        NamedRegister::new("moving", MOVING, Byte, false),
        NamedRegister::new(
            "present_current",
            PRESENT_CURRENT,
            Signed(WORD_SIGN_BIT),
            false,
        ),
    ];
    if let Some(addr) = map.position_offset {
        list.push(NamedRegister::new(
            "position_offset",
            addr,
            Signed(OFFSET_SIGN_BIT),
            true,
        ));
    }
    if let Some(addr) = map.mode {
        list.push(NamedRegister::new("mode", addr, Byte, true));
    }
    if series != Series::Scs {
        list.push(NamedRegister::new("acceleration", ACCELERATION, Byte, true));
    }
    if let Some(addr) = torque_limit(series) {
        list.push(NamedRegister::new("torque_limit", addr, Word, true));
    }
    list.sort_by_key(|register| register.addr);
    list
}

/// Sign bit of the position-offset register (STS: bit 11).
pub const OFFSET_SIGN_BIT: u8 = 11;

/// The SRAM torque-limit register (0–1000, 0.1 %), where the series has a confirmed one
/// (STS: 48; on SCS and SMCL address 48 is the lock).
pub fn torque_limit(series: Series) -> Option<u8> {
    match series {
        Series::Sts => Some(48),
        Series::Scs | Series::Smcl => None,
    }
}

/// Looks a register up by name, or by a decimal or `0x` address (then one byte wide unless a
/// named register starts there).
pub fn find_register(series: Series, text: &str) -> Option<NamedRegister> {
    let registers = named_registers(series);
    if let Some(register) = registers.iter().find(|register| register.name == text) {
        return Some(*register);
    }
    let addr = match text.strip_prefix("0x") {
        Some(hex) => u8::from_str_radix(hex, 16).ok()?,
        None => text.parse::<u8>().ok()?,
    };
    Some(
        registers
            .iter()
            .find(|register| register.addr == addr)
            .copied()
            .unwrap_or(NamedRegister {
                name: "raw",
                addr,
                len: 1,
                encoding: Encoding::Byte,
                writable: addr < PRESENT_POSITION,
            }),
    )
}

impl RegisterMap {
    /// Decodes a named register's bytes.
    pub fn decode(&self, encoding: Encoding, bytes: &[u8]) -> i32 {
        match (encoding, bytes) {
            (Encoding::Byte, [byte, ..]) => i32::from(*byte),
            (Encoding::Word, [a, b, ..]) => i32::from(self.word_from([*a, *b])),
            (Encoding::Position, [a, b, ..]) => self.position_from([*a, *b]),
            (Encoding::Signed(bit), [a, b, ..]) => self.signed_from([*a, *b], bit),
            _ => 0,
        }
    }

    /// Encodes a value for a named register; `None` when it does not fit.
    pub fn encode(&self, encoding: Encoding, value: i64) -> Option<Vec<u8>> {
        match encoding {
            Encoding::Byte => u8::try_from(value).ok().map(|byte| vec![byte]),
            Encoding::Word => u16::try_from(value)
                .ok()
                .map(|word| self.word_bytes(word).to_vec()),
            Encoding::Position => {
                let (low, high) = match self.position_sign_bit {
                    Some(_) => (-0x7FFF, 0x7FFF),
                    None => (0, i64::from(self.position_max)),
                };
                (low..=high)
                    .contains(&value)
                    .then(|| self.position_bytes(value as i32).to_vec())
            }
            Encoding::Signed(bit) => {
                let max = (1i64 << bit) - 1;
                (-max..=max)
                    .contains(&value)
                    .then(|| self.signed_bytes(value as i32, bit).to_vec())
            }
        }
    }
}

#[cfg(test)]
mod tests;
