//! The documented quality of service of each stream, as plain data.
//!
//! Transports map these onto their own settings (Zenoh: reliability, congestion control, priority,
//! express).
//! Control streams are latest-value: a stale sample is worth less than a fresh one, so they drop
//! under congestion instead of blocking; commands and replies must arrive, so they block.

use crate::key::Stream;

/// Delivery guarantee.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Reliability {
    /// Retransmitted on loss.
    Reliable,
    /// Never retransmitted.
    BestEffort,
}

/// What a publisher does when the link is congested.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Congestion {
    /// Drop the sample.
    Drop,
    /// Wait until it can be sent.
    Block,
}

/// Zenoh's priority classes, highest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[non_exhaustive]
pub enum Priority {
    /// Safety-critical control.
    RealTime,
    /// Interactive control.
    InteractiveHigh,
    /// Interactive, less urgent.
    InteractiveLow,
    /// Telemetry.
    DataHigh,
    /// Bulk data.
    Data,
    /// Background data.
    DataLow,
    /// Lowest.
    Background,
}

/// A stream's quality of service.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Qos {
    /// Delivery guarantee.
    pub reliability: Reliability,
    /// Behaviour under congestion.
    pub congestion: Congestion,
    /// Priority class.
    pub priority: Priority,
    /// Send at once instead of batching.
    pub express: bool,
    /// Nominal publish rate, Hz (0 for event-driven streams).
    pub rate_hz: f64,
}

/// The quality of service of `stream`.
pub fn qos(stream: Stream) -> Qos {
    use Congestion::{Block, Drop};
    use Priority::*;
    use Reliability::{BestEffort, Reliable};
    let (reliability, congestion, priority, express, rate_hz) = match stream {
        Stream::Trackers => (BestEffort, Drop, RealTime, true, 120.0),
        Stream::Hmd => (BestEffort, Drop, InteractiveHigh, true, 90.0),
        Stream::Gloves => (BestEffort, Drop, InteractiveHigh, true, 100.0),
        Stream::Pedals => (BestEffort, Drop, InteractiveHigh, true, 100.0),
        Stream::Face => (BestEffort, Drop, InteractiveLow, true, 60.0),
        Stream::OperatorAudio => (BestEffort, Drop, InteractiveLow, true, 50.0),
        Stream::Hello => (Reliable, Block, InteractiveLow, false, 0.0),
        Stream::Heartbeat => (BestEffort, Drop, InteractiveHigh, true, 10.0),
        Stream::Calibration => (Reliable, Block, InteractiveLow, false, 0.0),
        Stream::Command => (Reliable, Block, RealTime, true, 0.0),
        Stream::JointState => (BestEffort, Drop, DataHigh, false, 100.0),
        Stream::Pressure => (BestEffort, Drop, InteractiveHigh, true, 100.0),
        Stream::Ik => (BestEffort, Drop, DataHigh, false, 100.0),
        Stream::Base => (BestEffort, Drop, DataHigh, false, 50.0),
        Stream::BaseCommand => (BestEffort, Drop, RealTime, true, 100.0),
        Stream::Video => (BestEffort, Drop, Data, false, 30.0),
        Stream::Depth => (BestEffort, Drop, DataLow, false, 5.0),
        Stream::Preview => (BestEffort, Drop, DataLow, false, 5.0),
        Stream::RobotAudio => (BestEffort, Drop, InteractiveLow, true, 50.0),
        Stream::Status => (Reliable, Drop, DataHigh, false, 10.0),
        Stream::Events => (Reliable, Block, DataLow, false, 0.0),
        Stream::CommandReply => (Reliable, Block, RealTime, true, 0.0),
        Stream::Grasp => (BestEffort, Drop, DataLow, false, 2.0),
    };
    Qos {
        reliability,
        congestion,
        priority,
        express,
        rate_hz,
    }
}
