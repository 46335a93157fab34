//! Byte-exact Feetech bus emulator (docs/hardware.md, Emulators): one 256-byte register image per servo,
//! initialised from its series' factory map, simulated motion, load, voltage and temperature,
//! the bus's wire time plus each servo's return delay, and fault injection.
//!
//! Motion model, per servo, integrated in sub-steps of at most 1 ms:
//! - the goal is clamped to the angle limits (no clamp when both are 0: multi-turn);
//! - the velocity command is a first-order response `(goal − position) / τ` (τ = 20 ms),
//!   clamped to the goal speed (0 = the model's maximum) and to the speed from which the
//!   acceleration limit can still stop at the goal (`√(2·a·|error|)`), and the velocity changes
//!   by at most `a = 100 · ACC` steps/s² (ACC 0 = the model's maximum): a trapezoidal move
//!   that ends in a first-order approach, without overshoot;
//! - load (0.1 % units, sign bit 10 on the wire) is the position error through a saturating
//!   P gain plus any external load; temperature relaxes towards `ambient + k·|load|`;
//!   voltage sags slightly with load;
//! - status bits come from the physics (overheat above the max-temperature register, voltage
//!   outside the limit registers) plus injected bits, and protection bits listed in the
//!   unloading-condition register (19) switch torque off, as real servos do.
//!
//! Timing: a request ends when its last byte is on the wire; each addressed servo answers after
//! its return delay (register 7 × 2 µs), sync-read replies back to back in ID-list order.
//! A servo whose baud register does not match the line speed hears nothing (the pty server
//! follows the speed the client set, [`FeetechBusEmulator::set_line_baud`]).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::devices::servo::bus::{BusError, SerialLink, byte_time, check_capacity, wire_time};
use crate::devices::servo::packet::{
    BROADCAST_ID, Direction, ErrorFlags, Frame, Instruction, Receiver, encode_status_into,
    sync_write_entries,
};
use crate::devices::servo::reg::{self, RegisterMap};
use crate::devices::servo::{Series, ServoId};

use super::clock::SimClock;

/// Physical parameters of one emulated servo.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoModel {
    /// Maximum speed, steps/s (used when the goal speed is 0).
    pub max_speed: f64,
    /// Maximum acceleration, steps/s² (used when ACC is 0).
    pub max_acceleration: f64,
    /// First-order position time constant, seconds.
    pub time_constant_s: f64,
    /// Position error (steps) that produces full load (1000).
    pub full_load_error: f64,
    /// Supply voltage at no load, volts.
    pub supply_v: f64,
    /// Voltage drop at full load, volts.
    pub sag_v: f64,
    /// Ambient temperature, °C.
    pub ambient_c: f64,
    /// Steady-state temperature rise at full load, °C.
    pub heating_c: f64,
    /// Thermal time constant, seconds.
    pub thermal_tau_s: f64,
}

impl ServoModel {
    /// Defaults for a series: 12 V RS-485 servos for SM*, 6 V TTL for SCS/STS.
    pub fn for_series(series: Series) -> Self {
        let (max_speed, supply_v) = match series {
            Series::Scs => (1000.0, 6.0),
            Series::Sts => (3000.0, 6.0),
            Series::Smcl => (3000.0, 12.0),
        };
        Self {
            max_speed,
            max_acceleration: 25_000.0,
            time_constant_s: 0.02,
            full_load_error: 200.0,
            supply_v,
            sag_v: 0.3,
            ambient_c: 25.0,
            heating_c: 30.0,
            thermal_tau_s: 120.0,
        }
    }
}

/// One emulated servo: register image plus physical state.
#[derive(Debug, Clone)]
pub struct VirtualServo {
    series: Series,
    regs: [u8; 256],
    model: ServoModel,
    position: f64,
    velocity: f64,
    load: f64,
    temperature: f64,
    voltage: f64,
    /// Load added by the environment, 0.1 % units (e.g. a finger pressing on an object).
    pub external_load: f64,
    /// Error bits reported in addition to the physical ones.
    pub forced_error: ErrorFlags,
    /// A dead servo never answers and ignores every write.
    pub dead: bool,
    pending_reg_write: Option<(u8, Vec<u8>)>,
}

impl VirtualServo {
    /// A servo with factory registers for `series`, ID `id`, resting at mid-range.
    pub fn new(id: ServoId, series: Series) -> Self {
        let map = series.map();
        let mut servo = Self {
            series,
            regs: factory_image(map),
            model: ServoModel::for_series(series),
            position: f64::from(map.position_max / 2 + 1),
            velocity: 0.0,
            load: 0.0,
            temperature: 25.0,
            voltage: 0.0,
            external_load: 0.0,
            forced_error: ErrorFlags::NONE,
            dead: false,
            pending_reg_write: None,
        };
        servo.voltage = servo.model.supply_v;
        servo.regs[usize::from(reg::ID)] = id.get();
        let goal = servo.map().position_bytes(servo.position as i32);
        servo.write_word_raw(reg::GOAL_POSITION, goal);
        servo.refresh_registers();
        servo
    }

    fn map(&self) -> &'static RegisterMap {
        self.series.map()
    }

    /// The series this servo emulates.
    pub fn series(&self) -> Series {
        self.series
    }

    /// Current ID register.
    pub fn id(&self) -> u8 {
        self.regs[usize::from(reg::ID)]
    }

    /// The register image.
    pub fn registers(&self) -> &[u8; 256] {
        &self.regs
    }

    /// Physical model parameters (mutable for tests and the demo).
    pub fn model_mut(&mut self) -> &mut ServoModel {
        &mut self.model
    }

    /// Present position in steps (unrounded).
    pub fn position(&self) -> f64 {
        self.position
    }

    /// Teleports the horn (e.g. to set up a calibration pose).
    pub fn set_position(&mut self, ticks: f64) {
        self.position = ticks;
        self.velocity = 0.0;
        self.refresh_registers();
    }

    /// Sets the temperature (e.g. to inject an overheat).
    pub fn set_temperature(&mut self, celsius: f64) {
        self.temperature = celsius;
        self.refresh_registers();
    }

    /// Sets the supply voltage at no load.
    pub fn set_supply_voltage(&mut self, volts: f64) {
        self.model.supply_v = volts;
        self.voltage = volts;
        self.refresh_registers();
    }

    /// Sets the angle-limit registers (0, 0 selects multi-turn on STS/SMCL).
    pub fn set_angle_limits(&mut self, min: u16, max: u16) {
        let map = self.map();
        self.write_word_raw(reg::MIN_ANGLE_LIMIT, map.word_bytes(min));
        self.write_word_raw(reg::MAX_ANGLE_LIMIT, map.word_bytes(max));
    }

    /// Sets the return-delay register (units of 2 µs).
    pub fn set_return_delay(&mut self, units: u8) {
        self.regs[usize::from(reg::RETURN_DELAY_TIME)] = units;
    }

    /// Whether torque is enabled.
    pub fn torque_enabled(&self) -> bool {
        self.regs[usize::from(reg::TORQUE_ENABLE)] != 0
    }

    /// The goal position register, decoded.
    pub fn goal_position(&self) -> i32 {
        self.map().position_from(self.word_raw(reg::GOAL_POSITION))
    }

    /// Sets the baud-rate register to `baud`'s code (the servo then listens only at that line
    /// speed); false when Feetech defines no code for `baud`.
    pub fn set_baud_register(&mut self, baud: u32) -> bool {
        match reg::code_from_baud(baud) {
            Some(code) => {
                self.regs[usize::from(reg::BAUD_RATE)] = code;
                true
            }
            None => false,
        }
    }

    /// Sets the raw model-number bytes (e.g. an SM40BL on the STS map).
    pub fn set_model_bytes(&mut self, bytes: [u8; 2]) {
        self.write_word_raw(reg::MODEL_NUMBER, bytes);
    }

    fn return_delay(&self) -> Duration {
        Duration::from_micros(2 * u64::from(self.regs[usize::from(reg::RETURN_DELAY_TIME)]))
    }

    fn baud(&self) -> Option<u32> {
        reg::baud_from_code(self.regs[usize::from(reg::BAUD_RATE)])
    }

    fn word_raw(&self, addr: u8) -> [u8; 2] {
        let addr = usize::from(addr);
        [self.regs[addr], self.regs[addr + 1]]
    }

    fn write_word_raw(&mut self, addr: u8, bytes: [u8; 2]) {
        let addr = usize::from(addr);
        self.regs[addr..addr + 2].copy_from_slice(&bytes);
    }

    fn word(&self, addr: u8) -> u16 {
        self.map().word_from(self.word_raw(addr))
    }

    fn multi_turn(&self) -> bool {
        self.series != Series::Scs
            && self.word(reg::MIN_ANGLE_LIMIT) == 0
            && self.word(reg::MAX_ANGLE_LIMIT) == 0
    }

    fn clamped_goal(&self) -> f64 {
        let goal = self.goal_position();
        if self.multi_turn() {
            return f64::from(goal);
        }
        let min = i32::from(self.word(reg::MIN_ANGLE_LIMIT));
        let max = i32::from(self.word(reg::MAX_ANGLE_LIMIT)).max(min);
        f64::from(goal.clamp(min, max))
    }

    /// Physical status bits (before injected ones).
    fn physical_error(&self) -> ErrorFlags {
        let mut flags = ErrorFlags::NONE;
        if self.temperature > f64::from(self.regs[usize::from(reg::MAX_TEMPERATURE)]) {
            flags = flags.union(ErrorFlags::OVERHEAT);
        }
        let voltage_dv = self.voltage * 10.0;
        let max_dv = f64::from(self.regs[usize::from(reg::MAX_INPUT_VOLTAGE)]);
        let min_dv = f64::from(self.regs[usize::from(reg::MIN_INPUT_VOLTAGE)]);
        if voltage_dv > max_dv || voltage_dv < min_dv {
            flags = flags.union(ErrorFlags::VOLTAGE);
        }
        if self.load.abs() >= 1000.0 {
            flags = flags.union(ErrorFlags::OVERLOAD);
        }
        flags
    }

    /// The ERROR byte this servo reports now (bit 7 never set).
    pub fn error(&self) -> ErrorFlags {
        ErrorFlags::from_bits(self.physical_error().union(self.forced_error).bits() & 0x7F)
    }

    /// Integrates the physics over `dt`.
    pub fn advance(&mut self, dt: Duration) {
        let mut remaining = dt.as_secs_f64();
        // Long idle gaps: the servo has long settled; bound the work.
        if remaining > 10.0 {
            self.settle();
            remaining = 0.01;
        }
        let max_step = 0.001;
        while remaining > 0.0 {
            let step = remaining.min(max_step);
            self.integrate(step);
            remaining -= step;
        }
        self.refresh_registers();
    }

    fn settle(&mut self) {
        if self.torque_enabled() {
            self.position = self.clamped_goal();
        }
        self.velocity = 0.0;
    }

    /// Acceleration limit, steps/s²: 100 · ACC, or the model's maximum when ACC is 0 (SCS has
    /// no acceleration register).
    fn acceleration_limit(&self) -> f64 {
        let acc_reg = if self.series == Series::Scs {
            0.0
        } else {
            f64::from(self.regs[usize::from(reg::ACCELERATION)]) * 100.0
        };
        if acc_reg > 0.0 {
            acc_reg.min(self.model.max_acceleration)
        } else {
            self.model.max_acceleration
        }
    }

    fn integrate(&mut self, dt: f64) {
        let model = &self.model;
        let (target_velocity, drive) = if self.torque_enabled() {
            let error = self.clamped_goal() - self.position;
            let goal_speed =
                f64::from(reg::from_sign_magnitude(self.word(reg::GOAL_SPEED), 15)).abs();
            let v_max = if goal_speed > 0.0 {
                goal_speed.min(model.max_speed)
            } else {
                model.max_speed
            };
            // Never faster than what the acceleration limit can stop within the remaining error.
            let v_stop = (2.0 * self.acceleration_limit() * error.abs()).sqrt();
            let v = (error / model.time_constant_s)
                .clamp(-v_max, v_max)
                .clamp(-v_stop, v_stop);
            // The position loop's output saturates at 40 % while moving; only an external load
            // can push the servo into overload.
            let holding = (1000.0 * error / model.full_load_error).clamp(-400.0, 400.0);
            let drive = holding + 300.0 * self.velocity / model.max_speed;
            (v, drive)
        } else {
            (0.0, 0.0)
        };
        let a_max = self.acceleration_limit();
        let dv = (target_velocity - self.velocity).clamp(-a_max * dt, a_max * dt);
        self.velocity += dv;
        self.position += self.velocity * dt;
        self.load = (drive + self.external_load).clamp(-1000.0, 1000.0);
        let fraction = self.load.abs() / 1000.0;
        let target_temperature = model.ambient_c + model.heating_c * fraction;
        self.temperature +=
            (target_temperature - self.temperature) * (dt / model.thermal_tau_s).min(1.0);
        self.voltage = model.supply_v - model.sag_v * fraction;
        // Protection: bits listed in the unloading-condition register switch torque off.
        let unload_mask = self.regs[19];
        if self.physical_error().bits() & unload_mask != 0 {
            self.regs[usize::from(reg::TORQUE_ENABLE)] = 0;
        }
    }

    fn refresh_registers(&mut self) {
        let map = self.map();
        let position = self.position.round() as i32;
        let position = if map.position_sign_bit.is_some() {
            position
        } else {
            position.clamp(0, i32::from(map.position_max))
        };
        self.write_word_raw(reg::PRESENT_POSITION, map.position_bytes(position));
        let speed = self.velocity.round() as i32;
        self.write_word_raw(
            reg::PRESENT_SPEED,
            map.signed_bytes(speed, reg::WORD_SIGN_BIT),
        );
        let load = self.load.round() as i32;
        self.write_word_raw(
            reg::PRESENT_LOAD,
            map.signed_bytes(load, reg::LOAD_SIGN_BIT),
        );
        self.regs[usize::from(reg::PRESENT_VOLTAGE)] =
            (self.voltage * 10.0).round().clamp(0.0, 255.0) as u8;
        self.regs[usize::from(reg::PRESENT_TEMPERATURE)] =
            self.temperature.round().clamp(0.0, 255.0) as u8;
        self.regs[usize::from(reg::REGISTERED_INSTRUCTION)] =
            u8::from(self.pending_reg_write.is_some());
        self.regs[usize::from(reg::SERVO_STATUS)] = self.error().bits();
        let moving = self.velocity.abs() > 1.0;
        self.regs[usize::from(reg::MOVING)] = u8::from(moving);
        let current = (self.load * 0.5).round() as i32;
        self.write_word_raw(
            reg::PRESENT_CURRENT,
            map.signed_bytes(current, reg::WORD_SIGN_BIT),
        );
    }

    /// Applies a WRITE (or ACTION of a REG_WRITE) with its side effects.
    fn write(&mut self, addr: u8, data: &[u8]) {
        let start = usize::from(addr);
        let end = (start + data.len()).min(reg::PRESENT_POSITION as usize);
        // Present-value registers are read-only; writes there are ignored.
        for (offset, &byte) in data.iter().enumerate().take(end.saturating_sub(start)) {
            self.regs[start + offset] = byte;
        }
        let touches = |reg_addr: u8| {
            start <= usize::from(reg_addr) && usize::from(reg_addr) < start + data.len()
        };
        if touches(reg::TORQUE_ENABLE) && self.regs[usize::from(reg::TORQUE_ENABLE)] == 128 {
            // STS "middle calibration": the present position becomes 2048.
            if let Some(offset_addr) = self.map().position_offset {
                let shift = self.position.round() as i32 - 2048;
                let offset_addr = usize::from(offset_addr);
                let current = reg::from_sign_magnitude(
                    self.map()
                        .word_from([self.regs[offset_addr], self.regs[offset_addr + 1]]),
                    11,
                );
                let bytes = self.map().signed_bytes(current + shift, 11);
                self.regs[offset_addr..offset_addr + 2].copy_from_slice(&bytes);
                self.position = 2048.0;
                let goal = self.map().position_bytes(2048);
                self.write_word_raw(reg::GOAL_POSITION, goal);
            }
            self.regs[usize::from(reg::TORQUE_ENABLE)] = 1;
        }
        self.refresh_registers();
    }

    fn factory_reset(&mut self) {
        self.regs = factory_image(self.map());
        self.regs[usize::from(reg::ID)] = 1;
        let goal = self.map().position_bytes(self.position.round() as i32);
        self.write_word_raw(reg::GOAL_POSITION, goal);
        self.pending_reg_write = None;
        self.refresh_registers();
    }
}

fn factory_image(map: &RegisterMap) -> [u8; 256] {
    let mut regs = [0u8; 256];
    regs[usize::from(reg::FIRMWARE_MAJOR)] = 3;
    regs[usize::from(reg::FIRMWARE_MINOR)] = 10;
    regs[2] = u8::from(map.word_order == reg::WordOrder::Big);
    regs[3..5].copy_from_slice(&map.default_model);
    regs[usize::from(reg::ID)] = 1;
    regs[usize::from(reg::BAUD_RATE)] = 0;
    regs[usize::from(reg::RETURN_DELAY_TIME)] = 0;
    regs[usize::from(reg::RESPONSE_STATUS_LEVEL)] = 1;
    regs[9..11].copy_from_slice(&map.word_bytes(0));
    regs[11..13].copy_from_slice(&map.word_bytes(map.position_max));
    regs[usize::from(reg::MAX_TEMPERATURE)] = map.default_max_temperature;
    let (max_dv, min_dv) = match map.series {
        Series::Smcl => (160, 90),
        Series::Scs | Series::Sts => (140, 40),
    };
    regs[usize::from(reg::MAX_INPUT_VOLTAGE)] = max_dv;
    regs[usize::from(reg::MIN_INPUT_VOLTAGE)] = min_dv;
    regs[16..18].copy_from_slice(&map.word_bytes(1000));
    regs[19] = 0x25;
    regs[20] = 0x25;
    regs[21] = 32;
    regs[usize::from(map.lock)] = 1;
    regs
}

/// Probabilities and sizes of injected faults, applied per status packet.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// Probability that a reply is not sent.
    pub drop_reply: f64,
    /// Probability that one byte of a reply is flipped (checksum failure).
    pub corrupt_reply: f64,
    /// Probability, per reply byte, that one of its bits is flipped (line noise).
    pub corrupt_byte: f64,
    /// Probability that a reply is delayed by [`Faults::delay`].
    pub delay_reply: f64,
    /// Extra delay for delayed replies.
    pub delay: Duration,
}

/// Counters of what the emulator did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// Valid instruction packets received.
    pub requests: u64,
    /// Status packets sent.
    pub replies: u64,
    /// Replies dropped by fault injection.
    pub dropped: u64,
    /// Replies corrupted by fault injection.
    pub corrupted: u64,
    /// Reply bytes corrupted by per-byte fault injection.
    pub corrupted_bytes: u64,
    /// Replies delayed by fault injection.
    pub delayed: u64,
    /// Frames with bad checksum or length that were ignored.
    pub bad_frames: u64,
}

/// A status packet scheduled on the wire: its first byte starts at `start`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    /// Simulated time the first byte starts.
    pub start: Duration,
    /// Packet bytes.
    pub bytes: Vec<u8>,
}

impl Reply {
    /// When the last byte has been received, at `baud`.
    pub fn end(&self, baud: u32) -> Duration {
        self.start + wire_time(self.bytes.len(), baud)
    }
}

/// A bus of emulated servos.
#[derive(Debug)]
pub struct FeetechBusEmulator {
    servos: Vec<VirtualServo>,
    receiver: Receiver,
    baud: u32,
    faults: Faults,
    /// Seeded, so fault-injection runs repeat.
    rng: fastrand::Rng,
    time: Duration,
    stats: EmulatorStats,
}

impl FeetechBusEmulator {
    /// An empty bus at `baud`, with a fixed fault-injection seed.
    pub fn new(baud: u32) -> Self {
        Self {
            servos: Vec::new(),
            receiver: Receiver::new(Direction::FromHost),
            baud,
            faults: Faults::default(),
            rng: fastrand::Rng::with_seed(0x5EED_F00D),
            time: Duration::ZERO,
            stats: EmulatorStats::default(),
        }
    }

    /// A bus with servos `ids` of one series, baud register set to match `baud`.
    pub fn with_servos(baud: u32, series: Series, ids: impl IntoIterator<Item = ServoId>) -> Self {
        let mut bus = Self::new(baud);
        for id in ids {
            bus.add_servo(id, series);
        }
        bus
    }

    /// Adds a servo (its baud register is set to the bus baud when Feetech defines a code).
    pub fn add_servo(&mut self, id: ServoId, series: Series) -> &mut VirtualServo {
        let mut servo = VirtualServo::new(id, series);
        if let Some(code) = reg::code_from_baud(self.baud) {
            servo.regs[usize::from(reg::BAUD_RATE)] = code;
        }
        self.servos.push(servo);
        let last = self.servos.len() - 1;
        &mut self.servos[last]
    }

    /// Reseeds fault injection.
    pub fn set_seed(&mut self, seed: u64) {
        self.rng = fastrand::Rng::with_seed(seed);
    }

    /// Replaces the fault configuration.
    pub fn set_faults(&mut self, faults: Faults) {
        self.faults = faults;
    }

    /// The servo currently answering to `id`, if any.
    pub fn servo_mut(&mut self, id: u8) -> Option<&mut VirtualServo> {
        self.servos.iter_mut().find(|servo| servo.id() == id)
    }

    /// The servo currently answering to `id`, if any.
    pub fn servo(&self, id: u8) -> Option<&VirtualServo> {
        self.servos.iter().find(|servo| servo.id() == id)
    }

    /// All servos.
    pub fn servos(&self) -> &[VirtualServo] {
        &self.servos
    }

    /// The bus baud rate.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Changes the line speed the host talks at (the speed a client set on the pseudo-terminal):
    /// only servos whose baud register matches it hear anything. The servos' registers stay.
    pub fn set_line_baud(&mut self, baud: u32) {
        self.baud = baud;
    }

    /// Counters.
    pub fn stats(&self) -> EmulatorStats {
        self.stats
    }

    /// Simulated time the physics has been integrated to.
    pub fn time(&self) -> Duration {
        self.time
    }

    /// Integrates every servo up to `now` (no-op if `now` is in the past).
    pub fn advance_to(&mut self, now: Duration) {
        if now <= self.time {
            return;
        }
        let dt = now - self.time;
        for servo in &mut self.servos {
            servo.advance(dt);
        }
        self.time = now;
    }

    /// Feeds bytes whose last byte finished arriving at `request_end`, appending the replies
    /// they cause to `out`.
    pub fn receive(&mut self, bytes: &[u8], request_end: Duration, out: &mut Vec<Reply>) {
        self.receiver.push(bytes);
        self.drain(request_end, out, false);
    }

    /// Treats buffered input as complete (the line went idle): a truncated frame is skipped.
    pub fn line_idle(&mut self, now: Duration, out: &mut Vec<Reply>) {
        self.drain(now, out, true);
    }

    fn drain(&mut self, request_end: Duration, out: &mut Vec<Reply>, end_of_input: bool) {
        loop {
            let next = if end_of_input {
                self.receiver.next_frame_final()
            } else {
                self.receiver.next_frame()
            };
            match next {
                None => return,
                Some(Err(_)) => self.stats.bad_frames += 1,
                Some(Ok(frame)) => {
                    let start = out
                        .last()
                        .map_or(request_end, |reply| reply.end(self.baud).max(request_end));
                    self.advance_to(request_end);
                    self.execute(&frame, start, out);
                }
            }
        }
    }

    fn listening(&self, index: usize) -> bool {
        let servo = &self.servos[index];
        !servo.dead && servo.baud() == Some(self.baud)
    }

    fn execute(&mut self, frame: &Frame, wire_free: Duration, out: &mut Vec<Reply>) {
        let Ok(instruction) = Instruction::parse(frame) else {
            self.stats.bad_frames += 1;
            return;
        };
        self.stats.requests += 1;
        let mut cursor = wire_free;
        match instruction {
            Instruction::SyncRead { addr, len, ids } => {
                for &id in ids {
                    let Some(index) = self.servos.iter().position(|servo| servo.id() == id) else {
                        continue;
                    };
                    if !self.listening(index) || !self.servos[index].series.supports_sync_read() {
                        continue;
                    }
                    let data = read_range(&self.servos[index], addr, len);
                    self.schedule(index, &data, &mut cursor, out);
                }
            }
            Instruction::SyncWrite { addr, len, entries } => {
                for (id, data) in sync_write_entries(len, entries) {
                    for index in 0..self.servos.len() {
                        if self.servos[index].id() == id && self.listening(index) {
                            self.servos[index].write(addr, data);
                        }
                    }
                }
            }
            unicast => {
                let target = unicast.id();
                // Collect first: an ID change takes effect during the loop.
                let indices: Vec<usize> = (0..self.servos.len())
                    .filter(|&index| {
                        self.listening(index)
                            && (target == BROADCAST_ID || self.servos[index].id() == target)
                    })
                    .collect();
                let mut replies: Vec<(usize, Vec<u8>)> = Vec::new();
                for index in indices {
                    if let Some(data) = self.apply(index, &unicast) {
                        let servo = &self.servos[index];
                        let level = servo.regs[usize::from(reg::RESPONSE_STATUS_LEVEL)];
                        let is_query =
                            matches!(unicast, Instruction::Ping { .. } | Instruction::Read { .. });
                        let broadcast_silent =
                            target == BROADCAST_ID && !matches!(unicast, Instruction::Ping { .. });
                        if !broadcast_silent && (is_query || level >= 1) {
                            replies.push((index, data));
                        }
                    }
                }
                if replies.len() > 1 && target != BROADCAST_ID {
                    // Duplicate IDs: the replies collide on the wire and garble each other.
                    let mut garbled = Vec::new();
                    for (index, data) in &replies {
                        let mut bytes = Vec::new();
                        let servo = &self.servos[*index];
                        let _ = encode_status_into(&mut bytes, servo.id(), servo.error(), data);
                        if garbled.is_empty() {
                            garbled = bytes;
                        } else {
                            for (slot, byte) in garbled.iter_mut().zip(bytes) {
                                *slot &= byte.rotate_left(1);
                            }
                        }
                    }
                    let start = cursor + self.servos[replies[0].0].return_delay();
                    out.push(Reply {
                        start,
                        bytes: garbled,
                    });
                    self.stats.replies += 1;
                } else {
                    for (index, data) in replies {
                        self.schedule(index, &data, &mut cursor, out);
                    }
                }
            }
        }
    }

    /// Executes a unicast/broadcast instruction on one servo; returns reply data if the
    /// instruction produces a status packet.
    fn apply(&mut self, index: usize, instruction: &Instruction<'_>) -> Option<Vec<u8>> {
        let servo = &mut self.servos[index];
        match *instruction {
            Instruction::Ping { .. } => Some(Vec::new()),
            Instruction::Read { addr, len, .. } => Some(read_range(servo, addr, len)),
            Instruction::Write { addr, data, .. } => {
                servo.write(addr, data);
                Some(Vec::new())
            }
            Instruction::RegWrite { addr, data, .. } => {
                servo.pending_reg_write = Some((addr, data.to_vec()));
                servo.refresh_registers();
                Some(Vec::new())
            }
            Instruction::Action { .. } => {
                if let Some((addr, data)) = servo.pending_reg_write.take() {
                    servo.write(addr, &data);
                }
                Some(Vec::new())
            }
            Instruction::Reset { .. } => {
                // Factory baud is 1 Mbps: on a slower bus the servo goes deaf, as a real one would.
                servo.factory_reset();
                Some(Vec::new())
            }
            Instruction::ResetState { .. } | Instruction::OffsetCalibration { .. } => {
                Some(Vec::new())
            }
            Instruction::SyncRead { .. } | Instruction::SyncWrite { .. } => None,
        }
    }

    fn schedule(&mut self, index: usize, data: &[u8], cursor: &mut Duration, out: &mut Vec<Reply>) {
        let servo = &self.servos[index];
        let mut start = *cursor + servo.return_delay();
        let mut bytes = Vec::with_capacity(data.len() + 6);
        if encode_status_into(&mut bytes, servo.id(), servo.error(), data).is_err() {
            return;
        }
        if chance(&mut self.rng, self.faults.drop_reply) {
            self.stats.dropped += 1;
            return;
        }
        if chance(&mut self.rng, self.faults.corrupt_reply) {
            let at = self.rng.usize(2..bytes.len());
            bytes[at] ^= 1 << self.rng.u32(0..8);
            self.stats.corrupted += 1;
        }
        if self.faults.corrupt_byte > 0.0 {
            for byte in &mut bytes {
                if chance(&mut self.rng, self.faults.corrupt_byte) {
                    *byte ^= 1 << self.rng.u32(0..8);
                    self.stats.corrupted_bytes += 1;
                }
            }
        }
        if chance(&mut self.rng, self.faults.delay_reply) {
            start += self.faults.delay;
            self.stats.delayed += 1;
        }
        let reply = Reply { start, bytes };
        *cursor = reply.end(self.baud);
        self.stats.replies += 1;
        out.push(reply);
    }
}

fn read_range(servo: &VirtualServo, addr: u8, len: u8) -> Vec<u8> {
    let start = usize::from(addr);
    let end = (start + usize::from(len)).min(256);
    servo.regs[start..end].to_vec()
}

/// Shared handle to an emulator so tests and the demo can inject faults while a driver runs.
pub type SharedFeetechBus = Arc<Mutex<FeetechBusEmulator>>;

/// In-process link to an emulator: implements [`SerialLink`] and paces wire time on the
/// injected clock, so the control loop sees realistic timing (or, with a manual clock,
/// deterministic simulated timing).
pub struct EmulatedLink {
    bus: SharedFeetechBus,
    clock: Arc<dyn SimClock>,
    baud: u32,
    wire_busy_until: Duration,
    replies: Vec<Reply>,
}

impl std::fmt::Debug for EmulatedLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmulatedLink")
            .field("baud", &self.baud)
            .finish()
    }
}

impl EmulatedLink {
    /// A link to `bus` timed by `clock`.
    pub fn new(bus: SharedFeetechBus, clock: Arc<dyn SimClock>) -> Self {
        let baud = bus.lock().map(|bus| bus.baud()).unwrap_or(1_000_000);
        Self {
            bus,
            clock,
            baud,
            wire_busy_until: Duration::ZERO,
            replies: Vec::new(),
        }
    }
}

impl SerialLink for EmulatedLink {
    fn transact(
        &mut self,
        tx: &[u8],
        rx: &mut [u8],
        expected_len: usize,
        timeout: Duration,
    ) -> Result<usize, BusError> {
        check_capacity(tx, rx, expected_len)?;
        let t_write = self.clock.now();
        let tx_start = t_write.max(self.wire_busy_until);
        let tx_end = tx_start + wire_time(tx.len(), self.baud);
        self.replies.clear();
        {
            let mut bus = self.bus.lock().map_err(|_| BusError::Closed)?;
            bus.receive(tx, tx_end, &mut self.replies);
        }
        self.wire_busy_until = tx_end;
        if expected_len == 0 {
            return Ok(0);
        }
        let deadline = t_write + timeout;
        let per_byte = byte_time(self.baud);
        self.replies.sort_by_key(|reply| reply.start);
        let mut n_read = 0;
        let mut last_arrival = tx_end;
        'replies: for reply in &self.replies {
            let start = reply.start.max(last_arrival);
            for (offset, &byte) in reply.bytes.iter().enumerate() {
                let arrival = start + per_byte * (offset as u32 + 1);
                if arrival > deadline || n_read == expected_len {
                    break 'replies;
                }
                rx[n_read] = byte;
                n_read += 1;
                last_arrival = arrival;
            }
        }
        let finish = if n_read == expected_len {
            last_arrival
        } else {
            deadline
        };
        self.wire_busy_until = self.wire_busy_until.max(
            finish.min(
                self.replies
                    .iter()
                    .map(|reply| reply.end(self.baud))
                    .max()
                    .unwrap_or(tx_end),
            ),
        );
        self.clock.sleep_until(finish);
        Ok(n_read)
    }

    fn baud(&self) -> u32 {
        self.baud
    }
}

/// True with probability `p` (nothing below 0, always at 1 and above).
fn chance(rng: &mut fastrand::Rng, p: f64) -> bool {
    p > 0.0 && rng.f64() < p
}

#[cfg(test)]
mod tests;
