//! `asha-operator`: command-line entry point.
//!
//! Run with `cargo run --release -p asha-operator -- --help`.

fn main() -> std::process::ExitCode {
    std::process::ExitCode::SUCCESS
}
