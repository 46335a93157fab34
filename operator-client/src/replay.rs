//! Replay of recorded operator input: the JSON-lines files that `--record-bridge FILE` writes.
//!
//! Each line is `{"rx_us": <station time the datagram arrived, µs>, "datagram": <bridge message>}`.
//! Parsing is pure and checks the whole file up front (every datagram through the bridge schema,
//! times non-decreasing), so a bad file fails at start-up with its line number.
//! Playing keeps the recorded spacing and stamps each sample with the replay time.
//! MCAP recordings of the server are not read yet (they belong to the recording issue).

use std::time::Duration;

use asha_protocol::key::Stream;
use tokio::sync::mpsc;

use crate::bridge::schema::{OperatorSample, ParseContext, Rejection, parse_value};
use crate::config::BridgeFrame;
use crate::link::now_us;

/// Why a replay file was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReplayError {
    /// The file could not be read.
    #[error("cannot read replay file {path}: {source}")]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A line is not `{"rx_us": …, "datagram": {…}}`.
    #[error("replay line {line}: {reason}")]
    BadLine {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A datagram fails the bridge schema.
    #[error("replay line {line}: {source}")]
    Rejected {
        /// 1-based line number.
        line: usize,
        /// The bridge's reason.
        source: Rejection,
    },
    /// Time goes backwards.
    #[error("replay line {line}: rx_us goes backwards")]
    Backwards {
        /// 1-based line number.
        line: usize,
    },
    /// No entries.
    #[error("replay file has no entries")]
    Empty,
}

/// One recorded datagram.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayEntry {
    /// Time since the first entry.
    pub offset: Duration,
    /// The stream it feeds.
    pub stream: Stream,
    /// The datagram without its `stamp_us` (it is stamped again when played).
    pub datagram: serde_json::Value,
}

/// A parsed, checked recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    entries: Vec<ReplayEntry>,
    frame: BridgeFrame,
}

impl Replay {
    /// Parses and checks a JSON-lines recording whose poses use `frame`.
    pub fn parse(text: &str, frame: BridgeFrame) -> Result<Replay, ReplayError> {
        let mut entries = Vec::new();
        let mut first_us = None;
        let mut last_us = 0;
        for (index, line) in text.lines().enumerate() {
            let line_no = index + 1;
            if line.trim().is_empty() {
                continue;
            }
            let bad = |reason: String| ReplayError::BadLine {
                line: line_no,
                reason,
            };
            let value: serde_json::Value =
                serde_json::from_str(line).map_err(|error| bad(error.to_string()))?;
            let rx_us = value
                .get("rx_us")
                .and_then(|rx| rx.as_u64())
                .ok_or_else(|| bad("missing unsigned integer rx_us".into()))?;
            let mut datagram = value
                .get("datagram")
                .filter(|datagram| datagram.is_object())
                .cloned()
                .ok_or_else(|| bad("missing object datagram".into()))?;
            if let Some(object) = datagram.as_object_mut() {
                object.remove("stamp_us");
            }
            if rx_us < last_us {
                return Err(ReplayError::Backwards { line: line_no });
            }
            last_us = rx_us;
            let first = *first_us.get_or_insert(rx_us);
            let sample =
                parse_value(datagram.clone(), &context(frame, rx_us)).map_err(|source| {
                    ReplayError::Rejected {
                        line: line_no,
                        source,
                    }
                })?;
            entries.push(ReplayEntry {
                offset: Duration::from_micros(rx_us - first),
                stream: sample.stream(),
                datagram,
            });
        }
        if entries.is_empty() {
            return Err(ReplayError::Empty);
        }
        Ok(Replay { entries, frame })
    }

    /// Reads and parses a file.
    pub fn load(path: &std::path::Path, frame: BridgeFrame) -> Result<Replay, ReplayError> {
        let text = std::fs::read_to_string(path).map_err(|source| ReplayError::Read {
            path: path.to_owned(),
            source,
        })?;
        Replay::parse(&text, frame)
    }

    /// The entries, in order.
    pub fn entries(&self) -> &[ReplayEntry] {
        &self.entries
    }

    /// Time from the first to the last entry.
    pub fn duration(&self) -> Duration {
        self.entries
            .last()
            .map(|entry| entry.offset)
            .unwrap_or_default()
    }

    /// Entry `index` as a sample stamped `stamp_us`.
    pub fn sample(&self, index: usize, stamp_us: u64) -> Option<OperatorSample> {
        let entry = self.entries.get(index)?;
        parse_value(entry.datagram.clone(), &context(self.frame, stamp_us)).ok()
    }

    /// Plays the recording into `samples` (only streams `wanted` accepts), once or forever.
    pub async fn play(
        self,
        repeat: bool,
        wanted: impl Fn(Stream) -> bool,
        samples: mpsc::Sender<OperatorSample>,
    ) {
        loop {
            let start = tokio::time::Instant::now();
            for (index, entry) in self.entries.iter().enumerate() {
                if !wanted(entry.stream) {
                    continue;
                }
                tokio::time::sleep_until(start + entry.offset).await;
                if let Some(sample) = self.sample(index, now_us())
                    && samples.send(sample).await.is_err()
                {
                    return;
                }
            }
            if !repeat {
                return;
            }
            // Keep the spacing of the last sample before starting again.
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}

fn context(frame: BridgeFrame, now_us: u64) -> ParseContext {
    ParseContext {
        frame,
        now_us,
        max_skew_us: u64::MAX,
    }
}

#[cfg(test)]
mod tests;
