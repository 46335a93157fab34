//! `asha-server inspect`: what a recording holds — channels with schema names, message counts,
//! rates, time range, and gaps longer than twice a stream's nominal period
//! ([`asha_protocol::qos`]). Pure over the bytes ([`inspect_bytes`]); [`inspect`] reads the file.

use std::collections::BTreeMap;
use std::path::Path;

use asha_protocol::Stream;

use super::classify::TF_TOPIC;
use super::reader::{self, ReadError};

/// Gaps listed per channel (the count covers all of them).
const LISTED_GAPS: usize = 10;

/// A pause in a stream.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Gap {
    /// Where it starts, seconds after the recording's first message.
    pub at_s: f64,
    /// Its length, seconds.
    pub length_s: f64,
}

/// One channel's statistics.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChannelReport {
    /// Topic.
    pub topic: String,
    /// Schema name (`None`: schemaless).
    pub schema: Option<String>,
    /// Schema encoding.
    pub schema_encoding: Option<String>,
    /// Message encoding.
    pub message_encoding: String,
    /// Messages.
    pub count: u64,
    /// Mean rate over the channel's own span, Hz (0 with fewer than two messages).
    pub rate_hz: f64,
    /// The stream's nominal rate, Hz, when it has one.
    pub nominal_hz: Option<f64>,
    /// First message, seconds after the recording's first message.
    pub first_s: f64,
    /// Last message, seconds after the recording's first message.
    pub last_s: f64,
    /// Gaps longer than twice the nominal period.
    pub gap_count: u64,
    /// The longest gap, seconds.
    pub longest_gap_s: f64,
    /// The first gaps.
    pub gaps: Vec<Gap>,
}

/// What `inspect` reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Inspection {
    /// The file.
    pub file: String,
    /// Whether the file has its summary and index (a clean stop).
    pub complete: bool,
    /// Why reading stopped early, for a file whose recorder was killed or whose tail is broken.
    pub stopped: Option<String>,
    /// Messages read.
    pub messages: u64,
    /// First log time, ns since the epoch.
    pub start_ns: Option<u64>,
    /// Last log time, ns since the epoch.
    pub end_ns: Option<u64>,
    /// `end - start`, seconds.
    pub duration_s: f64,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Channels by topic order.
    pub channels: Vec<ChannelReport>,
}

/// The nominal rate of the stream behind `topic`, if it has one.
pub fn nominal_hz(topic: &str) -> Option<f64> {
    let stream = if topic == TF_TOPIC {
        Some(Stream::JointState)
    } else if topic.starts_with("robot/video/")
        || topic.starts_with("robot/depth/")
        || topic.starts_with("robot/preview/")
    {
        Some(Stream::Video)
    } else {
        Stream::ALL
            .into_iter()
            .find(|stream| stream.suffix() == topic)
    };
    stream
        .map(|stream| asha_protocol::qos::qos(stream).rate_hz)
        .filter(|rate| *rate > 0.0)
}

#[derive(Default)]
struct Tally {
    count: u64,
    first: u64,
    last: u64,
    gap_count: u64,
    longest: u64,
    gaps: Vec<(u64, u64)>,
}

/// Inspects recording bytes; `path` names the file in the report and in errors.
pub fn inspect_bytes(path: &Path, bytes: &[u8]) -> Result<Inspection, ReadError> {
    let mut tallies: BTreeMap<u16, Tally> = BTreeMap::new();
    let mut thresholds: BTreeMap<u16, Option<u64>> = BTreeMap::new();
    let mut start: Option<u64> = None;
    let mut end: Option<u64> = None;
    let scan = reader::scan(path, bytes, |scan, message| {
        let time = message.log_time_ns;
        start = Some(start.map_or(time, |start: u64| start.min(time)));
        end = Some(end.map_or(time, |end: u64| end.max(time)));
        let threshold = *thresholds.entry(message.channel).or_insert_with(|| {
            scan.channels
                .get(&message.channel)
                .and_then(|channel| nominal_hz(&channel.topic))
                .map(|hz| (2.0e9 / hz) as u64)
        });
        let tally = tallies.entry(message.channel).or_default();
        if tally.count == 0 {
            tally.first = time;
        } else if let Some(threshold) = threshold {
            let gap = time.saturating_sub(tally.last);
            if gap > threshold {
                tally.gap_count += 1;
                tally.longest = tally.longest.max(gap);
                if tally.gaps.len() < LISTED_GAPS {
                    tally.gaps.push((tally.last, gap));
                }
            }
        }
        tally.last = tally.last.max(time);
        tally.count += 1;
    })?;
    let origin = start.unwrap_or(0);
    let seconds = |ns: u64| ns.saturating_sub(origin) as f64 / 1e9;
    let mut channels: Vec<ChannelReport> = scan
        .channels
        .values()
        .map(|channel| {
            let tally = tallies.remove(&channel.id).unwrap_or_default();
            let span = tally.last.saturating_sub(tally.first) as f64 / 1e9;
            ChannelReport {
                topic: channel.topic.clone(),
                schema: channel.schema_name.clone(),
                schema_encoding: channel.schema_encoding.clone(),
                message_encoding: channel.message_encoding.clone(),
                count: tally.count,
                rate_hz: if tally.count > 1 && span > 0.0 {
                    (tally.count - 1) as f64 / span
                } else {
                    0.0
                },
                nominal_hz: nominal_hz(&channel.topic),
                first_s: seconds(tally.first),
                last_s: seconds(tally.last),
                gap_count: tally.gap_count,
                longest_gap_s: tally.longest as f64 / 1e9,
                gaps: tally
                    .gaps
                    .iter()
                    .map(|(at, length)| Gap {
                        at_s: seconds(*at),
                        length_s: *length as f64 / 1e9,
                    })
                    .collect(),
            }
        })
        .collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    Ok(Inspection {
        file: path.display().to_string(),
        complete: scan.complete,
        stopped: scan.stopped,
        messages: scan.messages,
        start_ns: start,
        end_ns: end,
        duration_s: match (start, end) {
            (Some(start), Some(end)) => end.saturating_sub(start) as f64 / 1e9,
            _ => 0.0,
        },
        metadata: scan.metadata,
        channels,
    })
}

/// Reads and inspects the file at `path`.
pub fn inspect(path: &Path) -> Result<Inspection, ReadError> {
    let bytes = reader::read_file(path)?;
    inspect_bytes(path, &bytes)
}

/// A warning line for a file that did not end cleanly, if it did not.
pub fn incomplete_warning(inspection: &Inspection) -> Option<String> {
    if inspection.complete {
        return None;
    }
    Some(format!(
        "{}: incomplete recording (no summary: the recorder did not stop cleanly), read {} messages up to the last flushed chunk{}",
        inspection.file,
        inspection.messages,
        inspection
            .stopped
            .as_ref()
            .map(|why| format!(" ({why})"))
            .unwrap_or_default()
    ))
}

/// The human-readable report.
pub fn render(inspection: &Inspection, out: &mut impl std::io::Write) -> std::io::Result<()> {
    writeln!(
        out,
        "{}: {} messages on {} channels, {:.2} s{}",
        inspection.file,
        inspection.messages,
        inspection.channels.len(),
        inspection.duration_s,
        if inspection.complete {
            ", complete"
        } else {
            ", INCOMPLETE (no summary)"
        }
    )?;
    if let (Some(start), Some(end)) = (inspection.start_ns, inspection.end_ns) {
        writeln!(
            out,
            "time range: {:.3} .. {:.3} s since the Unix epoch",
            start as f64 / 1e9,
            end as f64 / 1e9
        )?;
    }
    for (name, values) in &inspection.metadata {
        let fields: Vec<String> = values.iter().map(|(k, v)| format!("{k}={v}")).collect();
        writeln!(out, "metadata {name}: {}", fields.join(" "))?;
    }
    writeln!(
        out,
        "{:<28} {:<28} {:>8} {:>9} {:>8} {:>6}  longest gap",
        "topic", "schema", "count", "rate Hz", "nominal", "gaps"
    )?;
    for channel in &inspection.channels {
        writeln!(
            out,
            "{:<28} {:<28} {:>8} {:>9.2} {:>8} {:>6}  {}",
            channel.topic,
            channel.schema.as_deref().unwrap_or("(none)"),
            channel.count,
            channel.rate_hz,
            channel
                .nominal_hz
                .map_or_else(|| "-".to_owned(), |hz| format!("{hz}")),
            channel.gap_count,
            if channel.gap_count > 0 {
                format!("{:.3} s", channel.longest_gap_s)
            } else {
                "-".to_owned()
            }
        )?;
    }
    Ok(())
}
