//! `asha-server`: command-line entry point.
//!
//! Run with `cargo run --release -p asha-server -- --help`.
//! Each subcommand lives in the library; this file only parses flags and maps errors to exit codes.

use std::io::Write;

use anyhow::Context;
use asha_server::app::shutdown::Shutdown;
use asha_server::sim;
use clap::{Parser, Subcommand};

/// The asha robot-side teleoperation server.
#[derive(Debug, Parser)]
#[command(name = "asha-server", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a robot from a configuration file (real or emulated buses, per the hardware file).
    Run {
        /// Robot configuration.
        #[arg(long, value_name = "FILE", default_value = "config/robot.toml")]
        config: std::path::PathBuf,
        /// Replace the Zenoh listen endpoints.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Run every bus and Maestro on the in-process emulators.
        #[arg(long)]
        emulate: bool,
    },
    /// Measure operator-publish-to-servo-write latency, loop jitter, CPU and RSS (release build).
    BenchRuntime {
        /// Measurement time, seconds (after a 4 s warm-up).
        #[arg(long, default_value_t = 20.0)]
        duration_s: f64,
        /// The asha-operator binary (default: next to this one).
        #[arg(long, value_name = "FILE")]
        operator: Option<std::path::PathBuf>,
        /// Override `[ik] lookahead_steps` (0 = no look-ahead).
        #[arg(long)]
        lookahead_steps: Option<usize>,
        /// Override `[retarget] follow_operator_elbow` with true.
        #[arg(long)]
        elbow_follow: bool,
        /// Override `[ik] best_effort_orientation_m_per_rad` (1 = the plain pose error).
        #[arg(long, value_name = "M_PER_RAD")]
        best_effort_orientation: Option<f64>,
    },
    /// Measure audio mouth-to-ear latency through the jitter buffer against a separate
    /// asha-operator process (release build).
    #[cfg(feature = "media")]
    BenchAudio {
        /// Measurement time, seconds (after a 4 s warm-up).
        #[arg(long, default_value_t = 20.0)]
        duration_s: f64,
        /// The asha-operator binary (default: next to this one).
        #[arg(long, value_name = "FILE")]
        operator: Option<std::path::PathBuf>,
    },
    /// Run the whole system on this machine: emulated robot plus a scripted operator.
    Demo {
        /// Zenoh endpoint the robot listens on.
        #[arg(long, value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
        listen: String,
        /// Stop after this many seconds.
        #[arg(long)]
        duration_s: Option<f64>,
        /// Scripted motion: wave, reach, grasp, drive or demo.
        #[arg(long, default_value = "demo")]
        script: String,
        /// Robot only: drive it with an external operator.
        #[arg(long)]
        no_operator: bool,
    },
    /// Time one control-law step on a 43-joint example robot.
    LawBench {
        /// Number of steps to time.
        #[arg(long, default_value_t = 100_000)]
        steps: u64,
    },
    /// Benchmark the IK solvers on a URDF chain, or generate a targets file (`--generate N`).
    IkBench(asha_server::tools::ik_bench::IkBenchArgs),
    /// Emulate a Feetech servo bus on a pseudo-terminal linked at PATH until SIGTERM.
    SimBus {
        /// Symlink to create (removed on exit).
        #[arg(long, value_name = "PATH")]
        link: std::path::PathBuf,
        /// Servo series: sts, scs or smcl.
        #[arg(long)]
        series: String,
        /// Servo IDs, A-B inclusive.
        #[arg(long, value_name = "A-B")]
        ids: String,
        /// Bus baud rate (paces the emulated wire).
        #[arg(long, default_value_t = 1_000_000)]
        baud: u32,
        /// Probability of dropping a reply.
        #[arg(long, default_value_t = 0.0)]
        drop: f64,
        /// Probability of corrupting a reply.
        #[arg(long, default_value_t = 0.0)]
        corrupt: f64,
    },
    /// Emulate a Pololu Mini Maestro 24 command port on a pseudo-terminal until SIGTERM.
    SimMaestro {
        /// Symlink to create (removed on exit).
        #[arg(long, value_name = "PATH")]
        link: std::path::PathBuf,
    },
    /// Record every servo's present position as its zero offset (robot held in the zero pose).
    CalibrateZero {
        /// Hardware description.
        #[arg(long, value_name = "FILE", default_value = "config/hardware.toml")]
        hardware: std::path::PathBuf,
        /// Calibration file to write.
        #[arg(long, value_name = "FILE", default_value = "config/calibration.toml")]
        out: std::path::PathBuf,
    },
}

/// Runs the blocking `serve` until it returns; Ctrl-C or SIGTERM sets the flag it polls.
fn serve_until_signal(
    serve: impl FnOnce(&std::sync::atomic::AtomicBool) -> anyhow::Result<()> + Send + 'static,
) -> anyhow::Result<()> {
    runtime()?.block_on(async {
        let shutdown = Shutdown::new();
        shutdown.cancel_on_signals();
        let flag = shutdown.clone();
        tokio::task::spawn_blocking(move || serve(flag.flag()))
            .await
            .context("the emulator thread panicked")?
    })
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")
}

fn init_logging() {
    asha_operator::report::init_logging(std::io::stderr);
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            config,
            listen,
            emulate,
        } => {
            init_logging();
            let mut robot = asha_server::config::robot::RobotConfig::load(&config)?;
            if !listen.is_empty() {
                robot.zenoh.listen = listen;
            }
            if emulate {
                robot.hardware = robot.hardware.with_all_emulated();
            }
            runtime()?.block_on(asha_server::app::run(robot))
        }
        #[cfg(feature = "media")]
        Command::BenchAudio {
            duration_s,
            operator,
        } => {
            if !(duration_s.is_finite() && duration_s > 0.0) {
                anyhow::bail!("--duration-s must be a positive number of seconds");
            }
            let report = runtime()?.block_on(asha_server::tools::bench_audio::run(
                std::time::Duration::from_secs_f64(duration_s),
                operator,
            ))?;
            writeln!(
                std::io::stdout().lock(),
                "{}",
                serde_json::to_string_pretty(&report)?
            )
            .context("writing the report")?;
            Ok(())
        }
        Command::BenchRuntime {
            duration_s,
            operator,
            lookahead_steps,
            elbow_follow,
            best_effort_orientation,
        } => {
            if !(duration_s.is_finite() && duration_s > 0.0) {
                anyhow::bail!("--duration-s must be a positive number of seconds");
            }
            let options = asha_server::tools::bench_runtime::RuntimeBenchOptions {
                duration: std::time::Duration::from_secs_f64(duration_s),
                operator,
                lookahead_steps,
                elbow_follow,
                best_effort_orientation_m_per_rad: best_effort_orientation,
            };
            let report = runtime()?.block_on(asha_server::tools::bench_runtime::run(options))?;
            writeln!(
                std::io::stdout().lock(),
                "{}",
                serde_json::to_string_pretty(&report)?
            )
            .context("writing the report")?;
            Ok(())
        }
        Command::Demo {
            listen,
            duration_s,
            script,
            no_operator,
        } => {
            init_logging();
            let duration = match duration_s {
                Some(seconds) if seconds.is_finite() && seconds > 0.0 => {
                    Some(std::time::Duration::from_secs_f64(seconds))
                }
                Some(seconds) => anyhow::bail!(
                    "--duration-s must be a positive number of seconds, not {seconds}"
                ),
                None => None,
            };
            let script = script
                .parse()
                .map_err(|error| anyhow::anyhow!("--script: {error}"))?;
            let options = asha_server::app::demo::DemoOptions {
                listen,
                duration,
                script,
                no_operator,
            };
            runtime()?.block_on(asha_server::app::demo::run(options, &mut std::io::stdout()))
        }
        Command::LawBench { steps } => {
            let report = asha_server::tools::law_bench::run_law_bench(steps)
                .context("control-law bench failed")?;
            writeln!(std::io::stdout().lock(), "{report}").context("writing the report")?;
            Ok(())
        }
        Command::IkBench(args) => {
            asha_server::tools::ik_bench::run(&args, &mut std::io::stdout().lock())
        }
        Command::SimBus {
            link,
            series,
            ids,
            baud,
            drop,
            corrupt,
        } => {
            let options = sim::pty::SimBusOptions {
                link,
                series: sim::pty::parse_series(&series)?,
                ids: sim::pty::parse_id_range(&ids)?,
                baud,
                drop,
                corrupt,
            };
            serve_until_signal(move |stop| {
                sim::pty::run_sim_bus(&options, stop, &mut std::io::stdout())
                    .context("sim-bus failed")
            })
        }
        Command::SimMaestro { link } => serve_until_signal(move |stop| {
            sim::pty::run_sim_maestro(&link, stop, &mut std::io::stdout())
                .context("sim-maestro failed")
        }),
        Command::CalibrateZero { hardware, out } => {
            let clock = std::sync::Arc::new(sim::clock::RealClock::new());
            let offsets = asha_server::devices::open::calibrate_zero(&hardware, &out, clock)
                .context("calibration failed")?;
            eprintln!(
                "asha-server: recorded {} zero offsets in {}",
                offsets.len(),
                out.display()
            );
            Ok(())
        }
    }
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            use asha_operator::report::{ADDRESS_IN_USE, Hint, error_line};
            let hints = [Hint {
                when: ADDRESS_IN_USE,
                say: "another asha-server or demo holds that port: stop it, or choose another endpoint with --listen tcp/127.0.0.1:PORT",
            }];
            eprintln!("asha-server: {}", error_line(&error, &hints));
            std::process::ExitCode::FAILURE
        }
    }
}
