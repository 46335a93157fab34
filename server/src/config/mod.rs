//! The one home of configuration: `config/robot.toml` (plus the files it names) and flags.
//!
//! Loading has two stages: the raw TOML is deserialized and validated without touching any
//! device or network ([`robot::RobotConfig::load`]); devices are opened later from the resolved
//! settings ([`crate::devices::open`], [`crate::devices::robot`]).
//! Every error names the file and the key.

pub mod hardware;
pub mod robot;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// A configuration error, naming the file and the key.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (names the key and line).
        message: String,
    },
    /// A value is not acceptable.
    #[error("{path}: key `{key}`: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
}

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

fn check_endpoint(path: &Path, key: &str, endpoint: &str) -> Result<(), ConfigError> {
    let valid = endpoint.split_once('/').is_some_and(|(proto, address)| {
        ["tcp", "udp", "tls", "unixsock-stream", "quic", "ws"].contains(&proto)
            && !address.is_empty()
    });
    if valid {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            path: path.to_owned(),
            key: key.to_owned(),
            message: format!("{endpoint:?} is not an endpoint like tcp/127.0.0.1:7447"),
        })
    }
}

impl ZenohSettings {
    /// Checks endpoints and credentials.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        for endpoint in &self.listen {
            check_endpoint(path, "zenoh.listen", endpoint)?;
        }
        for endpoint in &self.connect {
            check_endpoint(path, "zenoh.connect", endpoint)?;
        }
        if self.mode == ZenohMode::Client && self.connect.is_empty() {
            return Err(ConfigError::Invalid {
                path: path.to_owned(),
                key: "zenoh.connect".to_owned(),
                message: "client mode needs at least one endpoint to connect to".to_owned(),
            });
        }
        Ok(())
    }
}

pub(crate) fn invalid(
    path: &Path,
    key: impl Into<String>,
    message: impl Into<String>,
) -> ConfigError {
    ConfigError::Invalid {
        path: path.to_owned(),
        key: key.into(),
        message: message.into(),
    }
}

pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|error| ConfigError::Parse {
        path: path.to_owned(),
        message: error.to_string(),
    })
}
