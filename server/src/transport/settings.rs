//! The transport's own settings (`robot.toml` `[zenoh]`): session mode, endpoints, scouting and
//! credentials. [`crate::config`] reads and validates them; [`super::zenoh_config`] turns them
//! into a Zenoh configuration.

use serde::{Deserialize, Serialize};

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZenohMode {
    /// Peer-to-peer.
    Peer,
    /// Client of a router.
    Client,
    /// Router.
    Router,
}

impl ZenohMode {
    /// Zenoh's name of the mode.
    pub fn as_str(self) -> &'static str {
        match self {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
            ZenohMode::Router => "router",
        }
    }
}

/// User/password authentication (Zenoh `auth_usrpwd`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Credentials {
    /// User name.
    pub user: String,
    /// Password.
    #[serde(skip_serializing)]
    pub password: String,
}

/// The `[zenoh]` table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohSettings {
    /// Session mode (default `peer`).
    #[serde(default = "default_mode")]
    pub mode: ZenohMode,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    #[serde(default)]
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    #[serde(default)]
    pub connect: Vec<String>,
    /// Multicast and gossip scouting (default off: robots should not be found by accident).
    #[serde(default)]
    pub multicast_scouting: bool,
    /// Optional credentials.
    #[serde(default)]
    pub credentials: Option<Credentials>,
}

fn default_mode() -> ZenohMode {
    ZenohMode::Peer
}

impl Default for ZenohSettings {
    fn default() -> Self {
        Self {
            mode: ZenohMode::Peer,
            listen: vec!["tcp/127.0.0.1:7447".to_owned()],
            connect: Vec::new(),
            multicast_scouting: false,
            credentials: None,
        }
    }
}
