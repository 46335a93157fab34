//! The `[audio]` table of `robot.toml`: what the robot captures and plays, the codec, the jitter
//! buffer and lip sync.

use asha_audio::jitter::JitterSettings;
use serde::Deserialize;

use crate::media::lips::LipSettings;

/// `[audio]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AudioSettings {
    /// Run the audio threads at all; default true.
    pub enabled: bool,
    /// The robot's microphone: `none`, `silence`, `tone:<Hz>`, `wav:<file>` or
    /// `device[:<name>]` (feature `audio-device`); default `silence`.
    pub source: String,
    /// The robot's speaker: `none`, `wav:<file>` or `device[:<name>]`; default `none`.
    pub sink: String,
    /// Opus bitrate, bit/s (6000..=510000); default 32000 (fullband with FEC).
    pub bitrate_bps: u32,
    /// In-band FEC in what the robot sends; default true.
    pub fec: bool,
    /// Expected loss, percent (FEC is produced only above 0); default 10.
    pub expected_loss_pct: u8,
    /// Packets buffered before playout starts; default 1 (20 ms).
    pub jitter_depth_packets: usize,
    /// Packets buffered at most (older ones are dropped); default 6.
    pub jitter_max_packets: usize,
    /// Trim 20 ms of surplus delay after this many packets in a row found more than
    /// `jitter_depth_packets` buffered (0: never); default 100 (2 s).
    pub jitter_trim_window_packets: usize,
    /// Drive the jaw and lips from the pilot's speech; default true.
    pub lip_sync: bool,
    /// Extra lip delay, ms, for a speaker whose output buffer delays the sound (multiple of
    /// 20 ms; 0 with a file or no sink); default 0.
    pub lip_delay_ms: u32,
    /// Quieter than this is silence (lips rest), dBFS; default −45.
    pub silence_db: f64,
    /// This loud opens the mouth fully, dBFS; default −15.
    pub full_db: f64,
}

impl Default for AudioSettings {
    fn default() -> Self {
        let lips = LipSettings::default();
        let jitter = JitterSettings::default();
        Self {
            enabled: true,
            source: "silence".to_owned(),
            sink: "none".to_owned(),
            bitrate_bps: 32_000,
            fec: true,
            expected_loss_pct: 10,
            jitter_depth_packets: jitter.depth_packets,
            jitter_max_packets: jitter.max_packets,
            jitter_trim_window_packets: jitter.trim_window_packets,
            lip_sync: true,
            lip_delay_ms: 0,
            silence_db: lips.silence_db,
            full_db: lips.full_db,
        }
    }
}

impl AudioSettings {
    /// The playback jitter buffer's settings.
    pub fn jitter(&self) -> JitterSettings {
        JitterSettings {
            depth_packets: self.jitter_depth_packets,
            max_packets: self.jitter_max_packets,
            trim_window_packets: self.jitter_trim_window_packets,
        }
    }

    /// The lip estimator's settings.
    pub fn lip_settings(&self) -> LipSettings {
        LipSettings {
            silence_db: self.silence_db,
            full_db: self.full_db,
            ..LipSettings::default()
        }
    }

    /// Checks the values; the error names the key (under `audio.`).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(6_000..=510_000).contains(&self.bitrate_bps) {
            return Err(("audio.bitrate_bps", "must be 6000..=510000".to_owned()));
        }
        if self.expected_loss_pct > 100 {
            return Err(("audio.expected_loss_pct", "must be 0..=100".to_owned()));
        }
        self.jitter()
            .check()
            .map_err(|error| (error.key(), error.to_string()))?;
        if self.lip_delay_ms > 500 || !self.lip_delay_ms.is_multiple_of(20) {
            return Err((
                "audio.lip_delay_ms",
                "must be a multiple of 20 up to 500".to_owned(),
            ));
        }
        if !(self.silence_db.is_finite()
            && self.full_db.is_finite()
            && self.silence_db < self.full_db
            && self.full_db <= 0.0)
        {
            return Err((
                "audio.silence_db",
                "silence_db < full_db <= 0 (dBFS) expected".to_owned(),
            ));
        }
        #[cfg(feature = "media")]
        for (key, text) in [("audio.source", &self.source), ("audio.sink", &self.sink)] {
            text.parse::<asha_audio::source::Endpoint>()
                .map_err(|error| (key, error.to_string()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use asha_audio::jitter;

    #[test]
    fn the_jitter_settings_are_checked_and_handed_to_the_buffer() {
        let defaults = AudioSettings::default();
        assert_eq!(defaults.validate(), Ok(()));
        assert_eq!(
            defaults.jitter(),
            JitterSettings {
                depth_packets: 1,
                max_packets: 6,
                trim_window_packets: jitter::DEFAULT_TRIM_WINDOW_PACKETS
            }
        );
        for window in [0, 4, 5, 3000, 3001] {
            let settings = AudioSettings {
                jitter_trim_window_packets: window,
                ..AudioSettings::default()
            };
            let result = settings.validate();
            assert_eq!(
                result.is_ok(),
                jitter::trim_window_is_valid(window),
                "{window}: {result:?}"
            );
            if let Err((key, message)) = result {
                assert_eq!(key, "audio.jitter_trim_window_packets");
                assert!(message.contains("5..=3000"), "{message}");
            }
        }
    }
}
