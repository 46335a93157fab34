//! The audio threads: capture → Opus → publish, and receive → jitter buffer → decode → sink.
//!
//! Each runs on its own `std::thread`; nothing here waits on the caller. Received packets come in
//! through a bounded queue ([`PlaybackInput::offer`], never blocking, a full queue drops and
//! counts); the playback thread ticks every 20 ms on its own clock, so a stalled network shows up
//! as jitter-buffer underruns and concealment, never as a stalled thread. Bad packets are
//! rejected and counted in [`AudioStats`] and the thread goes on.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use asha_protocol::media::AudioPacket;

use super::codec::{
    AudioDecoder, AudioEncoder, CodecError, EncoderSettings, FRAME_SAMPLES, FRAME_US, check_packet,
};
use super::jitter::{JitterBuffer, JitterSettings, Playout};
use super::source::{AudioSink, AudioSource};

/// Received packets queued for the playback thread at most.
const INPUT_QUEUE: usize = 64;
/// Latency samples kept for percentiles.
const LATENCY_WINDOW: usize = 4096;

/// The wall clock, µs since the Unix epoch (packet stamps are wall time).
pub fn wall_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |elapsed| elapsed.as_micros() as u64)
}

/// Counters of one audio direction, readable from any thread.
#[derive(Debug, Default)]
pub struct AudioStats {
    /// Packets encoded and published (capture side).
    pub sent: AtomicU64,
    /// Capture or encode failures (capture side).
    pub capture_errors: AtomicU64,
    /// Packets accepted into the jitter buffer.
    pub received: AtomicU64,
    /// Packets refused: bad header fields, not one 20 ms mono Opus frame, or unparsable.
    pub rejected: AtomicU64,
    /// Packets dropped because the playback queue was full.
    pub queue_full: AtomicU64,
    /// Packets buffered now.
    pub depth: AtomicU64,
    /// Frames whose packet was missing when due.
    pub lost: AtomicU64,
    /// Packets that arrived after their frame was played.
    pub late: AtomicU64,
    /// Packets dropped because the jitter buffer was full (the oldest go).
    pub overflow: AtomicU64,
    /// Times the jitter buffer ran dry and pre-buffered again.
    pub underruns: AtomicU64,
    /// Packets the jitter buffer dropped to trim surplus delay.
    pub trimmed: AtomicU64,
    /// Lost frames rebuilt from in-band FEC.
    pub fec: AtomicU64,
    /// Lost frames concealed (PLC).
    pub concealed: AtomicU64,
    /// Packets libopus could not decode.
    pub undecodable: AtomicU64,
    /// Frames handed to the sink.
    pub played: AtomicU64,
    /// Sink write failures.
    pub sink_errors: AtomicU64,
    /// Encode time of the latest frame, ns.
    pub encode_ns: AtomicU64,
    /// Decode time of the latest frame, ns.
    pub decode_ns: AtomicU64,
    latency_us: Mutex<VecDeque<u64>>,
    encode_window_ns: Mutex<VecDeque<u64>>,
    decode_window_ns: Mutex<VecDeque<u64>>,
}

fn push_window(window: &Mutex<VecDeque<u64>>, value: u64) {
    let mut window = window
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if window.len() == LATENCY_WINDOW {
        window.pop_front();
    }
    window.push_back(value);
}

/// Percentiles of a window of samples.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Spread {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Samples.
    pub count: usize,
}

fn spread(window: &Mutex<VecDeque<u64>>, scale: f64) -> Spread {
    let mut values: Vec<u64> = window
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .iter()
        .copied()
        .collect();
    if values.is_empty() {
        return Spread::default();
    }
    values.sort_unstable();
    let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize] as f64 * scale;
    Spread {
        p50: at(0.5),
        p99: at(0.99),
        max: at(1.0),
        count: values.len(),
    }
}

impl AudioStats {
    fn count(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Capture stamp → handed to the sink, ms (20 ms framing and the jitter buffer included;
    /// the codec's 6.5 ms lookahead and device buffers are not).
    pub fn latency_ms(&self) -> Spread {
        spread(&self.latency_us, 1e-3)
    }

    /// Encode time per frame, ms.
    pub fn encode_ms(&self) -> Spread {
        spread(&self.encode_window_ns, 1e-6)
    }

    /// Decode time per frame, ms.
    pub fn decode_ms(&self) -> Spread {
        spread(&self.decode_window_ns, 1e-6)
    }

    /// Frames lost (concealed or rebuilt) as a share of those due, percent.
    pub fn loss_pct(&self) -> f64 {
        let lost = self.lost.load(Ordering::Relaxed) as f64;
        let played = self.played.load(Ordering::Relaxed) as f64;
        if played > 0.0 {
            100.0 * lost / played
        } else {
            0.0
        }
    }

    /// One line for logs and summaries.
    pub fn summary(&self) -> String {
        let load = |counter: &AtomicU64| counter.load(Ordering::Relaxed);
        format!(
            "sent {} received {} played {} buffer {} lost {} ({:.1}%) fec {} late {} rejected {}",
            load(&self.sent),
            load(&self.received),
            load(&self.played),
            load(&self.depth),
            load(&self.lost),
            self.loss_pct(),
            load(&self.fec),
            load(&self.late),
            load(&self.rejected),
        )
    }
}

/// The stop flag of the audio threads.
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag not yet raised.
    pub fn new() -> Self {
        Self::default()
    }
    /// Asks the threads to stop.
    pub fn stop(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    /// Whether stop was asked for.
    pub fn stopped(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Sleeps until `deadline` unless stopped first (in slices, so a stop is seen within 20 ms).
fn sleep_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now {
        std::thread::sleep(deadline - now);
    }
}

/// Starts the capture thread: 20 ms frames from `source`, encoded and handed to `publish`
/// (encoded packet bytes), until the source ends or `stop` is raised.
pub fn spawn_capture(
    mut source: Box<dyn AudioSource>,
    settings: EncoderSettings,
    publish: Box<dyn Fn(Vec<u8>) + Send>,
    stats: Arc<AudioStats>,
    stop: StopFlag,
) -> Result<JoinHandle<()>, CodecError> {
    let mut encoder = AudioEncoder::new(&settings)?;
    std::thread::Builder::new()
        .name("audio-capture".to_owned())
        .spawn(move || {
            let mut frame = vec![0.0f32; FRAME_SAMPLES];
            let start = Instant::now();
            let start_wall_us = wall_us();
            let mut frame_idx: u64 = 0;
            while !stop.stopped() {
                let paced = source.paced();
                if !paced {
                    // The frame covering [k, k+1) × 20 ms is complete at (k + 1) × 20 ms.
                    sleep_until(start + Duration::from_micros((frame_idx + 1) * FRAME_US));
                }
                match source.read_frame(&mut frame) {
                    Ok(true) => {}
                    Ok(false) => break,
                    Err(error) => {
                        AudioStats::count(&stats.capture_errors);
                        tracing::warn!("audio capture: {error}");
                        std::thread::sleep(Duration::from_micros(FRAME_US));
                        continue;
                    }
                }
                let stamp_us = if paced {
                    wall_us().saturating_sub(FRAME_US)
                } else {
                    start_wall_us + frame_idx * FRAME_US
                };
                frame_idx += 1;
                let began = Instant::now();
                let encoded = encoder.encode(&frame, stamp_us).map_err(|e| e.to_string());
                let encode_ns = began.elapsed().as_nanos() as u64;
                stats.encode_ns.store(encode_ns, Ordering::Relaxed);
                push_window(&stats.encode_window_ns, encode_ns);
                match encoded.and_then(|packet| packet.encode().map_err(|e| e.to_string())) {
                    Ok(bytes) => {
                        publish(bytes);
                        AudioStats::count(&stats.sent);
                    }
                    Err(error) => {
                        AudioStats::count(&stats.capture_errors);
                        tracing::warn!("audio encode: {error}");
                    }
                }
            }
        })
        .map_err(|error| CodecError::Thread(error.to_string()))
}

/// A packet waiting in the jitter buffer.
#[derive(Debug, Clone)]
struct Buffered {
    stamp_us: u64,
    payload: Vec<u8>,
}

impl AsRef<[u8]> for Buffered {
    fn as_ref(&self) -> &[u8] {
        &self.payload
    }
}

/// Where received packets enter the playback thread (cheap to clone, never blocks).
#[derive(Debug, Clone)]
pub struct PlaybackInput {
    tx: SyncSender<AudioPacket>,
    stats: Arc<AudioStats>,
}

impl PlaybackInput {
    /// Checks `bytes` (header and Opus payload) and queues it; bad or surplus packets are
    /// counted and dropped. Returns whether the packet was queued.
    pub fn offer(&self, bytes: &[u8]) -> bool {
        let packet = match AudioPacket::decode(bytes) {
            Ok(packet) => packet,
            Err(_) => {
                AudioStats::count(&self.stats.rejected);
                return false;
            }
        };
        self.offer_packet(packet)
    }

    /// Checks and queues an already parsed packet.
    pub fn offer_packet(&self, packet: AudioPacket) -> bool {
        if check_packet(&packet).is_err() {
            AudioStats::count(&self.stats.rejected);
            return false;
        }
        match self.tx.try_send(packet) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                AudioStats::count(&self.stats.queue_full);
                false
            }
        }
    }
}

/// Called once per 20 ms tick with the frame handed to the sink (`None`: nothing played).
pub type FrameHook = Box<dyn FnMut(Option<&[f32]>) + Send>;

/// Starts the playback thread: every 20 ms it drains the queue into the jitter buffer, plays one
/// frame (decoded, FEC-rebuilt, concealed, or nothing while idle) into `sink` and calls `hook`.
pub fn spawn_playback(
    mut sink: Box<dyn AudioSink>,
    jitter: JitterSettings,
    mut hook: FrameHook,
    stats: Arc<AudioStats>,
    stop: StopFlag,
) -> Result<(PlaybackInput, JoinHandle<()>), CodecError> {
    let (tx, rx): (SyncSender<AudioPacket>, Receiver<AudioPacket>) = sync_channel(INPUT_QUEUE);
    let mut decoder = AudioDecoder::new()?;
    let input = PlaybackInput {
        tx,
        stats: stats.clone(),
    };
    let handle = std::thread::Builder::new()
        .name("audio-playback".to_owned())
        .spawn(move || {
            let mut buffer: JitterBuffer<Buffered> = JitterBuffer::new(jitter);
            let start = Instant::now();
            let mut tick: u64 = 0;
            while !stop.stopped() {
                tick += 1;
                sleep_until(start + Duration::from_micros(tick * FRAME_US));
                while let Ok(packet) = rx.try_recv() {
                    buffer.push(
                        packet.seq,
                        Buffered {
                            stamp_us: packet.stamp_us,
                            payload: packet.payload,
                        },
                    );
                }
                let playout = buffer.pop();
                let stamp_us = match &playout {
                    Playout::Packet(buffered) => Some(buffered.stamp_us),
                    _ => None,
                };
                let began = Instant::now();
                let frame = decoder.decode(&playout);
                let decode_ns = began.elapsed().as_nanos() as u64;
                if let Some(frame) = frame {
                    stats.decode_ns.store(decode_ns, Ordering::Relaxed);
                    push_window(&stats.decode_window_ns, decode_ns);
                    if sink.write_frame(frame).is_err() {
                        AudioStats::count(&stats.sink_errors);
                    }
                    AudioStats::count(&stats.played);
                    if let Some(stamp_us) = stamp_us {
                        push_window(&stats.latency_us, wall_us().saturating_sub(stamp_us));
                    }
                }
                hook(frame);
                let jitter = buffer.stats();
                let decode = decoder.stats();
                stats.depth.store(buffer.depth() as u64, Ordering::Relaxed);
                stats.received.store(jitter.received, Ordering::Relaxed);
                stats.lost.store(jitter.lost, Ordering::Relaxed);
                stats
                    .late
                    .store(jitter.late + jitter.duplicate, Ordering::Relaxed);
                stats.overflow.store(jitter.overflow, Ordering::Relaxed);
                stats.underruns.store(jitter.underruns, Ordering::Relaxed);
                stats.trimmed.store(jitter.trimmed, Ordering::Relaxed);
                stats.fec.store(decode.fec, Ordering::Relaxed);
                stats.concealed.store(decode.concealed, Ordering::Relaxed);
                stats
                    .undecodable
                    .store(decode.undecodable, Ordering::Relaxed);
            }
            if let Err(error) = sink.finish() {
                tracing::warn!("audio sink: {error}");
            }
        })
        .map_err(|error| CodecError::Thread(error.to_string()))?;
    Ok((input, handle))
}
