//! The operator streams of an MCAP recording made by `asha-server record` (docs/recording.md):
//! channels `operator/trackers`, `operator/hmd`, `operator/gloves`, `operator/pedals` and
//! `operator/face`, JSON protocol messages, timed by their log time (when the recorder received
//! them). Pure: bytes in, checked entries out.
//!
//! Every message goes through the protocol decoder (version and value checks) before it can be
//! replayed; messages that fail are skipped and counted. A recording whose recorder was killed is
//! read up to its last complete chunk. Other channels (robot streams, audio, commands) are ignored.

use std::time::Duration;

use asha_protocol::codec::{Message, decode};
use asha_protocol::key::Stream;
use asha_protocol::operator_to_robot::{FaceFrame, GloveFrame, HmdPose, PedalFrame, TrackerFrame};

use super::{ReplayEntry, ReplayError, ReplayPayload};
use crate::bridge::schema::OperatorSample;

/// The first bytes of every MCAP file.
pub const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// What reading a recording found besides the entries.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordingNotes {
    /// Operator messages skipped because they did not decode (another protocol major version,
    /// malformed or out-of-range values).
    pub skipped: u64,
    /// Why reading stopped early (a truncated or killed recording), if it did.
    pub truncated: Option<String>,
}

/// Whether `bytes` start like an MCAP file.
pub fn is_mcap(bytes: &[u8]) -> bool {
    bytes.starts_with(MCAP_MAGIC)
}

fn stream_of(topic: &str) -> Option<Stream> {
    match topic {
        "operator/trackers" => Some(Stream::Trackers),
        "operator/hmd" => Some(Stream::Hmd),
        "operator/gloves" => Some(Stream::Gloves),
        "operator/pedals" => Some(Stream::Pedals),
        "operator/face" => Some(Stream::Face),
        _ => None,
    }
}

fn sample(stream: Stream, data: &[u8]) -> Option<OperatorSample> {
    fn checked<M: Message>(data: &[u8]) -> Option<M> {
        decode::<M>(data).ok()
    }
    match stream {
        Stream::Trackers => checked::<TrackerFrame>(data).map(OperatorSample::Trackers),
        Stream::Hmd => checked::<HmdPose>(data).map(OperatorSample::Hmd),
        Stream::Gloves => checked::<GloveFrame>(data).map(OperatorSample::Gloves),
        Stream::Pedals => checked::<PedalFrame>(data).map(OperatorSample::Pedals),
        Stream::Face => checked::<FaceFrame>(data).map(OperatorSample::Face),
        _ => None,
    }
}

/// Reads the operator entries of the MCAP recording `bytes`, in log-time order, offsets from the
/// first one.
///
/// The mcap crate (0.26) overflows an addition on some corrupt record lengths (a panic in debug
/// builds); such a panic is caught here and reported as an unreadable recording.
pub fn parse(bytes: &[u8]) -> Result<(Vec<ReplayEntry>, RecordingNotes), ReplayError> {
    std::panic::catch_unwind(|| parse_checked(bytes)).unwrap_or_else(|_| {
        Err(ReplayError::Mcap {
            reason: "corrupt record (the MCAP reader gave up)".to_owned(),
        })
    })
}

fn parse_checked(bytes: &[u8]) -> Result<(Vec<ReplayEntry>, RecordingNotes), ReplayError> {
    let stream = mcap::MessageStream::new(bytes).map_err(|error| ReplayError::Mcap {
        reason: error.to_string(),
    })?;
    let mut notes = RecordingNotes::default();
    let mut timed = Vec::new();
    let mut messages = 0u64;
    for message in stream {
        let message = match message {
            Ok(message) => message,
            Err(error) if messages == 0 && timed.is_empty() => {
                return Err(ReplayError::Mcap {
                    reason: error.to_string(),
                });
            }
            Err(error) => {
                notes.truncated = Some(error.to_string());
                break;
            }
        };
        messages += 1;
        let Some(stream) = stream_of(&message.channel.topic) else {
            continue;
        };
        if message.channel.message_encoding != "json" {
            notes.skipped += 1;
            continue;
        }
        match sample(stream, &message.data) {
            Some(sample) => timed.push((message.log_time, sample)),
            None => notes.skipped += 1,
        }
    }
    if timed.is_empty() {
        return Err(ReplayError::NoOperatorStreams {
            messages,
            skipped: notes.skipped,
        });
    }
    // The recorder writes in arrival order; a stable sort keeps it for equal times.
    timed.sort_by_key(|(log_time, _)| *log_time);
    let first = timed[0].0;
    let entries = timed
        .into_iter()
        .map(|(log_time, sample)| ReplayEntry {
            offset: Duration::from_nanos(log_time - first),
            stream: sample.stream(),
            payload: ReplayPayload::Sample(Box::new(sample)),
        })
        .collect();
    Ok((entries, notes))
}

#[cfg(test)]
mod tests;
