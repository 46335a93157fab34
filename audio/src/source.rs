//! Where audio comes from and goes to: a narrow trait each for sources and sinks, with synthetic,
//! WAV-file and (feature `audio-device`) sound-card implementations.
//!
//! A source fills one 20 ms frame at a time; synthetic and file sources are paced by the capture
//! thread's clock (`paced() == false`), a device by its own hardware clock. WAV files of any rate
//! and channel count are mixed to mono and resampled (linearly) to 48 kHz when opened.

use std::path::{Path, PathBuf};

use super::codec::{FRAME_SAMPLES, SAMPLE_RATE_HZ};

/// Which source or sink to open, as named in config or on the command line:
/// `none`, `silence`, `tone:<Hz>`, `wav:<file>` or `device[:<name>]`.
#[derive(Debug, Clone, PartialEq)]
pub enum Endpoint {
    /// Nothing: no capture (source) or discard (sink).
    None,
    /// Digital silence (a source that still sends packets).
    Silence,
    /// A sine tone at this frequency, amplitude 0.3.
    Tone(f64),
    /// A WAV file (read by a source, written by a sink).
    Wav(PathBuf),
    /// A sound card through cpal (`None`: the default device).
    Device(Option<String>),
}

/// A malformed endpoint string.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?} is not none, silence, tone:<Hz>, wav:<file> or device[:<name>]")]
pub struct EndpointError(pub String);

impl std::str::FromStr for Endpoint {
    type Err = EndpointError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let bad = || EndpointError(text.to_owned());
        match text.split_once(':') {
            None => match text {
                "none" => Ok(Endpoint::None),
                "silence" => Ok(Endpoint::Silence),
                "device" => Ok(Endpoint::Device(None)),
                _ => Err(bad()),
            },
            Some(("tone", hz)) => {
                let hz: f64 = hz.parse().map_err(|_| bad())?;
                if hz.is_finite() && (20.0..=20_000.0).contains(&hz) {
                    Ok(Endpoint::Tone(hz))
                } else {
                    Err(bad())
                }
            }
            Some(("wav", path)) if !path.is_empty() => Ok(Endpoint::Wav(PathBuf::from(path))),
            Some(("device", name)) if !name.is_empty() => {
                Ok(Endpoint::Device(Some(name.to_owned())))
            }
            _ => Err(bad()),
        }
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Endpoint::None => write!(f, "none"),
            Endpoint::Silence => write!(f, "silence"),
            Endpoint::Tone(hz) => write!(f, "tone:{hz}"),
            Endpoint::Wav(path) => write!(f, "wav:{}", path.display()),
            Endpoint::Device(None) => write!(f, "device"),
            Endpoint::Device(Some(name)) => write!(f, "device:{name}"),
        }
    }
}

/// A source or sink failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AudioIoError {
    /// A WAV file could not be read or written.
    #[error("wav file {}", path.display())]
    Wav {
        /// The file.
        path: PathBuf,
        /// The reader's or writer's error.
        #[source]
        source: hound::Error,
    },
    /// A WAV file holds no samples.
    #[error("wav file {} has no samples", path.display())]
    EmptyWav {
        /// The file.
        path: PathBuf,
    },
    /// The sound card could not be opened or failed.
    #[error("audio device {device}: {message}")]
    Device {
        /// The device asked for.
        device: String,
        /// What went wrong.
        message: String,
    },
    /// A device was asked for, but this binary was built without the `audio-device` feature.
    #[error(
        "audio device {device} asked for, but this binary was built without sound-card support (cargo feature `audio-device`, needs libasound2-dev)"
    )]
    DeviceNotBuilt {
        /// The device asked for.
        device: String,
    },
}

/// Produces 20 ms mono frames at 48 kHz.
pub trait AudioSource: Send {
    /// Fills `frame` (`FRAME_SAMPLES` long); `Ok(false)` when the source has ended.
    /// A device source blocks until the frame is captured.
    fn read_frame(&mut self, frame: &mut [f32]) -> Result<bool, AudioIoError>;
    /// Whether the source keeps its own time (a device); otherwise the caller paces it.
    fn paced(&self) -> bool {
        false
    }
}

/// Consumes 20 ms mono frames at 48 kHz.
pub trait AudioSink: Send {
    /// Plays or stores one frame.
    fn write_frame(&mut self, frame: &[f32]) -> Result<(), AudioIoError>;
    /// Flushes and closes (a WAV file gets its final header).
    fn finish(&mut self) -> Result<(), AudioIoError> {
        Ok(())
    }
}

/// Digital silence, forever.
#[derive(Debug, Default)]
pub struct SilenceSource;

impl AudioSource for SilenceSource {
    fn read_frame(&mut self, frame: &mut [f32]) -> Result<bool, AudioIoError> {
        frame.fill(0.0);
        Ok(true)
    }
}

/// A sine tone, forever.
#[derive(Debug)]
pub struct ToneSource {
    frequency_hz: f64,
    sample_idx: u64,
}

impl ToneSource {
    /// A tone at `frequency_hz`.
    pub fn new(frequency_hz: f64) -> Self {
        Self {
            frequency_hz,
            sample_idx: 0,
        }
    }
}

impl AudioSource for ToneSource {
    fn read_frame(&mut self, frame: &mut [f32]) -> Result<bool, AudioIoError> {
        let step = std::f64::consts::TAU * self.frequency_hz / f64::from(SAMPLE_RATE_HZ);
        for sample in frame.iter_mut() {
            // The phase wraps every second of samples, so it stays exact.
            let idx = self.sample_idx % u64::from(SAMPLE_RATE_HZ);
            *sample = (0.3 * (step * idx as f64).sin()) as f32;
            self.sample_idx += 1;
        }
        Ok(true)
    }
}

/// A WAV file's samples, mono at 48 kHz, played once (then silence) or looped.
#[derive(Debug)]
pub struct WavSource {
    samples: Vec<f32>,
    position: usize,
    looped: bool,
}

/// Reads `path` as mono 48 kHz samples in −1..1.
pub fn read_wav(path: &Path) -> Result<Vec<f32>, AudioIoError> {
    let wav_error = |source| AudioIoError::Wav {
        path: path.to_owned(),
        source,
    };
    let mut reader = hound::WavReader::open(path).map_err(wav_error)?;
    let spec = reader.spec();
    let channels = usize::from(spec.channels.max(1));
    let interleaved: Vec<f32> = match spec.sample_format {
        hound::SampleFormat::Float => reader
            .samples::<f32>()
            .collect::<Result<_, _>>()
            .map_err(wav_error)?,
        hound::SampleFormat::Int => {
            let scale = 1.0 / (1u64 << (spec.bits_per_sample.clamp(1, 32) - 1)) as f32;
            reader
                .samples::<i32>()
                .map(|sample| sample.map(|value| value as f32 * scale))
                .collect::<Result<_, _>>()
                .map_err(wav_error)?
        }
    };
    let mono: Vec<f32> = interleaved
        .chunks_exact(channels)
        .map(|frame| frame.iter().sum::<f32>() / channels as f32)
        .collect();
    if mono.is_empty() || spec.sample_rate == 0 {
        return Err(AudioIoError::EmptyWav {
            path: path.to_owned(),
        });
    }
    Ok(resample_linear(&mono, spec.sample_rate, SAMPLE_RATE_HZ))
}

/// Linear-interpolation resampling (enough for speech into a 48 kHz voice codec).
pub fn resample_linear(samples: &[f32], from_hz: u32, to_hz: u32) -> Vec<f32> {
    if from_hz == to_hz || samples.is_empty() {
        return samples.to_vec();
    }
    let n_out = (samples.len() as u64 * u64::from(to_hz) / u64::from(from_hz)) as usize;
    let ratio = f64::from(from_hz) / f64::from(to_hz);
    (0..n_out)
        .map(|out_idx| {
            let at = out_idx as f64 * ratio;
            let idx = at.floor() as usize;
            let frac = (at - idx as f64) as f32;
            let a = samples[idx.min(samples.len() - 1)];
            let b = samples[(idx + 1).min(samples.len() - 1)];
            a + (b - a) * frac
        })
        .collect()
}

impl WavSource {
    /// Opens `path`; `looped` plays it again and again, otherwise silence follows the end.
    pub fn open(path: &Path, looped: bool) -> Result<Self, AudioIoError> {
        Ok(Self::from_samples(read_wav(path)?, looped))
    }

    /// A source over samples already at 48 kHz mono.
    pub fn from_samples(samples: Vec<f32>, looped: bool) -> Self {
        Self {
            samples,
            position: 0,
            looped,
        }
    }
}

impl AudioSource for WavSource {
    fn read_frame(&mut self, frame: &mut [f32]) -> Result<bool, AudioIoError> {
        for sample in frame.iter_mut() {
            if self.position >= self.samples.len() && self.looped {
                self.position = 0;
            }
            *sample = self.samples.get(self.position).copied().unwrap_or(0.0);
            self.position = self.position.saturating_add(1);
        }
        Ok(true)
    }
}

/// Discards every frame.
#[derive(Debug, Default)]
pub struct NullSink;

impl AudioSink for NullSink {
    fn write_frame(&mut self, _frame: &[f32]) -> Result<(), AudioIoError> {
        Ok(())
    }
}

/// Writes 16-bit mono 48 kHz WAV.
pub struct WavSink {
    path: PathBuf,
    writer: Option<hound::WavWriter<std::io::BufWriter<std::fs::File>>>,
}

impl std::fmt::Debug for WavSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WavSink").field("path", &self.path).finish()
    }
}

impl WavSink {
    /// Creates (or replaces) `path`.
    pub fn create(path: &Path) -> Result<Self, AudioIoError> {
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: SAMPLE_RATE_HZ,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let writer = hound::WavWriter::create(path, spec).map_err(|source| AudioIoError::Wav {
            path: path.to_owned(),
            source,
        })?;
        Ok(Self {
            path: path.to_owned(),
            writer: Some(writer),
        })
    }
}

impl AudioSink for WavSink {
    fn write_frame(&mut self, frame: &[f32]) -> Result<(), AudioIoError> {
        let Some(writer) = self.writer.as_mut() else {
            return Ok(());
        };
        for sample in frame {
            let value = (sample.clamp(-1.0, 1.0) * 32767.0).round() as i16;
            writer
                .write_sample(value)
                .map_err(|source| AudioIoError::Wav {
                    path: self.path.clone(),
                    source,
                })?;
        }
        // Keep the header current, so a reader sees what has been written so far.
        writer.flush().map_err(|source| AudioIoError::Wav {
            path: self.path.clone(),
            source,
        })
    }

    fn finish(&mut self) -> Result<(), AudioIoError> {
        match self.writer.take() {
            Some(writer) => writer.finalize().map_err(|source| AudioIoError::Wav {
                path: self.path.clone(),
                source,
            }),
            None => Ok(()),
        }
    }
}

impl Drop for WavSink {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// Opens the source `endpoint` names (`None` for [`Endpoint::None`]).
pub fn open_source(endpoint: &Endpoint) -> Result<Option<Box<dyn AudioSource>>, AudioIoError> {
    Ok(match endpoint {
        Endpoint::None => None,
        Endpoint::Silence => Some(Box::new(SilenceSource)),
        Endpoint::Tone(hz) => Some(Box::new(ToneSource::new(*hz))),
        Endpoint::Wav(path) => Some(Box::new(WavSource::open(path, false)?)),
        Endpoint::Device(name) => Some(open_device_source(name.as_deref())?),
    })
}

/// Opens the sink `endpoint` names ([`Endpoint::None`] and the synthetic ones discard).
pub fn open_sink(endpoint: &Endpoint) -> Result<Box<dyn AudioSink>, AudioIoError> {
    Ok(match endpoint {
        Endpoint::None | Endpoint::Silence | Endpoint::Tone(_) => Box::new(NullSink),
        Endpoint::Wav(path) => Box::new(WavSink::create(path)?),
        Endpoint::Device(name) => open_device_sink(name.as_deref())?,
    })
}

#[cfg(feature = "device")]
fn open_device_source(name: Option<&str>) -> Result<Box<dyn AudioSource>, AudioIoError> {
    Ok(Box::new(super::device::DeviceSource::open(name)?))
}

#[cfg(feature = "device")]
fn open_device_sink(name: Option<&str>) -> Result<Box<dyn AudioSink>, AudioIoError> {
    Ok(Box::new(super::device::DeviceSink::open(name)?))
}

#[cfg(not(feature = "device"))]
fn open_device_source(name: Option<&str>) -> Result<Box<dyn AudioSource>, AudioIoError> {
    Err(AudioIoError::DeviceNotBuilt {
        device: name.unwrap_or("default").to_owned(),
    })
}

#[cfg(not(feature = "device"))]
fn open_device_sink(name: Option<&str>) -> Result<Box<dyn AudioSink>, AudioIoError> {
    Err(AudioIoError::DeviceNotBuilt {
        device: name.unwrap_or("default").to_owned(),
    })
}

/// Frames of `FRAME_SAMPLES` from a source, for tests and tools.
pub fn frame_buffer() -> Vec<f32> {
    vec![0.0; FRAME_SAMPLES]
}

#[cfg(test)]
mod tests;
