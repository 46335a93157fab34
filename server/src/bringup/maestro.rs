//! `asha-server maestro scan|monitor|set`: one Pololu Maestro command port, through the same
//! driver as `run`: every channel's position (servo outputs in µs, inputs such as pads and
//! potentiometers in 0–1023 counts and volts), the error register, and one pulse set by hand.

use std::io::{IsTerminal, Write};
use std::ops::RangeInclusive;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;

use crate::devices::maestro::driver::{COMMAND_PORT_BAUD, MaestroBoard, MaestroError};
use crate::devices::maestro::packet::{Encoding, Framing};
use crate::devices::maestro::{Channel, QuarterMicros};
use crate::devices::servo::bus::BusError;

/// `asha-server maestro …`.
#[derive(Debug, Clone, clap::Args)]
pub struct MaestroArgs {
    #[command(subcommand)]
    command: MaestroCommand,
}

/// The command port.
#[derive(Debug, Clone, clap::Args)]
pub struct BoardArgs {
    /// The Maestro's command port (the first of its two ports), e.g. /dev/ttyACM0.
    #[arg(long, value_name = "PATH")]
    port: String,
    /// The board expects CRC-7 bytes (its serial setting "Enable CRC").
    #[arg(long)]
    crc: bool,
}

#[derive(Debug, Clone, clap::Subcommand)]
enum MaestroCommand {
    /// Every channel's position and the error register, once.
    Scan {
        #[command(flatten)]
        board: BoardArgs,
        /// Channels, A-B.
        #[arg(long, value_name = "A-B", default_value = "0-23")]
        channels: String,
    },
    /// The same as a live table until Ctrl-C.
    Monitor {
        #[command(flatten)]
        board: BoardArgs,
        /// Channels, A-B.
        #[arg(long, value_name = "A-B", default_value = "0-23")]
        channels: String,
        /// Refresh rate.
        #[arg(long, default_value_t = 5.0)]
        rate_hz: f64,
        /// Stop after N refreshes.
        #[arg(long, value_name = "N")]
        count: Option<u64>,
    },
    /// Set one servo channel's pulse (500–2500 µs, or 0 = off).
    Set {
        #[command(flatten)]
        board: BoardArgs,
        /// Channel.
        #[arg(long)]
        channel: u8,
        /// Pulse width, µs (0 switches the output off).
        #[arg(long, value_name = "US")]
        pulse_us: f64,
        /// Speed limit, (0.25 µs)/(10 ms); 0 = unlimited.
        #[arg(long, default_value_t = 20)]
        speed: u16,
    },
}

/// The pulse range `maestro set` accepts, µs.
pub const PULSE_RANGE_US: RangeInclusive<f64> = 500.0..=2500.0;

/// Runs one Maestro command.
pub fn run(args: &MaestroArgs, stop: &AtomicBool, out: &mut dyn Write) -> anyhow::Result<()> {
    match &args.command {
        MaestroCommand::Scan { board, channels } => {
            let channels = parse_channels(channels)?;
            let mut maestro = open(board, &[])?;
            write_table(&mut maestro, &channels, out)
        }
        MaestroCommand::Monitor {
            board,
            channels,
            rate_hz,
            count,
        } => {
            if !(rate_hz.is_finite() && *rate_hz > 0.0 && *rate_hz <= 50.0) {
                anyhow::bail!("--rate-hz must be in (0, 50], got {rate_hz}");
            }
            let channels = parse_channels(channels)?;
            let mut maestro = open(board, &[])?;
            let period = Duration::from_secs_f64(1.0 / rate_hz);
            let redraw = std::io::stdout().is_terminal();
            let mut n_refreshes = 0u64;
            while !stop.load(Ordering::Relaxed) && count.is_none_or(|count| n_refreshes < count) {
                let tick = Instant::now();
                if redraw {
                    write!(out, "\x1b[H\x1b[2J")?;
                }
                writeln!(out, "{} (Ctrl-C stops)", board.port)?;
                write_table(&mut maestro, &channels, out)?;
                out.flush()?;
                n_refreshes += 1;
                let wake = tick + period;
                while Instant::now() < wake && !stop.load(Ordering::Relaxed) {
                    std::thread::sleep((wake - Instant::now()).min(Duration::from_millis(20)));
                }
            }
            writeln!(out, "monitor stopped after {n_refreshes} refreshes")?;
            Ok(())
        }
        MaestroCommand::Set {
            board,
            channel,
            pulse_us,
            speed,
        } => {
            let channel = Channel::new(*channel)?;
            if *pulse_us != 0.0 && !PULSE_RANGE_US.contains(pulse_us) {
                anyhow::bail!(
                    "--pulse-us {pulse_us} is outside {}-{} µs (0 switches the output off): refused",
                    PULSE_RANGE_US.start(),
                    PULSE_RANGE_US.end()
                );
            }
            let mut maestro = open(board, &[channel])?;
            maestro.set_speed(channel, *speed)?;
            maestro.set_target(channel, QuarterMicros::from_micros(*pulse_us))?;
            let position = maestro.get_position(channel)?;
            writeln!(
                out,
                "channel {}: target {pulse_us} µs (speed {speed}); now at {:.1} µs",
                channel.get(),
                f64::from(position) / 4.0
            )?;
            Ok(())
        }
    }
}

fn parse_channels(text: &str) -> anyhow::Result<Vec<Channel>> {
    let usage = || format!("--channels must be A-B within 0-23, got {text:?}");
    let (first, last) = text.split_once('-').unwrap_or((text, text));
    let first: u8 = first.trim().parse().with_context(usage)?;
    let last: u8 = last.trim().parse().with_context(usage)?;
    if first > last {
        anyhow::bail!(usage());
    }
    (first..=last)
        .map(|raw| Channel::new(raw).with_context(usage))
        .collect()
}

fn open(board: &BoardArgs, outputs: &[Channel]) -> anyhow::Result<MaestroBoard> {
    let mut maestro = MaestroBoard::open(&board.port, outputs).map_err(|error| match error {
        MaestroError::Bus(bus @ BusError::Open { .. }) => {
            anyhow::Error::new(super::port::open_error(&board.port, COMMAND_PORT_BAUD, bus))
        }
        other => anyhow::Error::new(other),
    })?;
    if board.crc {
        maestro.set_encoding(Encoding {
            framing: Framing::Compact,
            crc: true,
        });
    }
    let errors = maestro
        .get_errors()
        .with_context(|| format!("the Maestro on {} does not answer", board.port))?;
    if errors != 0 {
        anyhow::bail!(
            "the Maestro on {} reports errors 0x{errors:04X} (Maestro Control Center's Errors tab names the bits)",
            board.port
        );
    }
    Ok(maestro)
}

fn write_table(
    maestro: &mut MaestroBoard,
    channels: &[Channel],
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    writeln!(
        out,
        "{:>7} {:>6} {:>9} {:>7}",
        "channel", "raw", "pulse µs", "input V"
    )?;
    for channel in channels {
        let raw = maestro.get_position(*channel)?;
        // A servo output reports its pulse in quarter-µs; an input reports 0-1023 for 0-5 V.
        let (pulse, volts) = if raw > 1023 || raw == 0 {
            (format!("{:.1}", f64::from(raw) / 4.0), "-".to_owned())
        } else {
            (
                "-".to_owned(),
                format!("{:.2}", f64::from(raw) * 5.0 / 1023.0),
            )
        };
        writeln!(
            out,
            "{:>7} {:>6} {:>9} {:>7}",
            channel.get(),
            raw,
            pulse,
            volts
        )?;
    }
    let errors = maestro.get_errors()?;
    writeln!(out, "errors 0x{errors:04X}")?;
    Ok(())
}
