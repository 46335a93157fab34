//! The bridge from Zenoh callbacks to the control thread: latest-value slots, counters, commands.
//!
//! Zenoh delivers samples on its own threads; each sample is decoded and validated here, then
//! swapped into a latest-value slot (a stale setpoint is overwritten, never queued) and the control
//! thread is woken.
//! Only the pilot's samples are accepted: every operator sample carries its client id as the Zenoh
//! attachment, and samples from anyone else are counted and dropped.
//! Nothing here blocks the control thread: slots are lock-free swaps, commands a bounded channel,
//! and who holds control is one immutable [`PilotState`] swapped atomically (the control thread
//! loads it without a lock or an allocation; only the writers, Zenoh callbacks, serialise on the
//! client table's mutex).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::Thread;

use arc_swap::{ArcSwap, ArcSwapOption};
use asha_protocol::codec::{DecodeError, Message};
use asha_protocol::media::{AudioPacket, MediaError};
use asha_protocol::operator_to_robot::{
    Calibration, CommandRequest, FaceFrame, GloveFrame, Heartbeat, HmdPose, OperatorHello,
    PedalFrame, TrackerFrame,
};
use asha_protocol::robot_to_operator::{CommandOutcome, HeartbeatEcho};

use crate::media::lips::LipFrame;

/// Takes a checked operator audio packet; returns whether it was accepted.
pub struct AudioPlayer(pub Box<dyn Fn(AudioPacket) -> bool + Send + Sync>);

impl std::fmt::Debug for AudioPlayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("AudioPlayer")
    }
}

/// Capacity of the command queue; a full queue rejects the command with `busy`.
pub const COMMAND_QUEUE: usize = 64;

/// A sample accepted into a slot.
#[derive(Debug)]
pub struct Received<T> {
    /// The decoded, validated message.
    pub value: T,
    /// When it arrived, monotonic µs.
    pub rx_us: u64,
}

/// Counters of one input stream, readable from any thread.
#[derive(Debug, Default)]
pub struct StreamCounters {
    /// Samples accepted.
    pub accepted: AtomicU64,
    /// Samples that failed to decode or validate.
    pub rejected: AtomicU64,
    /// Samples from a client that is not the pilot.
    pub not_pilot: AtomicU64,
    /// Samples older than the latest accepted one.
    pub out_of_order: AtomicU64,
}

/// A stream the robot counts but does not hold in a slot (heartbeat, command, operator audio):
/// its counters and when it last accepted a sample.
#[derive(Debug, Default)]
pub struct StreamActivity {
    /// The stream's counters.
    pub counters: StreamCounters,
    /// When the latest sample was accepted, monotonic µs + 1 (0: never).
    last_rx_us: AtomicU64,
}

impl StreamActivity {
    /// Counts an accepted sample at `rx_us`.
    pub fn accept(&self, rx_us: u64) {
        self.counters.accepted.fetch_add(1, Ordering::Relaxed);
        self.last_rx_us
            .store(rx_us.saturating_add(1), Ordering::Relaxed);
    }

    /// When the latest sample was accepted (monotonic µs), if ever.
    pub fn last_rx_us(&self) -> Option<u64> {
        match self.last_rx_us.load(Ordering::Relaxed) {
            0 => None,
            stored => Some(stored - 1),
        }
    }
}

/// Why a client may not take control.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlRefusal {
    /// Another live client holds control.
    #[error("{pilot} holds control")]
    Busy {
        /// The current pilot.
        pilot: String,
    },
    /// The client has no liveliness token, so losing it could never release control.
    #[error("{client} has no liveliness token; declare alive/operator/{client} first")]
    NotAlive {
        /// The client.
        client: String,
    },
}

/// Why an input sample was dropped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IngestError {
    /// Failed to decode or validate.
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// A media frame failed to decode or validate.
    #[error(transparent)]
    Media(#[from] MediaError),
    /// Sent by a client that does not hold control (or carried no client id).
    #[error("sample from {sender:?}, who is not the pilot")]
    NotPilot {
        /// The attachment's client id, if any.
        sender: Option<String>,
    },
    /// Its sequence number is not newer than the latest accepted.
    #[error("sample seq {seq} is older than {latest}")]
    OutOfOrder {
        /// The sample's sequence number.
        seq: u64,
        /// The latest accepted sequence number.
        latest: u64,
    },
}

/// A latest-value slot for one stream.
#[derive(Debug)]
pub struct Slot<T> {
    latest: ArcSwapOption<Received<T>>,
    /// The stream's counters.
    pub counters: StreamCounters,
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Self {
            latest: ArcSwapOption::empty(),
            counters: StreamCounters::default(),
        }
    }
}

impl<T> Slot<T> {
    /// The latest accepted sample, if any.
    pub fn latest(&self) -> Option<Arc<Received<T>>> {
        self.latest.load_full()
    }

    /// Forgets the latest sample (after the pilot changes).
    pub fn clear(&self) {
        self.latest.store(None);
    }
}

/// A command to be carried out by the control thread, which answers it on `reply`.
#[derive(Debug)]
pub struct QueuedCommand {
    /// The request.
    pub request: CommandRequest,
    /// When it arrived, monotonic µs.
    pub rx_us: u64,
    /// Where the control thread sends the outcome (a send never blocks; the transport may have
    /// stopped waiting).
    pub reply: tokio::sync::oneshot::Sender<CommandOutcome>,
}

impl QueuedCommand {
    /// Answers the request (ignored when nobody waits any more).
    pub fn answer(self, outcome: CommandOutcome) {
        let _ = self.reply.send(outcome);
    }
}

/// Why a keyframe request was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum KeyframeRefusal {
    /// No camera of that name.
    #[error("this robot has no camera named {camera:?}")]
    UnknownCamera {
        /// The camera asked for.
        camera: String,
    },
    /// The camera exists but is not running.
    #[error("camera {camera:?} is not running: {reason}")]
    NotRunning {
        /// The camera.
        camera: String,
        /// Why.
        reason: String,
    },
}

/// What applies `request_keyframe`: the media side.
pub trait KeyframeSink: Send + Sync + std::fmt::Debug {
    /// Makes `camera`'s next frame a keyframe.
    fn request_keyframe(&self, camera: &str) -> Result<(), KeyframeRefusal>;
    /// Makes every running camera's next frame a keyframe.
    fn request_every_keyframe(&self);
}

/// The registered [`KeyframeSink`], if any.
#[derive(Debug, Default)]
pub struct KeyframeRequests {
    sink: OnceLock<Arc<dyn KeyframeSink>>,
}

impl KeyframeRequests {
    /// Registers the media side (once; later calls are ignored).
    pub fn register(&self, sink: Arc<dyn KeyframeSink>) {
        let _ = self.sink.set(sink);
    }

    /// Asks every running camera for a keyframe (a recording that starts: its video then
    /// decodes from its first frames); nothing when no media side runs.
    pub fn request_all(&self) {
        if let Some(sink) = self.sink.get() {
            sink.request_every_keyframe();
        }
    }

    /// Applies a request: `UnknownCamera` when no media side runs.
    pub fn request(&self, camera: &str) -> Result<(), KeyframeRefusal> {
        match self.sink.get() {
            Some(sink) => sink.request_keyframe(camera),
            None => Err(KeyframeRefusal::UnknownCamera {
                camera: camera.to_owned(),
            }),
        }
    }
}

/// Why `start_recording` / `stop_recording` was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RecordingRefusal {
    /// No session recorder runs in this server (built without `record`).
    #[error("this server build has no session recorder")]
    NoRecorder,
    /// The requested name is not a recording name.
    #[error("{name:?} is not a recording name: {reason}")]
    BadName {
        /// The name as requested (shortened).
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A recording is running already.
    #[error("already recording into {file}; send stop_recording first")]
    AlreadyRecording {
        /// The file being written.
        file: String,
    },
    /// Nothing to stop.
    #[error("no recording is running")]
    NotRecording,
    /// The folder or the file could not be created.
    #[error("cannot start the recording: {detail}")]
    Failed {
        /// The cause.
        detail: String,
    },
}

impl RecordingRefusal {
    /// The reply code (docs/protocol.md §6).
    pub fn code(&self) -> &'static str {
        match self {
            Self::NoRecorder => "unsupported",
            Self::BadName { .. } | Self::NotRecording => "invalid",
            Self::AlreadyRecording { .. } | Self::Failed { .. } => "busy",
        }
    }
}

/// What applies `start_recording` / `stop_recording`: the robot's session recorder. Its
/// methods return quickly (no waiting on the writer) and never touch the control thread.
pub trait SessionRecorder: Send + Sync + std::fmt::Debug {
    /// Starts recording into `name` (or a generated name); returns the file's name.
    fn start(&self, name: Option<&str>) -> Result<String, RecordingRefusal>;
    /// Stops the running recording (it finishes on a thread of its own); returns its file name.
    fn stop(&self) -> Result<String, RecordingRefusal>;
    /// The recorder's status (without `refused`, which [`RecordingRequests`] counts).
    fn status(&self) -> asha_protocol::robot_to_operator::RecorderStatus;
    /// The folder the recordings go to.
    fn folder(&self) -> &std::path::Path;
    /// The files not finished yet: the running recording's and those still being finished
    /// after a stop (names in the folder, each the recording's first file; its split parts
    /// `<stem>-NNN.mcap` are as unfinished).
    fn unfinished(&self) -> Vec<String>;
}

/// The registered [`SessionRecorder`], if any, and the refused requests.
#[derive(Debug, Default)]
pub struct RecordingRequests {
    recorder: OnceLock<Arc<dyn SessionRecorder>>,
    refused: AtomicU64,
}

impl RecordingRequests {
    /// Registers the recorder (once; later calls are ignored).
    pub fn register(&self, recorder: Arc<dyn SessionRecorder>) {
        let _ = self.recorder.set(recorder);
    }

    fn counted<T>(&self, result: Result<T, RecordingRefusal>) -> Result<T, RecordingRefusal> {
        if result.is_err() {
            self.refused.fetch_add(1, Ordering::Relaxed);
        }
        result
    }

    /// Applies `start_recording`.
    pub fn start(&self, name: Option<&str>) -> Result<String, RecordingRefusal> {
        self.counted(match self.recorder.get() {
            Some(recorder) => recorder.start(name),
            None => Err(RecordingRefusal::NoRecorder),
        })
    }

    /// Applies `stop_recording`.
    pub fn stop(&self) -> Result<String, RecordingRefusal> {
        self.counted(match self.recorder.get() {
            Some(recorder) => recorder.stop(),
            None => Err(RecordingRefusal::NoRecorder),
        })
    }

    /// Whether a recording is running.
    pub fn is_recording(&self) -> bool {
        self.recorder
            .get()
            .is_some_and(|recorder| recorder.status().file.is_some())
    }

    /// The registered recorder, if any (the dashboard lists and serves its folder).
    pub fn recorder(&self) -> Option<&Arc<dyn SessionRecorder>> {
        self.recorder.get()
    }

    /// The status entry: none without a recorder.
    pub fn status(&self) -> Option<asha_protocol::robot_to_operator::RecorderStatus> {
        self.recorder.get().map(|recorder| {
            let mut status = recorder.status();
            status.refused = self.refused.load(Ordering::Relaxed);
            status
        })
    }
}

/// Everything the operator side sends, as the control thread sees it.
#[derive(Debug)]
pub struct InputHub {
    /// Wrist and chest trackers.
    pub trackers: Slot<TrackerFrame>,
    /// Headset pose.
    pub hmd: Slot<HmdPose>,
    /// Glove flex.
    pub gloves: Slot<GloveFrame>,
    /// Pedals.
    pub pedals: Slot<PedalFrame>,
    /// Face weights.
    pub face: Slot<FaceFrame>,
    /// Operator calibration.
    pub calibration: Slot<Calibration>,
    /// Hello samples of every client (`rejected` also counts samples on operator keys that
    /// are no stream).
    pub hello: StreamActivity,
    /// Heartbeats from any client.
    pub heartbeat: StreamActivity,
    /// Command requests, on either path.
    pub command: StreamActivity,
    /// The pilot's operator audio (checked, counted and handed to the audio player, if any).
    pub audio: StreamActivity,
    /// Where `request_keyframe` commands go (the media side registers itself when it runs).
    pub keyframes: KeyframeRequests,
    /// Where `start_recording` / `stop_recording` go (the session recorder registers itself).
    pub recording: RecordingRequests,
    /// Connections by role and refused attempts (docs/security.md), shown in status.
    pub security: Arc<crate::transport::security::SecurityCounters>,
    /// Lip-sync weights from the operator's decoded speech (written by the audio playback
    /// thread, merged with the face frame by the control thread; never woken for).
    pub lips: Slot<LipFrame>,
    audio_player: OnceLock<AudioPlayer>,
    pilot: ArcSwap<PilotState>,
    /// Known clients; locked by the writers (Zenoh callbacks) and telemetry, never by the control
    /// thread. Every change of the pilot happens under this lock, so writers never race.
    operators: Mutex<BTreeMap<String, OperatorInfo>>,
    commands_tx: SyncSender<QueuedCommand>,
    commands_rx: Mutex<Option<Receiver<QueuedCommand>>>,
    waker: OnceLock<Thread>,
}

/// Who holds control: one immutable snapshot, replaced as a whole on every change.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PilotState {
    /// The client holding control.
    pub client: Option<String>,
    /// Whether that client's liveliness token is present.
    pub alive: bool,
    /// Bumped every time the pilot changes; the control thread soft-starts on a change.
    pub generation: u64,
}

/// What the robot knows about one client.
#[derive(Debug, Clone, Default)]
pub struct OperatorInfo {
    /// Its liveliness token is present.
    pub alive: bool,
    /// Its latest hello.
    pub hello: Option<OperatorHello>,
    /// Its latest heartbeat, for the status echo.
    pub echo: Option<HeartbeatEcho>,
}

impl Default for InputHub {
    fn default() -> Self {
        Self::new()
    }
}

fn decode_counted<M: Message>(counters: &StreamCounters, payload: &[u8]) -> Result<M, IngestError> {
    asha_protocol::decode::<M>(payload).map_err(|error| {
        counters.rejected.fetch_add(1, Ordering::Relaxed);
        IngestError::Decode(error)
    })
}

impl InputHub {
    /// An empty hub.
    pub fn new() -> Self {
        let (commands_tx, commands_rx) = sync_channel(COMMAND_QUEUE);
        Self {
            trackers: Slot::default(),
            hmd: Slot::default(),
            gloves: Slot::default(),
            pedals: Slot::default(),
            face: Slot::default(),
            calibration: Slot::default(),
            hello: StreamActivity::default(),
            heartbeat: StreamActivity::default(),
            command: StreamActivity::default(),
            audio: StreamActivity::default(),
            keyframes: KeyframeRequests::default(),
            recording: RecordingRequests::default(),
            security: Arc::default(),
            lips: Slot::default(),
            audio_player: OnceLock::new(),
            pilot: ArcSwap::from_pointee(PilotState::default()),
            operators: Mutex::new(BTreeMap::new()),
            commands_tx,
            commands_rx: Mutex::new(Some(commands_rx)),
            waker: OnceLock::new(),
        }
    }

    /// Registers the control thread so that fresh samples wake it.
    pub fn set_waker(&self, thread: Thread) {
        let _ = self.waker.set(thread);
    }

    /// Takes the receiving end of the command queue (once, by the control thread).
    pub fn take_command_receiver(&self) -> Option<Receiver<QueuedCommand>> {
        self.commands_rx
            .lock()
            .ok()
            .and_then(|mut guard| guard.take())
    }

    fn wake(&self) {
        if let Some(thread) = self.waker.get() {
            thread.unpark();
        }
    }

    /// Who holds control, without a lock or an allocation (the control thread reads this).
    pub fn pilot_state(&self) -> arc_swap::Guard<Arc<PilotState>> {
        self.pilot.load()
    }

    /// The client holding control.
    pub fn pilot(&self) -> Option<String> {
        self.pilot.load().client.clone()
    }

    /// Bumped every time the pilot changes; the control thread soft-starts on a change.
    pub fn pilot_generation(&self) -> u64 {
        self.pilot.load().generation
    }

    /// Whether the pilot's liveliness token is present.
    pub fn pilot_alive(&self) -> bool {
        self.pilot.load().alive
    }

    /// Whether `client`'s liveliness token is present.
    pub fn is_alive(&self, client: &str) -> bool {
        self.lock_operators()
            .get(client)
            .is_some_and(|info| info.alive)
    }

    /// Snapshot of the known clients.
    pub fn operators(&self) -> BTreeMap<String, OperatorInfo> {
        self.lock_operators().clone()
    }

    fn lock_operators(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, OperatorInfo>> {
        // A writer that panicked left a consistent table (every update is one assignment).
        self.operators
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Publishes the pilot state for `client` as seen in `ops` (called with the table locked, so
    /// writers are serialised); a change of client bumps the generation and clears the slots.
    fn publish_pilot(&self, ops: &BTreeMap<String, OperatorInfo>, client: Option<String>) {
        let current = self.pilot.load();
        let alive = client
            .as_ref()
            .is_some_and(|client| ops.get(client).is_some_and(|info| info.alive));
        let changed = current.client != client;
        if !changed && current.alive == alive {
            return;
        }
        let generation = current.generation + u64::from(changed);
        self.pilot.store(Arc::new(PilotState {
            client,
            alive,
            generation,
        }));
        if changed {
            self.trackers.clear();
            self.hmd.clear();
            self.gloves.clear();
            self.pedals.clear();
            self.face.clear();
            self.lips.clear();
            // A calibration describes its sender's body: the next pilot sends its own.
            self.calibration.clear();
        }
    }

    /// Gives control to `client` if its liveliness token is present and no other live client
    /// holds it.
    pub fn take_control(&self, client: &str) -> Result<(), ControlRefusal> {
        let ops = self.lock_operators();
        if !ops.get(client).is_some_and(|info| info.alive) {
            return Err(ControlRefusal::NotAlive {
                client: client.to_owned(),
            });
        }
        let current = self.pilot.load();
        if let Some(pilot) = current.client.as_deref()
            && pilot != client
            && current.alive
        {
            return Err(ControlRefusal::Busy {
                pilot: pilot.to_owned(),
            });
        }
        self.publish_pilot(&ops, Some(client.to_owned()));
        drop(ops);
        self.wake();
        Ok(())
    }

    /// Releases control if `client` holds it.
    pub fn release_control(&self, client: &str) -> bool {
        let ops = self.lock_operators();
        let released = self.pilot.load().client.as_deref() == Some(client);
        if released {
            self.publish_pilot(&ops, None);
        }
        drop(ops);
        self.wake();
        released
    }

    /// A client's liveliness token appeared or disappeared.
    pub fn operator_liveliness(&self, client: &str, alive: bool) {
        let mut ops = self.lock_operators();
        ops.entry(client.to_owned()).or_default().alive = alive;
        let pilot = self.pilot.load().client.clone();
        if !alive && pilot.as_deref() == Some(client) {
            // The pilot is gone: the control thread sees no pilot and holds.
            self.publish_pilot(&ops, None);
        } else {
            self.publish_pilot(&ops, pilot);
        }
        drop(ops);
        self.wake();
    }

    fn check_pilot(
        &self,
        counters: &StreamCounters,
        sender: Option<&str>,
    ) -> Result<(), IngestError> {
        if sender.is_some() && self.pilot.load().client.as_deref() == sender {
            Ok(())
        } else {
            counters.not_pilot.fetch_add(1, Ordering::Relaxed);
            Err(IngestError::NotPilot {
                sender: sender.map(str::to_owned),
            })
        }
    }

    fn store<M: Message>(&self, slot: &Slot<M>, message: M, rx_us: u64) -> Result<(), IngestError> {
        if let Some(latest) = slot.latest.load().as_ref() {
            let latest_seq = latest.value.header().seq;
            let seq = message.header().seq;
            // A much smaller sequence number means the sender restarted; accept it.
            if seq <= latest_seq && latest_seq - seq < 1_000 {
                slot.counters.out_of_order.fetch_add(1, Ordering::Relaxed);
                return Err(IngestError::OutOfOrder {
                    seq,
                    latest: latest_seq,
                });
            }
        }
        slot.latest.store(Some(Arc::new(Received {
            value: message,
            rx_us,
        })));
        slot.counters.accepted.fetch_add(1, Ordering::Relaxed);
        self.wake();
        Ok(())
    }

    /// Decodes, checks and stores a pilot stream sample.
    pub fn ingest<M: Message>(
        &self,
        slot: &Slot<M>,
        payload: &[u8],
        sender: Option<&str>,
        rx_us: u64,
    ) -> Result<(), IngestError> {
        let message = decode_counted::<M>(&slot.counters, payload)?;
        self.check_pilot(&slot.counters, sender)?;
        self.store(slot, message, rx_us)
    }

    /// Handles a hello sample from any client.
    pub fn ingest_hello(&self, payload: &[u8], rx_us: u64) -> Result<OperatorHello, IngestError> {
        let hello = decode_counted::<OperatorHello>(&self.hello.counters, payload)?;
        self.hello.accept(rx_us);
        self.lock_operators()
            .entry(hello.client_id.clone())
            .or_default()
            .hello = Some(hello.clone());
        Ok(hello)
    }

    /// Checks and counts an operator audio packet from the pilot and hands it to the audio
    /// player (when one is set); a packet the player refuses (not one 20 ms mono Opus frame) is
    /// counted as rejected, but still shows the stream is alive.
    pub fn ingest_audio(
        &self,
        payload: &[u8],
        sender: Option<&str>,
        rx_us: u64,
    ) -> Result<(), IngestError> {
        let packet = AudioPacket::decode(payload).map_err(|error| {
            self.audio.counters.rejected.fetch_add(1, Ordering::Relaxed);
            IngestError::Media(error)
        })?;
        self.check_pilot(&self.audio.counters, sender)?;
        self.audio.accept(rx_us);
        if let Some(player) = self.audio_player.get()
            && !(player.0)(packet)
        {
            self.audio.counters.rejected.fetch_add(1, Ordering::Relaxed);
        }
        Ok(())
    }

    /// Sets where the pilot's audio packets go (once; the robot's audio playback). The player
    /// never blocks and returns whether it took the packet.
    pub fn set_audio_player(&self, player: AudioPlayer) {
        let _ = self.audio_player.set(player);
    }

    /// Stores the latest lip-sync weights (a lock-free swap; the control thread is not woken).
    pub fn offer_lips(&self, lips: LipFrame, rx_us: u64) {
        self.lips
            .latest
            .store(Some(Arc::new(Received { value: lips, rx_us })));
        self.lips.counters.accepted.fetch_add(1, Ordering::Relaxed);
    }

    /// Handles a heartbeat from any client: remembered for the status echo.
    pub fn ingest_heartbeat(
        &self,
        payload: &[u8],
        rx_us: u64,
        rx_wall_us: u64,
    ) -> Result<(), IngestError> {
        let heartbeat = decode_counted::<Heartbeat>(&self.heartbeat.counters, payload)?;
        self.heartbeat.accept(rx_us);
        self.lock_operators()
            .entry(heartbeat.client_id.clone())
            .or_default()
            .echo = Some(HeartbeatEcho {
            client_id: heartbeat.client_id.clone(),
            client_seq: heartbeat.header.seq,
            client_stamp_us: heartbeat.header.stamp_us,
            robot_rx_us: rx_wall_us,
        });
        Ok(())
    }

    /// Queues a command for the control thread; its outcome arrives on the returned receiver.
    pub fn queue_command(
        &self,
        request: CommandRequest,
        rx_us: u64,
    ) -> Result<tokio::sync::oneshot::Receiver<CommandOutcome>, CommandQueueFull> {
        let (reply, outcome) = tokio::sync::oneshot::channel();
        match self.commands_tx.try_send(QueuedCommand {
            request,
            rx_us,
            reply,
        }) {
            Ok(()) => {
                self.wake();
                Ok(outcome)
            }
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => Err(CommandQueueFull),
        }
    }
}

/// The command queue is full (or the control thread has stopped).
#[derive(Debug, Clone, Copy, thiserror::Error)]
#[error("the control thread's command queue is full")]
pub struct CommandQueueFull;

#[cfg(test)]
mod tests;
