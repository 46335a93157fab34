//! What the station measures of one camera's video: counters, and windows of decode time and
//! glass-to-glass latency (capture time read from the frame stamp in the decoded pixels, against
//! this station's wall clock). Pure: the decoder thread feeds it plain numbers.

use crate::rate::RateMeter;
use std::time::Duration;

/// Most samples kept for the run report.
const MAX_SAMPLES: usize = 200_000;
/// The run report leaves out the pictures of the first seconds after the first one (joining,
/// the first keyframe, the decoder's first allocation).
pub const RUN_WARMUP: Duration = Duration::from_secs(2);

/// Percentiles of a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Spread {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Values.
    pub count: usize,
}

impl Spread {
    /// The spread of `values` (sorted here).
    pub fn of(values: &mut [f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        values.sort_by(f64::total_cmp);
        let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
        Self {
            p50: at(0.5),
            p99: at(0.99),
            max: values[values.len() - 1],
            count: values.len(),
        }
    }
}

/// A camera's counters and windows.
#[derive(Debug, Clone, Default)]
pub struct VideoStats {
    /// Frames received on the key.
    pub received: u64,
    /// Pictures decoded.
    pub decoded: u64,
    /// Keyframes received.
    pub keyframes: u64,
    /// Frames refused before the decoder: truncated, oversized, bad header, wrong codec.
    pub bad_frames: u64,
    /// Access units the H.264 decoder refused (the decoder keeps running).
    pub decode_errors: u64,
    /// Frames dropped because the decoder was still busy.
    pub dropped: u64,
    /// Gaps in `seq` after a keyframe (a frame dropped here, lost on the way or refused): the
    /// frames after one are not decoded, because their reference is missing, until the next
    /// keyframe (which is asked for).
    pub gaps: u64,
    /// Decoded pictures whose stamp could not be read.
    pub unstamped: u64,
    /// Keyframe requests sent.
    pub keyframe_requests: u64,
    /// Latest frame counter read from the stamp.
    pub last_counter: Option<u32>,
    /// Latest decoded size.
    pub size: Option<(usize, usize)>,
    first_decoded: Option<Duration>,
    rate: RateMeter,
    window_latency_ms: Vec<f64>,
    window_decode_ms: Vec<f64>,
    run_latency_ms: Vec<f64>,
    run_keyframe_latency_ms: Vec<f64>,
    run_decode_ms: Vec<f64>,
}

/// Decode time and latency over a run (after [`RUN_WARMUP`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunSpreads {
    /// Decode time of every decoded picture, ms.
    pub decode_ms: Spread,
    /// Glass-to-glass latency of every stamped picture, ms.
    pub latency_ms: Spread,
    /// The same, of the keyframes alone (they are the largest access units, so the slowest to
    /// encode, carry and decode).
    pub keyframe_latency_ms: Spread,
}

/// One view's worth of numbers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VideoSnapshot {
    /// Decoded pictures per second.
    pub fps: f64,
    /// Decode time since the previous snapshot, ms.
    pub decode_ms: Spread,
    /// Glass-to-glass latency since the previous snapshot, ms.
    pub latency_ms: Spread,
}

impl VideoStats {
    /// Records a decoded picture at `now` (since the start of the run).
    pub fn decoded(
        &mut self,
        now: Duration,
        keyframe: bool,
        decode_ms: f64,
        latency_ms: Option<f64>,
    ) {
        self.decoded += 1;
        self.rate.record(now);
        let first = *self.first_decoded.get_or_insert(now);
        let in_run = now >= first + RUN_WARMUP;
        self.window_decode_ms.push(decode_ms);
        if in_run && self.run_decode_ms.len() < MAX_SAMPLES {
            self.run_decode_ms.push(decode_ms);
        }
        match latency_ms {
            Some(latency) => {
                self.window_latency_ms.push(latency);
                if in_run && self.run_latency_ms.len() < MAX_SAMPLES {
                    self.run_latency_ms.push(latency);
                    if keyframe {
                        self.run_keyframe_latency_ms.push(latency);
                    }
                }
            }
            None => self.unstamped += 1,
        }
    }

    /// The rate and the windows since the previous snapshot (which it empties).
    pub fn snapshot(&mut self, now: Duration) -> VideoSnapshot {
        let snapshot = VideoSnapshot {
            fps: self.rate.rate_hz(now),
            decode_ms: Spread::of(&mut self.window_decode_ms),
            latency_ms: Spread::of(&mut self.window_latency_ms),
        };
        self.window_decode_ms.clear();
        self.window_latency_ms.clear();
        snapshot
    }

    /// The rate and the windows since the previous snapshot, leaving them for the next
    /// [`VideoStats::snapshot`] (the desktop window's title reads them beside the TUI).
    pub fn peek(&mut self, now: Duration) -> VideoSnapshot {
        VideoSnapshot {
            fps: self.rate.rate_hz(now),
            decode_ms: Spread::of(&mut self.window_decode_ms),
            latency_ms: Spread::of(&mut self.window_latency_ms),
        }
    }

    /// Decode time and latency over the run (after [`RUN_WARMUP`]).
    pub fn run_spreads(&self) -> RunSpreads {
        RunSpreads {
            decode_ms: Spread::of(&mut self.run_decode_ms.clone()),
            latency_ms: Spread::of(&mut self.run_latency_ms.clone()),
            keyframe_latency_ms: Spread::of(&mut self.run_keyframe_latency_ms.clone()),
        }
    }
}
