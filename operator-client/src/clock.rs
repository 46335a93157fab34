//! Round-trip time and clock offset from the robot's heartbeat echoes, NTP style; one-way latency.
//!
//! Pure: the caller passes every timestamp.
//! For a heartbeat sent at `client_tx`, received by the robot at `robot_rx`, echoed in a status
//! stamped `robot_tx` and received back at `client_rx`:
//! `offset = ((robot_rx − client_tx) + (robot_tx − client_rx)) / 2` (robot clock minus station clock)
//! and `rtt = (client_rx − client_tx) − (robot_tx − robot_rx)`.
//! The estimate keeps the offset of the lowest-RTT sample of the last [`WINDOW`] echoes, the
//! sample least disturbed by queueing.

use std::collections::VecDeque;

/// Number of echoes the estimate looks back over.
pub const WINDOW: usize = 16;

/// The four timestamps of one echo, µs since the epoch on the clock named.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EchoTimes {
    /// Heartbeat send time (station clock).
    pub client_tx_us: u64,
    /// Heartbeat receive time (robot clock).
    pub robot_rx_us: u64,
    /// Status send time (robot clock): the status header's stamp.
    pub robot_tx_us: u64,
    /// Status receive time (station clock).
    pub client_rx_us: u64,
}

impl EchoTimes {
    /// Round-trip time without the robot's hold time, µs.
    pub fn rtt_us(&self) -> f64 {
        let total = self.client_rx_us as f64 - self.client_tx_us as f64;
        let hold = self.robot_tx_us as f64 - self.robot_rx_us as f64;
        total - hold
    }

    /// Robot clock minus station clock, µs.
    pub fn offset_us(&self) -> f64 {
        let up = self.robot_rx_us as f64 - self.client_tx_us as f64;
        let down = self.robot_tx_us as f64 - self.client_rx_us as f64;
        (up + down) / 2.0
    }
}

/// The current estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockEstimate {
    /// Latest round-trip time, µs.
    pub rtt_us: f64,
    /// Lowest round-trip time in the window, µs.
    pub min_rtt_us: f64,
    /// Robot clock minus station clock, µs (from the lowest-RTT echo).
    pub offset_us: f64,
}

/// Accumulates echoes and estimates RTT and offset.
#[derive(Debug, Clone, Default)]
pub struct ClockEstimator {
    window: VecDeque<EchoTimes>,
    last_seq: Option<u64>,
    latest_rtt_us: Option<f64>,
}

impl ClockEstimator {
    /// A new, empty estimator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds the echo of heartbeat `seq`; a repeated echo of the same heartbeat (the robot echoes the
    /// latest one in every status) and impossible timings are ignored. Returns whether it was used.
    pub fn add(&mut self, seq: u64, times: EchoTimes) -> bool {
        if self.last_seq == Some(seq) {
            return false;
        }
        let rtt_us = times.rtt_us();
        // A negative RTT beyond rounding means the robot held the echo longer than it took: nonsense.
        if !(-1000.0..60_000_000.0).contains(&rtt_us) || times.client_rx_us < times.client_tx_us {
            return false;
        }
        self.last_seq = Some(seq);
        self.latest_rtt_us = Some(rtt_us.max(0.0));
        if self.window.len() == WINDOW {
            self.window.pop_front();
        }
        self.window.push_back(times);
        true
    }

    /// The estimate, once at least one echo arrived.
    pub fn estimate(&self) -> Option<ClockEstimate> {
        let best = self
            .window
            .iter()
            .min_by(|a, b| a.rtt_us().total_cmp(&b.rtt_us()))?;
        Some(ClockEstimate {
            rtt_us: self.latest_rtt_us?,
            min_rtt_us: best.rtt_us().max(0.0),
            offset_us: best.offset_us(),
        })
    }

    /// One-way latency of a robot message stamped `robot_stamp_us` and received at `client_rx_us`, µs.
    pub fn one_way_us(&self, robot_stamp_us: u64, client_rx_us: u64) -> Option<f64> {
        let estimate = self.estimate()?;
        let sent_on_station_clock = robot_stamp_us as f64 - estimate.offset_us;
        Some(client_rx_us as f64 - sent_on_station_clock)
    }
}

#[cfg(test)]
mod tests;
