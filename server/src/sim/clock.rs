//! The emulators' injectable clock: real time for the demo and pty servers, manual time for
//! deterministic tests.
//!
//! Emulated links call [`SimClock::sleep_until`] to pace wire time. With [`RealClock`] that
//! really waits (sleep, then spin for the last stretch, because a pty does not pace bytes and a
//! plain sleep overshoots by tens of microseconds); with [`ManualClock`] it just moves time
//! forward, so a test can run thousands of bus cycles instantly and reproducibly.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Monotonic simulated time since the clock's origin.
pub trait SimClock: Send + Sync {
    /// Time since the origin.
    fn now(&self) -> Duration;
    /// Blocks (or advances) until `deadline`; returns at once if it has passed.
    fn sleep_until(&self, deadline: Duration);
}

/// Wall-clock time from a fixed origin.
#[derive(Debug, Clone, Copy)]
pub struct RealClock {
    origin: Instant,
}

impl RealClock {
    /// A clock whose origin is now.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }
}

impl Default for RealClock {
    fn default() -> Self {
        Self::new()
    }
}

/// Below this remaining time the clock spins instead of sleeping: a sleep with a 1 ns timer
/// slack overshoots by 24 µs at the median and 53 µs at p99 on the 2-core development machine
/// (73 and 110 µs with the default 50 µs slack, which needed a 150 µs window).
const SPIN_THRESHOLD: Duration = Duration::from_micros(60);

thread_local! {
    /// This thread's timer slack has been tightened.
    static SLACK_TIGHTENED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

impl SimClock for RealClock {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }

    fn sleep_until(&self, deadline: Duration) {
        SLACK_TIGHTENED.with(|tightened| {
            if !tightened.get() {
                crate::placement::tighten_timer_slack();
                tightened.set(true);
            }
        });
        loop {
            let now = self.now();
            if now >= deadline {
                return;
            }
            let remaining = deadline - now;
            if remaining > SPIN_THRESHOLD {
                std::thread::sleep(remaining - SPIN_THRESHOLD);
            } else {
                std::hint::spin_loop();
            }
        }
    }
}

/// Time that only moves when someone sleeps on it or calls [`ManualClock::advance`].
#[derive(Debug, Default)]
pub struct ManualClock {
    now: Mutex<Duration>,
}

impl ManualClock {
    /// A clock at time zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// Moves time forward by `step`.
    pub fn advance(&self, step: Duration) {
        let mut now = self.now.lock().unwrap_or_else(|poison| poison.into_inner());
        *now += step;
    }
}

impl SimClock for ManualClock {
    fn now(&self) -> Duration {
        *self.now.lock().unwrap_or_else(|poison| poison.into_inner())
    }

    fn sleep_until(&self, deadline: Duration) {
        let mut now = self.now.lock().unwrap_or_else(|poison| poison.into_inner());
        if deadline > *now {
            *now = deadline;
        }
    }
}

#[cfg(test)]
mod tests;
