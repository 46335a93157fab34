//! Configuration loading (the only module that reads `config/*.toml`).

pub mod hardware;
