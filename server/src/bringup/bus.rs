//! `asha-server bus scan|ping|read|write|set-id|set-baud|torque|jog|monitor`: one Feetech
//! port, one servo (or a range) at a time, on the same driver as `run` (docs/bringup.md).
//!
//! Safety rules every command keeps: EEPROM writes need `--yes`, are read back and verified
//! and never leave two servos with one id; `jog` is speed- and load-limited and refuses
//! targets outside the joint's URDF limits; torque is left as it was found unless the
//! command is `torque` itself or `jog --hold`; every failure is one line.

use std::io::{IsTerminal, Write};
use std::ops::RangeInclusive;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;

use super::port::{BringupError, BusPort, DEFAULT_TIMEOUT, Probe, ServoInfo, no_error_bits};
use crate::devices::servo::reg::{self, NamedRegister};
use crate::devices::servo::{Series, ServoId};

/// `asha-server bus …`.
#[derive(Debug, Clone, clap::Args)]
pub struct BusArgs {
    #[command(subcommand)]
    command: BusCommand,
}

/// The port every bus command talks to.
#[derive(Debug, Clone, clap::Args)]
pub struct PortArgs {
    /// Serial port of the bus adapter (FE-URT-1), e.g. /dev/ttyUSB0.
    #[arg(long, value_name = "PATH")]
    port: String,
    /// Baud rate of the bus.
    #[arg(long, default_value_t = 1_000_000)]
    baud: u32,
    /// Register map: auto (from the model number), sts, scs or smcl.
    #[arg(long, default_value = "auto")]
    series: String,
    /// Reply timeout beyond the wire time, milliseconds.
    #[arg(long, value_name = "MS", default_value_t = DEFAULT_TIMEOUT.as_millis() as u64)]
    timeout_ms: u64,
}

#[derive(Debug, Clone, clap::Subcommand)]
enum BusCommand {
    /// Find every servo that answers: id, baud, series, model, firmware, limits, offset, mode,
    /// voltage, temperature.
    Scan {
        /// Serial port of the bus adapter.
        #[arg(long, value_name = "PATH")]
        port: String,
        /// A baud rate, or `all` (every Feetech rate).
        #[arg(long, default_value = "1000000")]
        baud: String,
        /// Register map: auto, sts, scs or smcl.
        #[arg(long, default_value = "auto")]
        series: String,
        /// Ids to try, A-B.
        #[arg(long, value_name = "A-B", default_value = "0-253")]
        ids: String,
        /// Reply timeout beyond the wire time, milliseconds.
        #[arg(long, value_name = "MS", default_value_t = DEFAULT_TIMEOUT.as_millis() as u64)]
        timeout_ms: u64,
        /// Print a JSON array instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Ping one servo.
    Ping {
        #[command(flatten)]
        port: PortArgs,
        /// Servo id.
        #[arg(long)]
        id: u8,
    },
    /// Read registers by name (`present_position`) or address (`56`, `0x38`); all without names.
    Read {
        #[command(flatten)]
        port: PortArgs,
        /// Servo id.
        #[arg(long)]
        id: u8,
        /// Registers.
        registers: Vec<String>,
    },
    /// Write one register (EEPROM registers need --yes) and read it back.
    Write {
        #[command(flatten)]
        port: PortArgs,
        /// Servo id.
        #[arg(long)]
        id: u8,
        /// Register name or address.
        register: String,
        /// Value (decimal, or 0x hex).
        value: String,
        /// Confirm an EEPROM write.
        #[arg(long)]
        yes: bool,
    },
    /// Give a servo a new id (EEPROM; refused when the new id is taken).
    SetId {
        #[command(flatten)]
        port: PortArgs,
        /// Current id.
        #[arg(long)]
        id: u8,
        /// New id.
        #[arg(long, value_name = "ID")]
        new_id: u8,
        /// Confirm the EEPROM write.
        #[arg(long)]
        yes: bool,
    },
    /// Change a servo's baud rate (EEPROM; refused when its id is taken at the new rate).
    SetBaud {
        #[command(flatten)]
        port: PortArgs,
        /// Servo id.
        #[arg(long)]
        id: u8,
        /// New baud rate.
        #[arg(long, value_name = "BAUD")]
        new_baud: u32,
        /// Confirm the EEPROM write.
        #[arg(long)]
        yes: bool,
    },
    /// Switch torque on or off.
    Torque {
        #[command(flatten)]
        port: PortArgs,
        /// Servo id.
        #[arg(long)]
        id: u8,
        /// on or off.
        state: String,
    },
    /// Move one configured joint's servo slowly, within its URDF limits.
    Jog {
        #[command(flatten)]
        port: PortArgs,
        /// Servo id.
        #[arg(long)]
        id: u8,
        /// Robot configuration (the joint's limits and transmission).
        #[arg(long, value_name = "FILE", default_value = "config/robot.toml")]
        config: PathBuf,
        /// Target, servo ticks.
        #[arg(
            long,
            value_name = "TICKS",
            conflicts_with = "by",
            required_unless_present = "by"
        )]
        to: Option<i32>,
        /// Target relative to the present position, ticks.
        #[arg(long, value_name = "TICKS", allow_negative_numbers = true)]
        by: Option<i32>,
        /// Speed limit, ticks/s (at most 1000).
        #[arg(long, default_value_t = 200)]
        speed: u16,
        /// Load (0.1 % of full drive) at which the move stops and holds (at most 1000).
        #[arg(long, value_name = "PERMILLE", default_value_t = 700)]
        max_load: u16,
        /// Leave torque on afterwards (default: as found).
        #[arg(long)]
        hold: bool,
    },
    /// Live table of position, speed, load, voltage, temperature and errors until Ctrl-C.
    Monitor {
        #[command(flatten)]
        port: PortArgs,
        /// Ids to show, A-B.
        #[arg(long, value_name = "A-B")]
        ids: String,
        /// Refresh rate.
        #[arg(long, default_value_t = 5.0)]
        rate_hz: f64,
        /// Stop after N refreshes.
        #[arg(long, value_name = "N")]
        count: Option<u64>,
        /// Stop after S seconds.
        #[arg(long, value_name = "S")]
        duration_s: Option<f64>,
    },
}

/// Runs one bus command; `stop` is set on Ctrl-C or SIGTERM.
pub fn run(
    args: &BusArgs,
    stop: &AtomicBool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> anyhow::Result<()> {
    match &args.command {
        BusCommand::Scan {
            port,
            baud,
            series,
            ids,
            timeout_ms,
            json,
        } => {
            let bauds = parse_bauds(baud)?;
            let options = ScanOptions {
                port: port.clone(),
                bauds,
                series: parse_series(series)?,
                ids: parse_ids(ids)?,
                timeout: Duration::from_millis(*timeout_ms),
            };
            let found = scan(&options, stop, err)?;
            if *json {
                writeln!(out, "{}", scan_json(&found))?;
            } else {
                write_scan_table(out, &found)?;
            }
            Ok(())
        }
        BusCommand::Ping { port, id } => {
            let (mut bus, series) = open(port)?;
            let id = servo_id(*id)?;
            let flags = bus.ping(id)?;
            let identity = bus.identify(id, series)?;
            no_error_bits(id, flags)?;
            writeln!(
                out,
                "servo {id}: {} ({}) answers on {} at {} baud",
                identity.model,
                identity.series,
                bus.path(),
                bus.baud()
            )?;
            Ok(())
        }
        BusCommand::Read {
            port,
            id,
            registers,
        } => {
            let (mut bus, series) = open(port)?;
            let id = servo_id(*id)?;
            let series = bus.identify(id, series)?.series;
            let list: Vec<NamedRegister> = if registers.is_empty() {
                reg::named_registers(series)
            } else {
                registers
                    .iter()
                    .map(|text| find_register(series, text))
                    .collect::<anyhow::Result<_>>()?
            };
            let mut error_bits = None;
            for register in &list {
                let (value, flags) = bus.read_named(id, series, register)?;
                writeln!(
                    out,
                    "{:<20} {:>3} {} = {value}",
                    register.name,
                    register.addr,
                    if register.len == 1 { "byte" } else { "word" }
                )?;
                if !flags.is_empty() {
                    error_bits = Some(flags);
                }
            }
            if let Some(flags) = error_bits {
                no_error_bits(id, flags)?;
            }
            Ok(())
        }
        BusCommand::Write {
            port,
            id,
            register,
            value,
            yes,
        } => {
            let (mut bus, series) = open(port)?;
            let id = servo_id(*id)?;
            let series = bus.identify(id, series)?.series;
            let register = find_register(series, register)?;
            let value = parse_value(value)?;
            write_register(&mut bus, id, series, &register, value, *yes)?;
            writeln!(out, "servo {id}: {} = {value} (read back)", register.name)?;
            Ok(())
        }
        BusCommand::SetId {
            port,
            id,
            new_id,
            yes,
        } => {
            let (mut bus, series) = open(port)?;
            let (id, new_id) = (servo_id(*id)?, servo_id(*new_id)?);
            set_id(&mut bus, series, id, new_id, *yes)?;
            writeln!(
                out,
                "servo {id} is now servo {new_id} (read back; id {id} no longer answers)"
            )?;
            Ok(())
        }
        BusCommand::SetBaud {
            port,
            id,
            new_baud,
            yes,
        } => {
            let (bus, series) = open(port)?;
            let id = servo_id(*id)?;
            let timeout = Duration::from_millis(port.timeout_ms);
            set_baud(bus, series, id, *new_baud, timeout, *yes)?;
            writeln!(
                out,
                "servo {id} now listens at {new_baud} baud (read back there; open it with --baud {new_baud})"
            )?;
            Ok(())
        }
        BusCommand::Torque { port, id, state } => {
            let on = match state.as_str() {
                "on" => true,
                "off" => false,
                other => anyhow::bail!("torque state must be on or off, not {other:?}"),
            };
            let (mut bus, _) = open(port)?;
            let id = servo_id(*id)?;
            bus.set_torque(id, on)?;
            writeln!(out, "servo {id}: torque {state}")?;
            Ok(())
        }
        BusCommand::Jog {
            port,
            id,
            config,
            to,
            by,
            speed,
            max_load,
            hold,
        } => {
            let id = servo_id(*id)?;
            let range = super::jog_range(config, &port.port, id)?;
            let (mut bus, series) = open(port)?;
            let options = JogOptions {
                target: match (to, by) {
                    (Some(to), _) => JogTarget::To(*to),
                    (None, Some(by)) => JogTarget::By(*by),
                    (None, None) => anyhow::bail!("jog needs --to or --by"),
                },
                range,
                speed: (*speed).min(MAX_JOG_SPEED),
                max_load: (*max_load).min(1000),
                hold: *hold,
            };
            let report = jog(&mut bus, series, id, &options, stop)?;
            writeln!(out, "{report}")?;
            Ok(())
        }
        BusCommand::Monitor {
            port,
            ids,
            rate_hz,
            count,
            duration_s,
        } => {
            if !(rate_hz.is_finite() && *rate_hz > 0.0 && *rate_hz <= 100.0) {
                anyhow::bail!("--rate-hz must be in (0, 100], got {rate_hz}");
            }
            let duration = match duration_s {
                Some(seconds) if seconds.is_finite() && *seconds > 0.0 => {
                    Some(Duration::from_secs_f64(*seconds))
                }
                Some(seconds) => anyhow::bail!("--duration-s must be positive, got {seconds}"),
                None => None,
            };
            let (mut bus, series) = open(port)?;
            let ids = parse_ids(ids)?;
            let options = MonitorOptions {
                ids,
                series,
                period: Duration::from_secs_f64(1.0 / rate_hz),
                count: *count,
                duration,
                redraw: std::io::stdout().is_terminal(),
            };
            monitor(&mut bus, &options, stop, out)
        }
    }
}

/// The fastest `jog` moves, ticks/s.
pub const MAX_JOG_SPEED: u16 = 1000;

fn open(port: &PortArgs) -> anyhow::Result<(BusPort, Option<Series>)> {
    let series = parse_series(&port.series)?;
    if reg::code_from_baud(port.baud).is_none() {
        anyhow::bail!("--baud {} is not a Feetech baud rate", port.baud);
    }
    let bus = BusPort::open(
        &port.port,
        port.baud,
        Duration::from_millis(port.timeout_ms),
        1,
    )?;
    Ok((bus, series))
}

fn servo_id(raw: u8) -> anyhow::Result<ServoId> {
    Ok(ServoId::new(raw)?)
}

fn parse_series(text: &str) -> anyhow::Result<Option<Series>> {
    match text {
        "auto" => Ok(None),
        "sts" | "scs" | "smcl" => Ok(Series::parse(text)),
        other => anyhow::bail!("--series must be auto, sts, scs or smcl, not {other:?}"),
    }
}

fn parse_bauds(text: &str) -> anyhow::Result<Vec<u32>> {
    if text == "all" {
        return Ok((0..8).filter_map(reg::baud_from_code).collect());
    }
    let baud: u32 = text
        .parse()
        .with_context(|| format!("--baud must be all or a baud rate, not {text:?}"))?;
    if reg::code_from_baud(baud).is_none() {
        anyhow::bail!("--baud {baud} is not a Feetech baud rate");
    }
    Ok(vec![baud])
}

/// Parses `A-B` (or `A`) into servo ids.
pub fn parse_ids(text: &str) -> anyhow::Result<RangeInclusive<u8>> {
    let usage = || format!("--ids must be A-B with 0 <= A <= B <= 253, got {text:?}");
    let (first, last) = text.split_once('-').unwrap_or((text, text));
    let first: u8 = first.trim().parse().with_context(usage)?;
    let last: u8 = last.trim().parse().with_context(usage)?;
    if first > last || ServoId::new(last).is_err() {
        anyhow::bail!(usage());
    }
    Ok(first..=last)
}

fn parse_value(text: &str) -> anyhow::Result<i64> {
    let parsed = match text.strip_prefix("0x") {
        Some(hex) => i64::from_str_radix(hex, 16),
        None => text.parse(),
    };
    parsed.with_context(|| format!("{text:?} is not a number"))
}

fn find_register(series: Series, text: &str) -> anyhow::Result<NamedRegister> {
    reg::find_register(series, text).with_context(|| {
        let names: Vec<&str> = reg::named_registers(series)
            .iter()
            .map(|register| register.name)
            .collect();
        format!(
            "no register {text:?} on {series} servos (names: {})",
            names.join(", ")
        )
    })
}

/// What `bus scan` searches.
#[derive(Debug, Clone)]
pub struct ScanOptions {
    /// Port.
    pub port: String,
    /// Baud rates, in order.
    pub bauds: Vec<u32>,
    /// Register map, or auto.
    pub series: Option<Series>,
    /// Ids to ping.
    pub ids: RangeInclusive<u8>,
    /// Reply timeout beyond wire time.
    pub timeout: Duration,
}

/// One scan result: a servo, or an id on which several servos answer at once.
#[derive(Debug, Clone, PartialEq)]
pub enum Found {
    /// A servo.
    Servo(Box<ServoInfo>),
    /// Several servos share `id` at `baud`.
    Collision {
        /// Id.
        id: u8,
        /// Baud.
        baud: u32,
    },
}

/// Pings every id at every baud; a progress line per baud on `err`.
pub fn scan(
    options: &ScanOptions,
    stop: &AtomicBool,
    err: &mut dyn Write,
) -> anyhow::Result<Vec<Found>> {
    let mut found = Vec::new();
    let mut progress = Progress::new(err, options.bauds.len());
    for (index, &baud) in options.bauds.iter().enumerate() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        progress.show(index, baud, found.len());
        let mut bus = BusPort::open(&options.port, baud, options.timeout, 0)?;
        // One broadcast PING first: a baud nothing listens at costs one timeout, not 254.
        if !bus.anything_listens(options.timeout + Duration::from_millis(10))? {
            continue;
        }
        for raw in options.ids.clone() {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            let id = ServoId::new(raw)?;
            match bus.probe(id)? {
                Probe::Silent => {}
                Probe::Collision => found.push(Found::Collision { id: raw, baud }),
                Probe::Answered(_) => match bus.info(id, options.series) {
                    Ok(info) => found.push(Found::Servo(Box::new(info))),
                    Err(BringupError::Collision { .. }) => {
                        found.push(Found::Collision { id: raw, baud });
                    }
                    Err(BringupError::NoAnswer { .. }) => {}
                    Err(other) => return Err(other.into()),
                },
            }
        }
    }
    progress.finish(options.bauds.len(), found.len());
    Ok(found)
}

/// The scan progress: a bar on a terminal, a line per baud otherwise.
struct Progress<'a> {
    err: &'a mut dyn Write,
    n_bauds: usize,
    terminal: bool,
}

impl<'a> Progress<'a> {
    fn new(err: &'a mut dyn Write, n_bauds: usize) -> Self {
        Self {
            err,
            n_bauds,
            terminal: std::io::stderr().is_terminal(),
        }
    }

    fn bar(done: usize, total: usize) -> String {
        let width = 24;
        let filled = (done * width).checked_div(total).unwrap_or(width);
        format!("[{}{}]", "#".repeat(filled), ".".repeat(width - filled))
    }

    fn show(&mut self, index: usize, baud: u32, n_found: usize) {
        let bar = Self::bar(index, self.n_bauds);
        let _ = if self.terminal {
            write!(
                self.err,
                "\r{bar} {}/{} scanning at {baud} baud, {n_found} found ",
                index + 1,
                self.n_bauds
            )
        } else {
            writeln!(
                self.err,
                "{bar} {}/{} scanning at {baud} baud, {n_found} found",
                index + 1,
                self.n_bauds
            )
        };
        let _ = self.err.flush();
    }

    fn finish(&mut self, n_bauds: usize, n_found: usize) {
        let bar = Self::bar(n_bauds, n_bauds);
        let prefix = if self.terminal { "\r" } else { "" };
        let _ = writeln!(
            self.err,
            "{prefix}{bar} scanned {n_bauds} baud rate(s): {n_found} found          "
        );
    }
}

/// The scan results as a JSON array.
pub fn scan_json(found: &[Found]) -> String {
    let rows: Vec<serde_json::Value> = found
        .iter()
        .map(|entry| match entry {
            Found::Servo(info) => serde_json::json!({
                "id": info.id,
                "baud": info.baud,
                "series": info.series.name(),
                "model": info.model,
                "firmware": info.firmware,
                "min_angle_limit": info.min_angle_limit,
                "max_angle_limit": info.max_angle_limit,
                "offset": info.offset,
                "mode": info.mode,
                "torque": info.torque_on,
                "position": info.position,
                "voltage_v": info.voltage_v,
                "temperature_c": info.temperature_c,
                "error": info.error.to_string(),
                "error_bits": info.error.bits(),
                "collision": false,
            }),
            Found::Collision { id, baud } => serde_json::json!({
                "id": id,
                "baud": baud,
                "series": null,
                "model": null,
                "collision": true,
                "error": "several servos answer to this id",
            }),
        })
        .collect();
    serde_json::to_string_pretty(&rows).unwrap_or_else(|_| "[]".to_owned())
}

fn write_scan_table(out: &mut dyn Write, found: &[Found]) -> std::io::Result<()> {
    if found.is_empty() {
        return writeln!(out, "no servo answered");
    }
    writeln!(
        out,
        "{:>3} {:>7} {:<6} {:<9} {:<5} {:>11} {:>6} {:>4} {:>6} {:>8} {:>5} {:<6} errors",
        "id",
        "baud",
        "series",
        "model",
        "fw",
        "limits",
        "offset",
        "mode",
        "pos",
        "voltage",
        "temp",
        "torque"
    )?;
    for entry in found {
        match entry {
            Found::Servo(info) => writeln!(
                out,
                "{:>3} {:>7} {:<6} {:<9} {:<5} {:>11} {:>6} {:>4} {:>6} {:>7.1}V {:>4}C {:<6} {}",
                info.id,
                info.baud,
                info.series.name(),
                info.model,
                info.firmware,
                format!("{}-{}", info.min_angle_limit, info.max_angle_limit),
                info.offset
                    .map_or("-".to_owned(), |offset| offset.to_string()),
                info.mode.map_or("-".to_owned(), |mode| mode.to_string()),
                info.position,
                info.voltage_v,
                info.temperature_c,
                if info.torque_on { "on" } else { "off" },
                info.error
            )?,
            Found::Collision { id, baud } => writeln!(
                out,
                "{id:>3} {baud:>7} COLLISION: several servos answer to id {id}; connect them one at a time and give each its own id (bus set-id)"
            )?,
        }
    }
    Ok(())
}

/// `bus write`: refuses id, baud and lock (they have their own commands or are managed), and
/// EEPROM without `yes`.
pub fn write_register(
    bus: &mut BusPort,
    id: ServoId,
    series: Series,
    register: &NamedRegister,
    value: i64,
    yes: bool,
) -> Result<(), BringupError> {
    let refuse = |message: String| Err(BringupError::Refused(message));
    match register.name {
        "id" => {
            return refuse(
                "use `bus set-id` to change an id (it checks the new id is free)".into(),
            );
        }
        "baud_rate" => return refuse("use `bus set-baud` to change a baud rate".into()),
        "lock" => {
            return refuse("the EEPROM lock is opened and closed by each EEPROM write".into());
        }
        _ => {}
    }
    if !register.writable {
        return refuse(format!("{} is read-only", register.name));
    }
    if register.is_eeprom() && !yes {
        return refuse(format!(
            "{} is in EEPROM (kept across power cycles): add --yes to write it",
            register.name
        ));
    }
    bus.ping(id)?;
    bus.write_verified(id, series, register, value)
}

/// `bus set-id`: checks the servo answers alone and the new id is free, then unlocks, writes,
/// locks at the new id, reads it back and checks the old id is silent.
pub fn set_id(
    bus: &mut BusPort,
    series: Option<Series>,
    id: ServoId,
    new_id: ServoId,
    yes: bool,
) -> Result<(), BringupError> {
    if !yes {
        return Err(BringupError::Refused(format!(
            "changing id {id} to {new_id} writes EEPROM: add --yes"
        )));
    }
    if id == new_id {
        return Err(BringupError::Refused(format!(
            "servo {id} already has id {new_id}"
        )));
    }
    bus.ping(id)?;
    match bus.probe(new_id)? {
        Probe::Silent => {}
        Probe::Answered(_) | Probe::Collision => {
            return Err(BringupError::Refused(format!(
                "id {new_id} is taken on {} at {} baud: choose a free id (bus scan lists them)",
                bus.path(),
                bus.baud()
            )));
        }
    }
    let map = bus.identify(id, series)?.series.map();
    bus.write(id, map.lock, &[0])?;
    // The acknowledgement comes from the new id already: its absence at the old id is expected.
    match bus.write(id, reg::ID, &[new_id.get()]) {
        Ok(_) | Err(BringupError::NoAnswer { .. } | BringupError::Collision { .. }) => {}
        Err(other) => {
            let _ = bus.write(id, map.lock, &[1]);
            return Err(other);
        }
    }
    // Close the lock again whatever happened: at the new id, or at the old one.
    if let Err(error) = bus.write(new_id, map.lock, &[1]) {
        let _ = bus.write(id, map.lock, &[1]);
        return Err(error);
    }
    let (bytes, _) = bus.read(new_id, reg::ID, 1)?;
    if bytes[0] != new_id.get() {
        return Err(BringupError::Verify {
            id: new_id.get(),
            register: "id".into(),
            wrote: i64::from(new_id.get()),
            read: i64::from(bytes[0]),
        });
    }
    if bus.probe(id)? != Probe::Silent {
        return Err(BringupError::Refused(format!(
            "id {id} still answers after the change: another servo had id {id} too"
        )));
    }
    Ok(())
}

/// `bus set-baud`: checks the id is free at the new rate, then unlocks, writes the rate code,
/// locks and reads back at the new rate.
pub fn set_baud(
    bus: BusPort,
    series: Option<Series>,
    id: ServoId,
    new_baud: u32,
    timeout: Duration,
    yes: bool,
) -> Result<(), BringupError> {
    let Some(code) = reg::code_from_baud(new_baud) else {
        return Err(BringupError::Refused(format!(
            "{new_baud} is not a Feetech baud rate (1000000, 500000, 250000, 128000, 115200, 76800, 57600, 38400)"
        )));
    };
    if !yes {
        return Err(BringupError::Refused(format!(
            "changing servo {id} to {new_baud} baud writes EEPROM: add --yes"
        )));
    }
    let path = bus.path().to_owned();
    let old_baud = bus.baud();
    if old_baud == new_baud {
        return Err(BringupError::Refused(format!(
            "servo {id} already runs at {new_baud} baud"
        )));
    }
    let mut bus = bus;
    bus.ping(id)?;
    let map = bus.identify(id, series)?.series.map();
    drop(bus);
    let mut there = BusPort::open(&path, new_baud, timeout, 1)?;
    if there.probe(id)? != Probe::Silent {
        return Err(BringupError::Refused(format!(
            "id {id} is taken at {new_baud} baud on {path}: give one of them another id first"
        )));
    }
    drop(there);
    let mut bus = BusPort::open(&path, old_baud, timeout, 1)?;
    bus.write(id, map.lock, &[0])?;
    // The servo may switch before its acknowledgement leaves: a missing ack is expected.
    match bus.write(id, reg::BAUD_RATE, &[code]) {
        Ok(_) | Err(BringupError::NoAnswer { .. } | BringupError::Collision { .. }) => {}
        Err(other) => {
            let _ = bus.write(id, map.lock, &[1]);
            return Err(other);
        }
    }
    drop(bus);
    let mut there = BusPort::open(&path, new_baud, timeout, 1)?;
    if let Err(error) = there.write(id, map.lock, &[1]) {
        drop(there);
        // Still at the old rate: close the lock there.
        if let Ok(mut back) = BusPort::open(&path, old_baud, timeout, 1) {
            let _ = back.write(id, map.lock, &[1]);
        }
        return Err(error);
    }
    let (bytes, _) = there.read(id, reg::BAUD_RATE, 1)?;
    if bytes[0] != code {
        return Err(BringupError::Verify {
            id: id.get(),
            register: "baud_rate".into(),
            wrote: i64::from(code),
            read: i64::from(bytes[0]),
        });
    }
    Ok(())
}

/// Where a jog goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JogTarget {
    /// Absolute ticks.
    To(i32),
    /// Relative to the present position.
    By(i32),
}

/// A jog's limits.
#[derive(Debug, Clone, PartialEq)]
pub struct JogOptions {
    /// Target.
    pub target: JogTarget,
    /// Allowed ticks (the joint's URDF limits through its transmission).
    pub range: (i32, i32),
    /// Speed limit, ticks/s.
    pub speed: u16,
    /// Load at which the move stops, 0.1 %.
    pub max_load: u16,
    /// Leave torque on.
    pub hold: bool,
}

/// Moves one servo to a target inside `range` at `speed`, stopping (holding where it is)
/// when the load exceeds `max_load`, then restores torque (and the torque limit) as found.
pub fn jog(
    bus: &mut BusPort,
    series: Option<Series>,
    id: ServoId,
    options: &JogOptions,
    stop: &AtomicBool,
) -> Result<String, BringupError> {
    let flags = bus.ping(id)?;
    no_error_bits(id, flags)?;
    let series = bus.identify(id, series)?.series;
    let map = series.map();
    let position_register = reg::find_register(series, "present_position")
        .ok_or_else(|| BringupError::Refused("no position register".into()))?;
    let (start, _) = bus.read_named(id, series, &position_register)?;
    let target = match options.target {
        JogTarget::To(ticks) => ticks,
        JogTarget::By(delta) => start.saturating_add(delta),
    };
    let (low, high) = options.range;
    if !(low..=high).contains(&target) {
        return Err(BringupError::Refused(format!(
            "target {target} ticks is outside the joint's URDF limits ({low} to {high} ticks): refused"
        )));
    }
    let torque_was_on = bus.torque_on(id)?;
    let limit_register = reg::torque_limit(series);
    let old_limit = match limit_register {
        Some(addr) => Some(bus.read(id, addr, 2)?.0),
        None => None,
    };
    let (old_speed, _) = bus.read(id, reg::GOAL_SPEED, 2)?;
    let result = (|| {
        if let Some(addr) = limit_register {
            bus.write(id, addr, &map.word_bytes(options.max_load))?;
        }
        // Hold where it is first, so enabling torque never jumps to a stale goal.
        bus.write(id, reg::GOAL_POSITION, &map.position_bytes(start))?;
        if !torque_was_on {
            bus.write(id, reg::TORQUE_ENABLE, &[1])?;
        }
        let speed = map.word_bytes(options.speed.max(1));
        let goal = map.position_bytes(target);
        bus.write(
            id,
            reg::GOAL_POSITION,
            &[goal[0], goal[1], 0, 0, speed[0], speed[1]],
        )?;
        let distance = (target - start).unsigned_abs();
        let budget = Duration::from_secs_f64(f64::from(distance) / f64::from(options.speed.max(1)))
            + Duration::from_secs(2);
        let deadline = Instant::now() + budget;
        loop {
            let (state, flags) = bus.read(id, reg::STATE_BLOCK_START, reg::STATE_BLOCK_LEN)?;
            let position = map.position_from([state[0], state[1]]);
            let load = map.signed_from([state[4], state[5]], reg::LOAD_SIGN_BIT);
            if load.unsigned_abs() > u32::from(options.max_load) || !flags.is_empty() {
                bus.write(id, reg::GOAL_POSITION, &map.position_bytes(position))?;
                return Err(BringupError::Refused(format!(
                    "servo {id} stopped at {position} ticks: load {load} above {} or error bits {flags}",
                    options.max_load
                )));
            }
            if (position - target).abs() <= 3 {
                return Ok(position);
            }
            if stop.load(Ordering::Relaxed) {
                bus.write(id, reg::GOAL_POSITION, &map.position_bytes(position))?;
                return Err(BringupError::Refused(format!(
                    "interrupted: servo {id} held at {position} ticks"
                )));
            }
            if Instant::now() > deadline {
                bus.write(id, reg::GOAL_POSITION, &map.position_bytes(position))?;
                return Err(BringupError::Refused(format!(
                    "servo {id} did not reach {target} ticks in {:.1} s (at {position}): held there",
                    budget.as_secs_f64()
                )));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    })();
    // Restore what was found, whatever happened.
    let _ = bus.write(id, reg::GOAL_SPEED, &old_speed);
    if let (Some(addr), Some(bytes)) = (limit_register, &old_limit) {
        let _ = bus.write(id, addr, bytes);
    }
    let torque_off = !torque_was_on && !options.hold;
    if torque_off {
        bus.set_torque(id, false)?;
    }
    let reached = result?;
    Ok(format!(
        "servo {id}: moved from {start} to {reached} ticks (target {target}, limits {low} to {high}); torque {}",
        if torque_off {
            "off again, as found"
        } else {
            "on"
        }
    ))
}

/// What `bus monitor` shows.
#[derive(Debug, Clone)]
pub struct MonitorOptions {
    /// Ids.
    pub ids: RangeInclusive<u8>,
    /// Register map, or auto.
    pub series: Option<Series>,
    /// Refresh period.
    pub period: Duration,
    /// Stop after this many refreshes.
    pub count: Option<u64>,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Redraw in place (a terminal) instead of appending tables.
    pub redraw: bool,
}

/// Prints a state table every period until `stop`, `count` or `duration`.
pub fn monitor(
    bus: &mut BusPort,
    options: &MonitorOptions,
    stop: &AtomicBool,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let mut maps: Vec<(ServoId, Option<Series>)> = Vec::new();
    for raw in options.ids.clone() {
        let id = ServoId::new(raw)?;
        let series = match bus.identify(id, options.series) {
            Ok(identity) => Some(identity.series),
            Err(BringupError::NoAnswer { .. } | BringupError::Collision { .. }) => None,
            Err(other) => return Err(other.into()),
        };
        maps.push((id, series.or(options.series)));
    }
    let started = Instant::now();
    let mut n_refreshes = 0u64;
    while !stop.load(Ordering::Relaxed)
        && options.count.is_none_or(|count| n_refreshes < count)
        && options
            .duration
            .is_none_or(|duration| started.elapsed() < duration)
    {
        let tick = Instant::now();
        if options.redraw {
            write!(out, "\x1b[H\x1b[2J")?;
        }
        writeln!(
            out,
            "{} at {} baud, {:.1} s (Ctrl-C stops)",
            bus.path(),
            bus.baud(),
            started.elapsed().as_secs_f64()
        )?;
        writeln!(
            out,
            "{:>3} {:>8} {:>7} {:>6} {:>8} {:>5} {:>6} errors",
            "id", "position", "speed", "load", "voltage", "temp", "moving"
        )?;
        for (id, series) in &maps {
            let map = series.unwrap_or(Series::Sts).map();
            match bus.read(*id, reg::STATE_BLOCK_START, reg::STATE_BLOCK_LEN) {
                Ok((state, flags)) => writeln!(
                    out,
                    "{:>3} {:>8} {:>7} {:>6} {:>7.1}V {:>4}C {:>6} {}",
                    id.get(),
                    map.position_from([state[0], state[1]]),
                    map.signed_from([state[2], state[3]], reg::WORD_SIGN_BIT),
                    map.signed_from([state[4], state[5]], reg::LOAD_SIGN_BIT),
                    f32::from(state[6]) / 10.0,
                    state[7],
                    if state[10] != 0 { "yes" } else { "no" },
                    flags
                )?,
                Err(BringupError::NoAnswer { .. }) => writeln!(out, "{:>3} no answer", id.get())?,
                Err(BringupError::Collision { .. }) => {
                    writeln!(
                        out,
                        "{:>3} collision: several servos answer to this id",
                        id.get()
                    )?;
                }
                Err(other) => return Err(other.into()),
            }
        }
        out.flush()?;
        n_refreshes += 1;
        let elapsed = tick.elapsed();
        if elapsed < options.period {
            // Sleep in short slices so Ctrl-C stops promptly.
            let wake = tick + options.period;
            while Instant::now() < wake && !stop.load(Ordering::Relaxed) {
                std::thread::sleep((wake - Instant::now()).min(Duration::from_millis(20)));
            }
        }
    }
    writeln!(out, "monitor stopped after {n_refreshes} refreshes")?;
    Ok(())
}
