//! Maestro board driver over the USB command port: pipelined analog reads (pressure pads,
//! potentiometers; channels 0–11 only) and servo-channel targets for the L12-R actuators.
//!
//! `read_analog` writes one Get Position per channel in a single transaction and reads the
//! 2-byte replies, which arrive in command order. `stop` switches the configured output
//! channels' pulses off (target 0), which leaves an L12-R actuator where it is.

use std::time::Duration;

use super::packet::{Command, EncodeError, Encoding, decode_u16_reply};
use super::{Channel, QuarterMicros};
use crate::devices::servo::bus::{BusError, SerialLink, SerialPortLink};

/// Nominal rate used to open the command port (ignored by the board in USB Dual Port mode).
pub const COMMAND_PORT_BAUD: u32 = 115_200;

/// Driver errors.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MaestroError {
    /// The link failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A command could not be encoded.
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// The board did not answer in time.
    #[error("maestro did not answer: got {got} of {expected} reply bytes")]
    Timeout {
        /// Bytes received.
        got: usize,
        /// Bytes expected.
        expected: usize,
    },
    /// More channels than the reply buffer holds.
    #[error("cannot read {0} channels at once (at most 24)")]
    TooManyChannels(usize),
}

/// Counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MaestroStats {
    /// Transactions.
    pub transactions: u64,
    /// Timed-out reads.
    pub timeouts: u64,
}

/// One Mini Maestro 24.
pub struct MaestroBoard {
    link: Box<dyn SerialLink>,
    encoding: Encoding,
    outputs: Vec<Channel>,
    timeout: Duration,
    tx: Vec<u8>,
    rx: [u8; 64],
    stats: MaestroStats,
}

impl std::fmt::Debug for MaestroBoard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MaestroBoard")
            .field("outputs", &self.outputs)
            .finish()
    }
}

impl MaestroBoard {
    /// Opens the command port at `path`; `outputs` are the servo channels `stop` switches off.
    pub fn open(path: &str, outputs: &[Channel]) -> Result<Self, MaestroError> {
        let link = SerialPortLink::open(path, COMMAND_PORT_BAUD)?;
        Ok(Self::with_link(Box::new(link), outputs))
    }

    /// Uses an existing link (emulator, pty).
    pub fn with_link(link: Box<dyn SerialLink>, outputs: &[Channel]) -> Self {
        Self {
            link,
            encoding: Encoding::default(),
            outputs: outputs.to_vec(),
            timeout: Duration::from_millis(20),
            tx: Vec::with_capacity(128),
            rx: [0; 64],
            stats: MaestroStats::default(),
        }
    }

    /// Changes the framing/CRC (must match the board's settings).
    pub fn set_encoding(&mut self, encoding: Encoding) {
        self.encoding = encoding;
    }

    /// Clears the board's error register; returns what it held.
    pub fn start(&mut self) -> Result<u16, MaestroError> {
        self.get_errors()
    }

    /// The output channels this board drives.
    pub fn outputs(&self) -> &[Channel] {
        &self.outputs
    }

    /// Switches every configured output off (pulses stop; actuators hold).
    pub fn stop(&mut self) -> Result<(), MaestroError> {
        self.tx.clear();
        for channel in &self.outputs {
            Command::SetTarget {
                channel: channel.get(),
                target: 0,
            }
            .encode_into(self.encoding, &mut self.tx)?;
        }
        self.send(0).map(|_| ())
    }

    fn send(&mut self, expected: usize) -> Result<usize, MaestroError> {
        let n_read = self
            .link
            .transact(&self.tx, &mut self.rx, expected, self.timeout)?;
        self.stats.transactions += 1;
        if n_read < expected {
            self.stats.timeouts += 1;
            return Err(MaestroError::Timeout {
                got: n_read,
                expected,
            });
        }
        Ok(n_read)
    }

    /// Reads analog channels (one pipelined batch); `out[i]` gets channel `channels[i]`,
    /// 0–1023 for 0–5 V.
    pub fn read_analog(
        &mut self,
        channels: &[Channel],
        out: &mut [u16],
    ) -> Result<(), MaestroError> {
        if channels.len() > 24 || out.len() < channels.len() {
            return Err(MaestroError::TooManyChannels(channels.len()));
        }
        self.tx.clear();
        for channel in channels {
            Command::GetPosition {
                channel: channel.get(),
            }
            .encode_into(self.encoding, &mut self.tx)?;
        }
        self.send(2 * channels.len())?;
        for (index, value) in out.iter_mut().take(channels.len()).enumerate() {
            *value = decode_u16_reply([self.rx[2 * index], self.rx[2 * index + 1]]);
        }
        Ok(())
    }

    /// Reads one channel's position (servo: quarter-µs; input: 0–1023).
    pub fn get_position(&mut self, channel: Channel) -> Result<u16, MaestroError> {
        let mut value = [0u16];
        self.read_analog(&[channel], &mut value)?;
        Ok(value[0])
    }

    /// Sets one servo channel's target.
    pub fn set_target(
        &mut self,
        channel: Channel,
        target: QuarterMicros,
    ) -> Result<(), MaestroError> {
        self.tx.clear();
        Command::SetTarget {
            channel: channel.get(),
            target: target.get(),
        }
        .encode_into(self.encoding, &mut self.tx)?;
        self.send(0).map(|_| ())
    }

    /// Sets several targets in one write (one Set Target each, so channels need not be
    /// contiguous).
    pub fn set_targets(
        &mut self,
        targets: &[(Channel, QuarterMicros)],
    ) -> Result<(), MaestroError> {
        self.tx.clear();
        for (channel, target) in targets {
            Command::SetTarget {
                channel: channel.get(),
                target: target.get(),
            }
            .encode_into(self.encoding, &mut self.tx)?;
        }
        self.send(0).map(|_| ())
    }

    /// Speed limit of a servo channel, (0.25 µs)/(10 ms); 0 = unlimited.
    pub fn set_speed(&mut self, channel: Channel, speed: u16) -> Result<(), MaestroError> {
        self.tx.clear();
        Command::SetSpeed {
            channel: channel.get(),
            speed,
        }
        .encode_into(self.encoding, &mut self.tx)?;
        self.send(0).map(|_| ())
    }

    /// Acceleration limit of a servo channel, 0–255; 0 = unlimited.
    pub fn set_acceleration(
        &mut self,
        channel: Channel,
        acceleration: u8,
    ) -> Result<(), MaestroError> {
        self.tx.clear();
        Command::SetAcceleration {
            channel: channel.get(),
            acceleration: u16::from(acceleration),
        }
        .encode_into(self.encoding, &mut self.tx)?;
        self.send(0).map(|_| ())
    }

    /// Reads and clears the error register.
    pub fn get_errors(&mut self) -> Result<u16, MaestroError> {
        self.tx.clear();
        Command::GetErrors.encode_into(self.encoding, &mut self.tx)?;
        self.send(2)?;
        Ok(decode_u16_reply([self.rx[0], self.rx[1]]))
    }

    /// Whether any output is still ramping.
    pub fn moving(&mut self) -> Result<bool, MaestroError> {
        self.tx.clear();
        Command::GetMovingState.encode_into(self.encoding, &mut self.tx)?;
        self.send(1)?;
        Ok(self.rx[0] != 0)
    }

    /// Sends every channel to its home setting.
    pub fn go_home(&mut self) -> Result<(), MaestroError> {
        self.tx.clear();
        Command::GoHome.encode_into(self.encoding, &mut self.tx)?;
        self.send(0).map(|_| ())
    }

    /// Counters.
    pub fn stats(&self) -> MaestroStats {
        self.stats
    }
}

#[cfg(test)]
mod tests;
