//! Feetech serial-bus servos (SCS, STS/SMBL and SMCL series) behind an FE-URT-1 adapter.
//!
//! The module is split along the style guide's pure-core/I/O-edge line:
//! [`packet`] and [`reg`] are pure (framing, checksums, register maps, value encodings),
//! [`bus`] is the narrow byte-level I/O trait plus its `serialport` implementation, and
//! [`driver`] is the bus driver the control loop calls once per step.
//! The byte-level reference is `docs/hardware.md`.

pub mod bus;
pub mod driver;
pub mod packet;
pub mod reg;

use std::fmt;

/// Highest assignable servo ID (`0xFD`); `0xFE` is broadcast and `0xFF` is part of the header.
pub const MAX_SERVO_ID: u8 = 0xFD;

/// A servo's bus address, 0..=253 (never the broadcast ID).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ServoId(u8);

impl ServoId {
    /// Checks that `raw` is an assignable servo ID (0..=253).
    pub fn new(raw: u8) -> Result<Self, InvalidServoId> {
        if raw <= MAX_SERVO_ID {
            Ok(Self(raw))
        } else {
            Err(InvalidServoId(raw))
        }
    }

    /// The ID byte as sent on the wire.
    pub fn get(self) -> u8 {
        self.0
    }
}

impl fmt::Display for ServoId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// A byte that is not an assignable servo ID.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("servo id {0} is out of range 0..=253")]
pub struct InvalidServoId(pub u8);

/// A servo position or goal in encoder steps ("ticks"), signed because STS/SMCL servos in
/// multi-turn mode report negative positions (sign bit 15 on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct ServoTicks(i32);

impl ServoTicks {
    /// Largest magnitude a sign-magnitude position word can carry (15 bits).
    pub const MAX_MAGNITUDE: i32 = 0x7FFF;

    /// Checks that `ticks` fits the 15-bit sign-magnitude position word.
    pub fn new(ticks: i32) -> Result<Self, InvalidTicks> {
        if ticks.abs() <= Self::MAX_MAGNITUDE {
            Ok(Self(ticks))
        } else {
            Err(InvalidTicks(ticks))
        }
    }

    /// Clamps `ticks` into the representable range.
    pub fn saturating(ticks: i64) -> Self {
        let max = i64::from(Self::MAX_MAGNITUDE);
        Self(ticks.clamp(-max, max) as i32)
    }

    /// The raw step count.
    pub fn get(self) -> i32 {
        self.0
    }
}

impl fmt::Display for ServoTicks {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ticks", self.0)
    }
}

/// A tick count outside the 15-bit sign-magnitude range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{0} ticks does not fit a 15-bit sign-magnitude position")]
pub struct InvalidTicks(pub i32);

/// The Feetech register-map family a servo belongs to.
///
/// SM40BL ("SMBL" in Feetech's naming) uses the SMS/STS map unchanged, so it is [`Series::Sts`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Series {
    /// SCS / SCSCL (e.g. SCS40): big-endian words, positions 0–1023, no SYNC_READ.
    Scs,
    /// STS / SMS / SMBL (e.g. STS3032, SM40BL): little-endian, 0–4095, sign bit 15.
    Sts,
    /// SMCL (e.g. SM60CL): STS-like but lock at 48, offset at 33, mode at 35.
    Smcl,
}

impl Series {
    /// Parses the config/CLI spelling (`scs`, `sts`, `smcl`; `smbl` is accepted as `sts`).
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "scs" => Some(Self::Scs),
            "sts" | "smbl" => Some(Self::Sts),
            "smcl" => Some(Self::Smcl),
            _ => None,
        }
    }

    /// The canonical lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Scs => "scs",
            Self::Sts => "sts",
            Self::Smcl => "smcl",
        }
    }

    /// Whether the series answers SYNC_READ (SCS does not; see docs/hardware.md, Frames).
    pub fn supports_sync_read(self) -> bool {
        !matches!(self, Self::Scs)
    }

    /// The register map of this series.
    pub fn map(self) -> &'static reg::RegisterMap {
        match self {
            Self::Scs => &reg::SCS_MAP,
            Self::Sts => &reg::STS_MAP,
            Self::Smcl => &reg::SMCL_MAP,
        }
    }
}

impl fmt::Display for Series {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
