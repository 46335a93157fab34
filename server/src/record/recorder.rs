//! The recorder: a bounded queue from whoever receives samples (Zenoh's callback threads) to one
//! writer thread that classifies and writes them, flushes at least every
//! [`FLUSH_PERIOD`], and finishes the files on stop. No Zenoh here: samples arrive through
//! [`SampleSink::offer`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use asha_protocol::KeySpace;

use super::classify::{Classifier, ClassifyCounts};
use super::writer::{FileReport, RecordingFiles, WriteError, WriterOptions};

/// The longest time between two flushes (the crash-safety bound: a killed recorder loses at
/// most the samples of the last period, plus those still queued).
pub const FLUSH_PERIOD: Duration = Duration::from_millis(500);
/// Samples the queue holds before new ones are dropped (and counted).
pub const QUEUE_CAPACITY: usize = 4096;

struct Sample {
    key: String,
    payload: Vec<u8>,
    rx_ns: u64,
}

/// What a finished recording wrote.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RecordReport {
    /// The files, in order.
    pub files: Vec<PathBuf>,
    /// Messages written (derived ones included).
    pub messages: u64,
    /// Samples received.
    pub received: u64,
    /// Samples dropped because the queue was full.
    pub dropped: u64,
    /// Samples of keys outside the robot's prefix.
    pub foreign_keys: u64,
    /// Media frames kept raw because they did not decode.
    pub undecoded_media: u64,
    /// Structured messages of another major protocol version.
    pub other_version: u64,
    /// The write error that ended the recording early, if any.
    pub error: Option<String>,
}

/// Counters shared with the receiving side.
#[derive(Debug, Default)]
struct Counters {
    received: AtomicU64,
    dropped: AtomicU64,
}

/// A running recording.
pub struct Recorder {
    sender: Option<SyncSender<Sample>>,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<WriterOutcome>>,
    first_file: PathBuf,
}

struct WriterOutcome {
    files: Vec<FileReport>,
    counts: ClassifyCounts,
    error: Option<WriteError>,
}

/// The part of a recorder the receiving side holds: cheap to clone, never blocks.
#[derive(Clone)]
pub struct SampleSink {
    sender: SyncSender<Sample>,
    counters: Arc<Counters>,
}

impl SampleSink {
    /// Queues one sample received at `rx_ns` (ns since the epoch); drops and counts it if the
    /// queue is full. Never blocks.
    pub fn offer(&self, key: &str, payload: &[u8], rx_ns: u64) {
        self.counters.received.fetch_add(1, Ordering::Relaxed);
        let sample = Sample {
            key: key.to_owned(),
            payload: payload.to_vec(),
            rx_ns,
        };
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
            self.sender.try_send(sample)
        {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Recorder {
    /// Creates the first file at `out` (with the `asha` metadata record) and starts the writer
    /// thread for robot `keys`; `urdf` enables the link transforms.
    pub fn start(
        out: &Path,
        options: WriterOptions,
        keys: KeySpace,
        urdf: Option<String>,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self, WriteError> {
        let mut files = RecordingFiles::create(out, options, metadata)?;
        // The header and metadata reach the disk at once: even a recorder killed within the first
        // flush period leaves a readable (empty) recording.
        files.flush()?;
        let (sender, receiver) = std::sync::mpsc::sync_channel(QUEUE_CAPACITY);
        let stop = Arc::new(AtomicBool::new(false));
        let thread_stop = stop.clone();
        let thread = std::thread::Builder::new()
            .name("recorder".to_owned())
            .spawn(move || {
                let classifier = Classifier::new(keys, urdf.as_deref());
                writer_loop(receiver, files, classifier, &thread_stop)
            })
            .map_err(|source| WriteError::Create {
                path: out.to_path_buf(),
                source,
            })?;
        Ok(Self {
            sender: Some(sender),
            counters: Arc::new(Counters::default()),
            stop,
            thread: Some(thread),
            first_file: out.to_path_buf(),
        })
    }

    /// The first file of the recording.
    pub fn path(&self) -> &Path {
        &self.first_file
    }

    /// A handle for the receiving side.
    pub fn sink(&self) -> Option<SampleSink> {
        self.sender.as_ref().map(|sender| SampleSink {
            sender: sender.clone(),
            counters: self.counters.clone(),
        })
    }

    /// Samples offered so far.
    pub fn received(&self) -> u64 {
        self.counters.received.load(Ordering::Relaxed)
    }

    /// Samples dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(Ordering::Relaxed)
    }

    /// Whether the writer thread has ended (a write error, e.g. a full disk).
    pub fn has_failed(&self) -> bool {
        self.thread
            .as_ref()
            .is_some_and(std::thread::JoinHandle::is_finished)
    }

    /// Writes what is queued, then the summary and index, and reports. Sinks still held
    /// elsewhere stop being read.
    pub fn stop(mut self) -> RecordReport {
        self.sender = None;
        self.stop.store(true, Ordering::Relaxed);
        let outcome = self.thread.take().map(std::thread::JoinHandle::join);
        let received = self.counters.received.load(Ordering::Relaxed);
        let dropped = self.counters.dropped.load(Ordering::Relaxed);
        match outcome {
            Some(Ok(outcome)) => RecordReport {
                files: outcome.files.iter().map(|file| file.path.clone()).collect(),
                messages: outcome.files.iter().map(|file| file.messages).sum(),
                received,
                dropped,
                foreign_keys: outcome.counts.foreign_keys,
                undecoded_media: outcome.counts.undecoded_media,
                other_version: outcome.counts.other_version,
                error: outcome.error.map(|error| error.to_string()),
            },
            _ => RecordReport {
                files: vec![self.first_file.clone()],
                messages: 0,
                received,
                dropped,
                foreign_keys: 0,
                undecoded_media: 0,
                other_version: 0,
                error: Some("the recorder thread panicked".to_owned()),
            },
        }
    }
}

fn writer_loop(
    receiver: Receiver<Sample>,
    mut files: RecordingFiles,
    mut classifier: Classifier,
    stop: &AtomicBool,
) -> WriterOutcome {
    let mut entries = Vec::new();
    let mut last_flush = Instant::now();
    let mut error = None;
    loop {
        let wait = FLUSH_PERIOD.saturating_sub(last_flush.elapsed());
        let sample = match receiver.recv_timeout(wait) {
            Ok(sample) => Some(sample),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        if let Some(sample) = sample {
            entries.clear();
            classifier.classify(&sample.key, &sample.payload, sample.rx_ns, &mut entries);
            let written = entries.iter().try_for_each(|entry| {
                let spec = classifier.channel(entry.channel).clone();
                files.write(&spec, entry)
            });
            if let Err(write_error) = written {
                error = Some(write_error);
                break;
            }
        }
        if last_flush.elapsed() >= FLUSH_PERIOD {
            if let Err(write_error) = files.flush() {
                error = Some(write_error);
                break;
            }
            last_flush = Instant::now();
        }
        if stop.load(Ordering::Relaxed) {
            break;
        }
    }
    // Drain what was queued before the stop.
    if error.is_none() {
        for sample in receiver.try_iter().take(QUEUE_CAPACITY) {
            entries.clear();
            classifier.classify(&sample.key, &sample.payload, sample.rx_ns, &mut entries);
            if let Err(write_error) = entries.iter().try_for_each(|entry| {
                let spec = classifier.channel(entry.channel).clone();
                files.write(&spec, entry)
            }) {
                error = Some(write_error);
                break;
            }
        }
    }
    let counts = classifier.counts();
    match files.finish() {
        Ok(files) => WriterOutcome {
            files,
            counts,
            error,
        },
        Err(finish_error) => WriterOutcome {
            files: Vec::new(),
            counts,
            error: Some(error.unwrap_or(finish_error)),
        },
    }
}

#[cfg(test)]
mod tests;
