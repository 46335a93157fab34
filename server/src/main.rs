//! `asha-server`: command-line entry point.
//!
//! Run with `cargo run --release -p asha-server -- --help`.

fn main() -> std::process::ExitCode {
    std::process::ExitCode::SUCCESS
}
