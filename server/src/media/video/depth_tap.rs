//! The in-process depth tap: a camera's newest depth frame for a consumer on the robot (the
//! grasp detector), through a one-slot [`Handoff`]. The camera never waits for it; a frame the
//! consumer did not take before the next one is replaced and counted as dropped.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use super::frame::DepthFrame;
use super::handoff::Handoff;

/// One depth frame as published on `robot/depth/<camera>`.
#[derive(Debug, Clone, PartialEq)]
pub struct TappedDepth {
    /// Its `seq` on `robot/depth/<camera>`.
    pub seq: u64,
    /// The frame.
    pub frame: DepthFrame,
    /// Pinhole intrinsics `[fx, fy, cx, cy]` in depth pixels.
    pub intrinsics: [f64; 4],
}

/// The tap of one camera.
#[derive(Debug, Default)]
pub struct DepthTap {
    slot: Handoff<TappedDepth>,
    offered: AtomicU64,
    dropped: AtomicU64,
}

impl DepthTap {
    /// The camera side: never waits.
    pub fn offer(&self, depth: TappedDepth) {
        self.offered.fetch_add(1, Ordering::Relaxed);
        if self.slot.offer(depth) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The consumer side: the newest frame, waiting up to `timeout`.
    pub fn take(&self, timeout: Duration) -> Option<TappedDepth> {
        self.slot.take(timeout)
    }

    /// Frames offered and frames replaced before they were taken.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.offered.load(Ordering::Relaxed),
            self.dropped.load(Ordering::Relaxed),
        )
    }
}
