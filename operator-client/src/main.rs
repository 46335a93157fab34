//! `asha-operator`: command-line entry point of the operator station.
//!
//! Run with `cargo run --release -p asha-operator -- run` (the built-in `config/operator.toml`)
//! or `asha-operator run --config FILE`.
//! Each subcommand lives in the library; this file only parses flags and maps errors to exit codes.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use asha_operator::config::{self, Overrides, SourceKind};
use asha_operator::report;
use asha_operator::script::ScriptKind;
use asha_operator::station::{self, CalibrateOptions, RunOptions};
use clap::{Parser, Subcommand};

/// The asha operator station: VR devices to the robot, haptics and status back.
#[derive(Debug, Parser)]
#[command(name = "asha-operator", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Args)]
struct Common {
    /// The config file (default: the built-in copy of config/operator.toml, printed by
    /// `asha-operator default-config`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Robot id (replaces robot.id).
    #[arg(long)]
    robot: Option<String>,
    /// This station's client id (replaces client.id).
    #[arg(long)]
    client_id: Option<String>,
    /// Zenoh endpoint of the robot; repeat for several (replaces zenoh.connect).
    #[arg(long)]
    connect: Vec<String>,
    /// Bridge listen address (replaces bridge.listen).
    #[arg(long)]
    bridge_listen: Option<String>,
    /// Where haptic datagrams go (replaces bridge.haptics_to).
    #[arg(long)]
    haptics_to: Option<String>,
    /// JSON-lines file to replay (replaces replay.file).
    #[arg(long)]
    replay: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Connect to the robot and stream the operator's devices.
    Run {
        #[command(flatten)]
        common: Common,
        /// Every stream from this source: scripted, bridge, gamepad, replay or off.
        #[arg(long, value_parser = parse_source)]
        source_all: Option<SourceKind>,
        /// One stream's source, e.g. `--source pedals=gamepad`; repeatable, applied after --source-all.
        #[arg(long, value_parser = parse_stream_source)]
        source: Vec<(String, SourceKind)>,
        /// Script for scripted streams: wave, reach, grasp, drive or demo.
        #[arg(long)]
        script: Option<ScriptKind>,
        /// Print one summary line per second instead of the live view.
        #[arg(long)]
        no_tui: bool,
        /// Stop after this many seconds.
        #[arg(long)]
        duration_s: Option<f64>,
        /// Microphone → operator/audio: none, silence, tone:<Hz>, FILE.wav, device[:<name>].
        #[arg(long, value_name = "SOURCE")]
        audio_in: Option<String>,
        /// robot/audio → none, FILE.wav or device[:<name>].
        #[arg(long, value_name = "SINK")]
        audio_out: Option<String>,
        /// Append every accepted bridge datagram to this JSON-lines file.
        #[arg(long)]
        record_bridge: Option<PathBuf>,
        /// Decode no camera (`[video] cameras` ignored).
        #[arg(long)]
        no_video: bool,
        /// Show the first camera in a desktop window: side_by_side, left or off (overrides
        /// `[video] window`; needs the `window` feature).
        #[arg(long, value_name = "VIEW")]
        window: Option<String>,
        /// At the end, write the video numbers (glass-to-glass latency, decode time, counters)
        /// to this JSON file.
        #[arg(long, value_name = "FILE")]
        media_report: Option<PathBuf>,
    },
    /// Guided neutral/T-pose calibration: capture, compute, save and send to the robot.
    Calibrate {
        #[command(flatten)]
        common: Common,
        /// Where the calibration is written (JSON).
        #[arg(long)]
        out: PathBuf,
        /// Save only; do not send to the robot.
        #[arg(long)]
        no_send: bool,
        /// Where the trackers come from: bridge (a VR app), replay, or scripted (the scripted
        /// operator holds both poses); replaces sources.trackers.
        #[arg(long, value_parser = parse_source)]
        source: Option<SourceKind>,
    },
    /// Print the default configuration.
    DefaultConfig,
}

fn parse_source(name: &str) -> Result<SourceKind, String> {
    SourceKind::from_name(name)
        .ok_or_else(|| format!("unknown source {name:?} (scripted, bridge, gamepad, replay, off)"))
}

fn parse_stream_source(text: &str) -> Result<(String, SourceKind), String> {
    let (stream, source) = text
        .split_once('=')
        .ok_or_else(|| format!("{text:?} is not STREAM=SOURCE (e.g. pedals=gamepad)"))?;
    Ok((stream.to_owned(), parse_source(source)?))
}

fn overrides(common: &Common) -> Overrides {
    Overrides {
        robot: common.robot.clone(),
        client_id: common.client_id.clone(),
        connect: common.connect.clone(),
        bridge_listen: common.bridge_listen.clone(),
        haptics_to: common.haptics_to.clone(),
        replay: common.replay.clone(),
        ..Overrides::default()
    }
}

/// The config file at `--config`, or the built-in default.
fn load_config(
    common: &Common,
    overrides: &Overrides,
) -> Result<config::OperatorConfig, config::ConfigError> {
    match &common.config {
        Some(path) => config::load(path, overrides),
        None => config::load_builtin(overrides),
    }
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            common,
            source_all,
            source,
            script,
            no_tui,
            duration_s,
            record_bridge,
            no_video,
            window,
            media_report,
            audio_in,
            audio_out,
        } => {
            let overrides = Overrides {
                source_all,
                source,
                script,
                no_tui,
                record_bridge,
                no_video,
                window,
                audio_in,
                audio_out,
                ..overrides(&common)
            };
            let config = load_config(&common, &overrides)?;
            let duration = match duration_s {
                Some(seconds) if seconds.is_finite() && seconds > 0.0 => {
                    Some(Duration::from_secs_f64(seconds.min(1e9)))
                }
                Some(seconds) => anyhow::bail!("--duration-s {seconds} must be a positive number"),
                None => None,
            };
            let summary = runtime()?
                .block_on(async {
                    let options = RunOptions {
                        duration,
                        media_report,
                        ..RunOptions::default()
                    };
                    station::cancel_on_signals(options.shutdown.clone());
                    station::run(config, options).await
                })
                .context("operator station stopped")?;
            tracing::info!(?summary, "run finished");
            Ok(())
        }
        Command::Calibrate {
            common,
            out,
            no_send,
            source,
        } => {
            let overrides = Overrides {
                source: source
                    .map(|kind| vec![("trackers".to_owned(), kind)])
                    .unwrap_or_default(),
                ..overrides(&common)
            };
            let config = load_config(&common, &overrides)?;
            runtime()?
                .block_on(station::calibrate(
                    config,
                    CalibrateOptions {
                        out,
                        send: !no_send,
                    },
                ))
                .context("calibration failed")?;
            Ok(())
        }
        Command::DefaultConfig => {
            use std::io::Write;
            std::io::stdout()
                .write_all(config::DEFAULT_TOML.as_bytes())
                .context("cannot write to standard output")
        }
    }
}

fn main() -> std::process::ExitCode {
    report::init_logging(asha_operator::tui::log_writer);
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            // One line on standard error (the live view has restored the terminal by now).
            let hints = [
                report::Hint {
                    when: "cannot bind bridge socket",
                    say: "another station or VR app holds that port: choose another with --bridge-listen",
                },
                report::Hint {
                    when: report::ADDRESS_IN_USE,
                    say: "another process holds that port",
                },
            ];
            eprintln!("asha-operator: {}", report::error_line(&error, &hints));
            std::process::ExitCode::FAILURE
        }
    }
}
