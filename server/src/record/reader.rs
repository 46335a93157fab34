//! The MCAP reader core: a streaming pass over a recording's bytes that survives a killed
//! writer (no I/O besides [`read_file`]; no Zenoh).
//!
//! Reading is linear (records in file order, chunks decompressed), so it needs neither the
//! summary nor the footer: a file whose recorder was killed reads up to its last closed chunk,
//! and the pass reports where and why it stopped. Files that are empty, are not MCAP, break
//! before the first record, or carry an `asha` metadata record of another protocol major version
//! are refused with a [`ReadError`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use asha_protocol::VERSION;

use super::writer::METADATA_NAME;

/// MCAP's leading magic bytes.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// A channel as read from the file.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic (the key relative to `asha/<robot>/`).
    pub topic: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Schema name, if the channel has a schema.
    pub schema_name: Option<String>,
    /// Schema encoding, if the channel has a schema.
    pub schema_encoding: Option<String>,
    /// Whether the schema record has data.
    pub schema_bytes: usize,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
}

/// One message as read.
#[derive(Debug, Clone, Copy)]
pub struct MessageView<'a> {
    /// The channel's id (a key of [`Scan::channels`]).
    pub channel: u16,
    /// Sequence number.
    pub sequence: u32,
    /// Receive time, ns since the epoch.
    pub log_time_ns: u64,
    /// Source stamp, ns since the epoch.
    pub publish_time_ns: u64,
    /// The message bytes.
    pub data: &'a [u8],
}

/// What a pass found besides the messages.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Scan {
    /// Channels by id.
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// Metadata records by name (the last one of a name wins).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Messages read.
    pub messages: u64,
    /// Whether the file ended with its summary and footer (a clean stop).
    pub complete: bool,
    /// Why reading stopped early (a killed recorder, a truncated or corrupt tail).
    pub stopped: Option<String>,
}

/// Why a recording cannot be read at all.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be read.
    #[error("{}: cannot read: {detail}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        detail: String,
    },
    /// Zero bytes.
    #[error("{}: empty file, not an MCAP recording", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// Does not start with the MCAP magic.
    #[error("{}: not an MCAP file (no MCAP magic at the start)", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// Broken before anything could be read.
    #[error("{}: corrupt MCAP file: {detail}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The reader's complaint.
        detail: String,
    },
    /// Recorded with another protocol major version.
    #[error(
        "{}: recorded with protocol version {got}, this build reads major version {} only",
        path.display(),
        VERSION.major
    )]
    OtherMajor {
        /// The file.
        path: PathBuf,
        /// The version in the `asha` metadata record.
        got: String,
    },
}

/// The largest record the reader accepts, bytes: a chunk holding an 8 MiB video frame fits.
/// (Without a limit the mcap crate overflows on a garbage length.)
const RECORD_LENGTH_LIMIT: usize = 256 * 1024 * 1024;

/// The records of `bytes` in file order, chunks decompressed (the mcap crate's `ChunkFlattener`
/// with a record length limit and without the end magic check).
struct Records<'a> {
    buf: &'a [u8],
    reader: mcap::sans_io::LinearReader,
}

impl<'a> Records<'a> {
    fn new(buf: &'a [u8]) -> Self {
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT);
        Self {
            buf,
            reader: mcap::sans_io::LinearReader::new_with_options(options),
        }
    }
}

impl Iterator for Records<'_> {
    type Item = Result<mcap::records::Record<'static>, mcap::McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        use mcap::sans_io::LinearReadEvent;
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(self.buf.len());
                    self.reader.insert(len).copy_from_slice(&self.buf[..len]);
                    self.reader.notify_read(len);
                    self.buf = &self.buf[len..];
                }
                Ok(LinearReadEvent::Record { data, opcode }) => {
                    return Some(
                        mcap::read::parse_record(opcode, data).map(|record| record.into_owned()),
                    );
                }
                Err(error) => return Some(Err(error)),
            }
        }
        None
    }
}

/// Reads a whole file into memory (the recording is then [`scan`]ned).
pub fn read_file(path: &Path) -> Result<Vec<u8>, ReadError> {
    std::fs::read(path).map_err(|error| ReadError::Io {
        path: path.to_path_buf(),
        detail: error.to_string(),
    })
}

/// Reads every record of `bytes` in file order, calling `on_message` for each message.
/// `path` only names the file in errors.
pub fn scan(
    path: &Path,
    bytes: &[u8],
    mut on_message: impl FnMut(&Scan, MessageView<'_>),
) -> Result<Scan, ReadError> {
    let path_buf = || path.to_path_buf();
    if bytes.is_empty() {
        return Err(ReadError::Empty { path: path_buf() });
    }
    if !bytes.starts_with(MAGIC) {
        return Err(ReadError::NotMcap { path: path_buf() });
    }
    let records = Records::new(bytes);
    let mut scan = Scan::default();
    let mut schemas: BTreeMap<u16, (String, String, usize)> = BTreeMap::new();
    for (records_seen, record) in records.enumerate() {
        let record = match record {
            Ok(record) => record,
            Err(error) if records_seen == 0 => {
                return Err(ReadError::Corrupt {
                    path: path_buf(),
                    detail: error.to_string(),
                });
            }
            Err(error) => {
                scan.stopped = Some(error.to_string());
                break;
            }
        };
        use mcap::records::Record;
        match record {
            Record::Schema { header, data } => {
                schemas.insert(header.id, (header.name, header.encoding, data.len()));
            }
            Record::Channel(channel) => {
                let schema = schemas.get(&channel.schema_id);
                scan.channels.insert(
                    channel.id,
                    ChannelInfo {
                        id: channel.id,
                        topic: channel.topic,
                        message_encoding: channel.message_encoding,
                        schema_name: schema.map(|schema| schema.0.clone()),
                        schema_encoding: schema.map(|schema| schema.1.clone()),
                        schema_bytes: schema.map_or(0, |schema| schema.2),
                        metadata: channel.metadata,
                    },
                );
            }
            Record::Metadata(metadata) => {
                if metadata.name == METADATA_NAME
                    && let Some(version) = metadata.metadata.get("protocol_version")
                {
                    let major = version
                        .split('.')
                        .next()
                        .and_then(|m| m.parse::<u16>().ok());
                    if major != Some(VERSION.major) {
                        return Err(ReadError::OtherMajor {
                            path: path_buf(),
                            got: version.chars().take(40).collect(),
                        });
                    }
                }
                scan.metadata.insert(metadata.name, metadata.metadata);
            }
            Record::Message { header, data } => {
                scan.messages += 1;
                on_message(
                    &scan,
                    MessageView {
                        channel: header.channel_id,
                        sequence: header.sequence,
                        log_time_ns: header.log_time,
                        publish_time_ns: header.publish_time,
                        data: &data,
                    },
                );
            }
            Record::Footer(_) => scan.complete = true,
            _ => {}
        }
    }
    Ok(scan)
}

#[cfg(test)]
mod tests;
