//! The device worker threads: one per Feetech bus, one for all Maestro boards.
//!
//! The control thread hands each worker its latest goals through a latest-value exchange (a
//! mutex held for a copy, shared only between the control thread and that worker, never with
//! async code) and wakes it; the worker writes them at once (that write is the end of the
//! input-to-servo latency path), then reads the bus state back for the next step.
//! On stop every worker switches its devices off (torque off, pulses off), even after errors,
//! and reports whether the bus confirmed it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::clock::Clock;
use crate::devices::maestro::driver::MaestroBoard;
use crate::devices::maestro::{Channel, QuarterMicros};
use crate::devices::servo::driver::{BusStats, FeetechBus, ServoHealth, ServoState};
use crate::devices::servo::{ServoId, ServoTicks};
use crate::telemetry::latency::LatencyWindow;

/// Latest goal handed to a bus worker, and the bus state it read back.
#[derive(Debug, Default)]
struct Exchange {
    goals: Vec<(ServoId, ServoTicks)>,
    torque_off: Vec<ServoId>,
    generation: u64,
    input_stamp_us: Option<u64>,
    states: Vec<ServoState>,
    health: Vec<(ServoId, ServoHealth)>,
    stats: BusStats,
    write_latency: LatencyWindow,
    errors: u64,
    cycle_hz: f64,
}

#[derive(Debug, Default)]
struct Shared {
    exchange: Mutex<Exchange>,
    wake: Condvar,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Exchange> {
        // Every update is a whole copy: a poisoned exchange is still consistent.
        self.exchange.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Statistics of one bus, for the status stream.
#[derive(Debug, Clone)]
pub struct BusReport {
    /// Bus name.
    pub name: String,
    /// Driver counters.
    pub stats: BusStats,
    /// Driver-level errors (I/O failures).
    pub errors: u64,
    /// Bus cycles (write + read) per second, over the last half second.
    pub cycle_hz: f64,
    /// Input-to-write latency window (µs): operator stamp to sync-write done.
    pub write_latency: LatencyWindow,
}

/// Reads bus statistics without touching the control thread.
#[derive(Clone)]
pub struct BusReportsHandle {
    buses: Vec<(String, Arc<Shared>)>,
}

impl BusReportsHandle {
    /// Per-bus statistics.
    pub fn reports(&self) -> Vec<BusReport> {
        self.buses
            .iter()
            .map(|(name, shared)| {
                let exchange = shared.lock();
                BusReport {
                    name: name.clone(),
                    stats: exchange.stats,
                    errors: exchange.errors,
                    cycle_hz: exchange.cycle_hz,
                    write_latency: exchange.write_latency.clone(),
                }
            })
            .collect()
    }
}

/// How a worker's devices ended up when it stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StopReport {
    /// Bus or board name.
    pub device: String,
    /// What the device confirmed.
    pub outcome: StopOutcome,
}

/// The state a stopped device was left in, as far as it could be confirmed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StopOutcome {
    /// Every servo on the bus read back torque off.
    TorqueOff {
        /// Servos on the bus.
        servos: usize,
    },
    /// Torque off was sent but not every servo read it back (offline, or the write failed).
    TorqueUnconfirmed {
        /// Servos on the bus.
        servos: usize,
        /// Servos that read back torque off.
        confirmed: usize,
        /// The first error seen.
        error: Option<String>,
    },
    /// Pulses off was written to every output (a Maestro does not acknowledge commands).
    PulsesOff {
        /// Outputs on the board.
        outputs: usize,
    },
    /// Pulses off could not be written.
    PulsesOffFailed {
        /// The error.
        error: String,
    },
}

impl StopReport {
    /// Whether the device is known to be safe.
    pub fn is_safe(&self) -> bool {
        matches!(
            self.outcome,
            StopOutcome::TorqueOff { .. } | StopOutcome::PulsesOff { .. }
        )
    }
}

impl std::fmt::Display for StopReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let device = &self.device;
        match &self.outcome {
            StopOutcome::TorqueOff { servos } => {
                write!(f, "{device}: torque off on all {servos} servos (read back)")
            }
            StopOutcome::TorqueUnconfirmed {
                servos,
                confirmed,
                error,
            } => {
                write!(
                    f,
                    "{device}: torque off NOT confirmed: {confirmed} of {servos} servos read back off"
                )?;
                match error {
                    Some(error) => write!(f, " ({error})"),
                    None => Ok(()),
                }
            }
            StopOutcome::PulsesOff { outputs } => {
                write!(f, "{device}: pulses off on {outputs} outputs (written)")
            }
            StopOutcome::PulsesOffFailed { error } => {
                write!(f, "{device}: pulses off NOT written ({error})")
            }
        }
    }
}

/// One Feetech bus worker.
pub(super) struct BusWorker {
    name: String,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<StopReport>>,
}

impl BusWorker {
    /// Starts the worker thread on `driver` (already started).
    pub(super) fn spawn(name: String, driver: FeetechBus, clock: Arc<dyn Clock>) -> BusWorker {
        let shared = Arc::new(Shared::default());
        let worker_shared = shared.clone();
        let worker_name = name.clone();
        let mut driver = driver;
        let thread = std::thread::Builder::new()
            .name(format!("bus-{name}"))
            .spawn(move || bus_worker(&worker_name, &mut driver, &worker_shared, clock.as_ref()))
            .expect("spawning a bus worker thread");
        BusWorker {
            name,
            shared,
            thread: Some(thread),
        }
    }

    /// Hands new goals to the worker and wakes it.
    pub(super) fn hand_goals(
        &self,
        goals: &[(ServoId, ServoTicks)],
        torque_off: &[ServoId],
        input_stamp_us: Option<u64>,
    ) {
        {
            let mut exchange = self.shared.lock();
            exchange.goals.clear();
            exchange.goals.extend_from_slice(goals);
            exchange.torque_off.clear();
            exchange.torque_off.extend_from_slice(torque_off);
            exchange.generation += 1;
            exchange.input_stamp_us = input_stamp_us;
        }
        self.shared.wake.notify_one();
    }

    /// Copies the latest servo states into `states` (slot order); an offline servo's state is
    /// marked stale and very old.
    pub(super) fn copy_states(&self, states: &mut [Option<ServoState>]) {
        let exchange = self.shared.lock();
        for (slot, state) in states.iter_mut().zip(exchange.states.iter()) {
            *slot = Some(*state);
        }
        for (slot, (_, health)) in states.iter_mut().zip(exchange.health.iter()) {
            if !health.online
                && let Some(state) = slot.as_mut()
            {
                state.fresh = false;
                state.age_cycles = state.age_cycles.max(u32::MAX / 2);
            }
        }
    }

    /// Stops the worker; its servos are left without torque.
    pub(super) fn stop(&mut self) -> Option<StopReport> {
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.wake.notify_all();
        let thread = self.thread.take()?;
        Some(thread.join().unwrap_or_else(|_| StopReport {
            device: self.name.clone(),
            outcome: StopOutcome::TorqueUnconfirmed {
                servos: 0,
                confirmed: 0,
                error: Some("the bus worker panicked".to_owned()),
            },
        }))
    }
}

/// A handle that reads the statistics of `workers` from any thread.
pub(super) fn reports_handle(workers: &[BusWorker]) -> BusReportsHandle {
    BusReportsHandle {
        buses: workers
            .iter()
            .map(|worker| (worker.name.clone(), worker.shared.clone()))
            .collect(),
    }
}

/// Period of a bus worker's read cycle when no new goals arrive.
const IDLE_CYCLE: Duration = Duration::from_millis(5);

fn bus_worker(
    name: &str,
    driver: &mut FeetechBus,
    shared: &Shared,
    clock: &dyn Clock,
) -> StopReport {
    let mut goals: Vec<(ServoId, ServoTicks)> = Vec::with_capacity(64);
    let mut torque_off: Vec<ServoId> = Vec::with_capacity(64);
    let mut torque_is_off: Vec<ServoId> = Vec::with_capacity(64);
    let ids: Vec<ServoId> = driver.servos().map(|spec| spec.id).collect();
    let mut seen_generation = 0;
    let mut window_start_us = clock.monotonic_us();
    let mut window_cycles = 0u32;
    while !shared.stop.load(Ordering::SeqCst) {
        let mut input_stamp_us = None;
        let mut fresh_goals = false;
        {
            let guard = shared.lock();
            let (mut exchange, _) = shared
                .wake
                .wait_timeout_while(guard, IDLE_CYCLE, |exchange| {
                    exchange.generation == seen_generation && !shared.stop.load(Ordering::SeqCst)
                })
                .unwrap_or_else(PoisonError::into_inner);
            if exchange.generation != seen_generation {
                seen_generation = exchange.generation;
                goals.clear();
                goals.extend_from_slice(&exchange.goals);
                torque_off.clear();
                torque_off.extend_from_slice(&exchange.torque_off);
                input_stamp_us = exchange.input_stamp_us.take();
                fresh_goals = true;
            }
        }
        if shared.stop.load(Ordering::SeqCst) {
            break;
        }
        let mut errors = 0;
        if fresh_goals {
            errors += apply_goals(driver, &goals, &torque_off, &mut torque_is_off);
        }
        let written_us = clock.wall_us();
        if driver.read_states().is_err() {
            errors += 1;
        }
        let mut exchange = shared.lock();
        if let Some(stamp_us) = input_stamp_us {
            exchange
                .write_latency
                .record(written_us.saturating_sub(stamp_us) as f64);
        }
        exchange.states.clear();
        exchange.states.extend_from_slice(driver.states());
        exchange.health.clear();
        for id in &ids {
            if let Some(health) = driver.health(*id) {
                exchange.health.push((*id, *health));
            }
        }
        exchange.stats = *driver.stats();
        exchange.errors += errors;
        window_cycles += 1;
        let now_us = clock.monotonic_us();
        if now_us.saturating_sub(window_start_us) >= 500_000 {
            exchange.cycle_hz = f64::from(window_cycles) * 1e6 / (now_us - window_start_us) as f64;
            window_start_us = now_us;
            window_cycles = 0;
        }
    }
    // Every stop path leaves the servos without torque.
    stop_bus(name, driver, &ids)
}

/// Switches torque off on every servo of the bus (twice, as the broadcast is not acknowledged),
/// then reads each servo's torque-enable register back.
fn stop_bus(name: &str, driver: &mut FeetechBus, ids: &[ServoId]) -> StopReport {
    use crate::devices::servo::reg::TORQUE_ENABLE;
    let mut first_error = None;
    for _ in 0..2 {
        match driver.stop() {
            Ok(()) => break,
            Err(error) => {
                first_error.get_or_insert_with(|| error.to_string());
            }
        }
    }
    let mut confirmed = 0;
    for id in ids {
        let mut byte = [1u8];
        match driver.read_register(*id, TORQUE_ENABLE, &mut byte) {
            Ok(_) if byte[0] == 0 => confirmed += 1,
            Ok(_) => {
                first_error.get_or_insert_with(|| format!("servo {} still has torque", id.get()));
            }
            Err(error) => {
                first_error.get_or_insert_with(|| format!("servo {}: {error}", id.get()));
            }
        }
    }
    let outcome = if confirmed == ids.len() {
        StopOutcome::TorqueOff { servos: ids.len() }
    } else {
        StopOutcome::TorqueUnconfirmed {
            servos: ids.len(),
            confirmed,
            error: first_error,
        }
    };
    StopReport {
        device: name.to_owned(),
        outcome,
    }
}

/// Writes one frame of goals: torque off where asked, the goal before torque where it comes
/// back on, then the sync write. Returns the number of failed writes.
fn apply_goals(
    driver: &mut FeetechBus,
    goals: &[(ServoId, ServoTicks)],
    torque_off: &[ServoId],
    torque_is_off: &mut Vec<ServoId>,
) -> u64 {
    use crate::devices::servo::reg::TORQUE_ENABLE;
    for id in torque_off {
        // An offline servo (it stopped answering) cannot acknowledge: writing to it every cycle
        // would cost its bus the retries' timeouts and slow every other servo on it.
        let offline = driver.health(*id).is_some_and(|health| !health.online);
        if !offline
            && !torque_is_off.contains(id)
            && driver.write_register(*id, TORQUE_ENABLE, &[0]).is_ok()
        {
            torque_is_off.push(*id);
        }
    }
    // A servo whose torque comes back on gets its goal first (written below), then torque.
    let mut index = 0;
    while index < torque_is_off.len() {
        let id = torque_is_off[index];
        if !torque_off.contains(&id) && goals.iter().any(|(goal_id, _)| *goal_id == id) {
            let _ = driver.write_goals(goals);
            if driver.write_register(id, TORQUE_ENABLE, &[1]).is_ok() {
                torque_is_off.swap_remove(index);
                continue;
            }
        }
        index += 1;
    }
    u64::from(!goals.is_empty() && driver.write_goals(goals).is_err())
}

#[derive(Debug, Default)]
struct AuxExchange {
    targets: Vec<Vec<(Channel, QuarterMicros)>>,
    generation: u64,
    analog: Vec<Vec<u16>>,
    errors: u64,
}

#[derive(Debug, Default)]
struct AuxShared {
    exchange: Mutex<AuxExchange>,
    wake: Condvar,
    stop: AtomicBool,
}

impl AuxShared {
    fn lock(&self) -> MutexGuard<'_, AuxExchange> {
        self.exchange.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// The Maestro worker: output pulses and analog reads for every board.
pub(super) struct AuxWorker {
    shared: Arc<AuxShared>,
    thread: Option<JoinHandle<Vec<StopReport>>>,
}

/// Period of the Maestro worker (analog reads and girdle targets).
const AUX_CYCLE: Duration = Duration::from_millis(5);

impl AuxWorker {
    /// Starts the worker on `boards` (already started, with their names), reading
    /// `analog_channels[board]` every cycle.
    pub(super) fn spawn(
        boards: Vec<(String, MaestroBoard)>,
        analog_channels: Vec<Vec<Channel>>,
    ) -> AuxWorker {
        let shared = Arc::new(AuxShared::default());
        {
            let mut exchange = shared.lock();
            exchange.targets = vec![Vec::new(); boards.len()];
            exchange.analog = analog_channels
                .iter()
                .map(|channels| vec![0; channels.len()])
                .collect();
        }
        let worker_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("maestro".to_owned())
            .spawn(move || {
                let mut boards = boards;
                aux_worker(&mut boards, &analog_channels, &worker_shared)
            })
            .expect("spawning the maestro worker thread");
        AuxWorker {
            shared,
            thread: Some(thread),
        }
    }

    /// Hands new output pulses (per board) to the worker and wakes it.
    pub(super) fn hand_pulses(&self, pulses: &[Vec<(Channel, QuarterMicros)>]) {
        {
            let mut exchange = self.shared.lock();
            for (slot, targets) in exchange.targets.iter_mut().zip(pulses) {
                slot.clear();
                slot.extend_from_slice(targets);
            }
            exchange.generation += 1;
        }
        self.shared.wake.notify_one();
    }

    /// Copies the latest analog readings (per board, per read channel) into `analog`.
    pub(super) fn copy_analog(&self, analog: &mut [Vec<u16>]) {
        let exchange = self.shared.lock();
        for (local, latest) in analog.iter_mut().zip(exchange.analog.iter()) {
            local.clear();
            local.extend_from_slice(latest);
        }
    }

    /// Stops the worker; every board's pulses are switched off.
    pub(super) fn stop(&mut self) -> Vec<StopReport> {
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.wake.notify_all();
        match self.thread.take() {
            Some(thread) => thread.join().unwrap_or_else(|_| {
                vec![StopReport {
                    device: "maestro".to_owned(),
                    outcome: StopOutcome::PulsesOffFailed {
                        error: "the maestro worker panicked".to_owned(),
                    },
                }]
            }),
            None => Vec::new(),
        }
    }
}

fn aux_worker(
    boards: &mut [(String, MaestroBoard)],
    analog_channels: &[Vec<Channel>],
    shared: &AuxShared,
) -> Vec<StopReport> {
    let mut targets: Vec<Vec<(Channel, QuarterMicros)>> = vec![Vec::new(); boards.len()];
    let mut values: Vec<Vec<u16>> = analog_channels
        .iter()
        .map(|channels| vec![0; channels.len()])
        .collect();
    let mut seen_generation = 0;
    while !shared.stop.load(Ordering::SeqCst) {
        let mut fresh = false;
        {
            let guard = shared.lock();
            let (exchange, _) = shared
                .wake
                .wait_timeout_while(guard, AUX_CYCLE, |exchange| {
                    exchange.generation == seen_generation && !shared.stop.load(Ordering::SeqCst)
                })
                .unwrap_or_else(PoisonError::into_inner);
            if exchange.generation != seen_generation {
                seen_generation = exchange.generation;
                for (local, latest) in targets.iter_mut().zip(exchange.targets.iter()) {
                    local.clear();
                    local.extend_from_slice(latest);
                }
                fresh = true;
            }
        }
        let mut errors = 0;
        for (board_idx, (_, driver)) in boards.iter_mut().enumerate() {
            if fresh
                && !targets[board_idx].is_empty()
                && driver.set_targets(&targets[board_idx]).is_err()
            {
                errors += 1;
            }
            let channels = &analog_channels[board_idx];
            if !channels.is_empty()
                && driver
                    .read_analog(channels, &mut values[board_idx])
                    .is_err()
            {
                errors += 1;
            }
        }
        let mut exchange = shared.lock();
        for (latest, local) in exchange.analog.iter_mut().zip(values.iter()) {
            latest.clear();
            latest.extend_from_slice(local);
        }
        exchange.errors += errors;
    }
    boards
        .iter_mut()
        .map(|(name, driver)| {
            let outcome = match driver.stop() {
                Ok(()) => StopOutcome::PulsesOff {
                    outputs: driver.outputs().len(),
                },
                Err(error) => StopOutcome::PulsesOffFailed {
                    error: error.to_string(),
                },
            };
            StopReport {
                device: name.clone(),
                outcome,
            }
        })
        .collect()
}
