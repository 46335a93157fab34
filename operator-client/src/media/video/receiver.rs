//! The decoder thread of one camera.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use asha_protocol::media::{StereoLayout, VideoCodec, VideoFrame};
use openh264::decoder::Decoder;
use openh264::formats::YUVSource;

use super::display::PictureSlot;
use super::forward::Forwarder;
use super::stats::VideoStats;
use crate::link::now_us;

/// Frames waiting for the decoder; more are dropped (and counted) rather than queued.
pub const QUEUE: usize = 4;

/// One camera's decoder thread and its counters.
#[derive(Debug)]
pub struct VideoReceiver {
    camera: String,
    queue: Option<SyncSender<Vec<u8>>>,
    stats: Arc<Mutex<VideoStats>>,
    dropped: Arc<AtomicU64>,
    needs_keyframe: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl VideoReceiver {
    /// Starts the decoder thread; `forwarder` gets every valid access unit (from a keyframe on).
    pub fn start(camera: &str, forwarder: Option<Forwarder>) -> std::io::Result<Self> {
        Self::start_with_display(camera, forwarder, None)
    }

    /// [`VideoReceiver::start`], also handing every decoded picture to `display` (the desktop
    /// window's latest-value slot).
    pub fn start_with_display(
        camera: &str,
        forwarder: Option<Forwarder>,
        display: Option<Arc<PictureSlot>>,
    ) -> std::io::Result<Self> {
        let (queue, frames) = sync_channel(QUEUE);
        let stats = Arc::new(Mutex::new(VideoStats::default()));
        let needs_keyframe = Arc::new(AtomicBool::new(false));
        let thread = {
            let (stats, needs_keyframe) = (stats.clone(), needs_keyframe.clone());
            std::thread::Builder::new()
                .name("video-decode".to_owned())
                .spawn(move || {
                    decode_loop(
                        &frames,
                        &stats,
                        &needs_keyframe,
                        forwarder.as_ref(),
                        display.as_deref(),
                    );
                })?
        };
        Ok(Self {
            camera: camera.to_owned(),
            queue: Some(queue),
            stats,
            dropped: Arc::new(AtomicU64::new(0)),
            needs_keyframe,
            thread: Some(thread),
        })
    }

    /// The camera.
    pub fn camera(&self) -> &str {
        &self.camera
    }

    /// What the Zenoh callback calls with each sample's bytes: never blocks.
    pub fn sink(&self) -> impl Fn(Vec<u8>) + Send + Sync + 'static {
        let (queue, dropped) = (self.queue.clone(), self.dropped.clone());
        move |bytes| {
            if let Some(queue) = &queue
                && let Err(TrySendError::Full(_)) = queue.try_send(bytes)
            {
                dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Hands one frame to the decoder (what [`VideoReceiver::sink`] does).
    pub fn push(&self, bytes: Vec<u8>) {
        (self.sink())(bytes);
    }

    /// Whether the decoder wants a keyframe (cleared by the call).
    pub fn take_keyframe_request(&self) -> bool {
        self.needs_keyframe.swap(false, Ordering::Relaxed)
    }

    /// The shared counters, for readers on other threads (the desktop window).
    pub fn stats_handle(&self) -> Arc<Mutex<VideoStats>> {
        self.stats.clone()
    }

    /// The counters and windows.
    pub fn stats(&self) -> MutexGuard<'_, VideoStats> {
        let mut stats = self
            .stats
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        stats.dropped = self.dropped.load(Ordering::Relaxed);
        stats
    }

    /// Stops the decoder after the frames already queued.
    pub fn stop(&mut self) {
        self.queue = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for VideoReceiver {
    fn drop(&mut self) {
        self.stop();
    }
}

fn lock(stats: &Mutex<VideoStats>) -> MutexGuard<'_, VideoStats> {
    stats
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn decode_loop(
    frames: &Receiver<Vec<u8>>,
    stats: &Mutex<VideoStats>,
    needs_keyframe: &AtomicBool,
    forwarder: Option<&Forwarder>,
    display: Option<&PictureSlot>,
) {
    let start = Instant::now();
    let mut decoder = match Decoder::new() {
        Ok(decoder) => decoder,
        Err(error) => {
            tracing::error!(%error, "cannot create the H.264 decoder; video is off");
            return;
        }
    };
    let mut synced = false;
    let mut last_seq: Option<u64> = None;
    // Every queued frame is handled; the senders' drop ends the loop.
    while let Ok(bytes) = frames.recv() {
        lock(stats).received += 1;
        let frame = match VideoFrame::decode(&bytes) {
            Ok(frame) if frame.codec == VideoCodec::H264 => frame,
            _ => {
                lock(stats).bad_frames += 1;
                continue;
            }
        };
        let follows = last_seq.is_some_and(|last| frame.seq == last.wrapping_add(1));
        last_seq = Some(frame.seq);
        if frame.keyframe {
            lock(stats).keyframes += 1;
            synced = true;
        } else if synced && !follows {
            // An access unit is missing (dropped at the queue, lost, or refused above): this
            // frame's reference may be gone, so wait for the next keyframe instead of feeding
            // the decoder a stream it cannot decode.
            lock(stats).gaps += 1;
            synced = false;
        }
        if !synced {
            // Nothing to decode from yet: a P frame without its reference.
            needs_keyframe.store(true, Ordering::Relaxed);
            continue;
        }
        if let Some(forwarder) = forwarder {
            forwarder.send(&bytes, frame.keyframe);
        }
        let started = Instant::now();
        match decoder.decode(&frame.payload) {
            Ok(Some(picture)) => {
                let decode_ms = started.elapsed().as_secs_f64() * 1000.0;
                let (width, height) = picture.dimensions();
                let view_w = match frame.layout {
                    StereoLayout::SideBySide => width / 2,
                    _ => width,
                };
                let (stride, _, _) = picture.strides();
                let stamp = asha_protocol::stamp::read(asha_protocol::stamp::Luma {
                    data: picture.y(),
                    stride,
                    width: view_w,
                    height,
                });
                let latency_ms =
                    stamp.map(|stamp| (now_us() as f64 - stamp.stamp_us as f64) / 1000.0);
                if let Some(display) = display {
                    display.put(
                        (picture.y(), picture.u(), picture.v()),
                        picture.strides(),
                        (width, height),
                        frame.layout == StereoLayout::SideBySide,
                    );
                }
                let mut stats = lock(stats);
                stats.size = Some((width, height));
                stats.last_counter = stamp.map(|stamp| stamp.counter);
                stats.decoded(start.elapsed(), frame.keyframe, decode_ms, latency_ms);
            }
            Ok(None) => {}
            Err(error) => {
                let mut stats = lock(stats);
                stats.decode_errors += 1;
                if stats.decode_errors.is_power_of_two() {
                    tracing::warn!(%error, errors = stats.decode_errors, "undecodable video frame");
                }
                // Start again from the next keyframe.
                synced = false;
                needs_keyframe.store(true, Ordering::Relaxed);
            }
        }
    }
}
