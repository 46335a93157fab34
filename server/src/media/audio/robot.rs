//! The robot's audio threads: microphone capture → Opus → `robot/audio`, and the pilot's
//! `operator/audio` → jitter buffer → decode → speaker, with the lip-sync estimate of every
//! played frame written to the input hub's lip slot.
//!
//! Nothing here touches the control thread: packets arrive through the hub's audio player (a
//! non-blocking queue), lip frames leave through a lock-free latest-value slot that the control
//! thread merges with the face frame (`control::assembly`), so the weights reach the motors only
//! through the face rule, the joint limits and the watchdogs of the safety law.
//! Lip frames are written as the frame is handed to the sink (plus `lip_delay_ms` for a speaker's
//! output buffer), so lips and sound agree; after the pilot's audio stops, rest frames follow for
//! 200 ms, then nothing, and the face stream ages like any other input.

use std::collections::VecDeque;
use std::sync::Arc;
use std::thread::JoinHandle;

use anyhow::Context as _;
use asha_audio::codec::{EncoderSettings, SAMPLE_RATE_HZ};
use asha_audio::pipeline::{AudioStats, FrameHook, StopFlag, spawn_capture, spawn_playback};
use asha_audio::source::{Endpoint, open_sink, open_source};

use super::settings::AudioSettings;
use crate::clock::Clock;
use crate::media::lips::LipEstimator;
use crate::transport::inputs::{AudioPlayer, InputHub};

/// Rest frames written after the pilot's audio stops (200 ms).
const REST_TAIL_FRAMES: u32 = 10;

/// The running audio threads.
pub struct RobotAudio {
    /// Robot microphone → `robot/audio`.
    pub outgoing: Arc<AudioStats>,
    /// `operator/audio` → speaker.
    pub incoming: Arc<AudioStats>,
    /// What the robot captures and plays, for logs.
    pub description: String,
    stop: StopFlag,
    threads: Vec<JoinHandle<()>>,
}

/// The status's audio counters from the two directions' statistics.
pub fn audio_status(
    outgoing: &AudioStats,
    incoming: &AudioStats,
) -> asha_protocol::robot_to_operator::AudioStatus {
    use std::sync::atomic::Ordering::Relaxed;
    asha_protocol::robot_to_operator::AudioStatus {
        sent: outgoing.sent.load(Relaxed),
        received: incoming.received.load(Relaxed),
        played: incoming.played.load(Relaxed),
        lost: incoming.lost.load(Relaxed),
        fec: incoming.fec.load(Relaxed),
        concealed: incoming.concealed.load(Relaxed),
        late: incoming.late.load(Relaxed),
        dropped: incoming.overflow.load(Relaxed)
            + incoming.queue_full.load(Relaxed)
            + incoming.trimmed.load(Relaxed),
        rejected: incoming.rejected.load(Relaxed),
        decode_errors: incoming.undecodable.load(Relaxed),
        underruns: incoming.underruns.load(Relaxed),
        buffer_depth: incoming.depth.load(Relaxed),
    }
}

fn endpoint(text: &str, key: &str) -> anyhow::Result<Endpoint> {
    text.parse::<Endpoint>()
        .with_context(|| format!("[audio] {key}"))
}

fn lip_hook(settings: &AudioSettings, hub: Arc<InputHub>, clock: Arc<dyn Clock>) -> FrameHook {
    let mut estimator = LipEstimator::new(settings.lip_settings());
    let delay_frames = (settings.lip_delay_ms / 20) as usize;
    let mut delayed = VecDeque::with_capacity(delay_frames + 1);
    let mut tail = 0u32;
    Box::new(move |frame: Option<&[f32]>| {
        let lips = estimator.estimate(frame, SAMPLE_RATE_HZ);
        if frame.is_some() {
            tail = REST_TAIL_FRAMES;
        } else if tail == 0 {
            delayed.clear();
            return;
        } else {
            tail -= 1;
        }
        delayed.push_back(lips);
        while delayed.len() > delay_frames {
            if let Some(lips) = delayed.pop_front() {
                hub.offer_lips(lips, clock.monotonic_us());
            }
        }
    })
}

impl RobotAudio {
    /// The counters for the status (`Status::audio`).
    pub fn status(&self) -> asha_protocol::robot_to_operator::AudioStatus {
        audio_status(&self.outgoing, &self.incoming)
    }

    /// Opens the source and sink and starts the threads; `publish` sends one encoded packet on
    /// `robot/audio`.
    pub fn start(
        settings: &AudioSettings,
        hub: Arc<InputHub>,
        clock: Arc<dyn Clock>,
        publish: Box<dyn Fn(Vec<u8>) + Send>,
    ) -> anyhow::Result<RobotAudio> {
        let stop = StopFlag::new();
        let outgoing = Arc::new(AudioStats::default());
        let incoming = Arc::new(AudioStats::default());
        let mut threads = Vec::new();
        let source = endpoint(&settings.source, "source")?;
        let sink = endpoint(&settings.sink, "sink")?;
        if let Some(source) =
            open_source(&source).with_context(|| format!("[audio] source {source}"))?
        {
            let encoder = EncoderSettings {
                bitrate_bps: settings.bitrate_bps,
                fec: settings.fec,
                expected_loss_pct: settings.expected_loss_pct,
                ..EncoderSettings::default()
            };
            threads.push(
                spawn_capture(source, encoder, publish, outgoing.clone(), stop.clone())
                    .context("robot audio capture")?,
            );
        }
        let sink_device = open_sink(&sink).with_context(|| format!("[audio] sink {sink}"))?;
        let hook: FrameHook = if settings.lip_sync {
            lip_hook(settings, hub.clone(), clock)
        } else {
            Box::new(|_| {})
        };
        let (input, playback) = spawn_playback(
            sink_device,
            settings.jitter(),
            hook,
            incoming.clone(),
            stop.clone(),
        )
        .context("robot audio playback")?;
        threads.push(playback);
        hub.set_audio_player(AudioPlayer(Box::new(move |packet| {
            input.offer_packet(packet)
        })));
        Ok(RobotAudio {
            outgoing,
            incoming,
            description: format!(
                "robot/audio from {source}, operator/audio to {sink}, lip sync {}",
                if settings.lip_sync { "on" } else { "off" }
            ),
            stop,
            threads,
        })
    }

    /// Stops the threads (the sink is closed: a WAV file gets its final header).
    pub fn stop(&mut self) {
        self.stop.stop();
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }
}

impl Drop for RobotAudio {
    fn drop(&mut self) {
        self.stop();
    }
}
