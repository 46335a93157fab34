//! The one home of configuration: `config/robot.toml` (plus the files it names) and flags.
//!
//! Loading has two stages: the raw TOML is deserialized and validated without touching any
//! device or network ([`robot::RobotConfig::load`]); devices are opened later from the resolved
//! settings ([`crate::devices::open`], [`crate::devices::robot`]).
//! Every error names the file and the key.

pub mod collision;
pub mod hardware;
pub mod robot;

use std::path::{Path, PathBuf};

pub use crate::transport::settings::{Credentials, ZenohMode, ZenohSettings};

/// A configuration error, naming the file and the key; an error in a file that another one
/// names (the hardware description, the calibration) is nested under the naming file's key, so
/// the message reads from the file the user gave down to the offending value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (names the key and line).
        message: String,
    },
    /// A value is not acceptable.
    #[error("{}: key `{key}`: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The dotted key (or joint name).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A file named by `key` of `path` has an error.
    #[error("{}: key `{key}`", path.display())]
    Referenced {
        /// The naming file.
        path: PathBuf,
        /// The key that names the other file.
        key: String,
        /// The other file's error.
        #[source]
        source: Box<ConfigError>,
    },
}

impl ConfigError {
    /// Nests `self` (an error in a file named by `key` of `path`) under that key.
    pub fn referenced_by(self, path: &Path, key: impl Into<String>) -> ConfigError {
        ConfigError::Referenced {
            path: path.to_owned(),
            key: key.into(),
            source: Box::new(self),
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

/// Whether `endpoint` is a link Zenoh secures with `transport/link/tls` (`tls/` over TCP, `quic/`
/// over UDP): such an endpoint needs `[zenoh.tls]`.
pub fn is_tls_link(endpoint: &str) -> bool {
    endpoint.starts_with("tls/") || endpoint.starts_with("quic/")
}

/// Checks the `[zenoh]` table's endpoints and mode.
pub fn validate_zenoh(settings: &ZenohSettings, path: &Path) -> Result<(), ConfigError> {
    for endpoint in &settings.listen {
        check_endpoint(path, "zenoh.listen", endpoint)?;
    }
    for endpoint in &settings.connect {
        check_endpoint(path, "zenoh.connect", endpoint)?;
    }
    let tls_listen = settings.listen.iter().any(|endpoint| is_tls_link(endpoint));
    let tls_connect = settings
        .connect
        .iter()
        .any(|endpoint| is_tls_link(endpoint));
    match &settings.tls {
        None if tls_listen || tls_connect => {
            return Err(invalid(
                path,
                "zenoh.tls",
                "tls/ and quic/ endpoints need [zenoh.tls] (root_ca_certificate, and listen_certificate and listen_private_key to listen)",
            ));
        }
        Some(tls)
            if tls_listen
                && (tls.listen_certificate.is_none() || tls.listen_private_key.is_none()) =>
        {
            return Err(invalid(
                path,
                "zenoh.tls.listen_certificate",
                "a tls/ or quic/ listen endpoint needs listen_certificate and listen_private_key",
            ));
        }
        _ => {}
    }
    if let Some(access_control) = &settings.access_control {
        for (index, subject) in access_control.subjects.iter().enumerate() {
            let names = subject.cert_common_names.iter().chain(&subject.usernames);
            if subject.cert_common_names.is_empty() && subject.usernames.is_empty()
                || names.clone().any(String::is_empty)
            {
                return Err(invalid(
                    path,
                    format!("zenoh.access_control.subjects[{index}]"),
                    "a subject needs non-empty cert_common_names and/or usernames",
                ));
            }
        }
    }
    if settings.mode == ZenohMode::Client && settings.connect.is_empty() {
        return Err(ConfigError::Invalid {
            path: path.to_owned(),
            key: "zenoh.connect".to_owned(),
            message: "client mode needs at least one endpoint to connect to".to_owned(),
        });
    }
    Ok(())
}

/// `settings` with its TLS files and usrpwd dictionary resolved against `folder` (the config
/// file's).
pub fn resolve_zenoh_paths(mut settings: ZenohSettings, folder: &Path) -> ZenohSettings {
    let resolve = |path: &mut std::path::PathBuf| {
        if path.is_relative() {
            *path = folder.join(&*path);
        }
    };
    if let Some(tls) = &mut settings.tls {
        resolve(&mut tls.root_ca_certificate);
        for path in [
            &mut tls.listen_certificate,
            &mut tls.listen_private_key,
            &mut tls.connect_certificate,
            &mut tls.connect_private_key,
        ]
        .into_iter()
        .flatten()
        {
            resolve(path);
        }
    }
    if let Some(users) = &mut settings.users_file {
        resolve(users);
    }
    settings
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
