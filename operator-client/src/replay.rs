//! Replay of recorded operator input, from either of two formats (told apart by the MCAP magic):
//!
//! - the JSON-lines files that `--record-bridge FILE` writes: each line is
//!   `{"rx_us": <station time the datagram arrived, µs>, "datagram": <bridge message>}`;
//! - MCAP recordings made by `asha-server record` ([`recording`]): their `operator/*` channels.
//!
//! Parsing is pure and checks the whole file up front (every datagram through the bridge schema,
//! times non-decreasing; every MCAP message through the protocol decoder), so a bad file fails at
//! start-up with its line number or reason.
//! Playing keeps the recorded spacing and stamps each sample with the replay time.

pub mod recording;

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
    /// The file is neither UTF-8 JSON lines nor an MCAP recording.
    #[error(
        "replay file {path} is neither a JSON-lines bridge recording nor an MCAP recording (no MCAP magic)"
    )]
    UnknownFormat {
        /// The file.
        path: std::path::PathBuf,
    },
    /// The MCAP recording could not be read.
    #[error("MCAP recording unreadable: {reason}")]
    Mcap {
        /// The reader's message.
        reason: String,
    },
    /// The MCAP recording has no operator message that decodes.
    #[error(
        "MCAP recording has no replayable operator stream (operator/trackers, hmd, gloves, pedals, face): {messages} messages read, {skipped} operator messages did not decode"
    )]
    NoOperatorStreams {
        /// Messages read.
        messages: u64,
        /// Operator messages that did not decode.
        skipped: u64,
    },
}

/// What an entry replays.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayPayload {
    /// A bridge datagram without its `stamp_us` (it is stamped again when played).
    Datagram(serde_json::Value),
    /// A decoded protocol message from an MCAP recording (stamped again when played).
    Sample(Box<OperatorSample>),
}

/// One recorded datagram.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayEntry {
    /// Time since the first entry.
    pub offset: Duration,
    /// The stream it feeds.
    pub stream: Stream,
    /// What it replays.
    pub payload: ReplayPayload,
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
                payload: ReplayPayload::Datagram(datagram),
            });
        }
        if entries.is_empty() {
            return Err(ReplayError::Empty);
        }
        Ok(Replay { entries, frame })
    }

    /// Parses the operator streams of an MCAP recording (poses are already in the robot's
    /// frame; `frame` is kept for the JSON-lines case only).
    pub fn parse_mcap(
        bytes: &[u8],
        frame: BridgeFrame,
    ) -> Result<(Replay, recording::RecordingNotes), ReplayError> {
        let (entries, notes) = recording::parse(bytes)?;
        Ok((Replay { entries, frame }, notes))
    }

    /// Reads and parses a file: an MCAP recording when it starts with the MCAP magic, JSON lines
    /// otherwise.
    pub fn load(path: &std::path::Path, frame: BridgeFrame) -> Result<Replay, ReplayError> {
        let bytes = std::fs::read(path).map_err(|source| ReplayError::Read {
            path: path.to_owned(),
            source,
        })?;
        if recording::is_mcap(&bytes) {
            let (replay, notes) = Replay::parse_mcap(&bytes, frame)?;
            if notes.skipped > 0 {
                tracing::warn!(
                    skipped = notes.skipped,
                    "replay: operator messages of the recording that did not decode are skipped"
                );
            }
            if let Some(reason) = &notes.truncated {
                tracing::warn!(
                    "replay: incomplete recording ({reason}); replaying what was read ({:.1} s)",
                    replay.duration().as_secs_f64()
                );
            }
            return Ok(replay);
        }
        let text = String::from_utf8(bytes).map_err(|_| ReplayError::UnknownFormat {
            path: path.to_owned(),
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
        match &entry.payload {
            ReplayPayload::Datagram(datagram) => {
                parse_value(datagram.clone(), &context(self.frame, stamp_us)).ok()
            }
            ReplayPayload::Sample(sample) => {
                let mut sample = OperatorSample::clone(sample);
                sample.header_mut().stamp_us = stamp_us;
                Some(sample)
            }
        }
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
