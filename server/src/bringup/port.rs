//! One Feetech port opened for bring-up: the bus driver with no configured servos, addressed
//! one servo at a time, with the answers the tools need to tell apart (no answer, two servos
//! colliding on one id, a reply with error bits) and EEPROM writes that unlock, write, lock
//! and read back.
//!
//! Everything goes through [`FeetechBus`] and so through the one `SerialLink::transact`.

use std::time::Duration;

use crate::devices::servo::bus::{BusError, SerialPortLink};
use crate::devices::servo::driver::{DriverError, DriverOptions, FeetechBus};
use crate::devices::servo::packet::ErrorFlags;
use crate::devices::servo::reg::{self, NamedRegister};
use crate::devices::servo::{Series, ServoId};

/// Why a bring-up command stopped; each renders as one line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BringupError {
    /// The port is not there.
    #[error("cannot open {path}: no such port (is the adapter plugged in? `ls /dev/ttyUSB*`)")]
    NoPort {
        /// Device path.
        path: String,
    },
    /// Another program holds the port.
    #[error(
        "cannot open {path}: the port is busy (another asha-server, FD or terminal has it open)"
    )]
    Busy {
        /// Device path.
        path: String,
    },
    /// Opening failed otherwise.
    #[error("cannot open {path} at {baud} baud: {message}")]
    Open {
        /// Device path.
        path: String,
        /// Baud rate.
        baud: u32,
        /// Cause.
        message: String,
    },
    /// A servo did not answer.
    #[error(
        "servo {id} does not answer on {path} at {baud} baud (try `asha-server bus scan --port {path} --baud all`)"
    )]
    NoAnswer {
        /// Servo.
        id: u8,
        /// Device path.
        path: String,
        /// Baud rate.
        baud: u32,
    },
    /// Two or more servos answer to one id.
    #[error(
        "two or more servos answer to id {id} on {path} (their replies collide): connect one at a time and give each its own id with `bus set-id`"
    )]
    Collision {
        /// Servo id.
        id: u8,
        /// Device path.
        path: String,
    },
    /// A reply carried error bits.
    #[error("servo {id} replied with error bits {flags} (0x{bits:02X})")]
    ErrorBits {
        /// Servo.
        id: u8,
        /// Decoded bits.
        flags: ErrorFlags,
        /// Raw byte.
        bits: u8,
    },
    /// A written value did not read back.
    #[error("servo {id}: wrote {wrote} to {register} but read back {read}")]
    Verify {
        /// Servo.
        id: u8,
        /// Register name.
        register: String,
        /// Value written.
        wrote: i64,
        /// Value read.
        read: i64,
    },
    /// The command is refused for safety (the message says why and what to do).
    #[error("{0}")]
    Refused(String),
    /// The driver failed otherwise.
    #[error(transparent)]
    Driver(#[from] DriverError),
}

/// What a single probe heard.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Probe {
    /// One valid reply, with its error bits.
    Answered(ErrorFlags),
    /// Nothing.
    Silent,
    /// Bytes, but no valid reply: several servos answered at once.
    Collision,
}

/// A port at one baud rate.
pub struct BusPort {
    path: String,
    baud: u32,
    bus: FeetechBus,
    retries: u8,
    timeout: Duration,
}

/// What an unanswered request heard.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Unanswered {
    /// Nothing.
    Silent,
    /// Bytes that were no valid reply.
    Garbled,
}

impl std::fmt::Debug for BusPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BusPort")
            .field("path", &self.path)
            .field("baud", &self.baud)
            .finish()
    }
}

/// How long a bring-up tool waits for each reply beyond its wire time, by default: USB
/// adapters (FTDI's latency timer) can hold a reply for up to 16 ms.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_millis(20);

impl BusPort {
    /// Opens `path` at `baud`; `retries` extra attempts per request.
    pub fn open(
        path: &str,
        baud: u32,
        timeout: Duration,
        retries: u8,
    ) -> Result<Self, BringupError> {
        let link =
            SerialPortLink::open(path, baud).map_err(|error| open_error(path, baud, error))?;
        // Retries are done here, with a pause that lets a late reply pass (the next request's
        // input flush then drops it instead of taking it for its own answer).
        let options = DriverOptions {
            retries: 0,
            timeout_margin: timeout,
            ..DriverOptions::default()
        };
        let bus = FeetechBus::with_link(Box::new(link), &[], options)?;
        Ok(Self {
            path: path.to_owned(),
            baud,
            bus,
            retries,
            timeout,
        })
    }

    /// The port's path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The baud rate.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Whether anything answers a broadcast PING within `wait`.
    pub fn anything_listens(&mut self, wait: Duration) -> Result<bool, BringupError> {
        Ok(self.bus.ping_broadcast(wait)? > 0)
    }

    /// Runs one driver request up to `1 + retries` times.
    fn attempt<T>(
        &mut self,
        mut request: impl FnMut(&mut FeetechBus) -> Result<T, DriverError>,
    ) -> Result<Result<T, Unanswered>, BringupError> {
        let mut heard = Unanswered::Silent;
        for _ in 0..=self.retries {
            let before = self.bus.stats().rx_bytes;
            match request(&mut self.bus) {
                Ok(value) => return Ok(Ok(value)),
                Err(DriverError::Timeout { .. }) => {
                    if self.bus.stats().rx_bytes > before {
                        heard = Unanswered::Garbled;
                    }
                    std::thread::sleep(self.timeout / 2);
                }
                Err(other) => return Err(other.into()),
            }
        }
        Ok(Err(heard))
    }

    /// Pings `id` and tells a reply, silence and a collision apart.
    pub fn probe(&mut self, id: ServoId) -> Result<Probe, BringupError> {
        Ok(match self.attempt(|bus| bus.ping(id))? {
            Ok(flags) => Probe::Answered(flags),
            Err(Unanswered::Garbled) => Probe::Collision,
            Err(Unanswered::Silent) => Probe::Silent,
        })
    }

    /// Pings `id`: its error bits, or why there is no usable reply.
    pub fn ping(&mut self, id: ServoId) -> Result<ErrorFlags, BringupError> {
        match self.probe(id)? {
            Probe::Answered(flags) => Ok(flags),
            Probe::Silent => Err(self.no_answer(id)),
            Probe::Collision => Err(self.collision(id)),
        }
    }

    fn no_answer(&self, id: ServoId) -> BringupError {
        BringupError::NoAnswer {
            id: id.get(),
            path: self.path.clone(),
            baud: self.baud,
        }
    }

    fn collision(&self, id: ServoId) -> BringupError {
        BringupError::Collision {
            id: id.get(),
            path: self.path.clone(),
        }
    }

    fn answered<T>(&self, id: ServoId, outcome: Result<T, Unanswered>) -> Result<T, BringupError> {
        match outcome {
            Ok(value) => Ok(value),
            Err(Unanswered::Silent) => Err(self.no_answer(id)),
            Err(Unanswered::Garbled) => Err(self.collision(id)),
        }
    }

    /// Reads `len` bytes at `addr`; the bytes and the reply's error bits.
    pub fn read(
        &mut self,
        id: ServoId,
        addr: u8,
        len: u8,
    ) -> Result<(Vec<u8>, ErrorFlags), BringupError> {
        let mut bytes = vec![0u8; usize::from(len)];
        let outcome = self.attempt(|bus| bus.read_register(id, addr, &mut bytes))?;
        let flags = self.answered(id, outcome)?;
        Ok((bytes, flags))
    }

    /// Writes raw bytes at `addr` and waits for the acknowledgement; its error bits.
    pub fn write(
        &mut self,
        id: ServoId,
        addr: u8,
        data: &[u8],
    ) -> Result<ErrorFlags, BringupError> {
        let outcome = self.attempt(|bus| bus.write_register(id, addr, data))?;
        self.answered(id, outcome)
    }

    /// Identifies `id`: its model bytes, and the series (`series` when given, otherwise from
    /// the model table, STS when the model is unknown).
    pub fn identify(
        &mut self,
        id: ServoId,
        series: Option<Series>,
    ) -> Result<Identity, BringupError> {
        let (bytes, _) = self.read(id, reg::MODEL_NUMBER, 2)?;
        let raw = [bytes[0], bytes[1]];
        let known = reg::identify_model(raw);
        let series = series
            .or(known.map(|(_, series)| series))
            .unwrap_or(Series::Sts);
        let model = match known {
            Some((name, _)) => name.to_owned(),
            None => format!("unknown {:02X}{:02X}", raw[0], raw[1]),
        };
        Ok(Identity {
            series,
            model,
            model_raw: raw,
        })
    }

    /// Reads a named register and decodes it.
    pub fn read_named(
        &mut self,
        id: ServoId,
        series: Series,
        register: &NamedRegister,
    ) -> Result<(i32, ErrorFlags), BringupError> {
        let (bytes, flags) = self.read(id, register.addr, register.len)?;
        Ok((series.map().decode(register.encoding, &bytes), flags))
    }

    /// Writes a named register and reads it back; EEPROM registers are unlocked first and
    /// locked again afterwards (also when the write fails).
    pub fn write_verified(
        &mut self,
        id: ServoId,
        series: Series,
        register: &NamedRegister,
        value: i64,
    ) -> Result<(), BringupError> {
        let map = series.map();
        let bytes = map.encode(register.encoding, value).ok_or_else(|| {
            BringupError::Refused(format!(
                "{value} does not fit {} ({} bytes)",
                register.name, register.len
            ))
        })?;
        if register.is_eeprom() {
            self.write(id, map.lock, &[0])?;
        }
        let written = self.write(id, register.addr, &bytes);
        if register.is_eeprom() {
            let locked = self.write(id, map.lock, &[1]);
            written?;
            locked?;
        } else {
            written?;
        }
        let (read, _) = self.read_named(id, series, register)?;
        if i64::from(read) != value {
            return Err(BringupError::Verify {
                id: id.get(),
                register: register.name.to_owned(),
                wrote: value,
                read: i64::from(read),
            });
        }
        Ok(())
    }

    /// Reads everything `bus scan` shows about one servo.
    pub fn info(&mut self, id: ServoId, series: Option<Series>) -> Result<ServoInfo, BringupError> {
        let identity = self.identify(id, series)?;
        let map = identity.series.map();
        let (eeprom, _) = self.read(id, 0, reg::TORQUE_ENABLE + 1)?;
        let (state, error) = self.read(id, reg::STATE_BLOCK_START, reg::STATE_BLOCK_LEN)?;
        let word = |addr: u8| {
            let addr = usize::from(addr);
            map.word_from([eeprom[addr], eeprom[addr + 1]])
        };
        let offset = map.position_offset.map(|addr| {
            let addr = usize::from(addr);
            map.signed_from([eeprom[addr], eeprom[addr + 1]], reg::OFFSET_SIGN_BIT)
        });
        Ok(ServoInfo {
            id: id.get(),
            baud: self.baud,
            series: identity.series,
            model: identity.model,
            firmware: format!(
                "{}.{}",
                eeprom[usize::from(reg::FIRMWARE_MAJOR)],
                eeprom[usize::from(reg::FIRMWARE_MINOR)]
            ),
            min_angle_limit: word(reg::MIN_ANGLE_LIMIT),
            max_angle_limit: word(reg::MAX_ANGLE_LIMIT),
            offset,
            mode: map.mode.map(|addr| eeprom[usize::from(addr)]),
            torque_on: eeprom[usize::from(reg::TORQUE_ENABLE)] != 0,
            position: map.position_from([state[0], state[1]]),
            voltage_v: f32::from(state[6]) / 10.0,
            temperature_c: state[7],
            error,
        })
    }

    /// Whether torque is on.
    pub fn torque_on(&mut self, id: ServoId) -> Result<bool, BringupError> {
        let (bytes, _) = self.read(id, reg::TORQUE_ENABLE, 1)?;
        Ok(bytes[0] != 0)
    }

    /// Switches torque on or off and reads it back.
    pub fn set_torque(&mut self, id: ServoId, on: bool) -> Result<(), BringupError> {
        self.write(id, reg::TORQUE_ENABLE, &[u8::from(on)])?;
        if self.torque_on(id)? != on {
            return Err(BringupError::Verify {
                id: id.get(),
                register: "torque_enable".to_owned(),
                wrote: i64::from(on),
                read: i64::from(!on),
            });
        }
        Ok(())
    }
}

/// Maps an open failure to the line a user needs.
pub(crate) fn open_error(path: &str, baud: u32, error: BusError) -> BringupError {
    let BusError::Open { source, .. } = &error else {
        return BringupError::Open {
            path: path.to_owned(),
            baud,
            message: error.to_string(),
        };
    };
    if !std::path::Path::new(path).exists() {
        return BringupError::NoPort {
            path: path.to_owned(),
        };
    }
    let message = source.to_string();
    let lower = message.to_lowercase();
    // serialport takes an exclusive flock and TIOCEXCL: either failing means someone has it.
    if [
        "busy",
        "exclusive lock",
        "temporarily unavailable",
        "would block",
    ]
    .iter()
    .any(|needle| lower.contains(needle))
    {
        return BringupError::Busy {
            path: path.to_owned(),
        };
    }
    BringupError::Open {
        path: path.to_owned(),
        baud,
        message,
    }
}

/// A servo's model and register map.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Register map in use.
    pub series: Series,
    /// Model name (`STS3032`, or `unknown XXXX`).
    pub model: String,
    /// Raw model bytes.
    pub model_raw: [u8; 2],
}

/// What `bus scan` reports per servo.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoInfo {
    /// Servo id.
    pub id: u8,
    /// Baud it answered at.
    pub baud: u32,
    /// Register map.
    pub series: Series,
    /// Model name.
    pub model: String,
    /// Firmware `major.minor`.
    pub firmware: String,
    /// Minimum angle limit (EEPROM), ticks.
    pub min_angle_limit: u16,
    /// Maximum angle limit (EEPROM), ticks.
    pub max_angle_limit: u16,
    /// Position offset (EEPROM), ticks, where the series has one.
    pub offset: Option<i32>,
    /// Operating mode, where the series has one.
    pub mode: Option<u8>,
    /// Torque enable.
    pub torque_on: bool,
    /// Present position, ticks.
    pub position: i32,
    /// Present voltage.
    pub voltage_v: f32,
    /// Present temperature.
    pub temperature_c: u8,
    /// Error bits of the last reply.
    pub error: ErrorFlags,
}

/// Checks that the error bits are clear.
pub fn no_error_bits(id: ServoId, flags: ErrorFlags) -> Result<(), BringupError> {
    if flags.is_empty() {
        Ok(())
    } else {
        Err(BringupError::ErrorBits {
            id: id.get(),
            flags,
            bits: flags.bits(),
        })
    }
}
