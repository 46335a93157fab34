//! `asha-server`: command-line entry point.
//!
//! Run with `cargo run --release -p asha-server -- --help`.
//! Each subcommand lives in the library; this file only parses flags and maps errors to exit codes.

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
    /// Benchmark the IK solvers on a URDF chain, or generate a targets file (`--generate N`).
    IkBench(asha_server::ik_bench::IkBenchArgs),
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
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
