//! The live Foxglove server's own settings (`robot.toml` `[foxglove]`, and the flags of
//! `asha-server foxglove`); [`crate::config`] builds them.

use std::net::SocketAddr;

/// Messages queued per WebSocket client before its oldest ones are dropped.
pub const DEFAULT_CLIENT_BACKLOG: usize = 256;
/// Samples queued between Zenoh's threads and the publishing thread before new ones are
/// dropped (and counted).
pub const DEFAULT_QUEUE: usize = 1024;
/// Where the server listens by default.
pub const DEFAULT_LISTEN: SocketAddr =
    SocketAddr::new(std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST), 8765);

/// How the live Foxglove WebSocket server runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FoxgloveSettings {
    /// Address and port of the WebSocket server (port 0: any free port).
    pub listen: SocketAddr,
    /// Messages queued per client (a slow client loses its oldest ones).
    pub client_backlog: usize,
    /// Samples queued from Zenoh to the publishing thread.
    pub queue: usize,
}

impl FoxgloveSettings {
    /// Settings listening on `listen`, with the default queue sizes.
    pub fn new(listen: SocketAddr) -> Self {
        Self {
            listen,
            client_backlog: DEFAULT_CLIENT_BACKLOG,
            queue: DEFAULT_QUEUE,
        }
    }
}

impl Default for FoxgloveSettings {
    fn default() -> Self {
        Self::new(DEFAULT_LISTEN)
    }
}
