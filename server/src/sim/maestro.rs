//! Pololu Mini Maestro 24 command-port emulator (docs/hardware.md, Emulators).
//!
//! Per channel: mode (servo output or input), min/max/home, speed and acceleration limits,
//! target and ramped position. Servo outputs ramp at `speed` (0.25 µs)/(10 ms) with
//! `acceleration` (0.25 µs)/(10 ms)/(80 ms) (the latter unit is unconfirmed); targets are
//! clamped to min/max (factory 992–2000 µs), 0 switches pulses off. Input channels 0–11 read the
//! [`AnalogSource`]; inputs 12–23 read 0 or 1023. Bad bytes set error bit 4, a bad CRC bit 3;
//! Get Errors returns and clears the register. Replies are sent after a fixed USB latency.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::devices::maestro::N_ANALOG_CHANNELS;
use crate::devices::maestro::packet::{Command, CommandParser, DEFAULT_DEVICE_NUMBER, Parsed};
use crate::devices::servo::bus::{BusError, SerialLink, check_capacity};

use super::clock::SimClock;
use super::world::AnalogSource;

/// How a channel is configured (set with Maestro Control Center on real boards).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelMode {
    /// Servo pulse output.
    Servo,
    /// Input (analog on 0–11, digital on 12–23).
    Input,
}

/// One channel's settings and state.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatedChannel {
    /// Mode.
    pub mode: ChannelMode,
    /// Minimum target, quarter-µs.
    pub min: u16,
    /// Maximum target, quarter-µs.
    pub max: u16,
    /// Home target (0 = off), quarter-µs.
    pub home: u16,
    speed: u16,
    acceleration: u16,
    target: u16,
    position: f64,
    velocity: f64,
}

impl EmulatedChannel {
    fn new(mode: ChannelMode) -> Self {
        Self {
            mode,
            min: 3968,
            max: 8000,
            home: 0,
            speed: 0,
            acceleration: 0,
            target: 0,
            position: 0.0,
            velocity: 0.0,
        }
    }

    /// Current target, quarter-µs.
    pub fn target(&self) -> u16 {
        self.target
    }

    /// Current (ramped) output, quarter-µs.
    pub fn position(&self) -> f64 {
        self.position
    }

    fn set_target(&mut self, target: u16) {
        if self.mode != ChannelMode::Servo {
            return;
        }
        self.target = if target == 0 {
            0
        } else {
            target.clamp(self.min, self.max)
        };
        if self.target == 0 {
            self.position = 0.0;
            self.velocity = 0.0;
        } else if self.position == 0.0 || self.speed == 0 && self.acceleration == 0 {
            // From "off", or without limits, the output jumps to the target.
            self.position = f64::from(self.target);
            self.velocity = 0.0;
        }
    }

    fn moving(&self) -> bool {
        self.mode == ChannelMode::Servo
            && self.target != 0
            && (self.position - f64::from(self.target)).abs() > 0.5
    }

    fn advance(&mut self, dt: f64) {
        if !self.moving() {
            return;
        }
        let target = f64::from(self.target);
        let error = target - self.position;
        let v_max = if self.speed == 0 {
            f64::INFINITY
        } else {
            f64::from(self.speed) * 100.0
        };
        let mut velocity = if self.acceleration == 0 {
            v_max.copysign(error)
        } else {
            let a = f64::from(self.acceleration) * 1250.0;
            // Brake so as to stop at the target.
            let v_stop = (2.0 * a * error.abs()).sqrt();
            let v_wanted = v_max.min(v_stop).copysign(error);
            self.velocity + (v_wanted - self.velocity).clamp(-a * dt, a * dt)
        };
        if !velocity.is_finite() {
            velocity = error / dt.max(1e-9);
        }
        let step = velocity * dt;
        if step.abs() >= error.abs() {
            self.position = target;
            self.velocity = 0.0;
        } else {
            self.position += step;
            self.velocity = velocity;
        }
    }
}

/// The emulated board.
pub struct MaestroEmulator {
    channels: Vec<EmulatedChannel>,
    parser: CommandParser,
    errors: u16,
    inputs: Arc<dyn AnalogSource>,
    time: Duration,
    latency: Duration,
    parsed: Vec<Parsed>,
}

impl std::fmt::Debug for MaestroEmulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MaestroEmulator")
            .field("errors", &self.errors)
            .field("time", &self.time)
            .finish()
    }
}

impl MaestroEmulator {
    /// A board whose `servo_channels` are outputs and all others inputs, reading `inputs`.
    pub fn new(servo_channels: &[u8], inputs: Arc<dyn AnalogSource>) -> Self {
        let channels = (0..24u8)
            .map(|channel| {
                EmulatedChannel::new(if servo_channels.contains(&channel) {
                    ChannelMode::Servo
                } else {
                    ChannelMode::Input
                })
            })
            .collect();
        Self {
            channels,
            parser: CommandParser::new(DEFAULT_DEVICE_NUMBER, false),
            errors: 0,
            inputs,
            time: Duration::ZERO,
            latency: Duration::from_micros(500),
            parsed: Vec::new(),
        }
    }

    /// Enables or disables CRC checking (the board's "CRC enabled" setting).
    pub fn set_crc(&mut self, crc: bool) {
        self.parser = CommandParser::new(DEFAULT_DEVICE_NUMBER, crc);
    }

    /// Reply latency of the USB command port.
    pub fn latency(&self) -> Duration {
        self.latency
    }

    /// A channel (0..=23).
    pub fn channel(&self, channel: u8) -> Option<&EmulatedChannel> {
        self.channels.get(usize::from(channel))
    }

    /// A channel's settings, mutable.
    pub fn channel_mut(&mut self, channel: u8) -> Option<&mut EmulatedChannel> {
        self.channels.get_mut(usize::from(channel))
    }

    /// The error register (not cleared).
    pub fn errors(&self) -> u16 {
        self.errors
    }

    /// Ramps outputs up to `now`.
    pub fn advance_to(&mut self, now: Duration) {
        if now <= self.time {
            return;
        }
        let mut remaining = (now - self.time).as_secs_f64().min(60.0);
        while remaining > 0.0 {
            let step = remaining.min(0.001);
            for channel in &mut self.channels {
                channel.advance(step);
            }
            remaining -= step;
        }
        self.time = now;
    }

    /// Feeds bytes received at `now`, appending reply bytes to `out`.
    pub fn receive(&mut self, bytes: &[u8], now: Duration, out: &mut Vec<u8>) {
        self.advance_to(now);
        self.parsed.clear();
        for &byte in bytes {
            self.parser.push(byte, &mut self.parsed);
        }
        let parsed = std::mem::take(&mut self.parsed);
        for item in &parsed {
            match item {
                Parsed::Error(bit) => self.errors |= bit,
                Parsed::Command(command) => self.execute(command, out),
            }
        }
        self.parsed = parsed;
    }

    fn execute(&mut self, command: &Command, out: &mut Vec<u8>) {
        match *command {
            Command::SetTarget { channel, target } => {
                if let Some(channel) = self.channels.get_mut(usize::from(channel)) {
                    channel.set_target(target);
                }
            }
            Command::SetMultipleTargets {
                first_channel,
                ref targets,
            } => {
                for (offset, &target) in targets.iter().enumerate() {
                    if let Some(channel) =
                        self.channels.get_mut(usize::from(first_channel) + offset)
                    {
                        channel.set_target(target);
                    }
                }
            }
            Command::SetSpeed { channel, speed } => {
                if let Some(channel) = self.channels.get_mut(usize::from(channel)) {
                    channel.speed = speed;
                }
            }
            Command::SetAcceleration {
                channel,
                acceleration,
            } => {
                if let Some(channel) = self.channels.get_mut(usize::from(channel)) {
                    channel.acceleration = acceleration.min(255);
                }
            }
            Command::GetPosition { channel } => {
                let value = self.position_of(channel);
                out.extend_from_slice(&value.to_le_bytes());
            }
            Command::GetMovingState => {
                out.push(u8::from(self.channels.iter().any(EmulatedChannel::moving)))
            }
            Command::GetErrors => {
                out.extend_from_slice(&self.errors.to_le_bytes());
                self.errors = 0;
            }
            Command::GoHome => {
                for channel in &mut self.channels {
                    let home = channel.home;
                    channel.set_target(home);
                }
            }
            Command::StopScript => {}
            Command::MiniSsc { channel, value } => {
                let target = 6000.0 + (f64::from(value) - 127.0) * 1905.0 / 127.0;
                if let Some(channel) = self.channels.get_mut(usize::from(channel)) {
                    channel.set_target(target.round() as u16);
                }
            }
        }
    }

    fn position_of(&self, channel: u8) -> u16 {
        let Some(state) = self.channels.get(usize::from(channel)) else {
            return 0;
        };
        match state.mode {
            ChannelMode::Servo => state.position.round() as u16,
            ChannelMode::Input if channel < N_ANALOG_CHANNELS => {
                self.inputs.sample(channel).min(1023)
            }
            ChannelMode::Input => {
                if self.inputs.sample(channel) >= 512 {
                    1023
                } else {
                    0
                }
            }
        }
    }
}

/// Shared handle to a Maestro emulator.
pub type SharedMaestro = Arc<Mutex<MaestroEmulator>>;

/// In-process link to a Maestro emulator (USB CDC: no baud pacing, fixed latency).
pub struct MaestroLink {
    board: SharedMaestro,
    clock: Arc<dyn SimClock>,
    reply: Vec<u8>,
}

impl std::fmt::Debug for MaestroLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MaestroLink").finish()
    }
}

impl MaestroLink {
    /// A link to `board` timed by `clock`.
    pub fn new(board: SharedMaestro, clock: Arc<dyn SimClock>) -> Self {
        Self {
            board,
            clock,
            reply: Vec::new(),
        }
    }
}

impl SerialLink for MaestroLink {
    fn transact(
        &mut self,
        tx: &[u8],
        rx: &mut [u8],
        expected_len: usize,
        timeout: Duration,
    ) -> Result<usize, BusError> {
        check_capacity(tx, rx, expected_len)?;
        let now = self.clock.now();
        self.reply.clear();
        let latency = {
            let mut board = self.board.lock().map_err(|_| BusError::Closed)?;
            board.receive(tx, now, &mut self.reply);
            board.latency()
        };
        if expected_len == 0 {
            return Ok(0);
        }
        let n_read = self.reply.len().min(expected_len);
        rx[..n_read].copy_from_slice(&self.reply[..n_read]);
        let finish = if n_read == expected_len && latency <= timeout {
            now + latency
        } else {
            now + timeout
        };
        self.clock.sleep_until(finish);
        Ok(if latency <= timeout { n_read } else { 0 })
    }

    fn baud(&self) -> u32 {
        // The command port is USB CDC; the nominal rate only sizes timeouts.
        115_200
    }
}

#[cfg(test)]
mod tests;
