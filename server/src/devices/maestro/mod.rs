//! Pololu Mini Maestro 24 boards: fingertip pressure pads and potentiometers on the analog
//! inputs (channels 0–11 only), Actuonix L12-R shoulder actuators on servo outputs.
//!
//! [`packet`] is the pure command codec (compact and Pololu protocols, optional CRC-7);
//! [`driver`] talks to the board's USB command port through [`crate::devices::servo::bus::SerialLink`].

pub mod driver;
pub mod packet;

/// Channels on a Mini Maestro 24.
pub const N_CHANNELS: u8 = 24;
/// Channels 0..N_ANALOG_CHANNELS are analog inputs; the others read 0 or 1023.
pub const N_ANALOG_CHANNELS: u8 = 12;

/// A channel number 0..=23.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Channel(u8);

impl Channel {
    /// Checks that `raw` is a Mini Maestro 24 channel.
    pub fn new(raw: u8) -> Result<Self, InvalidChannel> {
        if raw < N_CHANNELS {
            Ok(Self(raw))
        } else {
            Err(InvalidChannel::OutOfRange(raw))
        }
    }

    /// Checks that `raw` is an analog-capable channel (0..=11).
    pub fn analog(raw: u8) -> Result<Self, InvalidChannel> {
        if raw < N_ANALOG_CHANNELS {
            Ok(Self(raw))
        } else if raw < N_CHANNELS {
            Err(InvalidChannel::NotAnalog(raw))
        } else {
            Err(InvalidChannel::OutOfRange(raw))
        }
    }

    /// The channel byte.
    pub fn get(self) -> u8 {
        self.0
    }
}

/// A bad channel number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum InvalidChannel {
    /// Not 0..=23.
    #[error("maestro channel {0} is out of range 0..=23")]
    OutOfRange(u8),
    /// 12..=23 are digital-only on the Mini Maestro 24.
    #[error("maestro channel {0} is not analog (only channels 0-11 are)")]
    NotAnalog(u8),
}

/// A servo-channel target in quarter-microseconds (6000 = 1500 µs; 0 = pulses off).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct QuarterMicros(u16);

impl QuarterMicros {
    /// Largest 14-bit value.
    pub const MAX: u16 = 0x3FFF;

    /// Checks the 14-bit range.
    pub fn new(raw: u16) -> Result<Self, InvalidTarget> {
        if raw <= Self::MAX {
            Ok(Self(raw))
        } else {
            Err(InvalidTarget(raw))
        }
    }

    /// From a pulse width in microseconds (rounded, saturating at 14 bits).
    pub fn from_micros(pulse_us: f64) -> Self {
        Self((pulse_us * 4.0).round().clamp(0.0, f64::from(Self::MAX)) as u16)
    }

    /// The raw value.
    pub fn get(self) -> u16 {
        self.0
    }

    /// The pulse width in microseconds.
    pub fn micros(self) -> f64 {
        f64::from(self.0) / 4.0
    }
}

/// A target beyond 14 bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("maestro target {0} exceeds 14 bits")]
pub struct InvalidTarget(pub u16);
