//! `asha-server`: command-line entry point.
//!
//! Run with `cargo run --release -p asha-server -- --help`.
//! Each subcommand lives in the library; this file only parses flags and maps errors to exit codes.

use std::io::Write;

use anyhow::Context;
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
    /// Time one control-law step on a 43-joint example robot.
    LawBench {
        /// Number of steps to time.
        #[arg(long, default_value_t = 100_000)]
        steps: u64,
    },
    /// Benchmark the IK solvers on a URDF chain, or generate a targets file (`--generate N`).
    IkBench(asha_server::ik_bench::IkBenchArgs),
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::LawBench { steps } => {
            let report = asha_server::control::bench::run_law_bench(steps)
                .context("control-law bench failed")?;
            writeln!(std::io::stdout().lock(), "{report}").context("writing the report")?;
            Ok(())
        }
        Command::IkBench(args) => asha_server::ik_bench::run(&args, &mut std::io::stdout().lock()),
    }
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("asha-server: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
