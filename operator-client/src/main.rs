//! `asha-operator`: command-line entry point of the operator station.
//!
//! Run with `cargo run --release -p asha-operator -- run --config config/operator.toml`.
//! Each subcommand lives in the library; this file only parses flags and maps errors to exit codes.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use asha_operator::config::{self, Overrides, SourceKind};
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
    /// The config file (see config/operator.toml).
    #[arg(long)]
    config: PathBuf,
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
        /// Append every accepted bridge datagram to this JSON-lines file.
        #[arg(long)]
        record_bridge: Option<PathBuf>,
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
        } => {
            let overrides = Overrides {
                source_all,
                source,
                script,
                no_tui,
                record_bridge,
                ..overrides(&common)
            };
            let config = config::load(&common.config, &overrides)?;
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
        } => {
            let config = config::load(&common.config, &overrides(&common))?;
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
    tracing_subscriber::fmt()
        .with_writer(asha_operator::tui::log_writer)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn")),
        )
        .init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            tracing::error!("{error:#}");
            eprintln!("asha-operator: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
