//! The MCAP writer core: files, channels, chunks, the `asha` metadata record and splitting
//! (files only; no Zenoh, no clock: times come with the entries).
//!
//! Chunks are zstd-compressed and close when they pass [`WriterOptions::chunk_size`] bytes
//! (uncompressed) or when [`RecordingFiles::flush`] is called; the recorder calls it at least
//! every second, so a killed recorder loses at most the last second. [`RecordingFiles::finish`]
//! writes the summary and the index.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::classify::{ChannelSpec, Entry};

/// Name of the session metadata record.
pub const METADATA_NAME: &str = "asha";

/// How files are written and split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriterOptions {
    /// Uncompressed size at which a chunk closes, bytes.
    pub chunk_size: u64,
    /// Start a new file when the current one reaches this size, bytes.
    pub split_bytes: Option<u64>,
    /// Start a new file when the current one spans this much log time, ns.
    pub split_duration_ns: Option<u64>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            chunk_size: 1024 * 1024,
            split_bytes: None,
            split_duration_ns: None,
        }
    }
}

/// Why a recording file could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriteError {
    /// The file exists already (recordings are never overwritten).
    #[error("{}: file exists (recordings are never overwritten)", path.display())]
    Exists {
        /// The file.
        path: PathBuf,
    },
    /// The file could not be created.
    #[error("{}: cannot create: {source}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Writing failed (disk full, I/O error).
    #[error("{}: write failed: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: mcap::McapError,
    },
}

type McapWriter = mcap::Writer<BufWriter<File>>;

struct OpenFile {
    path: PathBuf,
    writer: McapWriter,
    ids: HashMap<usize, u16>,
    first_log_ns: Option<u64>,
    messages: u64,
    unflushed: bool,
}

/// One finished (or, after an error, abandoned) file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileReport {
    /// The file.
    pub path: PathBuf,
    /// Messages written into it.
    pub messages: u64,
}

/// The files of one recording: `FILE.mcap`, then `FILE-001.mcap`, `FILE-002.mcap`… when split.
pub struct RecordingFiles {
    base: PathBuf,
    options: WriterOptions,
    metadata: BTreeMap<String, String>,
    current: Option<OpenFile>,
    next_index: usize,
    finished: Vec<FileReport>,
}

/// The path of file `index` of a recording whose first file is `base`.
pub fn split_path(base: &Path, index: usize) -> PathBuf {
    if index == 0 {
        return base.to_path_buf();
    }
    let stem = base
        .file_stem()
        .map(|stem| stem.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match base.extension() {
        Some(ext) => format!("{stem}-{index:03}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{index:03}"),
    };
    base.with_file_name(name)
}

impl RecordingFiles {
    /// Creates the first file at `base` and writes the `asha` metadata record into it.
    pub fn create(
        base: &Path,
        options: WriterOptions,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self, WriteError> {
        let mut files = Self {
            base: base.to_path_buf(),
            options,
            metadata,
            current: None,
            next_index: 0,
            finished: Vec::new(),
        };
        files.open_next()?;
        Ok(files)
    }

    /// The file being written.
    pub fn current_path(&self) -> Option<&Path> {
        self.current.as_ref().map(|file| file.path.as_path())
    }

    fn open_next(&mut self) -> Result<(), WriteError> {
        let index = self.next_index;
        let path = split_path(&self.base, index);
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|source| match source.kind() {
                std::io::ErrorKind::AlreadyExists => WriteError::Exists { path: path.clone() },
                _ => WriteError::Create {
                    path: path.clone(),
                    source,
                },
            })?;
        let mcap_error = |path: &Path| {
            let path = path.to_path_buf();
            move |source| WriteError::Mcap { path, source }
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(self.options.chunk_size))
            // One thread: the multithreaded default stalls ~9 ms at chunk close on 2 cores.
            .compression_threads(0)
            .profile("")
            .library(format!("asha-server/{}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_error(&path))?;
        let mut metadata = self.metadata.clone();
        metadata.insert("split_index".to_owned(), index.to_string());
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.to_owned(),
                metadata,
            })
            .map_err(mcap_error(&path))?;
        self.next_index += 1;
        self.current = Some(OpenFile {
            path,
            writer,
            ids: HashMap::new(),
            first_log_ns: None,
            messages: 0,
            unflushed: false,
        });
        Ok(())
    }

    fn must_split(&self, log_time_ns: u64) -> bool {
        let Some(file) = &self.current else {
            return false;
        };
        if file.messages == 0 {
            return false;
        }
        // The size on disk (behind by at most the write buffer), looked at every 64 messages.
        let too_big = self
            .options
            .split_bytes
            .is_some_and(|limit| file.messages.is_multiple_of(64) && file_len(&file.path) >= limit);
        let too_long = match (self.options.split_duration_ns, file.first_log_ns) {
            (Some(limit), Some(first)) => log_time_ns.saturating_sub(first) >= limit,
            _ => false,
        };
        too_big || too_long
    }

    /// Writes one entry on `spec`'s channel (registered in the current file on first use),
    /// starting a new file first when a split limit is reached.
    pub fn write(&mut self, spec: &ChannelSpec, entry: &Entry) -> Result<(), WriteError> {
        if self.must_split(entry.log_time_ns) {
            self.finish_current()?;
            self.open_next()?;
        }
        let Some(file) = self.current.as_mut() else {
            return Ok(());
        };
        let error = |source| WriteError::Mcap {
            path: file.path.clone(),
            source,
        };
        let id = match file.ids.get(&entry.channel) {
            Some(id) => *id,
            None => {
                let schema_id = match &spec.schema {
                    Some(schema) => file
                        .writer
                        .add_schema(&schema.name, &schema.encoding, &schema.data)
                        .map_err(error)?,
                    None => 0,
                };
                let id = file
                    .writer
                    .add_channel(
                        schema_id,
                        &spec.topic,
                        &spec.message_encoding,
                        &spec.metadata,
                    )
                    .map_err(error)?;
                file.ids.insert(entry.channel, id);
                id
            }
        };
        file.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: entry.sequence,
                    log_time: entry.log_time_ns,
                    publish_time: entry.publish_time_ns,
                },
                &entry.data,
            )
            .map_err(error)?;
        file.first_log_ns.get_or_insert(entry.log_time_ns);
        file.messages += 1;
        file.unflushed = true;
        Ok(())
    }

    /// Closes the open chunk and hands the bytes to the kernel (a killed recorder keeps them).
    pub fn flush(&mut self) -> Result<(), WriteError> {
        if let Some(file) = self.current.as_mut()
            && file.unflushed
        {
            file.writer.flush().map_err(|source| WriteError::Mcap {
                path: file.path.clone(),
                source,
            })?;
            file.unflushed = false;
        }
        Ok(())
    }

    fn finish_current(&mut self) -> Result<(), WriteError> {
        if let Some(mut file) = self.current.take() {
            let result = file.writer.finish().map(drop).and_then(|()| {
                let mut inner = file.writer.into_inner();
                inner.flush().map_err(mcap::McapError::from)
            });
            self.finished.push(FileReport {
                path: file.path.clone(),
                messages: file.messages,
            });
            result.map_err(|source| WriteError::Mcap {
                path: file.path,
                source,
            })?;
        }
        Ok(())
    }

    /// Writes the summary and index of the open file and returns every file of the recording.
    pub fn finish(mut self) -> Result<Vec<FileReport>, WriteError> {
        self.finish_current()?;
        Ok(std::mem::take(&mut self.finished))
    }
}

fn file_len(path: &Path) -> u64 {
    std::fs::metadata(path).map_or(0, |metadata| metadata.len())
}

#[cfg(test)]
pub(crate) mod tests;
