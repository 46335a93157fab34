//! Rate of a stream, measured over one-second windows (pure: the caller passes the time).

use std::time::Duration;

/// Counts events and reports the rate of the last complete window.
#[derive(Debug, Clone, Default)]
pub struct RateMeter {
    total: u64,
    in_window: u64,
    window_start: Option<Duration>,
    rate_hz: f64,
}

/// Window length.
pub const WINDOW: Duration = Duration::from_secs(1);

impl RateMeter {
    /// Counts one event at `now`.
    pub fn record(&mut self, now: Duration) {
        self.roll(now);
        self.total += 1;
        self.in_window += 1;
    }

    /// The rate of the last complete window at `now`, events per second.
    pub fn rate_hz(&mut self, now: Duration) -> f64 {
        self.roll(now);
        self.rate_hz
    }

    /// Events counted since the start.
    pub fn total(&self) -> u64 {
        self.total
    }

    fn roll(&mut self, now: Duration) {
        let start = *self.window_start.get_or_insert(now);
        let elapsed = now.saturating_sub(start);
        if elapsed >= WINDOW {
            // A window with no events at all (or several empty ones) reads as 0.
            self.rate_hz = if elapsed >= 2 * WINDOW {
                0.0
            } else {
                self.in_window as f64 / elapsed.as_secs_f64()
            };
            self.in_window = 0;
            self.window_start = Some(now);
        }
    }
}

#[cfg(test)]
mod tests;
