//! Fingertip pressure to per-finger haptic intensity: a pure curve with deadband, gamma and saturation.
//!
//! `intensity = ((grams − deadband) / (saturation − deadband))^gamma`, clamped to `0..=1`; pressure
//! older than the stale limit gives 0 on every finger, so a lost robot never leaves a glove buzzing.

use asha_protocol::robot_to_operator::FingertipPressure;

/// A haptic curve's parameters, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HapticCurve {
    deadband_g: f64,
    saturation_g: f64,
    gamma: f64,
}

/// Why curve parameters were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CurveError {
    /// `0 <= deadband < saturation <= 5000` does not hold.
    #[error(
        "deadband {deadband_g} g and saturation {saturation_g} g must satisfy 0 <= deadband < saturation <= 5000"
    )]
    BadRange {
        /// Deadband, grams.
        deadband_g: f64,
        /// Saturation, grams.
        saturation_g: f64,
    },
    /// Gamma is not in `0.1..=10`.
    #[error("gamma {gamma} is outside [0.1, 10]")]
    BadGamma {
        /// The gamma given.
        gamma: f64,
    },
}

impl HapticCurve {
    /// A curve: below `deadband_g` gives 0, `saturation_g` and above give 1, `gamma` shapes between.
    pub fn new(deadband_g: f64, saturation_g: f64, gamma: f64) -> Result<Self, CurveError> {
        let range_ok = deadband_g.is_finite()
            && saturation_g.is_finite()
            && deadband_g >= 0.0
            && deadband_g < saturation_g
            && saturation_g <= 5000.0;
        if !range_ok {
            return Err(CurveError::BadRange {
                deadband_g,
                saturation_g,
            });
        }
        if !(0.1..=10.0).contains(&gamma) {
            return Err(CurveError::BadGamma { gamma });
        }
        Ok(Self {
            deadband_g,
            saturation_g,
            gamma,
        })
    }

    /// The intensity `0..=1` for a pressure in grams (NaN gives 0).
    pub fn intensity(&self, grams: f64) -> f64 {
        if !grams.is_finite() {
            return 0.0;
        }
        let x = (grams - self.deadband_g) / (self.saturation_g - self.deadband_g);
        x.clamp(0.0, 1.0).powf(self.gamma)
    }
}

impl Default for HapticCurve {
    /// 20 g deadband, 800 g saturation, gamma 0.6 (light touches are felt).
    fn default() -> Self {
        Self {
            deadband_g: 20.0,
            saturation_g: 800.0,
            gamma: 0.6,
        }
    }
}

/// Intensities for both gloves, fingers in the order thumb, index, middle, ring, pinky.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HapticFrame {
    /// Left glove.
    pub left: [f64; 5],
    /// Right glove.
    pub right: [f64; 5],
    /// False when the pressure was stale or missing (every intensity is then 0).
    pub fresh: bool,
}

impl HapticFrame {
    /// Every finger at 0, not fresh.
    pub const OFF: HapticFrame = HapticFrame {
        left: [0.0; 5],
        right: [0.0; 5],
        fresh: false,
    };
}

/// Maps pressure samples to glove intensities with a curve and a staleness limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HapticMapper {
    /// The curve.
    pub curve: HapticCurve,
    /// Pressure older than this gives [`HapticFrame::OFF`], milliseconds.
    pub stale_ms: f64,
}

impl HapticMapper {
    /// Maps the latest pressure (or none) whose age is `age_ms`.
    pub fn map(&self, pressure: Option<&FingertipPressure>, age_ms: f64) -> HapticFrame {
        match pressure {
            Some(pressure) if age_ms.is_finite() && age_ms <= self.stale_ms => HapticFrame {
                left: pressure.left.map(|pad| self.curve.intensity(pad.grams)),
                right: pressure.right.map(|pad| self.curve.intensity(pad.grams)),
                fresh: true,
            },
            _ => HapticFrame::OFF,
        }
    }
}

#[cfg(test)]
mod tests;
