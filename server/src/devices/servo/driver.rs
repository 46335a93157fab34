//! The Feetech bus driver the control loop calls once per step: one SYNC_WRITE of goals, one
//! SYNC_READ of the state block (per-servo READs for SCS, which has no SYNC_READ), per-servo
//! health and bus statistics.
//!
//! Fault policy (docs/hardware.md, Failures and retries): every transaction has a timeout of wire time plus a
//! margin; a sync read is retried (2 times by default) for the servos that did not answer;
//! a servo that misses `dead_after` consecutive cycles is marked offline, dropped from the sync
//! read (so it never stalls the others) and probed with one short READ every `probe_interval`
//! cycles. A non-zero ERROR byte is data, not a communication failure: it is recorded in the
//! servo's health. `stop` switches torque off on every servo even after errors.
//!
//! Steady-state calls (`write_goals`, `read_states`) reuse their buffers and do not allocate.

use std::time::Duration;

use super::bus::{BusError, SerialLink, SerialPortLink, wire_time};
use super::packet::{
    BROADCAST_ID, Direction, ErrorFlags, Instruction, PacketError, Receiver, RxError,
    STATUS_OVERHEAD, SyncWriteBuilder,
};
use super::reg;
use super::{Series, ServoId, ServoTicks};

/// Default baud rate of the servo buses.
pub const DEFAULT_BAUD: u32 = 1_000_000;

/// A servo the driver manages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoSpec {
    /// Bus address.
    pub id: ServoId,
    /// Register-map family.
    pub series: Series,
}

/// Tunables of the driver.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverOptions {
    /// Immediate retries of a failed read (per cycle).
    pub retries: u8,
    /// Added to the computed wire time of each transaction to form its timeout (USB latency,
    /// scheduling).
    pub timeout_margin: Duration,
    /// Return delay assumed per reply when budgeting timeouts.
    pub assumed_return_delay: Duration,
    /// Consecutive failed cycles after which a servo is marked offline.
    pub dead_after: u32,
    /// Cycles between probes of an offline servo.
    pub probe_interval: u32,
    /// Temperature (°C) at or above which a servo is flagged as overheated even before its
    /// firmware sets the overheat bit.
    pub overheat_c: u8,
}

impl Default for DriverOptions {
    fn default() -> Self {
        Self {
            retries: 2,
            timeout_margin: Duration::from_millis(2),
            assumed_return_delay: Duration::from_micros(20),
            dead_after: 3,
            probe_interval: 50,
            overheat_c: 70,
        }
    }
}

/// The last state read from one servo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoState {
    /// Servo.
    pub id: ServoId,
    /// Present position.
    pub position: ServoTicks,
    /// Present speed, steps/s.
    pub speed_ticks_per_s: i32,
    /// Present load, 0.1 % of maximum drive (±1000).
    pub load_permille: i32,
    /// Present supply voltage.
    pub voltage_v: f32,
    /// Present temperature.
    pub temperature_c: u8,
    /// Moving flag.
    pub moving: bool,
    /// ERROR byte of the last reply.
    pub error: ErrorFlags,
    /// Whether this cycle's read succeeded.
    pub fresh: bool,
    /// Cycles since the last successful read (0 when fresh).
    pub age_cycles: u32,
}

impl ServoState {
    fn unknown(id: ServoId) -> Self {
        Self {
            id,
            position: ServoTicks::default(),
            speed_ticks_per_s: 0,
            load_permille: 0,
            voltage_v: 0.0,
            temperature_c: 0,
            moving: false,
            error: ErrorFlags::NONE,
            fresh: false,
            age_cycles: u32::MAX,
        }
    }
}

/// Health counters of one servo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServoHealth {
    /// False once the servo missed `dead_after` consecutive cycles; true again when a probe
    /// succeeds.
    pub online: bool,
    /// Consecutive cycles without a valid reply.
    pub consecutive_failures: u32,
    /// Transactions that timed out for this servo.
    pub timeouts: u64,
    /// Replies from this servo rejected for a bad checksum.
    pub checksum_errors: u64,
    /// Replies with a non-zero ERROR byte.
    pub error_replies: u64,
    /// ERROR byte of the last reply.
    pub last_error: ErrorFlags,
    /// Overheat bit set, or temperature at/above the configured threshold.
    pub overheated: bool,
    /// Last temperature read.
    pub temperature_c: Option<u8>,
    /// Cycle number of the last valid reply.
    pub last_seen_cycle: Option<u64>,
    /// Successful reads.
    pub reads_ok: u64,
}

/// Bus-wide counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BusStats {
    /// `read_states` calls.
    pub cycles: u64,
    /// Transactions on the link.
    pub transactions: u64,
    /// Bytes written.
    pub tx_bytes: u64,
    /// Bytes read.
    pub rx_bytes: u64,
    /// Per-servo timeouts.
    pub timeouts: u64,
    /// Frames rejected for bad checksum.
    pub checksum_errors: u64,
    /// Frames rejected for bad length, unexpected ID or size.
    pub bad_frames: u64,
    /// Retry transactions issued.
    pub retries: u64,
    /// Bytes skipped while resynchronising.
    pub discarded_bytes: u64,
}

/// What `start` found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct StartReport {
    /// Servos that answered and now hold their present position with torque on.
    pub online: Vec<ServoId>,
    /// Servos that did not answer.
    pub offline: Vec<ServoId>,
}

/// Outcome of one `read_states` cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReadSummary {
    /// Servos read successfully this cycle.
    pub n_fresh: usize,
    /// Online servos that failed this cycle.
    pub n_failed: usize,
    /// Servos currently offline.
    pub n_offline: usize,
}

/// Driver errors. Per-servo timeouts in `read_states` are not errors (they degrade health).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError {
    /// The link failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A packet could not be built.
    #[error(transparent)]
    Packet(#[from] PacketError),
    /// The ID is not managed by this driver.
    #[error("servo {0} is not configured on this bus")]
    UnknownServo(ServoId),
    /// The same ID was configured twice.
    #[error("servo {0} is configured twice on this bus")]
    DuplicateServo(ServoId),
    /// No valid reply within the timeout (after retries).
    #[error("servo {id} did not answer")]
    Timeout {
        /// Servo.
        id: ServoId,
    },
}

#[derive(Debug, Clone)]
struct Slot {
    spec: ServoSpec,
    health: ServoHealth,
    state: ServoState,
    /// Goal clamp from the servo's angle-limit registers (None = multi-turn / unknown).
    limits: Option<(i32, i32)>,
    answered_this_cycle: bool,
}

const RX_CAPACITY: usize = 4096;

/// One Feetech bus (one FE-URT-1 port).
pub struct FeetechBus {
    link: Box<dyn SerialLink>,
    slots: Vec<Slot>,
    states: Vec<ServoState>,
    options: DriverOptions,
    stats: BusStats,
    receiver: Receiver,
    tx: Vec<u8>,
    rx: Vec<u8>,
    ids: Vec<u8>,
    cycle: u64,
}

impl std::fmt::Debug for FeetechBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FeetechBus")
            .field("servos", &self.slots.len())
            .field("stats", &self.stats)
            .finish()
    }
}

impl FeetechBus {
    /// Opens the serial port at `path` and manages `servos` on it.
    pub fn open(
        path: &str,
        baud: u32,
        servos: &[ServoSpec],
        options: DriverOptions,
    ) -> Result<Self, DriverError> {
        let link = SerialPortLink::open(path, baud)?;
        Self::with_link(Box::new(link), servos, options)
    }

    /// Manages `servos` over an existing link (an emulator, a pty, a real port).
    pub fn with_link(
        link: Box<dyn SerialLink>,
        servos: &[ServoSpec],
        options: DriverOptions,
    ) -> Result<Self, DriverError> {
        let mut slots: Vec<Slot> = Vec::with_capacity(servos.len());
        for spec in servos {
            if slots.iter().any(|slot| slot.spec.id == spec.id) {
                return Err(DriverError::DuplicateServo(spec.id));
            }
            slots.push(Slot {
                spec: *spec,
                health: ServoHealth {
                    online: true,
                    ..ServoHealth::default()
                },
                state: ServoState::unknown(spec.id),
                limits: None,
                answered_this_cycle: false,
            });
        }
        let states = slots.iter().map(|slot| slot.state).collect();
        Ok(Self {
            link,
            slots,
            states,
            options,
            stats: BusStats::default(),
            receiver: Receiver::new(Direction::FromServos),
            tx: Vec::with_capacity(512),
            rx: vec![0; RX_CAPACITY],
            ids: Vec::with_capacity(256),
            cycle: 0,
        })
    }

    /// Pings every servo, reads its angle limits and present state, sets the goal to the
    /// present position and enables torque, so nothing jumps at start.
    pub fn start(&mut self) -> Result<StartReport, DriverError> {
        let mut report = StartReport::default();
        for index in 0..self.slots.len() {
            let id = self.slots[index].spec.id;
            match self.start_one(index) {
                Ok(()) => report.online.push(id),
                Err(DriverError::Timeout { .. }) => {
                    self.slots[index].health.online = false;
                    report.offline.push(id);
                }
                Err(other) => return Err(other),
            }
        }
        self.publish_states();
        Ok(report)
    }

    fn start_one(&mut self, index: usize) -> Result<(), DriverError> {
        let spec = self.slots[index].spec;
        let map = spec.series.map();
        let mut limits = [0u8; 4];
        self.read_register(spec.id, reg::MIN_ANGLE_LIMIT, &mut limits)?;
        let min = map.word_from([limits[0], limits[1]]);
        let max = map.word_from([limits[2], limits[3]]);
        self.slots[index].limits = if spec.series != Series::Scs && min == 0 && max == 0 {
            None
        } else {
            Some((i32::from(min), i32::from(max.max(min))))
        };
        let mut block = [0u8; reg::STATE_BLOCK_LEN as usize];
        let error = self.read_register(spec.id, reg::STATE_BLOCK_START, &mut block)?;
        self.record_state(index, &block, error);
        let present = self.slots[index].state.position.get();
        self.write_register(spec.id, reg::GOAL_POSITION, &map.position_bytes(present))?;
        self.write_register(spec.id, reg::TORQUE_ENABLE, &[1])?;
        Ok(())
    }

    /// One control step: write goals, then read every servo's state.
    pub fn step(&mut self, goals: &[(ServoId, ServoTicks)]) -> Result<ReadSummary, DriverError> {
        self.write_goals(goals)?;
        self.read_states()
    }

    /// Switches torque off on every servo (broadcast WRITE, then a SYNC_WRITE listing each
    /// servo, twice because neither is acknowledged). Works after any earlier error.
    pub fn stop(&mut self) -> Result<(), DriverError> {
        let mut first_error: Option<DriverError> = None;
        for _ in 0..2 {
            self.tx.clear();
            let broadcast = Instruction::Write {
                id: BROADCAST_ID,
                addr: reg::TORQUE_ENABLE,
                data: &[0],
            };
            if let Err(error) = broadcast.encode_into(&mut self.tx) {
                first_error.get_or_insert(error.into());
            }
            let mut builder = SyncWriteBuilder::new(&mut self.tx, reg::TORQUE_ENABLE, 1);
            for slot in &self.slots {
                if let Err(error) = builder.push(slot.spec.id.get(), &[0]) {
                    first_error.get_or_insert(error.into());
                }
            }
            builder.finish();
            if let Err(error) = self.send_only() {
                first_error.get_or_insert(error);
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    /// Writes goal positions for the listed servos in one SYNC_WRITE (2 bytes at 42). Goals
    /// are clamped to each servo's angle-limit registers read at start.
    pub fn write_goals(&mut self, goals: &[(ServoId, ServoTicks)]) -> Result<(), DriverError> {
        self.write_goal_block(goals.iter().map(|&(id, ticks)| (id, ticks, None)), false)
    }

    /// Like [`Self::write_goals`] with a goal speed (steps/s, 0 = maximum) per servo:
    /// 6 bytes at 42 (position, time = 0, speed).
    pub fn write_goals_with_speed(
        &mut self,
        goals: &[(ServoId, ServoTicks, u16)],
    ) -> Result<(), DriverError> {
        self.write_goal_block(
            goals
                .iter()
                .map(|&(id, ticks, speed)| (id, ticks, Some(speed))),
            true,
        )
    }

    fn write_goal_block(
        &mut self,
        goals: impl Iterator<Item = (ServoId, ServoTicks, Option<u16>)>,
        with_speed: bool,
    ) -> Result<(), DriverError> {
        self.tx.clear();
        let data_len = if with_speed { 6 } else { 2 };
        let mut builder = SyncWriteBuilder::new(&mut self.tx, reg::GOAL_POSITION, data_len);
        for (id, ticks, speed) in goals {
            let slot = self
                .slots
                .iter()
                .find(|slot| slot.spec.id == id)
                .ok_or(DriverError::UnknownServo(id))?;
            let map = slot.spec.series.map();
            let mut ticks = ticks.get();
            if let Some((min, max)) = slot.limits {
                ticks = ticks.clamp(min, max);
            }
            let position = map.position_bytes(ticks);
            if let Some(speed) = speed {
                let speed = map.word_bytes(speed.min(0x7FFF));
                builder.push(
                    id.get(),
                    &[position[0], position[1], 0, 0, speed[0], speed[1]],
                )?;
            } else {
                builder.push(id.get(), &position)?;
            }
        }
        if builder.finish() == 0 {
            return Ok(());
        }
        self.send_only()
    }

    /// Reads the state block of every online servo: one SYNC_READ for the series that support
    /// it (retried for the missing ones), one READ per SCS servo, and a probe of offline
    /// servos every `probe_interval` cycles.
    pub fn read_states(&mut self) -> Result<ReadSummary, DriverError> {
        self.cycle += 1;
        self.stats.cycles += 1;
        for slot in &mut self.slots {
            slot.answered_this_cycle = false;
        }
        self.sync_read_group()?;
        for index in 0..self.slots.len() {
            let slot = &self.slots[index];
            if slot.health.online && !slot.spec.series.supports_sync_read() {
                self.read_one_state(index, self.options.retries)?;
            }
        }
        let probe = self.options.probe_interval.max(1);
        if self.cycle.is_multiple_of(u64::from(probe)) {
            for index in 0..self.slots.len() {
                if !self.slots[index].health.online {
                    self.read_one_state(index, 0)?;
                }
            }
        }
        let mut summary = ReadSummary::default();
        let dead_after = self.options.dead_after.max(1);
        for slot in &mut self.slots {
            if slot.answered_this_cycle {
                slot.health.consecutive_failures = 0;
                slot.health.online = true;
                slot.state.fresh = true;
                slot.state.age_cycles = 0;
                summary.n_fresh += 1;
            } else {
                slot.state.fresh = false;
                slot.state.age_cycles = slot.state.age_cycles.saturating_add(1);
                if slot.health.online {
                    slot.health.consecutive_failures += 1;
                    summary.n_failed += 1;
                    if slot.health.consecutive_failures >= dead_after {
                        slot.health.online = false;
                    }
                }
            }
            if !slot.health.online {
                summary.n_offline += 1;
            }
        }
        self.publish_states();
        Ok(summary)
    }

    fn publish_states(&mut self) {
        for (state, slot) in self.states.iter_mut().zip(&self.slots) {
            *state = slot.state;
        }
    }

    fn sync_read_group(&mut self) -> Result<(), DriverError> {
        let len = reg::STATE_BLOCK_LEN;
        for attempt in 0..=self.options.retries {
            self.ids.clear();
            for slot in &self.slots {
                if slot.health.online
                    && slot.spec.series.supports_sync_read()
                    && !slot.answered_this_cycle
                {
                    self.ids.push(slot.spec.id.get());
                }
            }
            if self.ids.is_empty() {
                return Ok(());
            }
            if attempt > 0 {
                self.stats.retries += 1;
            }
            self.tx.clear();
            Instruction::SyncRead {
                addr: reg::STATE_BLOCK_START,
                len,
                ids: &self.ids,
            }
            .encode_into(&mut self.tx)?;
            let n_expected = self.ids.len() * (STATUS_OVERHEAD + usize::from(len));
            let n_read = self.transact(n_expected, self.ids.len())?;
            self.receiver.clear();
            self.receiver.push(&self.rx[..n_read]);
            while let Some(result) = self.receiver.next_frame_final() {
                match result {
                    Ok(frame) => {
                        let Some(index) = self.slot_index(frame.id) else {
                            self.stats.bad_frames += 1;
                            continue;
                        };
                        if !self.ids.contains(&frame.id) || frame.params().len() != usize::from(len)
                        {
                            self.stats.bad_frames += 1;
                            continue;
                        }
                        let mut block = [0u8; reg::STATE_BLOCK_LEN as usize];
                        block.copy_from_slice(frame.params());
                        self.record_state(index, &block, frame.error());
                    }
                    Err(error) => self.record_rx_error(error),
                }
            }
            self.stats.discarded_bytes = self.receiver.discarded();
            for &id in &self.ids {
                if let Some(index) = self.slot_index(id)
                    && !self.slots[index].answered_this_cycle
                {
                    self.slots[index].health.timeouts += 1;
                    self.stats.timeouts += 1;
                }
            }
        }
        Ok(())
    }

    fn read_one_state(&mut self, index: usize, retries: u8) -> Result<(), DriverError> {
        let id = self.slots[index].spec.id;
        let mut block = [0u8; reg::STATE_BLOCK_LEN as usize];
        match self.read_register_with_retries(id, reg::STATE_BLOCK_START, &mut block, retries) {
            Ok(error) => {
                self.record_state(index, &block, error);
                Ok(())
            }
            Err(DriverError::Timeout { .. }) => Ok(()),
            Err(other) => Err(other),
        }
    }

    fn record_rx_error(&mut self, error: RxError) {
        match error {
            RxError::ChecksumMismatch { id, .. } => {
                self.stats.checksum_errors += 1;
                if let Some(index) = self.slot_index(id) {
                    self.slots[index].health.checksum_errors += 1;
                }
            }
            _ => self.stats.bad_frames += 1,
        }
    }

    fn record_state(
        &mut self,
        index: usize,
        block: &[u8; reg::STATE_BLOCK_LEN as usize],
        error: ErrorFlags,
    ) {
        let overheat_c = self.options.overheat_c;
        let cycle = self.cycle;
        let slot = &mut self.slots[index];
        let map = slot.spec.series.map();
        let position = ServoTicks::saturating(i64::from(map.position_from([block[0], block[1]])));
        let temperature_c = block[7];
        slot.state = ServoState {
            id: slot.spec.id,
            position,
            speed_ticks_per_s: map.signed_from([block[2], block[3]], reg::WORD_SIGN_BIT),
            load_permille: map.signed_from([block[4], block[5]], reg::LOAD_SIGN_BIT),
            voltage_v: f32::from(block[6]) / 10.0,
            temperature_c,
            moving: block[10] != 0,
            error,
            fresh: true,
            age_cycles: 0,
        };
        slot.answered_this_cycle = true;
        let health = &mut slot.health;
        health.reads_ok += 1;
        health.last_seen_cycle = Some(cycle);
        health.last_error = error;
        if !error.is_empty() {
            health.error_replies += 1;
        }
        health.temperature_c = Some(temperature_c);
        health.overheated = error.contains(ErrorFlags::OVERHEAT) || temperature_c >= overheat_c;
    }

    fn slot_index(&self, id: u8) -> Option<usize> {
        self.slots.iter().position(|slot| slot.spec.id.get() == id)
    }

    fn timeout_for(&self, n_expected: usize, n_replies: usize) -> Duration {
        let baud = self.link.baud();
        wire_time(self.tx.len() + n_expected, baud)
            + self.options.assumed_return_delay * n_replies as u32
            + self.options.timeout_margin
    }

    fn transact(&mut self, n_expected: usize, n_replies: usize) -> Result<usize, DriverError> {
        let timeout = self.timeout_for(n_expected, n_replies);
        let n_read = self
            .link
            .transact(&self.tx, &mut self.rx, n_expected, timeout)?;
        self.stats.transactions += 1;
        self.stats.tx_bytes += self.tx.len() as u64;
        self.stats.rx_bytes += n_read as u64;
        Ok(n_read)
    }

    fn send_only(&mut self) -> Result<(), DriverError> {
        self.transact(0, 0).map(|_| ())
    }

    /// Reads `out.len()` bytes at `addr` from one servo (raw register bytes, in the servo's
    /// byte order); retries per the options. Returns the reply's ERROR byte.
    pub fn read_register(
        &mut self,
        id: ServoId,
        addr: u8,
        out: &mut [u8],
    ) -> Result<ErrorFlags, DriverError> {
        self.read_register_with_retries(id, addr, out, self.options.retries)
    }

    fn read_register_with_retries(
        &mut self,
        id: ServoId,
        addr: u8,
        out: &mut [u8],
        retries: u8,
    ) -> Result<ErrorFlags, DriverError> {
        let len = u8::try_from(out.len()).map_err(|_| PacketError::TooLong {
            n_params: out.len(),
        })?;
        let index = self.slot_index(id.get());
        for attempt in 0..=retries {
            if attempt > 0 {
                self.stats.retries += 1;
            }
            self.tx.clear();
            Instruction::Read {
                id: id.get(),
                addr,
                len,
            }
            .encode_into(&mut self.tx)?;
            let n_expected = STATUS_OVERHEAD + out.len();
            let n_read = self.transact(n_expected, 1)?;
            if let Some(error) = self.find_reply(id, n_read, out)? {
                return Ok(error);
            }
            self.stats.timeouts += 1;
            if let Some(index) = index {
                self.slots[index].health.timeouts += 1;
            }
        }
        Err(DriverError::Timeout { id })
    }

    /// Scans the received bytes for `id`'s reply with `out.len()` data bytes.
    fn find_reply(
        &mut self,
        id: ServoId,
        n_read: usize,
        out: &mut [u8],
    ) -> Result<Option<ErrorFlags>, DriverError> {
        self.receiver.clear();
        self.receiver.push(&self.rx[..n_read]);
        let mut found = None;
        while let Some(result) = self.receiver.next_frame_final() {
            match result {
                Ok(frame) if frame.id == id.get() && frame.params().len() == out.len() => {
                    out.copy_from_slice(frame.params());
                    found = Some(frame.error());
                }
                Ok(_) => self.stats.bad_frames += 1,
                Err(error) => self.record_rx_error(error),
            }
        }
        Ok(found)
    }

    /// Writes raw register bytes to one servo and waits for its acknowledgement.
    pub fn write_register(
        &mut self,
        id: ServoId,
        addr: u8,
        data: &[u8],
    ) -> Result<ErrorFlags, DriverError> {
        for attempt in 0..=self.options.retries {
            if attempt > 0 {
                self.stats.retries += 1;
            }
            self.tx.clear();
            Instruction::Write {
                id: id.get(),
                addr,
                data,
            }
            .encode_into(&mut self.tx)?;
            let n_read = self.transact(STATUS_OVERHEAD, 1)?;
            if let Some(error) = self.find_reply(id, n_read, &mut [])? {
                return Ok(error);
            }
            self.stats.timeouts += 1;
        }
        Err(DriverError::Timeout { id })
    }

    /// Pings one servo; returns its ERROR byte.
    pub fn ping(&mut self, id: ServoId) -> Result<ErrorFlags, DriverError> {
        for _ in 0..=self.options.retries {
            self.tx.clear();
            Instruction::Ping { id: id.get() }.encode_into(&mut self.tx)?;
            let n_read = self.transact(STATUS_OVERHEAD, 1)?;
            if let Some(error) = self.find_reply(id, n_read, &mut [])? {
                return Ok(error);
            }
        }
        Err(DriverError::Timeout { id })
    }

    /// Broadcasts a PING and returns how many reply bytes arrived within `wait` (every servo
    /// that hears it answers, so on a real bus the replies may collide: this only tells
    /// whether anything listens at this baud, for a quick scan).
    pub fn ping_broadcast(&mut self, wait: Duration) -> Result<usize, DriverError> {
        self.tx.clear();
        Instruction::Ping { id: BROADCAST_ID }.encode_into(&mut self.tx)?;
        let n_expected = self.rx.len().min(256 * STATUS_OVERHEAD);
        let n_read = self
            .link
            .transact(&self.tx, &mut self.rx, n_expected, wait)?;
        self.stats.transactions += 1;
        self.stats.tx_bytes += self.tx.len() as u64;
        self.stats.rx_bytes += n_read as u64;
        Ok(n_read)
    }

    /// Reads one servo's present position (used by calibration).
    pub fn read_present_position(&mut self, id: ServoId) -> Result<ServoTicks, DriverError> {
        let index = self
            .slot_index(id.get())
            .ok_or(DriverError::UnknownServo(id))?;
        let map = self.slots[index].spec.series.map();
        let mut bytes = [0u8; 2];
        self.read_register(id, reg::PRESENT_POSITION, &mut bytes)?;
        Ok(ServoTicks::saturating(i64::from(map.position_from(bytes))))
    }

    /// The last state of every servo, in configuration order.
    pub fn states(&self) -> &[ServoState] {
        &self.states
    }

    /// The last state of one servo.
    pub fn state(&self, id: ServoId) -> Option<&ServoState> {
        self.states.iter().find(|state| state.id == id)
    }

    /// Health of one servo.
    pub fn health(&self, id: ServoId) -> Option<&ServoHealth> {
        self.slots
            .iter()
            .find(|slot| slot.spec.id == id)
            .map(|slot| &slot.health)
    }

    /// Bus statistics.
    pub fn stats(&self) -> &BusStats {
        &self.stats
    }

    /// The managed servos, in configuration order.
    pub fn servos(&self) -> impl Iterator<Item = ServoSpec> + '_ {
        self.slots.iter().map(|slot| slot.spec)
    }
}

#[cfg(test)]
mod tests;
