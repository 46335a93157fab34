//! `asha-server calibrate --config FILE [--joint NAME] [--sweep]`: guided zero offsets.
//!
//! Per servo: torque off, the user brings the joint to its zero mark and presses Enter, the
//! present position becomes its zero offset; every offset is validated against the joint
//! limits like `run` validates the file, and merged into the calibration file (entries of
//! other servos are kept). With `--sweep`, each calibrated joint then moves slowly and
//! load-limited to its lower and upper URDF limit and back to zero (after a `y`), confirming
//! direction and range. Answers come from the reader given (stdin), so tests pipe them.

use std::io::{BufRead, Write};
use std::path::Path;
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use super::bus::{JogOptions, JogTarget, jog};
use super::port::{BusPort, DEFAULT_TIMEOUT};
use crate::config::hardware::{
    DevicePath, HardwareConfig, ZeroOffset, apply_calibration_text, read_calibration,
    render_calibration, write_calibration,
};
use crate::config::robot::RobotConfig;
use crate::devices::servo::reg;

/// What `calibrate` does.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrateOptions {
    /// Only this joint (or wrist servo label, `R_wrist.a`); every servo when absent.
    pub joint: Option<String>,
    /// Offer a slow sweep through the limits after each zero.
    pub sweep: bool,
    /// Sweep speed, ticks/s.
    pub sweep_speed: u16,
    /// Sweep load limit, 0.1 %.
    pub max_load: u16,
}

/// Runs the guided calibration; returns the offsets recorded in this run.
pub fn calibrate(
    config: &Path,
    options: &CalibrateOptions,
    input: &mut dyn BufRead,
    out: &mut dyn Write,
    stop: &AtomicBool,
) -> anyhow::Result<Vec<ZeroOffset>> {
    let robot = RobotConfig::load(config)?;
    let file = robot.calibration_file.clone().with_context(|| {
        format!(
            "{} names no calibration file: add calibration = \"calibration.toml\"",
            config.display()
        )
    })?;
    // The nominal zeros of the hardware file, not the old calibration: limits are validated
    // against the new offsets.
    let hardware = HardwareConfig::load(&robot.hardware.file)?;
    let placements: Vec<_> = hardware
        .servos()
        .filter(|servo| {
            options
                .joint
                .as_deref()
                .is_none_or(|joint| servo.label == joint)
        })
        .cloned()
        .collect();
    if placements.is_empty() {
        let names: Vec<String> = hardware.servos().map(|servo| servo.label.clone()).collect();
        anyhow::bail!(
            "no servo drives {:?} (joints: {})",
            options.joint.as_deref().unwrap_or(""),
            names.join(", ")
        );
    }
    let mut offsets: Vec<ZeroOffset> = if file.exists() {
        read_calibration(&file)?
    } else {
        Vec::new()
    };
    let mut recorded = Vec::new();
    for placement in &placements {
        let Some(bus) = hardware.buses.iter().find(|bus| bus.name == placement.bus) else {
            continue;
        };
        let DevicePath::Port(path) = &bus.path else {
            writeln!(
                out,
                "{}: bus {} is emulated, skipped",
                placement.label, bus.name
            )?;
            continue;
        };
        let mut port = BusPort::open(path, bus.baud, DEFAULT_TIMEOUT, bus.options.retries)?;
        let id = placement.spec.id;
        let map = placement.spec.series.map();
        let torque_was_on = port.torque_on(id)?;
        port.set_torque(id, false)?;
        writeln!(
            out,
            "{} (bus {}, id {id}): torque is off. Bring the joint to its zero mark, then press Enter (s Enter skips, q Enter stops).",
            placement.label, bus.name
        )?;
        out.flush()?;
        let answer = read_answer(input)?;
        let decision = match answer.as_deref() {
            None | Some("q") => Decision::Quit,
            Some("s") => Decision::Skip,
            Some(_) => Decision::Record,
        };
        if decision == Decision::Record {
            let (bytes, _) = port.read(id, reg::PRESENT_POSITION, 2)?;
            let zero_ticks = map.position_from([bytes[0], bytes[1]]);
            let entry = ZeroOffset {
                joint: placement.label.clone(),
                bus: bus.name.clone(),
                id,
                zero_ticks,
            };
            offsets.retain(|offset| !(offset.bus == entry.bus && offset.id == entry.id));
            offsets.push(entry.clone());
            // Validated as `run` will read it: the joint limits must still fit the servo.
            apply_calibration_text(&hardware, &render_calibration(&offsets), &file)?;
            write_calibration(&file, &offsets)?;
            writeln!(
                out,
                "{}: zero at {zero_ticks} ticks, saved in {}",
                placement.label,
                file.display()
            )?;
            recorded.push(entry);
        }
        if torque_was_on {
            // Hold where it is now, so torque never jumps to an old goal.
            let (bytes, _) = port.read(id, reg::PRESENT_POSITION, 2)?;
            port.write(id, reg::GOAL_POSITION, &bytes)?;
            port.set_torque(id, true)?;
        }
        if decision == Decision::Quit {
            writeln!(out, "stopped; {} offset(s) recorded", recorded.len())?;
            return Ok(recorded);
        }
        if decision == Decision::Record && options.sweep {
            sweep(
                &hardware, &file, placement, &mut port, options, input, out, stop,
            )?;
        }
    }
    writeln!(
        out,
        "calibrated {} servo(s); {} holds {} zero offset(s)",
        recorded.len(),
        file.display(),
        offsets.len()
    )?;
    Ok(recorded)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Decision {
    Record,
    Skip,
    Quit,
}

/// One trimmed line, or `None` at the end of input.
fn read_answer(input: &mut dyn BufRead) -> anyhow::Result<Option<String>> {
    let mut line = String::new();
    if input.read_line(&mut line).context("reading the answer")? == 0 {
        return Ok(None);
    }
    Ok(Some(line.trim().to_lowercase()))
}

#[allow(clippy::too_many_arguments)]
fn sweep(
    hardware: &HardwareConfig,
    file: &Path,
    placement: &crate::config::hardware::ServoPlacement,
    port: &mut BusPort,
    options: &CalibrateOptions,
    input: &mut dyn BufRead,
    out: &mut dyn Write,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let calibrated = crate::config::hardware::apply_calibration(hardware, file)?;
    let Some(joint) = calibrated
        .joints
        .iter()
        .find(|joint| joint.servo.bus == placement.bus && joint.servo.spec.id == placement.spec.id)
    else {
        writeln!(out, "{}: coupled wrist servo, no sweep", placement.label)?;
        return Ok(());
    };
    let limits = joint.transmission.limits;
    let lower = joint.transmission.to_ticks(limits.lower_rad)?.get();
    let upper = joint.transmission.to_ticks(limits.upper_rad)?.get();
    let zero = joint
        .transmission
        .to_ticks(0.0_f64.clamp(limits.lower_rad, limits.upper_rad))?
        .get();
    writeln!(
        out,
        "{}: sweep to the lower limit ({:.1}°, {lower} ticks), the upper ({:.1}°, {upper} ticks) and back at {} ticks/s, load limit {}? [y/N]",
        placement.label,
        limits.lower_rad.to_degrees(),
        limits.upper_rad.to_degrees(),
        options.sweep_speed,
        options.max_load
    )?;
    out.flush()?;
    if read_answer(input)?.as_deref() != Some("y") {
        writeln!(out, "{}: no sweep", placement.label)?;
        return Ok(());
    }
    let range = (lower.min(upper), lower.max(upper));
    for (name, target) in [("lower", lower), ("upper", upper), ("zero", zero)] {
        let jog_options = JogOptions {
            target: JogTarget::To(target),
            range,
            speed: options.sweep_speed,
            max_load: options.max_load,
            hold: false,
        };
        let report = jog(
            port,
            Some(placement.spec.series),
            placement.spec.id,
            &jog_options,
            stop,
        )
        .with_context(|| format!("{} sweep to its {name} limit", placement.label))?;
        writeln!(out, "{}: {name}: {report}", placement.label)?;
    }
    Ok(())
}
