//! Sound cards through cpal (ALSA on Linux; feature `audio-device`).
//!
//! A cpal stream is not `Send`, so each device runs its stream on a thread of its own and trades
//! samples with the audio pipeline through a bounded channel (capture) or a small shared queue
//! (playback). Devices run at their default rate and channel count; capture is mixed to mono and
//! resampled to 48 kHz, playback the reverse.
//! A machine without a sound card still lists ALSA's `null` device, which "captures" zeros in a
//! busy loop: it is never used, and a default device whose configuration cannot be read
//! (`DeviceNotAvailable`) is reported as "no microphone" / "no speaker", naming the device.

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};

use super::codec::SAMPLE_RATE_HZ;
use super::source::{AudioIoError, AudioSink, AudioSource, resample_linear};

/// Playback samples queued at most (200 ms); older ones are dropped.
const PLAYBACK_QUEUE: usize = SAMPLE_RATE_HZ as usize / 5;

fn device_error(device: &str, message: impl std::fmt::Display) -> AudioIoError {
    AudioIoError::Device {
        device: device.to_owned(),
        message: message.to_string(),
    }
}

fn is_null(device: &cpal::Device) -> bool {
    let text = device.to_string().to_lowercase();
    text == "null" || text.contains("discard all samples")
}

fn find_device(name: Option<&str>, input: bool) -> Result<(cpal::Device, String), AudioIoError> {
    let host = cpal::default_host();
    let label = name.unwrap_or("default").to_owned();
    let what = if input { "microphone" } else { "speaker" };
    let device = match name {
        None => if input {
            host.default_input_device()
        } else {
            host.default_output_device()
        }
        .ok_or_else(|| {
            device_error(&label, format!("no {what}: the host has no default device"))
        })?,
        Some(name) => {
            let devices = if input {
                host.input_devices().map(|d| d.collect::<Vec<_>>())
            } else {
                host.output_devices().map(|d| d.collect::<Vec<_>>())
            }
            .map_err(|error| device_error(&label, error))?;
            devices
                .into_iter()
                .find(|device| {
                    device.to_string() == name
                        || device
                            .id()
                            .is_ok_and(|id| id.to_string() == name || id.id() == name)
                })
                .ok_or_else(|| device_error(&label, format!("no such {what}")))?
        }
    };
    if is_null(&device) {
        return Err(device_error(
            &label,
            format!("only ALSA's null device is present (no {what}); refusing to use it"),
        ));
    }
    Ok((device, label))
}

/// A microphone.
pub struct DeviceSource {
    samples: Receiver<Vec<f32>>,
    pending: VecDeque<f32>,
    label: String,
    _keep: std::sync::mpsc::SyncSender<()>,
}

impl DeviceSource {
    /// Opens the named (or default) input device.
    pub fn open(name: Option<&str>) -> Result<Self, AudioIoError> {
        let (samples_tx, samples) = sync_channel::<Vec<f32>>(64);
        let (ready_tx, ready_rx) = sync_channel::<Result<String, AudioIoError>>(1);
        let (keep, stop_rx) = sync_channel::<()>(1);
        let name = name.map(str::to_owned);
        std::thread::Builder::new()
            .name("audio-mic".to_owned())
            .spawn(move || {
                let opened = (|| {
                    let (device, label) = find_device(name.as_deref(), true)?;
                    let config = device.default_input_config().map_err(|error| {
                        device_error(&label, format!("no microphone ({error})"))
                    })?;
                    let channels = usize::from(config.channels().max(1));
                    let rate = config.sample_rate();
                    let stream = device
                        .build_input_stream(
                            config.config(),
                            move |data: &[f32], _: &cpal::InputCallbackInfo| {
                                let mono: Vec<f32> = data
                                    .chunks(channels)
                                    .map(|frame| frame.iter().sum::<f32>() / channels as f32)
                                    .collect();
                                let _ = samples_tx.try_send(resample_linear(
                                    &mono,
                                    rate,
                                    SAMPLE_RATE_HZ,
                                ));
                            },
                            |error| tracing::warn!("microphone: {error}"),
                            Some(Duration::from_secs(2)),
                        )
                        .map_err(|error| device_error(&label, error))?;
                    stream.play().map_err(|error| device_error(&label, error))?;
                    Ok((stream, label))
                })();
                match opened {
                    Ok((stream, label)) => {
                        let _ = ready_tx.send(Ok(label));
                        // Runs until the source is dropped.
                        let _ = stop_rx.recv();
                        drop(stream);
                    }
                    Err(error) => {
                        let _ = ready_tx.send(Err(error));
                    }
                }
            })
            .map_err(|error| device_error("default", error))?;
        let label = ready_rx
            .recv()
            .map_err(|_| device_error("default", "the device thread ended"))??;
        Ok(Self {
            samples,
            pending: VecDeque::new(),
            label,
            _keep: keep,
        })
    }
}

impl AudioSource for DeviceSource {
    fn read_frame(&mut self, frame: &mut [f32]) -> Result<bool, AudioIoError> {
        while self.pending.len() < frame.len() {
            match self.samples.recv_timeout(Duration::from_secs(1)) {
                Ok(chunk) => self.pending.extend(chunk),
                Err(_) => return Err(device_error(&self.label, "the microphone stopped")),
            }
        }
        for sample in frame.iter_mut() {
            *sample = self.pending.pop_front().unwrap_or(0.0);
        }
        Ok(true)
    }

    fn paced(&self) -> bool {
        true
    }
}

/// A speaker.
pub struct DeviceSink {
    queue: Arc<Mutex<VecDeque<f32>>>,
    rate: u32,
    _keep: std::sync::mpsc::SyncSender<()>,
}

impl DeviceSink {
    /// Opens the named (or default) output device.
    pub fn open(name: Option<&str>) -> Result<Self, AudioIoError> {
        let queue = Arc::new(Mutex::new(VecDeque::<f32>::new()));
        let (ready_tx, ready_rx) = sync_channel::<Result<u32, AudioIoError>>(1);
        let (keep, stop_rx) = sync_channel::<()>(1);
        let name = name.map(str::to_owned);
        let shared = queue.clone();
        std::thread::Builder::new()
            .name("audio-speaker".to_owned())
            .spawn(move || {
                let opened = (|| {
                    let (device, label) = find_device(name.as_deref(), false)?;
                    let config = device
                        .default_output_config()
                        .map_err(|error| device_error(&label, format!("no speaker ({error})")))?;
                    let channels = usize::from(config.channels().max(1));
                    let rate = config.sample_rate();
                    let stream = device
                        .build_output_stream(
                            config.config(),
                            move |data: &mut [f32], _: &cpal::OutputCallbackInfo| {
                                let mut queue = shared
                                    .lock()
                                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                                for frame in data.chunks_mut(channels) {
                                    let sample = queue.pop_front().unwrap_or(0.0);
                                    frame.fill(sample);
                                }
                            },
                            |error| tracing::warn!("speaker: {error}"),
                            Some(Duration::from_secs(2)),
                        )
                        .map_err(|error| device_error(&label, error))?;
                    stream.play().map_err(|error| device_error(&label, error))?;
                    Ok((stream, rate))
                })();
                match opened {
                    Ok((stream, rate)) => {
                        let _ = ready_tx.send(Ok(rate));
                        let _ = stop_rx.recv();
                        drop(stream);
                    }
                    Err(error) => {
                        let _ = ready_tx.send(Err(error));
                    }
                }
            })
            .map_err(|error| device_error("default", error))?;
        let rate = ready_rx
            .recv()
            .map_err(|_| device_error("default", "the device thread ended"))??;
        Ok(Self {
            queue,
            rate,
            _keep: keep,
        })
    }
}

impl AudioSink for DeviceSink {
    fn write_frame(&mut self, frame: &[f32]) -> Result<(), AudioIoError> {
        let samples = resample_linear(frame, SAMPLE_RATE_HZ, self.rate);
        let mut queue = self
            .queue
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        queue.extend(samples);
        while queue.len() > PLAYBACK_QUEUE {
            queue.pop_front();
        }
        Ok(())
    }
}
