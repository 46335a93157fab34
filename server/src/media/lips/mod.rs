//! Lip sync (pure): mouth opening and a small viseme set estimated from 10–20 ms blocks of
//! decoded speech, as face weights for the jaw and lips.
//!
//! Per block: the level (RMS, dBFS) gives the opening between `silence_db` and `full_db`; a
//! Goertzel spectrum (Hann window, 50 Hz bins, 100–4000 Hz) gives band powers: the power
//! centroid of 200–1000 Hz estimates F1, `front_db` (1400–2600 Hz against 800–1400 Hz) is high
//! when F2 is high, `back_db` (1000–1400 Hz against 200–1000 Hz) is low when F1 and F2 both
//! sit below 1 kHz; the zero-crossing rate marks fricatives. Band ratios instead of formant
//! peak picking: they survive merged F1/F2 (O) and a strong F3. The viseme follows
//! (docs/media.md "Lip sync"): silence → rest; noise → spread, barely open (S/T); a nasal murmur
//! (over 97 % of the power below 400 Hz, or over 70 % with the F2 region 18 dB down and no
//! rounded vowel's dip) → closed (M/B/P); `front_db` > −5 → spread (E/I);
//! `back_db` < −10 → rounded (O/U); anything else → open (A and neutral vowels).
//! The jaw opens with the level scaled by the F1 estimate (F1 rises with jaw opening); rounding and spreading
//! drive `lip_pucker` and the lip corners. Weights move towards their target with a fast attack
//! and a slower release, and snap to exactly zero at rest.
//! No I/O and no clock: the caller feeds blocks in playback order.

use asha_protocol::operator_to_robot::FaceChannel;

/// The mouth shapes told apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Viseme {
    /// Silence: lips and jaw at rest.
    Rest,
    /// Lips closed (M, B, P and nasal murmur).
    Closed,
    /// Jaw open (A and neutral vowels).
    Open,
    /// Lips rounded (O, U, W).
    Rounded,
    /// Lips spread (E, I, S).
    Spread,
}

/// How the estimator reads levels and moves the weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LipSettings {
    /// Blocks quieter than this (dBFS RMS) are silence.
    pub silence_db: f64,
    /// Blocks this loud or louder open the mouth fully.
    pub full_db: f64,
    /// Share of the way to a larger target a weight moves per block (0..=1).
    pub attack: f64,
    /// Share of the way to a smaller target a weight moves per block (0..=1).
    pub release: f64,
}

impl Default for LipSettings {
    fn default() -> Self {
        Self {
            silence_db: -45.0,
            full_db: -15.0,
            attack: 0.7,
            release: 0.5,
        }
    }
}

/// The estimate of one block.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LipFrame {
    /// The block's viseme (before smoothing); `None` before the first block.
    pub viseme: Option<Viseme>,
    /// Jaw opening weight, 0..1.
    pub jaw_open: f64,
    /// Lips pushed forward, 0..1.
    pub lip_pucker: f64,
    /// Lip corners pulled (spread), 0..1, both sides.
    pub lip_corner: f64,
}

impl LipFrame {
    /// The face channels this frame drives, with their weights.
    pub fn weights(&self) -> [(FaceChannel, f64); 4] {
        [
            (FaceChannel::JawOpen, self.jaw_open),
            (FaceChannel::LipPucker, self.lip_pucker),
            (FaceChannel::LipCornerLeft, self.lip_corner),
            (FaceChannel::LipCornerRight, self.lip_corner),
        ]
    }

    /// Whether the mouth is at rest.
    pub fn at_rest(&self) -> bool {
        self.jaw_open == 0.0 && self.lip_pucker == 0.0 && self.lip_corner == 0.0
    }
}

/// Features of one block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockFeatures {
    /// RMS level, dBFS.
    pub level_db: f64,
    /// Power centroid of 200–1000 Hz, Hz: a first-formant estimate (rises as the jaw opens).
    pub f1_hz: f64,
    /// Power in 1400–2600 Hz against 800–1400 Hz, dB: high when F2 is high (spread vowels).
    pub front_db: f64,
    /// Power in 1000–1400 Hz against 200–1000 Hz, dB: low when F1 and F2 both sit below
    /// 1 kHz (rounded vowels).
    pub back_db: f64,
    /// Share of 100–4000 Hz power below 400 Hz.
    pub low_share: f64,
    /// Sign changes per sample.
    pub zero_crossing_rate: f64,
}

const BIN_HZ: f64 = 50.0;
const LOW_HZ: f64 = 100.0;
const HIGH_HZ: f64 = 4000.0;
const N_BINS: usize = ((HIGH_HZ - LOW_HZ) / BIN_HZ) as usize + 1;

fn bin_hz(bin: usize) -> f64 {
    LOW_HZ + bin as f64 * BIN_HZ
}

/// Measures `block` (mono samples at `sample_rate_hz`).
pub fn features(block: &[f32], sample_rate_hz: u32) -> BlockFeatures {
    let n = block.len().max(1);
    let finite = |sample: &f32| {
        if sample.is_finite() {
            f64::from(*sample)
        } else {
            0.0
        }
    };
    let energy: f64 = block.iter().map(|s| finite(s).powi(2)).sum::<f64>() / n as f64;
    let level_db = 10.0 * energy.clamp(1e-12, 1e12).log10();
    let crossings = block
        .windows(2)
        .filter(|pair| (pair[0] < 0.0) != (pair[1] < 0.0))
        .count();
    let zero_crossing_rate = crossings as f64 / n as f64;
    let mut power = [0.0f64; N_BINS];
    let rate = f64::from(sample_rate_hz.max(1));
    let window_step = std::f64::consts::TAU / n as f64;
    for (bin, slot) in power.iter_mut().enumerate() {
        let frequency = bin_hz(bin);
        if frequency >= rate / 2.0 {
            break;
        }
        let coefficient = 2.0 * (std::f64::consts::TAU * frequency / rate).cos();
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        for (idx, sample) in block.iter().enumerate() {
            let hann = 0.5 - 0.5 * (window_step * idx as f64).cos();
            let s0 = finite(sample) * hann + coefficient * s1 - s2;
            s2 = s1;
            s1 = s0;
        }
        let value = s1 * s1 + s2 * s2 - coefficient * s1 * s2;
        *slot = if value.is_finite() {
            value.max(0.0)
        } else {
            0.0
        };
    }
    let band = |from_hz: f64, to_hz: f64| -> f64 {
        (0..N_BINS)
            .filter(|bin| (from_hz..to_hz).contains(&bin_hz(*bin)))
            .map(|bin| power[bin])
            .sum()
    };
    let ratio_db = |num: f64, den: f64| 10.0 * (num.max(1e-30) / den.max(1e-30)).log10();
    let (weighted, low_total) = (0..N_BINS)
        .filter(|bin| (200.0..1000.0).contains(&bin_hz(*bin)))
        .fold((0.0, 0.0), |(weighted, total), bin| {
            (weighted + bin_hz(bin) * power[bin], total + power[bin])
        });
    let f1_hz = if low_total > 0.0 {
        weighted / low_total
    } else {
        0.0
    };
    let total = band(LOW_HZ, HIGH_HZ + 1.0);
    let low_share = if total > 0.0 {
        band(LOW_HZ, 400.0) / total
    } else {
        0.0
    };
    BlockFeatures {
        level_db,
        f1_hz,
        front_db: ratio_db(band(1400.0, 2600.0), band(800.0, 1400.0)),
        back_db: ratio_db(band(1000.0, 1400.0), band(200.0, 1000.0)),
        low_share,
        zero_crossing_rate,
    }
}

/// A nasal murmur (M; the closures of B and P are silence): nearly all the power below 400 Hz,
/// or most of it with the F2 region 18 dB below 800–1400 Hz and without the dip at 1000–1400 Hz
/// of a rounded vowel. Measured: espeak-ng's M has 80–84 % below 400 Hz, `front_db` −22 and
/// `back_db` −6; a synthetic U 79 %, −14 and −16; an I 93 % but `front_db` +3.
fn is_murmur(features: &BlockFeatures) -> bool {
    features.low_share > 0.97
        || (features.low_share > 0.7 && features.front_db < -18.0 && features.back_db > -10.0)
}

/// The viseme and unsmoothed target of a block.
pub fn classify(features: &BlockFeatures, settings: &LipSettings) -> (Viseme, LipFrame) {
    if features.level_db.is_nan() || features.level_db < settings.silence_db {
        return (Viseme::Rest, LipFrame::default());
    }
    let span = (settings.full_db - settings.silence_db).max(1.0);
    let opening = ((features.level_db - settings.silence_db) / span).clamp(0.0, 1.0);
    let jaw_factor = ((features.f1_hz - 200.0) / 500.0).clamp(0.25, 1.0);
    let fricative = features.zero_crossing_rate > 0.25;
    let viseme = if fricative {
        Viseme::Spread
    } else if is_murmur(features) {
        Viseme::Closed
    } else if features.front_db > -5.0 {
        Viseme::Spread
    } else if features.back_db < -10.0 {
        Viseme::Rounded
    } else {
        Viseme::Open
    };
    let shape = |jaw_open: f64, lip_pucker: f64, lip_corner: f64| LipFrame {
        viseme: None,
        jaw_open,
        lip_pucker,
        lip_corner,
    };
    let target = match viseme {
        Viseme::Rest => LipFrame::default(),
        Viseme::Closed => shape(0.0, 0.15, 0.0),
        Viseme::Open => shape(opening * jaw_factor, 0.0, 0.1 * opening),
        Viseme::Rounded => shape(
            opening * jaw_factor,
            opening * ((700.0 - features.f1_hz) / 400.0).clamp(0.5, 1.0),
            0.0,
        ),
        Viseme::Spread if fricative => shape(0.15 * opening, 0.0, 0.4 * opening),
        Viseme::Spread => shape(opening * jaw_factor, 0.0, 0.7 * opening),
    };
    (viseme, target)
}

/// Turns blocks of speech into smoothed lip frames.
#[derive(Debug, Clone)]
pub struct LipEstimator {
    settings: LipSettings,
    current: LipFrame,
}

impl LipEstimator {
    /// An estimator at rest.
    pub fn new(settings: LipSettings) -> Self {
        Self {
            settings,
            current: LipFrame::default(),
        }
    }

    /// The current (smoothed) frame.
    pub fn current(&self) -> LipFrame {
        self.current
    }

    /// Folds in the next block (10–20 ms of mono speech at `sample_rate_hz`; `None` or an empty
    /// block is silence).
    pub fn estimate(&mut self, block: Option<&[f32]>, sample_rate_hz: u32) -> LipFrame {
        let (viseme, target) = match block {
            Some(block) if !block.is_empty() => {
                classify(&features(block, sample_rate_hz), &self.settings)
            }
            _ => (Viseme::Rest, LipFrame::default()),
        };
        let settings = self.settings;
        let approach = |current: f64, target: f64| {
            let rate = if target > current {
                settings.attack
            } else {
                settings.release
            };
            let next = current + rate.clamp(0.0, 1.0) * (target - current);
            if next.abs() < 1e-3 && target == 0.0 {
                0.0
            } else {
                next.clamp(0.0, 1.0)
            }
        };
        self.current = LipFrame {
            viseme: Some(viseme),
            jaw_open: approach(self.current.jaw_open, target.jaw_open),
            lip_pucker: approach(self.current.lip_pucker, target.lip_pucker),
            lip_corner: approach(self.current.lip_corner, target.lip_corner),
        };
        self.current
    }
}

#[cfg(test)]
mod tests;
