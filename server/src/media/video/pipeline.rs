//! One camera's threads: capture → (one-slot hand-off) → H.264 encode → publish, and a side
//! thread for the JPEG preview and the depth frames.
//!
//! The capture thread never waits for the encoder: a frame the encoder has not taken yet is
//! replaced by the newer one and counted as dropped. The encoder never waits for the network
//! (the video publisher drops under congestion). Nothing here touches the control thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use asha_protocol::media::{StereoLayout, VideoCodec, VideoFrame};
use asha_protocol::robot_to_operator::CameraStatus;

use super::encoder::{EncoderSettings, H264Encoder};
use super::frame::I420Frame;
use super::handoff::Handoff;
use super::pattern::PatternScene;
use super::preview::encode_preview;
use super::source::Capture;
use crate::media::settings::CameraSettings;
use crate::transport::CameraPublishers;

/// How long a waiting thread sleeps before it looks at the stop flag again.
const POLL: Duration = Duration::from_millis(100);

/// What a camera's threads share with the status and the command path.
#[derive(Debug)]
pub struct CameraShared {
    /// The camera's settings.
    pub settings: CameraSettings,
    /// Set by `request_keyframe` and by a first subscriber; the encoder clears it.
    pub keyframe_requested: AtomicBool,
    captured: AtomicU64,
    published: AtomicU64,
    keyframes: AtomicU64,
    dropped: AtomicU64,
    errors: AtomicU64,
    depth_published: AtomicU64,
    preview_published: AtomicU64,
    running: AtomicBool,
    encode_ms: Mutex<Vec<f32>>,
    run_encode_ms: Mutex<Vec<f32>>,
    error: Mutex<Option<String>>,
    last_report: Mutex<(Instant, u64)>,
    /// The in-process depth consumer, once one asked ([`crate::media::MediaHandle::depth_tap`]).
    pub depth_tap: std::sync::OnceLock<Arc<super::depth_tap::DepthTap>>,
}

impl CameraShared {
    /// A camera that has not started yet.
    pub fn new(settings: CameraSettings) -> Self {
        Self {
            settings,
            keyframe_requested: AtomicBool::new(true),
            captured: AtomicU64::new(0),
            published: AtomicU64::new(0),
            keyframes: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            errors: AtomicU64::new(0),
            depth_published: AtomicU64::new(0),
            preview_published: AtomicU64::new(0),
            running: AtomicBool::new(false),
            encode_ms: Mutex::new(Vec::new()),
            run_encode_ms: Mutex::new(Vec::new()),
            error: Mutex::new(None),
            last_report: Mutex::new((Instant::now(), 0)),
            depth_tap: std::sync::OnceLock::new(),
        }
    }

    /// Records a failure (logged by the caller).
    pub fn fail(&self, message: String) {
        self.errors.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut error) = self.error.lock() {
            *error = Some(message);
        }
    }

    /// Marks the camera stopped for good, with why.
    pub fn stopped(&self, message: String) {
        self.running.store(false, Ordering::Relaxed);
        self.fail(message);
    }

    /// The counters for the status; fps and the median encode time cover the time since the
    /// previous call.
    pub fn report(&self) -> CameraStatus {
        let published = self.published.load(Ordering::Relaxed);
        let fps = match self.last_report.lock() {
            Ok(mut last) => {
                let elapsed = last.0.elapsed().as_secs_f64();
                let fps = if elapsed > 0.0 {
                    published.saturating_sub(last.1) as f64 / elapsed
                } else {
                    0.0
                };
                *last = (Instant::now(), published);
                fps
            }
            Err(_) => 0.0,
        };
        let encode_ms = match self.encode_ms.lock() {
            Ok(mut times) => {
                times.sort_by(f32::total_cmp);
                let median = times.get(times.len() / 2).copied().unwrap_or(0.0);
                times.clear();
                f64::from(median)
            }
            Err(_) => 0.0,
        };
        CameraStatus {
            name: self.settings.name.clone(),
            running: self.running.load(Ordering::Relaxed),
            captured: self.captured.load(Ordering::Relaxed),
            published,
            keyframes: self.keyframes.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            errors: self.errors.load(Ordering::Relaxed),
            fps,
            encode_ms,
            depth_published: self.depth_published.load(Ordering::Relaxed),
            preview_published: self.preview_published.load(Ordering::Relaxed),
            error: self.error.lock().ok().and_then(|error| error.clone()),
        }
    }

    fn record_encode(&self, ms: f32) {
        if let Ok(mut times) = self.encode_ms.lock() {
            // Bounded even if nobody reads the status.
            if times.len() < 4096 {
                times.push(ms);
            }
        }
        if let Ok(mut times) = self.run_encode_ms.lock()
            && times.len() < 200_000
        {
            times.push(ms);
        }
    }

    /// Every encode time (ms) since the start or the previous call, which empties the list (for
    /// benchmarks).
    pub fn take_encode_times(&self) -> Vec<f32> {
        self.run_encode_ms
            .lock()
            .map(|mut times| std::mem::take(&mut *times))
            .unwrap_or_default()
    }
}

/// The threads of one running camera.
#[derive(Debug)]
pub struct CameraThreads {
    handles: Vec<std::thread::JoinHandle<()>>,
}

impl CameraThreads {
    /// Waits for the threads (after the stop flag was set).
    pub fn join(self) {
        for handle in self.handles {
            let _ = handle.join();
        }
    }
}

/// Starts the capture, encoder and preview/depth threads of one camera.
pub fn spawn(
    shared: Arc<CameraShared>,
    capture: Box<dyn Capture>,
    publishers: CameraPublishers,
    stop: Arc<AtomicBool>,
    placement: crate::placement::Placement,
) -> std::io::Result<CameraThreads> {
    let settings = shared.settings.clone();
    let (width, height) = (usize::from(settings.width), usize::from(settings.height));
    let encoder_settings = EncoderSettings {
        width,
        height,
        fps: settings.fps,
        bitrate_bps: settings.bitrate_bps,
        keyframe_every: ((settings.keyframe_interval_s * settings.fps).round() as u32).max(1),
        threads: settings.encoder_threads,
        slice_max_bytes: settings.slice_max_bytes,
    };
    let to_encoder: Arc<Handoff<Arc<I420Frame>>> = Arc::new(Handoff::default());
    let to_aux: Arc<Handoff<Arc<I420Frame>>> = Arc::new(Handoff::default());
    let (recycle_tx, recycle_rx) = sync_channel::<Arc<I420Frame>>(2);
    let publishers = Arc::new(publishers);
    let scene = capture.scene();
    let aux_hz = settings.preview_hz.max(if scene.is_some() {
        settings.depth_hz
    } else {
        0.0
    });
    shared.running.store(true, Ordering::Relaxed);
    let mut handles = Vec::new();
    {
        let (shared, stop, to_encoder, to_aux, placement) = (
            shared.clone(),
            stop.clone(),
            to_encoder.clone(),
            to_aux.clone(),
            placement.clone(),
        );
        handles.push(
            std::thread::Builder::new()
                .name("video-capture".to_owned())
                .spawn(move || {
                    crate::placement::apply_and_log("video-capture", &placement);
                    capture_loop(CaptureLoop {
                        shared,
                        capture,
                        to_encoder,
                        to_aux,
                        aux_hz,
                        recycled: recycle_rx,
                        stop,
                        width,
                        height,
                    });
                })?,
        );
    }
    {
        let (shared, stop, publishers, placement) = (
            shared.clone(),
            stop.clone(),
            publishers.clone(),
            placement.clone(),
        );
        handles.push(
            std::thread::Builder::new()
                .name("video-encode".to_owned())
                .spawn(move || {
                    crate::placement::apply_and_log("video-encode", &placement);
                    encode_loop(
                        &shared,
                        encoder_settings,
                        &to_encoder,
                        &recycle_tx,
                        &publishers,
                        &stop,
                    );
                })?,
        );
    }
    if aux_hz > 0.0 {
        handles.push(
            std::thread::Builder::new()
                .name("video-aux".to_owned())
                .spawn(move || {
                    crate::placement::apply_and_log("video-aux", &placement);
                    aux_loop(&shared, scene, &to_aux, &publishers, &stop);
                })?,
        );
    }
    Ok(CameraThreads { handles })
}

struct CaptureLoop {
    shared: Arc<CameraShared>,
    capture: Box<dyn Capture>,
    to_encoder: Arc<Handoff<Arc<I420Frame>>>,
    to_aux: Arc<Handoff<Arc<I420Frame>>>,
    aux_hz: f64,
    recycled: Receiver<Arc<I420Frame>>,
    stop: Arc<AtomicBool>,
    width: usize,
    height: usize,
}

fn capture_loop(mut parts: CaptureLoop) {
    let aux_period = (parts.aux_hz > 0.0).then(|| Duration::from_secs_f64(1.0 / parts.aux_hz));
    let mut next_aux = Instant::now();
    // A frame the source did not fill (no picture within its wait) is used next time.
    let mut spare: Option<I420Frame> = None;
    while !parts.stop.load(Ordering::Relaxed) {
        // Reuse a frame the encoder is done with, if nobody else still holds it.
        let mut frame = spare
            .take()
            .or_else(|| {
                parts
                    .recycled
                    .try_recv()
                    .ok()
                    .and_then(|frame| Arc::try_unwrap(frame).ok())
            })
            .unwrap_or_else(|| I420Frame::new(parts.width, parts.height));
        match parts.capture.next(&mut frame) {
            Ok(true) => {}
            Ok(false) => {
                spare = Some(frame);
                continue;
            }
            Err(error) if error.is_fatal() => {
                tracing::error!("{error}; the robot runs without this camera");
                parts.shared.stopped(error.to_string());
                return;
            }
            Err(error) => {
                tracing::warn!("{error}");
                parts.shared.fail(error.to_string());
                spare = Some(frame);
                continue;
            }
        }
        parts.shared.captured.fetch_add(1, Ordering::Relaxed);
        let frame = Arc::new(frame);
        if let Some(period) = aux_period {
            let now = Instant::now();
            if now >= next_aux {
                next_aux = now + period;
                parts.to_aux.offer(frame.clone());
            }
        }
        if parts.to_encoder.offer(frame) {
            parts.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn encode_loop(
    shared: &CameraShared,
    settings: EncoderSettings,
    frames: &Handoff<Arc<I420Frame>>,
    recycle: &SyncSender<Arc<I420Frame>>,
    publishers: &CameraPublishers,
    stop: &AtomicBool,
) {
    let name = &shared.settings.name;
    let mut encoder = match H264Encoder::new(settings) {
        Ok(encoder) => encoder,
        Err(error) => {
            tracing::error!(camera = %name, %error, "cannot create the H.264 encoder");
            shared.stopped(format!("encoder: {error}"));
            return;
        }
    };
    let mut seq = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let Some(frame) = frames.take(POLL) else {
            continue;
        };
        if shared.keyframe_requested.swap(false, Ordering::Relaxed) {
            encoder.force_keyframe();
        }
        let started = Instant::now();
        let unit = match encoder.encode(&frame) {
            Ok(unit) => unit,
            Err(error) => {
                tracing::warn!(camera = %name, %error, "encoding a frame failed");
                shared.fail(format!("encoder: {error}"));
                continue;
            }
        };
        shared.record_encode(started.elapsed().as_secs_f32() * 1000.0);
        if !unit.bytes.is_empty() {
            let video = VideoFrame {
                seq,
                stamp_us: frame.stamp_us,
                codec: VideoCodec::H264,
                keyframe: unit.keyframe,
                layout: shared.settings.layout,
                width: shared.settings.width,
                height: shared.settings.height,
                payload: unit.bytes,
            };
            seq += 1;
            match video
                .encode()
                .map_err(anyhow::Error::from)
                .and_then(|bytes| publishers.video.put(bytes))
            {
                Ok(()) => {
                    shared.published.fetch_add(1, Ordering::Relaxed);
                    if unit.keyframe {
                        shared.keyframes.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(error) => shared.fail(format!("publish: {error}")),
            }
        }
        let _ = recycle.try_send(frame);
    }
}

fn aux_loop(
    shared: &CameraShared,
    scene: Option<PatternScene>,
    frames: &Handoff<Arc<I420Frame>>,
    publishers: &CameraPublishers,
    stop: &AtomicBool,
) {
    let settings = &shared.settings;
    let (view_w, view_h) = settings.left_view();
    let period = |hz: f64| (hz > 0.0).then(|| Duration::from_secs_f64(1.0 / hz));
    let (preview_period, depth_period) = (
        period(settings.preview_hz),
        scene.as_ref().and(period(settings.depth_hz)),
    );
    let (mut next_preview, mut next_depth) = (Instant::now(), Instant::now());
    let (mut preview_seq, mut depth_seq) = (0u64, 0u64);
    while !stop.load(Ordering::Relaxed) {
        let Some(frame) = frames.take(POLL) else {
            continue;
        };
        let now = Instant::now();
        if let Some(period) = preview_period.filter(|_| now >= next_preview) {
            next_preview = now + period.mul_f64(0.9);
            match encode_preview(&frame, view_w, view_h, settings.preview_quality) {
                Ok(preview) => {
                    let message = VideoFrame {
                        seq: preview_seq,
                        stamp_us: frame.stamp_us,
                        codec: VideoCodec::Jpeg,
                        keyframe: true,
                        layout: StereoLayout::Mono,
                        width: preview.width,
                        height: preview.height,
                        payload: preview.jpeg,
                    };
                    preview_seq += 1;
                    match message
                        .encode()
                        .map_err(anyhow::Error::from)
                        .and_then(|bytes| publishers.preview.put(bytes))
                    {
                        Ok(()) => {
                            shared.preview_published.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(error) => shared.fail(format!("preview: {error}")),
                    }
                }
                Err(error) => shared.fail(format!("preview: {error}")),
            }
        }
        if let (Some(period), Some(scene)) = (depth_period.filter(|_| now >= next_depth), &scene) {
            next_depth = now + period.mul_f64(0.9);
            let depth = scene.depth(frame.counter, frame.stamp_us);
            let mut payload = Vec::with_capacity(depth.mm.len() * 2);
            for sample in &depth.mm {
                payload.extend_from_slice(&sample.to_le_bytes());
            }
            let message = VideoFrame {
                seq: depth_seq,
                stamp_us: depth.stamp_us,
                codec: VideoCodec::Depth16,
                keyframe: true,
                layout: StereoLayout::Mono,
                width: depth.width as u16,
                height: depth.height as u16,
                payload,
            };
            depth_seq += 1;
            match message
                .encode()
                .map_err(anyhow::Error::from)
                .and_then(|bytes| publishers.depth.put(bytes))
            {
                Ok(()) => {
                    shared.depth_published.fetch_add(1, Ordering::Relaxed);
                }
                Err(error) => shared.fail(format!("depth: {error}")),
            }
            if let Some(tap) = shared.depth_tap.get() {
                tap.offer(super::depth_tap::TappedDepth {
                    seq: depth_seq - 1,
                    intrinsics: scene.depth_intrinsics(),
                    frame: depth,
                });
            }
        }
    }
}
