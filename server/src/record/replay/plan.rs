//! What a replay sends and when (pure): the selected messages of a recording with their offsets
//! from the recording's first message, topic patterns, and the time window.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use super::super::reader::{self, ChannelInfo, ReadError};
use super::super::writer::METADATA_NAME;
use super::media::Restore;

/// One message to send: `offset_ns` after the recording's first message (log time).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TimedMessage {
    /// Log time minus the recording's first log time, ns.
    pub offset_ns: u64,
    /// Topic (the key relative to the robot prefix).
    pub topic: Arc<str>,
    /// The recorded payload bytes.
    pub data: Vec<u8>,
}

/// The selected messages of a recording, in log-time order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Timeline {
    /// `robot_id` of the `asha` metadata record, if any.
    pub robot_id: Option<String>,
    /// The recording's first log time (any channel), ns since the epoch.
    pub first_ns: u64,
    /// The recording's span (all channels), ns.
    pub span_ns: u64,
    /// Selected messages.
    pub messages: Vec<TimedMessage>,
    /// Topics left out because their recorded bytes cannot be turned back into what was
    /// published (derived channels, a media channel without its geometry in the metadata).
    pub skipped_topics: Vec<String>,
    /// Media messages left out because they did not rebuild (a corrupt protobuf, an invalid
    /// frame), per topic; see [`super::media`].
    pub unrestorable: BTreeMap<String, u64>,
    /// Whether the file ended cleanly (false: a killed recorder; read up to its last chunk).
    pub complete: bool,
}

/// A topic pattern: comma-separated key expressions relative to the robot prefix, where `*` is
/// one whole segment and `**` any number of segments (`robot/joint_state`, `robot/*`,
/// `robot/video/**,robot/status`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicPattern {
    alternatives: Vec<Vec<String>>,
}

/// A pattern that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{pattern:?} is not a topic pattern: {reason}")]
pub struct PatternError {
    /// The pattern (shortened).
    pub pattern: String,
    /// Why.
    pub reason: &'static str,
}

impl TopicPattern {
    /// Parses `pattern`.
    pub fn parse(pattern: &str) -> Result<Self, PatternError> {
        let error = |reason| PatternError {
            pattern: pattern.chars().take(100).collect(),
            reason,
        };
        if pattern.len() > 1024 {
            return Err(error("longer than 1024 characters"));
        }
        let mut alternatives = Vec::new();
        for alternative in pattern.split(',').map(str::trim) {
            if alternative.is_empty() {
                return Err(error("an empty alternative"));
            }
            if alternative.starts_with("asha/") {
                return Err(error(
                    "give topics relative to asha/<robot>/, e.g. robot/joint_state",
                ));
            }
            let segments: Vec<String> = alternative.split('/').map(str::to_owned).collect();
            if segments.iter().any(String::is_empty) {
                return Err(error("an empty segment"));
            }
            alternatives.push(segments);
        }
        Ok(Self { alternatives })
    }

    /// Whether `topic` matches one alternative.
    pub fn matches(&self, topic: &str) -> bool {
        let topic: Vec<&str> = topic.split('/').collect();
        self.alternatives
            .iter()
            .any(|pattern| segments_match(pattern, &topic))
    }
}

fn segments_match(pattern: &[String], topic: &[&str]) -> bool {
    match pattern.split_first() {
        None => topic.is_empty(),
        Some((head, rest)) if head == "**" => {
            (0..=topic.len()).any(|skip| segments_match(rest, &topic[skip..]))
        }
        Some((head, rest)) => match topic.split_first() {
            Some((first, tail)) => (head == "*" || head == first) && segments_match(rest, tail),
            None => false,
        },
    }
}

/// Whether a replay can republish a channel: its recorded bytes are the payload as published
/// (JSON unchanged, media frames kept raw, unknown bytes) or a Foxglove media message that
/// rebuilds into the published frame ([`Restore`]).
pub fn republishable(channel: &ChannelInfo) -> bool {
    Restore::for_channel(channel).is_some()
}

/// Reads `bytes` (the file at `path`) and keeps the messages of the channels `select` accepts,
/// within `[from_ns, to_ns]` after the first message (any channel). Channels that match by
/// topic but fail [`republishable`] are listed in `skipped_topics`.
pub fn load(
    path: &Path,
    bytes: &[u8],
    select: impl Fn(&str) -> bool,
    from_ns: u64,
    to_ns: Option<u64>,
) -> Result<Timeline, ReadError> {
    let mut first_ns: Option<u64> = None;
    let mut last_ns = 0u64;
    let mut raw: Vec<(u64, u16, Vec<u8>)> = Vec::new();
    let mut wanted: BTreeMap<u16, Option<Restore>> = BTreeMap::new();
    let mut unrestorable: BTreeMap<u16, u64> = BTreeMap::new();
    let scan = reader::scan(path, bytes, |scan, message| {
        first_ns =
            Some(first_ns.map_or(message.log_time_ns, |first| first.min(message.log_time_ns)));
        last_ns = last_ns.max(message.log_time_ns);
        let restore = *wanted.entry(message.channel).or_insert_with(|| {
            scan.channels
                .get(&message.channel)
                .filter(|channel| select(&channel.topic))
                .and_then(Restore::for_channel)
        });
        if let Some(restore) = restore {
            match restore.payload(message.data, message.sequence, message.publish_time_ns) {
                Ok(payload) => raw.push((message.log_time_ns, message.channel, payload)),
                Err(_) => *unrestorable.entry(message.channel).or_default() += 1,
            }
        }
    })?;
    let first = first_ns.unwrap_or(0);
    let topics: BTreeMap<u16, Arc<str>> = scan
        .channels
        .iter()
        .map(|(id, channel)| (*id, Arc::from(channel.topic.as_str())))
        .collect();
    let skipped_topics = scan
        .channels
        .values()
        .filter(|channel| select(&channel.topic) && !republishable(channel))
        .map(|channel| channel.topic.clone())
        .collect();
    let mut messages: Vec<TimedMessage> = raw
        .into_iter()
        .filter_map(|(log_ns, channel, data)| {
            let offset_ns = log_ns.saturating_sub(first);
            let inside = offset_ns >= from_ns && to_ns.is_none_or(|to| offset_ns <= to);
            inside.then(|| TimedMessage {
                offset_ns,
                topic: topics
                    .get(&channel)
                    .cloned()
                    .unwrap_or_else(|| Arc::from("")),
                data,
            })
        })
        .collect();
    messages.sort_by_key(|message| message.offset_ns);
    Ok(Timeline {
        robot_id: scan
            .metadata
            .get(METADATA_NAME)
            .and_then(|metadata| metadata.get("robot_id"))
            .cloned(),
        first_ns: first,
        span_ns: last_ns.saturating_sub(first),
        messages,
        skipped_topics,
        unrestorable: unrestorable
            .into_iter()
            .map(|(channel, count)| {
                let topic = topics.get(&channel).map_or("", |topic| topic);
                (topic.to_owned(), count)
            })
            .collect(),
        complete: scan.complete,
    })
}

#[cfg(test)]
mod tests;
