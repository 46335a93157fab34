//! The robot's own session recorder: `start_recording` / `stop_recording` record the robot's
//! `asha/<robot>/**` streams with the same [`Recorder`] as `asha-server record`, into
//! `[record] dir`.
//!
//! The transport hands every sample of the robot's session to [`OnboardRecorder::offer`]
//! (a lock-free load while nothing records; a bounded `try_send` while recording, drops
//! counted). Start and stop run on the command path's threads (Zenoh callbacks, the
//! dashboard), never on the control thread; a stop finishes the file on a thread of its own.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use arc_swap::ArcSwapOption;
use asha_protocol::KeySpace;
use asha_protocol::robot_to_operator::RecorderStatus;

use super::recorder::{Recorder, SampleSink};
use super::settings::RecordSettings;
use crate::transport::inputs::{RecordingRefusal, SessionRecorder};

/// The longest name stem (without `.mcap`), bytes.
pub const MAX_NAME_LEN: usize = 64;

/// The file name for a requested recording name: an identifier (letters, digits, `_`, `-`;
/// at most [`MAX_NAME_LEN`]) with `.mcap` appended if missing; `None` gives
/// `session-<unix seconds>.mcap`. Pure.
pub fn file_name(name: Option<&str>, now_ns: u64) -> Result<String, RecordingRefusal> {
    let Some(name) = name else {
        return Ok(format!("session-{}.mcap", now_ns / 1_000_000_000));
    };
    let bad = |reason: &str| RecordingRefusal::BadName {
        name: name.chars().take(80).collect(),
        reason: reason.to_owned(),
    };
    let stem = name.strip_suffix(".mcap").unwrap_or(name);
    if stem.is_empty() {
        return Err(bad("it is empty"));
    }
    if name.contains('/') || name.contains('\\') {
        return Err(bad("path separators are not allowed"));
    }
    if name.contains("..") {
        return Err(bad("`..` is not allowed"));
    }
    if stem.len() > MAX_NAME_LEN {
        return Err(bad(&format!(
            "at most {MAX_NAME_LEN} characters before .mcap"
        )));
    }
    if !asha_protocol::validate::is_identifier(stem) {
        return Err(bad(
            "only letters, digits, _ and - are allowed (and an optional .mcap)",
        ));
    }
    Ok(format!("{stem}.mcap"))
}

struct Running {
    recorder: Recorder,
    file: String,
}

/// The robot's session recorder (registered with the hub's `recording`).
pub struct OnboardRecorder {
    settings: RecordSettings,
    keys: KeySpace,
    urdf: String,
    config_reply: Vec<u8>,
    /// Locked by start, stop and status (command path and telemetry), never by the control
    /// thread or the sample callback.
    running: Mutex<Option<Running>>,
    /// What the sample callback offers to (lock-free).
    sink: ArcSwapOption<SampleSink>,
    finishing: Mutex<Vec<std::thread::JoinHandle<()>>>,
    /// The files of stopped recordings whose writer has not finished yet.
    finishing_files: Arc<Mutex<Vec<String>>>,
    finished: Arc<AtomicU64>,
    last_counts: Arc<(AtomicU64, AtomicU64)>,
}

impl std::fmt::Debug for OnboardRecorder {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter
            .debug_struct("OnboardRecorder")
            .field("dir", &self.settings.dir)
            .finish_non_exhaustive()
    }
}

impl OnboardRecorder {
    /// A recorder for robot `keys` into `settings.dir`; `config_reply` is the robot's
    /// `query/config` reply (for the `asha` metadata record), `urdf` its robot description.
    pub fn new(
        settings: RecordSettings,
        keys: KeySpace,
        urdf: String,
        config_reply: Vec<u8>,
    ) -> Self {
        Self {
            settings,
            keys,
            urdf,
            config_reply,
            running: Mutex::new(None),
            sink: ArcSwapOption::empty(),
            finishing: Mutex::new(Vec::new()),
            finishing_files: Arc::new(Mutex::new(Vec::new())),
            finished: Arc::new(AtomicU64::new(0)),
            last_counts: Arc::new((AtomicU64::new(0), AtomicU64::new(0))),
        }
    }

    /// Offers one sample of the robot's session (never blocks; nothing happens while not
    /// recording).
    pub fn offer(&self, key: &str, payload: &[u8]) {
        if let Some(sink) = self.sink.load().as_ref() {
            sink.offer(key, payload, super::now_ns());
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<Running>> {
        self.running
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The folder recordings go to.
    pub fn dir(&self) -> &std::path::Path {
        &self.settings.dir
    }

    /// Stops a running recording and waits until every file is finished (server shutdown).
    pub fn shutdown(&self) {
        let _ = self.stop();
        let handles: Vec<_> = std::mem::take(
            &mut *self
                .finishing
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner),
        );
        for handle in handles {
            let _ = handle.join();
        }
    }

    fn path_for(&self, file: &str) -> PathBuf {
        self.settings.dir.join(file)
    }
}

impl SessionRecorder for OnboardRecorder {
    fn start(&self, name: Option<&str>) -> Result<String, RecordingRefusal> {
        let now_ns = super::now_ns();
        let file = file_name(name, now_ns)?;
        let mut running = self.lock();
        if let Some(current) = running.as_ref() {
            return Err(RecordingRefusal::AlreadyRecording {
                file: current.file.clone(),
            });
        }
        std::fs::create_dir_all(&self.settings.dir).map_err(|error| RecordingRefusal::Failed {
            detail: format!("creating {}: {error}", self.settings.dir.display()),
        })?;
        let path = self.path_for(&file);
        if path.exists() {
            return Err(RecordingRefusal::Failed {
                detail: format!("{file} exists already (recordings are never overwritten)"),
            });
        }
        let metadata = super::session_metadata(self.keys.robot(), Some(&self.config_reply), now_ns);
        let recorder = Recorder::start(
            &path,
            self.settings.writer,
            self.keys.clone(),
            Some(self.urdf.clone()),
            metadata,
        )
        .map_err(|error| RecordingRefusal::Failed {
            detail: error.to_string(),
        })?;
        let sink = recorder.sink().ok_or_else(|| RecordingRefusal::Failed {
            detail: "the recorder stopped before it started".to_owned(),
        })?;
        self.sink.store(Some(Arc::new(sink)));
        tracing::info!(file = %path.display(), "recording the robot's streams");
        *running = Some(Running {
            recorder,
            file: file.clone(),
        });
        Ok(file)
    }

    fn stop(&self) -> Result<String, RecordingRefusal> {
        let mut running = self.lock();
        let Some(Running { recorder, file }) = running.take() else {
            return Err(RecordingRefusal::NotRecording);
        };
        // Listed as finishing before it stops being the running one: never neither.
        let finishing_files = self.finishing_files.clone();
        lock_files(&finishing_files).push(file.clone());
        drop(running);
        self.sink.store(None);
        let (finished, counts) = (self.finished.clone(), self.last_counts.clone());
        let name = file.clone();
        let finish = move || {
            let report = recorder.stop();
            lock_files(&finishing_files).retain(|unfinished| *unfinished != name);
            counts.0.store(report.received, Ordering::Relaxed);
            counts.1.store(report.dropped, Ordering::Relaxed);
            finished.fetch_add(1, Ordering::Relaxed);
            match &report.error {
                None => tracing::info!(
                    file = name,
                    messages = report.messages,
                    received = report.received,
                    dropped = report.dropped,
                    "recording finished"
                ),
                Some(error) => tracing::error!(file = name, error, "recording failed"),
            }
        };
        match std::thread::Builder::new()
            .name("recorder-stop".to_owned())
            .spawn(finish)
        {
            Ok(handle) => self
                .finishing
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .push(handle),
            Err(error) => {
                tracing::error!(%error, "cannot spawn the recorder's stop thread");
                lock_files(&self.finishing_files).retain(|unfinished| *unfinished != file);
            }
        }
        Ok(file)
    }

    fn status(&self) -> RecorderStatus {
        let running = self.lock();
        match running.as_ref() {
            Some(current) => RecorderStatus {
                file: Some(current.file.clone()),
                received: current.recorder.received(),
                dropped: current.recorder.dropped(),
                refused: 0,
                finished: self.finished.load(Ordering::Relaxed),
            },
            None => RecorderStatus {
                file: None,
                received: self.last_counts.0.load(Ordering::Relaxed),
                dropped: self.last_counts.1.load(Ordering::Relaxed),
                refused: 0,
                finished: self.finished.load(Ordering::Relaxed),
            },
        }
    }

    fn folder(&self) -> &std::path::Path {
        &self.settings.dir
    }

    fn unfinished(&self) -> Vec<String> {
        let mut files = lock_files(&self.finishing_files).clone();
        if let Some(current) = self.lock().as_ref() {
            files.push(current.file.clone());
        }
        files
    }
}

fn lock_files(files: &Mutex<Vec<String>>) -> std::sync::MutexGuard<'_, Vec<String>> {
    files
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

#[cfg(test)]
mod tests;
