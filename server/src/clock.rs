//! Time, injected: a monotonic clock for control and watchdogs, a wall clock for wire timestamps.
//!
//! Everything that needs time takes a `&dyn Clock`, so tests can step time deterministically.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// A source of time.
pub trait Clock: Send + Sync {
    /// Monotonic microseconds since an arbitrary origin (the clock's creation).
    fn monotonic_us(&self) -> u64;
    /// Wall-clock microseconds since the Unix epoch, for protocol timestamps.
    fn wall_us(&self) -> u64;
}

/// The operating system's clocks.
#[derive(Debug)]
pub struct SystemClock {
    origin: Instant,
}

impl SystemClock {
    /// A clock whose monotonic origin is now.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SystemClock {
    fn monotonic_us(&self) -> u64 {
        self.origin.elapsed().as_micros() as u64
    }

    fn wall_us(&self) -> u64 {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0)
    }
}

/// A clock that moves only when told to; for deterministic tests.
#[derive(Debug)]
pub struct ManualClock {
    now_us: AtomicU64,
    wall_origin_us: u64,
}

impl ManualClock {
    /// A manual clock at monotonic zero whose wall time starts at `wall_origin_us`.
    pub fn new(wall_origin_us: u64) -> Self {
        Self {
            now_us: AtomicU64::new(0),
            wall_origin_us,
        }
    }

    /// Moves time forward by `delta_us`.
    pub fn advance_us(&self, delta_us: u64) {
        self.now_us.fetch_add(delta_us, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn monotonic_us(&self) -> u64 {
        self.now_us.load(Ordering::SeqCst)
    }

    fn wall_us(&self) -> u64 {
        self.wall_origin_us + self.monotonic_us()
    }
}
