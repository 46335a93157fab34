//! `asha-server check --config config/robot.toml`: opens every configured device and reports,
//! per bus and per joint, missing or extra ids, two servos on one id, a wrong model or series,
//! EEPROM angle limits that disagree with the URDF limits through the transmission, error bits,
//! and a missing calibration; the caller exits non-zero when anything is wrong, so it can gate
//! `run`.

use std::io::Write;
use std::path::Path;
use std::time::Duration;

use super::port::{BringupError, BusPort, Probe};
use crate::config::hardware::{DevicePath, HardwareConfig, ServoPlacement, ZeroOffset};
use crate::config::robot::RobotConfig;
use crate::devices::maestro::driver::MaestroBoard;
use crate::devices::servo::reg;
use crate::devices::servo::{MAX_SERVO_ID, ServoId};

/// The outcome of a check: how many problems were reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CheckSummary {
    /// Things that are wrong (each printed as one `FAIL` line).
    pub problems: usize,
    /// Servos that answered as configured.
    pub servos_ok: usize,
}

/// Runs the check and prints one line per finding.
pub fn check(config: &Path, out: &mut dyn Write) -> anyhow::Result<CheckSummary> {
    let robot = RobotConfig::load(config)?;
    let hardware = &robot.hardware;
    let mut summary = CheckSummary::default();
    let calibration = check_calibration(&robot, out, &mut summary)?;
    for bus in &hardware.buses {
        let DevicePath::Port(path) = &bus.path else {
            writeln!(out, "bus {}: emulated, nothing to check", bus.name)?;
            continue;
        };
        writeln!(out, "bus {} ({path} at {} baud)", bus.name, bus.baud)?;
        // At least the tools' default wait: a check must not call a slow adapter's servo missing.
        let timeout = bus.options.timeout_margin.max(Duration::from_millis(5));
        let mut port = match BusPort::open(path, bus.baud, timeout, bus.options.retries) {
            Ok(port) => port,
            Err(error) => {
                fail(out, &mut summary, &format!("  FAIL  {error}"))?;
                continue;
            }
        };
        let placements = hardware.servos_on(&bus.name);
        for placement in &placements {
            check_servo(
                &mut port,
                hardware,
                placement,
                &calibration,
                out,
                &mut summary,
            )?;
        }
        drop(port);
        // Extra ids: one quick ping each (no retries).
        let mut quick = match BusPort::open(path, bus.baud, timeout, 0) {
            Ok(port) => port,
            Err(error) => {
                fail(out, &mut summary, &format!("  FAIL  {error}"))?;
                continue;
            }
        };
        for raw in 0..=MAX_SERVO_ID {
            if placements
                .iter()
                .any(|placement| placement.spec.id.get() == raw)
            {
                continue;
            }
            let id = ServoId::new(raw)?;
            match quick.probe(id)? {
                Probe::Silent => {}
                Probe::Collision => fail(
                    out,
                    &mut summary,
                    &format!(
                        "  FAIL  extra id {raw}: several servos answer, none is in {}",
                        hardware.file.display()
                    ),
                )?,
                Probe::Answered(_) => {
                    let model = quick
                        .identify(id, None)
                        .map(|identity| format!("{} ({})", identity.model, identity.series))
                        .unwrap_or_else(|_| "unknown model".to_owned());
                    fail(
                        out,
                        &mut summary,
                        &format!(
                            "  FAIL  extra id {raw}: a {model} answers but {} has no servo {raw} on {}",
                            hardware.file.display(),
                            bus.name
                        ),
                    )?;
                }
            }
        }
    }
    for board in &hardware.maestros {
        let DevicePath::Port(path) = &board.path else {
            writeln!(out, "maestro {}: emulated, nothing to check", board.name)?;
            continue;
        };
        let outputs = hardware.outputs_on(&board.name);
        match MaestroBoard::open(path, &outputs).and_then(|mut board| board.get_errors()) {
            Ok(0) => writeln!(out, "maestro {} ({path}): ok", board.name)?,
            Ok(errors) => fail(
                out,
                &mut summary,
                &format!(
                    "  FAIL  maestro {} ({path}) reports errors 0x{errors:04X}",
                    board.name
                ),
            )?,
            Err(error) => fail(
                out,
                &mut summary,
                &format!("  FAIL  maestro {} ({path}): {error}", board.name),
            )?,
        }
    }
    writeln!(
        out,
        "check: {} servo(s) ok, {} problem(s)",
        summary.servos_ok, summary.problems
    )?;
    Ok(summary)
}

fn fail(out: &mut dyn Write, summary: &mut CheckSummary, line: &str) -> std::io::Result<()> {
    summary.problems += 1;
    writeln!(out, "{line}")
}

fn check_calibration(
    robot: &RobotConfig,
    out: &mut dyn Write,
    summary: &mut CheckSummary,
) -> anyhow::Result<Option<Vec<ZeroOffset>>> {
    let Some(file) = &robot.calibration_file else {
        fail(
            out,
            summary,
            "  FAIL  calibration: robot.toml names no calibration file (add calibration = \"calibration.toml\" and run `asha-server calibrate`)",
        )?;
        return Ok(None);
    };
    if !file.exists() {
        fail(
            out,
            summary,
            &format!(
                "  FAIL  calibration: {} does not exist (record it with `asha-server calibrate --config {}`)",
                file.display(),
                robot.file.display()
            ),
        )?;
        return Ok(None);
    }
    let entries = crate::config::hardware::read_calibration(file)?;
    writeln!(
        out,
        "calibration {}: {} zero offset(s)",
        file.display(),
        entries.len()
    )?;
    Ok(Some(entries))
}

fn check_servo(
    port: &mut BusPort,
    hardware: &HardwareConfig,
    placement: &ServoPlacement,
    calibration: &Option<Vec<ZeroOffset>>,
    out: &mut dyn Write,
    summary: &mut CheckSummary,
) -> anyhow::Result<()> {
    let id = placement.spec.id;
    let label = &placement.label;
    let prefix = format!("{label} (id {id})");
    let flags = match port.probe(id)? {
        Probe::Answered(flags) => flags,
        Probe::Silent => {
            return Ok(fail(
                out,
                summary,
                &format!("  FAIL  {prefix}: missing, does not answer"),
            )?);
        }
        Probe::Collision => {
            return Ok(fail(
                out,
                summary,
                &format!("  FAIL  {prefix}: several servos answer to this id"),
            )?);
        }
    };
    let mut problems = Vec::new();
    if !flags.is_empty() {
        problems.push(format!("error bits {flags}"));
    }
    let identity = match port.identify(id, None) {
        Ok(identity) => identity,
        Err(BringupError::NoAnswer { .. } | BringupError::Collision { .. }) => {
            return Ok(fail(
                out,
                summary,
                &format!("  FAIL  {prefix}: answers a ping but not a read"),
            )?);
        }
        Err(other) => return Err(other.into()),
    };
    let model_known = reg::identify_model(identity.model_raw).is_some();
    if model_known && identity.series != placement.spec.series {
        problems.push(format!(
            "series {} but configured {}",
            identity.series, placement.spec.series
        ));
    }
    if model_known && !identity.model.eq_ignore_ascii_case(&placement.model) {
        problems.push(format!(
            "model {} but configured {}",
            identity.model, placement.model
        ));
    }
    let map = placement.spec.series.map();
    let (bytes, _) = port.read(id, reg::MIN_ANGLE_LIMIT, 4)?;
    let min = i32::from(map.word_from([bytes[0], bytes[1]]));
    let max = i32::from(map.word_from([bytes[2], bytes[3]]));
    let mut limits_note = format!("limits {min}-{max}");
    if placement.multi_turn {
        if (min, max) != (0, 0) {
            problems.push(format!(
                "EEPROM angle limits {min}-{max}, but the joint is multi-turn and needs 0/0 (bus write min_angle_limit/max_angle_limit 0 --yes)"
            ));
        }
    } else if let Some(joint) = hardware
        .joints
        .iter()
        .find(|joint| joint.servo.bus == placement.bus && joint.servo.spec.id == id)
    {
        let limits = joint.transmission.limits;
        let a = joint.transmission.to_ticks(limits.lower_rad)?.get();
        let b = joint.transmission.to_ticks(limits.upper_rad)?.get();
        let (low, high) = (a.min(b), a.max(b));
        limits_note = format!("limits {min}-{max} cover the URDF range {low}-{high}");
        if low < min || high > max {
            problems.push(format!(
                "EEPROM angle limits {min}-{max} do not cover the URDF range {low}-{high} ticks (the joint could not reach its limits)"
            ));
        }
    }
    // A missing file was reported once already.
    if let Some(calibration) = calibration
        && !calibration
            .iter()
            .any(|entry| entry.bus == placement.bus && entry.id == id)
    {
        problems.push("no zero offset in the calibration file (asha-server calibrate)".to_owned());
    }
    if problems.is_empty() {
        summary.servos_ok += 1;
        writeln!(
            out,
            "  ok    {prefix}: {} ({}), {limits_note}",
            identity.model, identity.series
        )?;
    } else {
        for problem in problems {
            fail(out, summary, &format!("  FAIL  {prefix}: {problem}"))?;
        }
    }
    Ok(())
}
