//! Link state from the server's liveliness token and the freshness of its status (pure).
//!
//! The link is up while the server's token is alive and a status arrived within the lost limit;
//! a deleted token shows as lost at once, a silent robot after the limit.

use std::time::Duration;

/// What the station knows about the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum LinkState {
    /// Not yet connected.
    Connecting,
    /// Token alive and status fresh.
    Up,
    /// The robot's liveliness token is gone.
    RobotGone,
    /// No status for longer than the lost limit.
    StatusStale,
}

impl LinkState {
    /// Whether samples reach a live robot.
    pub fn is_up(self) -> bool {
        self == LinkState::Up
    }

    /// Short label for the views.
    pub fn label(self) -> &'static str {
        match self {
            LinkState::Connecting => "connecting",
            LinkState::Up => "up",
            LinkState::RobotGone => "LOST (robot gone)",
            LinkState::StatusStale => "LOST (no status)",
        }
    }
}

/// Tracks the inputs of the link state; times are durations since any fixed start.
#[derive(Debug, Clone)]
pub struct LinkMonitor {
    lost_after: Duration,
    server_alive: bool,
    ever_up: bool,
    last_status: Option<Duration>,
}

impl LinkMonitor {
    /// A monitor that declares the link lost after `lost_after` without status.
    pub fn new(lost_after: Duration) -> Self {
        Self {
            lost_after,
            server_alive: false,
            ever_up: false,
            last_status: None,
        }
    }

    /// The server's token appeared (`true`) or disappeared.
    pub fn server_alive(&mut self, alive: bool) {
        self.server_alive = alive;
        if !alive {
            self.last_status = None;
        }
    }

    /// A status arrived at `now`.
    pub fn status(&mut self, now: Duration) {
        self.last_status = Some(now);
    }

    /// The state at `now`.
    pub fn state(&mut self, now: Duration) -> LinkState {
        let fresh = self
            .last_status
            .is_some_and(|at| now.saturating_sub(at) <= self.lost_after);
        let state = match (self.server_alive, fresh) {
            (true, true) => LinkState::Up,
            (false, _) if self.ever_up => LinkState::RobotGone,
            (true, false) if self.ever_up => LinkState::StatusStale,
            _ => LinkState::Connecting,
        };
        if state == LinkState::Up {
            self.ever_up = true;
        }
        state
    }
}

#[cfg(test)]
mod tests;
