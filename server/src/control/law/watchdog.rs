//! Staged watchdog for one operator input stream: fresh → stale (hold) → lost (park).
//!
//! The watchdog only counts samples the law accepted (finite, well-formed).
//! Its state is a pure function of the time of the last accepted sample and `now`.

#[cfg(test)]
mod tests;

/// Thresholds of one stream's watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WatchdogConfig {
    /// Age of the last accepted sample from which the stream is stale and its joints hold (µs).
    pub hold_after_us: u64,
    /// Age of the last accepted sample from which the stream is lost and its joints park (µs).
    pub park_after_us: u64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            hold_after_us: 100_000,
            park_after_us: 2_000_000,
        }
    }
}

/// The state of one stream's watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WatchdogState {
    /// No accepted sample yet.
    NoData,
    /// The last accepted sample is younger than `hold_after`.
    Fresh,
    /// The last accepted sample is at least `hold_after` old: hold.
    Stale,
    /// The last accepted sample is at least `park_after` old: park.
    Lost,
}

impl WatchdogState {
    /// Ordering used to pick the best stream: fresh beats stale beats lost; no data ranks last.
    pub(crate) fn rank(self) -> u8 {
        match self {
            Self::Fresh => 0,
            Self::Stale => 1,
            Self::Lost => 2,
            Self::NoData => 3,
        }
    }
}

/// One stream's watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Watchdog {
    last_accepted_us: Option<u64>,
    last_seen_sample_us: Option<u64>,
}

/// What [`Watchdog::offer`] did with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offer {
    /// No new sample (same timestamp as before, or none).
    NoNewSample,
    /// A new valid sample; the watchdog was fed.
    Accepted,
    /// A new sample that failed validation; the watchdog was not fed.
    Rejected,
}

impl Watchdog {
    /// Offers the latest sample timestamp (same monotonic clock as `now_us`) and its validity.
    ///
    /// A timestamp in the future counts as `now_us`.
    /// Each distinct timestamp is judged once, so a rejected sample is counted once.
    pub fn offer(&mut self, sample_us: Option<u64>, valid: bool, now_us: u64) -> Offer {
        let Some(sample_us) = sample_us else {
            return Offer::NoNewSample;
        };
        if self.last_seen_sample_us == Some(sample_us) {
            return Offer::NoNewSample;
        }
        self.last_seen_sample_us = Some(sample_us);
        if !valid {
            return Offer::Rejected;
        }
        let sample_us = sample_us.min(now_us);
        // A late sample older than the one already accepted never rewinds the watchdog.
        self.last_accepted_us = Some(
            self.last_accepted_us
                .map_or(sample_us, |t| t.max(sample_us)),
        );
        Offer::Accepted
    }

    /// The state at `now_us`.
    pub fn state(&self, config: &WatchdogConfig, now_us: u64) -> WatchdogState {
        let Some(last_us) = self.last_accepted_us else {
            return WatchdogState::NoData;
        };
        let age_us = now_us.saturating_sub(last_us);
        if age_us >= config.park_after_us {
            WatchdogState::Lost
        } else if age_us >= config.hold_after_us {
            WatchdogState::Stale
        } else {
            WatchdogState::Fresh
        }
    }

    /// Time of the last accepted sample (µs).
    pub fn last_accepted_us(&self) -> Option<u64> {
        self.last_accepted_us
    }
}
