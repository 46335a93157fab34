//! Hands: glove flex sensors → finger servo targets through per-channel calibration curves.
//!
//! A calibration curve maps one raw glove reading to a normalized flexion in [0, 1]
//! (0 = open, 1 = closed) by piecewise-linear interpolation; readings outside the curve
//! saturate at its ends.
//! The joint then maps the normalized value onto its own `open_rad..closed_rad` span.

#[cfg(test)]
mod tests;

/// The glove channels, in the order of [`GloveInput::raw`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HandChannel {
    /// Thumb flexion.
    Thumb,
    /// Index finger flexion.
    Index,
    /// Middle finger flexion.
    Middle,
    /// Ring finger flexion.
    Ring,
    /// Pinky flexion.
    Pinky,
    /// Thumb roll (opposition).
    ThumbRoll,
    /// Finger spread (abduction).
    Spread,
}

impl HandChannel {
    /// Number of glove channels.
    pub const COUNT: usize = 7;
    /// All channels in index order.
    pub const ALL: [HandChannel; Self::COUNT] = [
        Self::Thumb,
        Self::Index,
        Self::Middle,
        Self::Ring,
        Self::Pinky,
        Self::ThumbRoll,
        Self::Spread,
    ];

    /// Index into [`GloveInput::raw`] and [`HandCalibration::curves`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// One glove sample: raw sensor readings per channel, in [`HandChannel`] order.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GloveInput {
    /// Raw readings, in the glove's own units (the calibration curves convert them).
    pub raw: [f64; HandChannel::COUNT],
}

impl GloveInput {
    /// True when every reading is finite.
    pub fn is_valid(&self) -> bool {
        self.raw.iter().all(|value| value.is_finite())
    }
}

/// A piecewise-linear calibration curve from a raw reading to a normalized flexion in [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationCurve {
    /// `(raw, normalized)` points with strictly increasing `raw` and `normalized` in [0, 1].
    pub points: Vec<(f64, f64)>,
}

impl Default for CalibrationCurve {
    /// The identity on [0, 1].
    fn default() -> Self {
        Self {
            points: vec![(0.0, 0.0), (1.0, 1.0)],
        }
    }
}

impl CalibrationCurve {
    /// Evaluates the curve; a non-finite reading or an empty curve gives `None`.
    pub fn evaluate(&self, raw: f64) -> Option<f64> {
        if !raw.is_finite() {
            return None;
        }
        let (first, last) = (self.points.first()?, self.points.last()?);
        if raw <= first.0 {
            return Some(first.1);
        }
        if raw >= last.0 {
            return Some(last.1);
        }
        self.points.windows(2).find_map(|pair| {
            let ((x0, y0), (x1, y1)) = (pair[0], pair[1]);
            (raw <= x1).then(|| y0 + (y1 - y0) * (raw - x0) / (x1 - x0))
        })
    }
}

/// The calibration of one hand: a curve per channel, in [`HandChannel`] order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HandCalibration {
    /// One curve per channel.
    pub curves: [CalibrationCurve; HandChannel::COUNT],
}

/// The target of a hand joint: `open_rad + n·(closed_rad − open_rad)` for the normalized flexion `n`.
pub fn hand_target(
    glove: &GloveInput,
    calibration: &HandCalibration,
    channel: HandChannel,
    open_rad: f64,
    closed_rad: f64,
) -> Option<f64> {
    let normalized = calibration.curves[channel.index()]
        .evaluate(glove.raw[channel.index()])?
        .clamp(0.0, 1.0);
    Some(open_rad + normalized * (closed_rad - open_rad))
}
