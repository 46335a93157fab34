//! `RecordSettings`: where the robot's own recordings go and how they split (`[record]` of
//! robot.toml, built by `config`).

use std::path::PathBuf;

use super::writer::WriterOptions;

/// The robot-side recorder's settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSettings {
    /// The recordings folder (created at the first `start_recording` if missing; a relative
    /// path is relative to the server's working directory).
    pub dir: PathBuf,
    /// Chunking and splitting.
    pub writer: WriterOptions,
}

impl Default for RecordSettings {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("recordings"),
            writer: WriterOptions::default(),
        }
    }
}
