//! The station's audio: microphone (or a WAV file) → Opus → `operator/audio`, and `robot/audio`
//! → jitter buffer → speaker (or a WAV file), each on its own thread beside the station loop.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;

use super::codec::EncoderSettings;
use super::pipeline::{AudioStats, StopFlag, spawn_capture, spawn_playback};
use super::source::{Endpoint, open_sink, open_source};
use crate::config::AudioSettings;
use crate::link::{AudioLink, Link, RobotAudioHandler};

/// The running audio threads of a station.
pub struct StationAudio {
    /// Microphone → `operator/audio`.
    pub outgoing: Arc<AudioStats>,
    /// `robot/audio` → speaker.
    pub incoming: Arc<AudioStats>,
    playing: bool,
    stop: StopFlag,
    threads: Vec<JoinHandle<()>>,
    _link: Arc<AudioLink>,
}

/// The audio could not start.
#[derive(Debug, thiserror::Error)]
#[error("audio: {0}")]
pub struct StationAudioError(pub String);

fn parse(text: &str) -> Result<Endpoint, StationAudioError> {
    text.parse::<Endpoint>()
        .map_err(|error| StationAudioError(error.to_string()))
}

impl StationAudio {
    /// Starts capture from `audio_in` and playback into `audio_out` through a jitter buffer
    /// set by `settings` (`None` when both are `none`).
    pub async fn start(
        link: &Link,
        audio_in: &str,
        audio_out: &str,
        settings: AudioSettings,
    ) -> Result<Option<StationAudio>, StationAudioError> {
        let (source, sink) = (parse(audio_in)?, parse(audio_out)?);
        if source == Endpoint::None && sink == Endpoint::None {
            return Ok(None);
        }
        let stop = StopFlag::new();
        let outgoing = Arc::new(AudioStats::default());
        let incoming = Arc::new(AudioStats::default());
        let mut threads = Vec::new();
        let playing = sink != Endpoint::None;
        let on_robot_audio: RobotAudioHandler = if playing {
            let sink = open_sink(&sink).map_err(|error| StationAudioError(error.to_string()))?;
            let (input, handle) = spawn_playback(
                sink,
                settings.jitter(),
                Box::new(|_| {}),
                incoming.clone(),
                stop.clone(),
            )
            .map_err(|error| StationAudioError(error.to_string()))?;
            threads.push(handle);
            Box::new(move |bytes| {
                input.offer(bytes);
            })
        } else {
            Box::new(|_| {})
        };
        let audio_link = Arc::new(
            link.open_audio(on_robot_audio)
                .await
                .map_err(|error| StationAudioError(error.to_string()))?,
        );
        if let Some(source) =
            open_source(&source).map_err(|error| StationAudioError(error.to_string()))?
        {
            let publisher = audio_link.clone();
            let errors = outgoing.clone();
            threads.push(
                spawn_capture(
                    source,
                    EncoderSettings::default(),
                    Box::new(move |bytes| {
                        if publisher.publish(bytes).is_err() {
                            errors.capture_errors.fetch_add(1, Ordering::Relaxed);
                        }
                    }),
                    outgoing.clone(),
                    stop.clone(),
                )
                .map_err(|error| StationAudioError(error.to_string()))?,
            );
        }
        Ok(Some(StationAudio {
            outgoing,
            incoming,
            playing,
            stop,
            threads,
            _link: audio_link,
        }))
    }

    /// One line for the view: packets sent, and the playback buffer depth and loss.
    pub fn line(&self) -> String {
        let sent = self.outgoing.sent.load(Ordering::Relaxed);
        if self.playing {
            format!(
                "mic sent {sent}, robot audio buffer {} lost {:.1}% ({} fec, {} rejected)",
                self.incoming.depth.load(Ordering::Relaxed),
                self.incoming.loss_pct(),
                self.incoming.fec.load(Ordering::Relaxed),
                self.incoming.rejected.load(Ordering::Relaxed),
            )
        } else {
            format!("mic sent {sent}")
        }
    }

    /// Stops the threads (a WAV sink gets its final header).
    pub fn stop(&mut self) {
        self.stop.stop();
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }
}

impl Drop for StationAudio {
    fn drop(&mut self) {
        self.stop();
    }
}
