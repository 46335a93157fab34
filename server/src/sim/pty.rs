//! Serving an emulator on a pseudo-terminal, for `asha-server sim-bus` and `sim-maestro`.
//!
//! A pty delivers bytes instantly, so the server paces them itself: a request is taken to
//! finish arriving `n · byte_time` after it was written (queued behind any earlier traffic),
//! and each status packet is written when its last byte would have left the servo (request end
//! plus return delay plus its own wire time). The link path is a symlink to the pty's slave
//! side, created on start and removed on stop; the slave stays open here so the master never
//! sees a hang-up between clients. The Feetech server reads the line speed the client set on
//! the pty (its termios) before each request: servos hear only requests sent at their baud.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

use super::clock::{RealClock, SimClock};
use super::feetech::{Faults, FeetechBusEmulator, Reply, SharedFeetechBus};
use super::maestro::{MaestroEmulator, SharedMaestro};
use super::world::FixedInputs;
use crate::devices::servo::bus::wire_time;
use crate::devices::servo::{Series, ServoId};

/// Errors of the pty servers.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PtyError {
    /// The pty pair could not be created.
    #[error("cannot create a pseudo-terminal")]
    Create(#[source] serialport::Error),
    /// The slave has no path.
    #[error("the pseudo-terminal has no slave path")]
    NoSlavePath,
    /// The link exists and is not a symlink (refusing to replace a real file).
    #[error("{0} exists and is not a symlink")]
    LinkOccupied(PathBuf),
    /// Creating or removing the link failed.
    #[error("cannot create link {path}")]
    Link {
        /// Link path.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Reading or writing the pty failed.
    #[error("pseudo-terminal i/o failed")]
    Io(#[source] std::io::Error),
    /// A bad command-line value.
    #[error("{0}")]
    Usage(String),
}

/// A pty whose slave is reachable at a symlink.
pub struct PtyLink {
    master: TTYPort,
    slave: TTYPort,
    link: PathBuf,
    slave_path: PathBuf,
}

impl std::fmt::Debug for PtyLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PtyLink").field("link", &self.link).finish()
    }
}

impl PtyLink {
    /// Creates a pty pair and points `link` at its slave.
    pub fn create(link: &Path) -> Result<Self, PtyError> {
        let (master, slave) = TTYPort::pair().map_err(PtyError::Create)?;
        let slave_path = slave.name().ok_or(PtyError::NoSlavePath)?;
        match std::fs::symlink_metadata(link) {
            Ok(metadata) if metadata.file_type().is_symlink() => {
                std::fs::remove_file(link).map_err(|source| PtyError::Link {
                    path: link.to_path_buf(),
                    source,
                })?;
            }
            Ok(_) => return Err(PtyError::LinkOccupied(link.to_path_buf())),
            Err(_) => {}
        }
        std::os::unix::fs::symlink(&slave_path, link).map_err(|source| PtyError::Link {
            path: link.to_path_buf(),
            source,
        })?;
        Ok(Self {
            master,
            slave,
            link: link.to_path_buf(),
            slave_path: PathBuf::from(slave_path),
        })
    }

    /// The symlink path.
    pub fn link(&self) -> &Path {
        &self.link
    }

    /// The line speed the client last set on the pseudo-terminal (its termios, which the pair
    /// shares), if readable.
    pub fn line_baud(&self) -> Option<u32> {
        self.slave.baud_rate().ok()
    }

    /// The pseudo-terminal the symlink points at (`/dev/pts/N`).
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }
}

impl Drop for PtyLink {
    fn drop(&mut self) {
        if std::fs::symlink_metadata(&self.link)
            .is_ok_and(|metadata| metadata.file_type().is_symlink())
        {
            let _ = std::fs::remove_file(&self.link);
        }
    }
}

/// How long input may sit incomplete before the line counts as idle.
const IDLE_FLUSH: Duration = Duration::from_millis(3);
/// Replies due within this window are waited for precisely instead of polling the port.
const SPIN_WINDOW: Duration = Duration::from_millis(1);

fn read_with_timeout(
    master: &mut TTYPort,
    buf: &mut [u8],
    timeout: Duration,
) -> Result<usize, PtyError> {
    master
        .set_timeout(timeout)
        .map_err(|error| PtyError::Io(error.into()))?;
    match master.read(buf) {
        Ok(n) => Ok(n),
        Err(error)
            if matches!(
                error.kind(),
                std::io::ErrorKind::TimedOut
                    | std::io::ErrorKind::Interrupted
                    | std::io::ErrorKind::WouldBlock
            ) =>
        {
            Ok(0)
        }
        Err(error) => Err(PtyError::Io(error)),
    }
}

/// Serves a Feetech bus emulator on `pty` until `stop` is set.
pub fn serve_feetech(
    pty: &mut PtyLink,
    bus: &SharedFeetechBus,
    clock: &dyn SimClock,
    stop: &AtomicBool,
) -> Result<(), PtyError> {
    let mut baud = bus.lock().map(|bus| bus.baud()).unwrap_or(1_000_000);
    let mut outgoing: VecDeque<(Duration, Vec<u8>)> = VecDeque::new();
    let mut replies: Vec<Reply> = Vec::new();
    let mut buf = [0u8; 1024];
    let mut wire_free = Duration::ZERO;
    let mut last_input: Option<Duration> = None;
    while !stop.load(Ordering::Relaxed) {
        let now = clock.now();
        if let Some((due, _)) = outgoing.front()
            && *due <= now + SPIN_WINDOW
        {
            clock.sleep_until(*due);
            if let Some((_, bytes)) = outgoing.pop_front() {
                pty.master.write_all(&bytes).map_err(PtyError::Io)?;
            }
            continue;
        }
        let wait = outgoing
            .front()
            .map_or(Duration::from_millis(5), |(due, _)| {
                due.saturating_sub(now + SPIN_WINDOW)
            })
            .clamp(Duration::from_millis(1), Duration::from_millis(5));
        let n = read_with_timeout(&mut pty.master, &mut buf, wait)?;
        let now = clock.now();
        let Ok(mut emulator) = bus.lock() else {
            return Ok(());
        };
        if n > 0 {
            // Bytes sent at a speed the servos do not listen at are noise to them: follow the
            // speed the client set, as a real bus does.
            if let Some(line_baud) = pty.line_baud()
                && line_baud != baud
            {
                baud = line_baud;
                emulator.set_line_baud(baud);
            }
            let request_end = now.max(wire_free) + wire_time(n, baud);
            wire_free = request_end;
            replies.clear();
            emulator.receive(&buf[..n], request_end, &mut replies);
            last_input = Some(now);
            for reply in replies.drain(..) {
                let end = reply.end(baud);
                wire_free = wire_free.max(end);
                outgoing.push_back((end, reply.bytes));
            }
        } else if last_input.is_some_and(|at| now - at > IDLE_FLUSH) {
            replies.clear();
            emulator.line_idle(now, &mut replies);
            last_input = None;
            for reply in replies.drain(..) {
                let end = reply.end(baud);
                outgoing.push_back((end, reply.bytes));
            }
        } else {
            emulator.advance_to(now);
        }
        outgoing.make_contiguous().sort_by_key(|(due, _)| *due);
    }
    Ok(())
}

/// Serves a Maestro emulator on `pty` until `stop` is set.
pub fn serve_maestro(
    pty: &mut PtyLink,
    board: &SharedMaestro,
    clock: &dyn SimClock,
    stop: &AtomicBool,
) -> Result<(), PtyError> {
    let mut buf = [0u8; 1024];
    let mut reply = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        let n = read_with_timeout(&mut pty.master, &mut buf, Duration::from_millis(5))?;
        let now = clock.now();
        let latency = {
            let Ok(mut board) = board.lock() else {
                return Ok(());
            };
            reply.clear();
            if n > 0 {
                board.receive(&buf[..n], now, &mut reply);
            } else {
                board.advance_to(now);
            }
            board.latency()
        };
        if !reply.is_empty() {
            clock.sleep_until(now + latency);
            pty.master.write_all(&reply).map_err(PtyError::Io)?;
        }
    }
    Ok(())
}

/// One servo `sim-bus` emulates.
#[derive(Debug, Clone, PartialEq)]
pub struct SimServo {
    /// Bus address.
    pub id: ServoId,
    /// Register map.
    pub series: Series,
    /// Raw model bytes (the series' factory model when absent).
    pub model: Option<[u8; 2]>,
    /// Resting position, ticks (mid-range when absent).
    pub position: Option<f64>,
    /// Angle limits 0/0 (multi-turn), as a configured multi-turn joint's servo has.
    pub multi_turn: bool,
}

impl SimServo {
    /// A factory-fresh servo of `series` at `id`.
    pub fn factory(id: ServoId, series: Series) -> Self {
        Self {
            id,
            series,
            model: None,
            position: None,
            multi_turn: false,
        }
    }
}

/// Bring-up scenarios `sim-bus` can set up (all empty by default).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimBusFaults {
    /// Servos that never answer and ignore every write (`--dead ID`).
    pub dead: Vec<u8>,
    /// IDs answered by a second servo as well (`--duplicate ID`): their replies collide.
    pub duplicate: Vec<u8>,
    /// Servos listening at another baud than the bus's (`--servo-baud ID=BAUD`).
    pub servo_baud: Vec<(u8, u32)>,
    /// Error bits a servo reports in every reply (`--error-bits ID=BITS`).
    pub error_bits: Vec<(u8, u8)>,
}

/// Options of `asha-server sim-bus`.
#[derive(Debug, Clone, PartialEq)]
pub struct SimBusOptions {
    /// Symlink to create.
    pub link: PathBuf,
    /// The servos, in bus order.
    pub servos: Vec<SimServo>,
    /// Bus baud rate (every servo's baud register, unless a fault says otherwise).
    pub baud: u32,
    /// Reply drop probability.
    pub drop: f64,
    /// Reply corruption probability.
    pub corrupt: f64,
    /// Bring-up scenarios.
    pub faults: SimBusFaults,
}

/// Parses `ID=VALUE` (a `--servo-baud` or `--error-bits` value; VALUE decimal or `0x` hex).
pub fn parse_id_value(flag: &str, text: &str) -> Result<(u8, u32), PtyError> {
    let usage = || PtyError::Usage(format!("--{flag} must be ID=VALUE, got {text:?}"));
    let (id, value) = text.split_once('=').ok_or_else(usage)?;
    let id: u8 = id.trim().parse().map_err(|_| usage())?;
    let value = value.trim();
    let value = match value.strip_prefix("0x") {
        Some(hex) => u32::from_str_radix(hex, 16),
        None => value.parse(),
    }
    .map_err(|_| usage())?;
    ServoId::new(id).map_err(|error| PtyError::Usage(error.to_string()))?;
    Ok((id, value))
}

/// Parses `A-B` (or a single `A`) into an ID range.
pub fn parse_id_range(text: &str) -> Result<RangeInclusive<u8>, PtyError> {
    let usage = || {
        PtyError::Usage(format!(
            "--ids must be A-B with 0 <= A <= B <= 253, got {text:?}"
        ))
    };
    let (first, last) = text.split_once('-').unwrap_or((text, text));
    let first: u8 = first.trim().parse().map_err(|_| usage())?;
    let last: u8 = last.trim().parse().map_err(|_| usage())?;
    if first > last || ServoId::new(last).is_err() {
        return Err(usage());
    }
    Ok(first..=last)
}

/// Parses a series name for the CLI.
pub fn parse_series(text: &str) -> Result<Series, PtyError> {
    match text {
        "sts" | "scs" | "smcl" => {
            Series::parse(text).ok_or_else(|| PtyError::Usage(format!("unknown series {text:?}")))
        }
        _ => Err(PtyError::Usage(format!(
            "--series must be sts, scs or smcl, got {text:?}"
        ))),
    }
}

fn check_probability(name: &str, p: f64) -> Result<f64, PtyError> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(PtyError::Usage(format!(
            "--{name} must be a probability in [0, 1], got {p}"
        )))
    }
}

/// Builds the emulated bus `options` describe.
pub fn build_sim_bus(options: &SimBusOptions) -> Result<FeetechBusEmulator, PtyError> {
    if crate::devices::servo::reg::code_from_baud(options.baud).is_none() {
        return Err(PtyError::Usage(format!(
            "--baud {} is not a Feetech baud rate",
            options.baud
        )));
    }
    let mut emulator = FeetechBusEmulator::new(options.baud);
    let faults = &options.faults;
    let known = |id: u8| options.servos.iter().any(|servo| servo.id.get() == id);
    for id in faults
        .dead
        .iter()
        .chain(&faults.duplicate)
        .chain(faults.servo_baud.iter().map(|(id, _)| id))
        .chain(faults.error_bits.iter().map(|(id, _)| id))
    {
        if !known(*id) {
            return Err(PtyError::Usage(format!("no emulated servo has id {id}")));
        }
    }
    for spec in &options.servos {
        let copies = 1 + usize::from(faults.duplicate.contains(&spec.id.get()));
        for _ in 0..copies {
            let servo = emulator.add_servo(spec.id, spec.series);
            if let Some(model) = spec.model {
                servo.set_model_bytes(model);
            }
            if spec.multi_turn {
                servo.set_angle_limits(0, 0);
            }
            if let Some(position) = spec.position {
                servo.set_position(position);
            }
            let raw = spec.id.get();
            servo.dead = faults.dead.contains(&raw);
            if let Some((_, baud)) = faults.servo_baud.iter().find(|(id, _)| *id == raw)
                && !servo.set_baud_register(*baud)
            {
                return Err(PtyError::Usage(format!(
                    "--servo-baud {raw}={baud}: {baud} is not a Feetech baud rate"
                )));
            }
            if let Some((_, bits)) = faults.error_bits.iter().find(|(id, _)| *id == raw) {
                servo.forced_error = crate::devices::servo::packet::ErrorFlags::from_bits(*bits);
            }
        }
    }
    emulator.set_faults(Faults {
        drop_reply: check_probability("drop", options.drop)?,
        corrupt_reply: check_probability("corrupt", options.corrupt)?,
        ..Faults::default()
    });
    Ok(emulator)
}

/// What `sim-bus` says it emulates: `3 emulated sts servos, ids 1-3` for one series on a
/// contiguous range, otherwise every servo by id and series.
fn describe_servos(servos: &[SimServo]) -> String {
    let first = servos.first();
    let one_series = first.is_some_and(|first| servos.iter().all(|s| s.series == first.series));
    let contiguous = servos
        .windows(2)
        .all(|pair| pair[1].id.get() == pair[0].id.get() + 1);
    match (first, servos.last()) {
        (Some(first), Some(last)) if one_series && contiguous => format!(
            "{} emulated {} servos, ids {}-{}",
            servos.len(),
            first.series.name(),
            first.id,
            last.id
        ),
        _ => {
            let list: Vec<String> = servos
                .iter()
                .map(|servo| format!("{}:{}", servo.id, servo.series.name()))
                .collect();
            format!("{} emulated servos ({})", servos.len(), list.join(" "))
        }
    }
}

fn describe_faults(faults: &SimBusFaults) -> String {
    let mut parts = Vec::new();
    let ids = |ids: &[u8]| ids.iter().map(u8::to_string).collect::<Vec<_>>().join(",");
    if !faults.dead.is_empty() {
        parts.push(format!("dead {}", ids(&faults.dead)));
    }
    if !faults.duplicate.is_empty() {
        parts.push(format!("two servos at id {}", ids(&faults.duplicate)));
    }
    for (id, baud) in &faults.servo_baud {
        parts.push(format!("id {id} at {baud} baud"));
    }
    for (id, bits) in &faults.error_bits {
        parts.push(format!("id {id} reports error bits 0x{bits:02X}"));
    }
    if parts.is_empty() {
        String::new()
    } else {
        format!("; {}", parts.join("; "))
    }
}

/// Runs `sim-bus` until `stop` is set (SIGTERM), then removes the link.
pub fn run_sim_bus(
    options: &SimBusOptions,
    stop: &AtomicBool,
    out: &mut dyn std::io::Write,
) -> Result<(), PtyError> {
    let emulator = build_sim_bus(options)?;
    let bus = Arc::new(Mutex::new(emulator));
    let mut pty = PtyLink::create(&options.link)?;
    announce(
        out,
        &format!(
            "asha-server sim-bus: {} at {} baud (drop {}, corrupt {}{}) on {} -> {}; it answers only at the line speed its servos listen at; Ctrl-C or SIGTERM stops",
            describe_servos(&options.servos),
            options.baud,
            options.drop,
            options.corrupt,
            describe_faults(&options.faults),
            pty.link().display(),
            pty.slave_path().display(),
        ),
    );
    serve_feetech(&mut pty, &bus, &RealClock::new(), stop)
}

/// Tells the user what runs where (a closed output is no reason to stop emulating).
fn announce(out: &mut dyn std::io::Write, line: &str) {
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// Runs `sim-maestro` until `stop` is set. Channels 12–23 are servo outputs (e.g. L12
/// actuators); inputs 0–11 read fixed mid-scale values (no simulated robot in this process).
pub fn run_sim_maestro(
    link: &Path,
    stop: &AtomicBool,
    out: &mut dyn std::io::Write,
) -> Result<(), PtyError> {
    let inputs = Arc::new(FixedInputs::uniform(512));
    let outputs: Vec<u8> = (12..24).collect();
    let board = Arc::new(Mutex::new(MaestroEmulator::new(&outputs, inputs)));
    let mut pty = PtyLink::create(link)?;
    announce(
        out,
        &format!(
            "asha-server sim-maestro: an emulated Pololu Mini Maestro 24 (outputs 12-23, inputs 0-11 at mid-scale 512) on {} -> {}; Ctrl-C or SIGTERM stops",
            pty.link().display(),
            pty.slave_path().display(),
        ),
    );
    serve_maestro(&mut pty, &board, &RealClock::new(), stop)
}

#[cfg(test)]
mod tests;
