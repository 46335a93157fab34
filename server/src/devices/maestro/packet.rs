//! Pure Pololu Maestro command codec (docs/hardware.md, Frames): compact protocol (`cmd, data…`),
//! Pololu protocol (`0xAA, device, cmd & 0x7F, data…`), Mini-SSC (`0xFF, ch, 0–254`) and the
//! optional CRC-7 (polynomial 0x91, LSB first). Data bytes carry 7 bits; 14-bit values are
//! sent low 7 bits first. Replies are plain little-endian and never carry a CRC.
//!
//! [`CommandParser`] is the device side (used by the emulator); it never panics and reports the
//! error-register bit each problem sets.

/// Command bytes (compact protocol; the Pololu protocol sends them with bit 7 cleared).
pub mod cmd {
    /// Set Target: ch, lo7, hi7.
    pub const SET_TARGET: u8 = 0x84;
    /// Set Multiple Targets (Mini only): count, first, {lo7, hi7} × count.
    pub const SET_MULTIPLE_TARGETS: u8 = 0x9F;
    /// Set Speed: ch, lo7, hi7.
    pub const SET_SPEED: u8 = 0x87;
    /// Set Acceleration: ch, lo7, hi7.
    pub const SET_ACCELERATION: u8 = 0x89;
    /// Set PWM (Mini only): on lo7/hi7, period lo7/hi7.
    pub const SET_PWM: u8 = 0x8A;
    /// Get Position: ch → u16 LE.
    pub const GET_POSITION: u8 = 0x90;
    /// Get Moving State → 1 byte.
    pub const GET_MOVING_STATE: u8 = 0x93;
    /// Get Errors → u16 LE, clears the register.
    pub const GET_ERRORS: u8 = 0xA1;
    /// Go Home.
    pub const GO_HOME: u8 = 0xA2;
    /// Stop Script.
    pub const STOP_SCRIPT: u8 = 0xA4;
    /// Restart Script at Subroutine: sub.
    pub const RESTART_SCRIPT: u8 = 0xA7;
    /// Restart Script at Subroutine with Parameter: sub, lo7, hi7.
    pub const RESTART_SCRIPT_WITH_PARAMETER: u8 = 0xA8;
    /// Get Script Status → 1 byte.
    pub const GET_SCRIPT_STATUS: u8 = 0xAE;
    /// Pololu-protocol start byte (also the baud-detection byte).
    pub const POLOLU_START: u8 = 0xAA;
    /// Mini-SSC start byte.
    pub const MINI_SSC: u8 = 0xFF;
}

/// Factory device number for the Pololu protocol.
pub const DEFAULT_DEVICE_NUMBER: u8 = 12;

/// Error-register bits (the Pololu Maestro User's Guide §4.e).
pub mod error_bit {
    /// Bad stop bit.
    pub const SERIAL_SIGNAL: u16 = 1 << 0;
    /// UART overrun.
    pub const SERIAL_OVERRUN: u16 = 1 << 1;
    /// RX buffer full.
    pub const SERIAL_BUFFER_FULL: u16 = 1 << 2;
    /// Bad CRC.
    pub const SERIAL_CRC: u16 = 1 << 3;
    /// Bad or unfinished packet, unknown command.
    pub const SERIAL_PROTOCOL: u16 = 1 << 4;
    /// Serial timeout.
    pub const SERIAL_TIMEOUT: u16 = 1 << 5;
}

/// How commands are framed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Framing {
    /// `cmd, data…`.
    Compact,
    /// `0xAA, device, cmd & 0x7F, data…`.
    Pololu {
        /// Device number (0..=127).
        device: u8,
    },
}

/// Framing plus whether a CRC-7 byte is appended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Encoding {
    /// Framing.
    pub framing: Framing,
    /// Append CRC-7 (must match the board's setting).
    pub crc: bool,
}

impl Default for Encoding {
    fn default() -> Self {
        Self {
            framing: Framing::Compact,
            crc: false,
        }
    }
}

/// A Maestro command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Command {
    /// Set one channel's target (quarter-µs for servos).
    SetTarget {
        /// Channel.
        channel: u8,
        /// 14-bit target.
        target: u16,
    },
    /// Set contiguous channels' targets.
    SetMultipleTargets {
        /// First channel.
        first_channel: u8,
        /// Targets, one per channel.
        targets: Vec<u16>,
    },
    /// Speed limit, (0.25 µs)/(10 ms); 0 = unlimited.
    SetSpeed {
        /// Channel.
        channel: u8,
        /// 14-bit speed.
        speed: u16,
    },
    /// Acceleration limit, 0–255; 0 = unlimited.
    SetAcceleration {
        /// Channel.
        channel: u8,
        /// Acceleration.
        acceleration: u16,
    },
    /// Read a channel's position or input value.
    GetPosition {
        /// Channel.
        channel: u8,
    },
    /// Whether any output is still ramping.
    GetMovingState,
    /// Read and clear the error register.
    GetErrors,
    /// All channels to home.
    GoHome,
    /// Stop the script.
    StopScript,
    /// Mini-SSC set target (8-bit, mapped through neutral/range).
    MiniSsc {
        /// Channel (plus offset).
        channel: u8,
        /// 0–254.
        value: u8,
    },
}

/// Errors encoding a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// A data value does not fit 7 (or 14) bits.
    #[error("value {value} does not fit the command's {bits}-bit field")]
    ValueTooLarge {
        /// Value.
        value: u16,
        /// Field width.
        bits: u8,
    },
    /// Set Multiple Targets with no or too many targets.
    #[error("set multiple targets needs 1 to 24 targets, got {0}")]
    BadTargetCount(usize),
}

/// Pololu CRC-7 (polynomial 0x91, LSB first) over `bytes`.
pub fn crc7(bytes: &[u8]) -> u8 {
    let mut crc = 0u8;
    for &byte in bytes {
        crc ^= byte;
        for _ in 0..8 {
            if crc & 1 != 0 {
                crc ^= 0x91;
            }
            crc >>= 1;
        }
    }
    crc
}

fn data7(value: u8) -> Result<u8, EncodeError> {
    if value <= 0x7F {
        Ok(value)
    } else {
        Err(EncodeError::ValueTooLarge {
            value: u16::from(value),
            bits: 7,
        })
    }
}

fn data14(value: u16) -> Result<[u8; 2], EncodeError> {
    if value <= 0x3FFF {
        Ok([(value & 0x7F) as u8, ((value >> 7) & 0x7F) as u8])
    } else {
        Err(EncodeError::ValueTooLarge { value, bits: 14 })
    }
}

impl Command {
    /// The compact-protocol command byte.
    pub fn code(&self) -> u8 {
        match self {
            Self::SetTarget { .. } => cmd::SET_TARGET,
            Self::SetMultipleTargets { .. } => cmd::SET_MULTIPLE_TARGETS,
            Self::SetSpeed { .. } => cmd::SET_SPEED,
            Self::SetAcceleration { .. } => cmd::SET_ACCELERATION,
            Self::GetPosition { .. } => cmd::GET_POSITION,
            Self::GetMovingState => cmd::GET_MOVING_STATE,
            Self::GetErrors => cmd::GET_ERRORS,
            Self::GoHome => cmd::GO_HOME,
            Self::StopScript => cmd::STOP_SCRIPT,
            Self::MiniSsc { .. } => cmd::MINI_SSC,
        }
    }

    /// Bytes the board answers with.
    pub fn reply_len(&self) -> usize {
        match self {
            Self::GetPosition { .. } | Self::GetErrors => 2,
            Self::GetMovingState => 1,
            _ => 0,
        }
    }

    /// Appends the encoded command to `out`.
    pub fn encode_into(&self, encoding: Encoding, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let start = out.len();
        if let Self::MiniSsc { channel, value } = *self {
            out.extend_from_slice(&[cmd::MINI_SSC, channel, value.min(254)]);
        } else {
            match encoding.framing {
                Framing::Compact => out.push(self.code()),
                Framing::Pololu { device } => {
                    out.extend_from_slice(&[cmd::POLOLU_START, data7(device)?, self.code() & 0x7F]);
                }
            }
            match self {
                Self::SetTarget {
                    channel,
                    target: value,
                }
                | Self::SetSpeed {
                    channel,
                    speed: value,
                }
                | Self::SetAcceleration {
                    channel,
                    acceleration: value,
                } => {
                    out.push(data7(*channel)?);
                    out.extend_from_slice(&data14(*value)?);
                }
                Self::SetMultipleTargets {
                    first_channel,
                    targets,
                } => {
                    if targets.is_empty() || targets.len() > 24 {
                        out.truncate(start);
                        return Err(EncodeError::BadTargetCount(targets.len()));
                    }
                    out.push(targets.len() as u8);
                    out.push(data7(*first_channel)?);
                    for &target in targets {
                        out.extend_from_slice(&data14(target)?);
                    }
                }
                Self::GetPosition { channel } => out.push(data7(*channel)?),
                Self::GetMovingState
                | Self::GetErrors
                | Self::GoHome
                | Self::StopScript
                | Self::MiniSsc { .. } => {}
            }
        }
        if encoding.crc {
            let crc = crc7(&out[start..]);
            out.push(crc);
        }
        Ok(())
    }
}

/// Decodes a Get Position reply (plain little-endian, 8 bits per byte).
pub fn decode_u16_reply(reply: [u8; 2]) -> u16 {
    u16::from_le_bytes(reply)
}

/// What the parser produced for one input byte.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Parsed {
    /// A complete command addressed to this device.
    Command(Command),
    /// A problem; the value is the error-register bit it sets.
    Error(u16),
}

#[derive(Debug, Clone, Default)]
struct Pending {
    /// Bytes of the current command, as received (for the CRC).
    raw: Vec<u8>,
    /// Compact command byte, once known.
    code: Option<u8>,
    /// Data bytes.
    data: Vec<u8>,
    /// In Pololu framing: the device number, once received.
    pololu_device: Option<Option<u8>>,
    mini_ssc: bool,
}

/// Device-side streaming parser for the command port.
#[derive(Debug, Clone)]
pub struct CommandParser {
    device: u8,
    crc: bool,
    pending: Option<Pending>,
}

fn data_len(code: u8, data: &[u8]) -> Option<usize> {
    Some(match code {
        cmd::SET_TARGET
        | cmd::SET_SPEED
        | cmd::SET_ACCELERATION
        | cmd::RESTART_SCRIPT_WITH_PARAMETER => 3,
        cmd::SET_PWM => 4,
        cmd::GET_POSITION | cmd::RESTART_SCRIPT => 1,
        cmd::GET_MOVING_STATE
        | cmd::GET_ERRORS
        | cmd::GO_HOME
        | cmd::STOP_SCRIPT
        | cmd::GET_SCRIPT_STATUS => 0,
        cmd::SET_MULTIPLE_TARGETS => match data.first() {
            Some(&count) => 2 + 2 * usize::from(count),
            None => 1,
        },
        _ => return None,
    })
}

impl CommandParser {
    /// A parser answering to `device` in the Pololu protocol, with or without CRC.
    pub fn new(device: u8, crc: bool) -> Self {
        Self {
            device,
            crc,
            pending: None,
        }
    }

    /// Feeds one byte, appending anything it completes to `out`.
    pub fn push(&mut self, byte: u8, out: &mut Vec<Parsed>) {
        if let Some(pending) = self.pending.as_mut()
            && pending.mini_ssc
        {
            pending.raw.push(byte);
            pending.data.push(byte);
            self.try_complete(out);
            return;
        }
        if byte & 0x80 != 0 {
            // A command byte: any unfinished command is a protocol error.
            if self.pending.take().is_some() {
                out.push(Parsed::Error(error_bit::SERIAL_PROTOCOL));
            }
            let mut pending = Pending {
                raw: vec![byte],
                ..Pending::default()
            };
            match byte {
                cmd::POLOLU_START => pending.pololu_device = Some(None),
                cmd::MINI_SSC => pending.mini_ssc = true,
                code if data_len(code, &[]).is_some() => pending.code = Some(code),
                _ => {
                    out.push(Parsed::Error(error_bit::SERIAL_PROTOCOL));
                    return;
                }
            }
            self.pending = Some(pending);
            self.try_complete(out);
            return;
        }
        let Some(pending) = self.pending.as_mut() else {
            out.push(Parsed::Error(error_bit::SERIAL_PROTOCOL));
            return;
        };
        pending.raw.push(byte);
        match (pending.pololu_device, pending.code) {
            (Some(None), _) => pending.pololu_device = Some(Some(byte)),
            (Some(Some(_)), None) => {
                let code = byte | 0x80;
                if data_len(code, &[]).is_none() {
                    self.pending = None;
                    out.push(Parsed::Error(error_bit::SERIAL_PROTOCOL));
                    return;
                }
                pending.code = Some(code);
            }
            _ => pending.data.push(byte),
        }
        self.try_complete(out);
    }

    fn try_complete(&mut self, out: &mut Vec<Parsed>) {
        if let Some(parsed) = self.complete() {
            out.push(parsed);
        }
    }

    fn complete(&mut self) -> Option<Parsed> {
        let pending = self.pending.as_ref()?;
        let (code, n_data) = if pending.mini_ssc {
            (cmd::MINI_SSC, 2)
        } else {
            let code = pending.code?;
            (code, data_len(code, &pending.data)?)
        };
        let n_crc = usize::from(self.crc && !pending.mini_ssc);
        if pending.data.len() < n_data + n_crc {
            return None;
        }
        let pending = self.pending.take()?;
        if n_crc == 1 {
            let body = &pending.raw[..pending.raw.len() - 1];
            if crc7(body) != pending.raw[pending.raw.len() - 1] {
                return Some(Parsed::Error(error_bit::SERIAL_CRC));
            }
        }
        if let Some(Some(device)) = pending.pololu_device
            && device != self.device
        {
            return None;
        }
        let data = &pending.data[..n_data];
        let word = |at: usize| u16::from(data[at]) | (u16::from(data[at + 1]) << 7);
        let command = match code {
            cmd::SET_TARGET => Command::SetTarget {
                channel: data[0],
                target: word(1),
            },
            cmd::SET_SPEED => Command::SetSpeed {
                channel: data[0],
                speed: word(1),
            },
            cmd::SET_ACCELERATION => Command::SetAcceleration {
                channel: data[0],
                acceleration: word(1),
            },
            cmd::SET_MULTIPLE_TARGETS => Command::SetMultipleTargets {
                first_channel: data[1],
                targets: (0..usize::from(data[0]))
                    .map(|index| word(2 + 2 * index))
                    .collect(),
            },
            cmd::GET_POSITION => Command::GetPosition { channel: data[0] },
            cmd::GET_MOVING_STATE => Command::GetMovingState,
            cmd::GET_ERRORS => Command::GetErrors,
            cmd::GO_HOME => Command::GoHome,
            cmd::STOP_SCRIPT => Command::StopScript,
            cmd::MINI_SSC => Command::MiniSsc {
                channel: data[0],
                value: data[1],
            },
            // Script and PWM commands are accepted and ignored (no script engine here).
            _ => return None,
        };
        Some(Parsed::Command(command))
    }
}

#[cfg(test)]
mod tests;
