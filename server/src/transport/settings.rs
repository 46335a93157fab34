//! The transport's own settings (`robot.toml` `[zenoh]`): session mode, endpoints, scouting,
//! credentials, TLS, the usrpwd dictionary and access control (docs/security.md). [`crate::config`] reads and validates them; [`super::zenoh_config`] turns them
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
    /// TLS keys and certificates for `tls/` endpoints (`[zenoh.tls]`).
    #[serde(default)]
    pub tls: Option<TlsSettings>,
    /// The usrpwd dictionary (`user:password` per line): connecting clients must log in.
    #[serde(default)]
    pub users_file: Option<std::path::PathBuf>,
    /// Zenoh access control by role (`[zenoh.access_control]`), enforced by the robot's session.
    #[serde(default)]
    pub access_control: Option<AccessControl>,
}

/// A client's certificate and login for a secure robot (the files `gen-certs` and
/// `demo --secure` write: `tools::gen_certs::client_login`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClientLogin {
    /// The CA and this client's certificate (mTLS).
    pub tls: TlsSettings,
    /// Its usrpwd login.
    pub credentials: Credentials,
}

impl ZenohSettings {
    /// A client session that only connects to `endpoint` (a tool must not listen on the robot's
    /// port), logging in with `login` on a secure robot.
    pub fn client_of(endpoint: &str, login: Option<&ClientLogin>) -> Self {
        ZenohSettings {
            mode: ZenohMode::Client,
            connect: vec![endpoint.to_owned()],
            listen: Vec::new(),
            tls: login.map(|login| login.tls.clone()),
            credentials: login.map(|login| login.credentials.clone()),
            ..ZenohSettings::default()
        }
    }
}

/// `[zenoh.tls]`: file paths as Zenoh's `transport/link/tls` takes them (relative paths are
/// resolved by the config loader against the config file's directory).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSettings {
    /// The CA that verifies the peer (the server when connecting; clients when mTLS is on).
    pub root_ca_certificate: std::path::PathBuf,
    /// This side's certificate chain for listening (the server certificate).
    #[serde(default)]
    pub listen_certificate: Option<std::path::PathBuf>,
    /// Its private key.
    #[serde(default)]
    pub listen_private_key: Option<std::path::PathBuf>,
    /// This side's certificate when connecting with mTLS (a client certificate).
    #[serde(default)]
    pub connect_certificate: Option<std::path::PathBuf>,
    /// Its private key.
    #[serde(default)]
    pub connect_private_key: Option<std::path::PathBuf>,
    /// Mutual TLS: a listener requires client certificates, a connecting side sends one.
    #[serde(default)]
    pub enable_mtls: bool,
}

/// A role a Zenoh connection can hold (docs/security.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZenohRole {
    /// Publishes `operator/**`, declares its liveliness token, sends commands, may pilot.
    Operator,
    /// Sends commands on `query/supervisor_command` only: e-stop, release, torque, recording,
    /// and releasing the pilot's control.
    Supervisor,
    /// Subscribes to `robot/**` and queries status only.
    Viewer,
}

impl ZenohRole {
    /// Every role.
    pub const ALL: [ZenohRole; 3] = [
        ZenohRole::Operator,
        ZenohRole::Supervisor,
        ZenohRole::Viewer,
    ];

    /// The role's name (`operator`, `supervisor`, `viewer`).
    pub fn as_str(self) -> &'static str {
        match self {
            ZenohRole::Operator => "operator",
            ZenohRole::Supervisor => "supervisor",
            ZenohRole::Viewer => "viewer",
        }
    }
}

/// Who holds a role: certificate common names and/or usrpwd user names. Both set: a connection
/// needs both (Zenoh ANDs the fields of one subject).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoleSubject {
    /// The role.
    pub role: ZenohRole,
    /// mTLS client certificate common names.
    #[serde(default)]
    pub cert_common_names: Vec<String>,
    /// usrpwd user names.
    #[serde(default)]
    pub usernames: Vec<String>,
}

/// `[zenoh.access_control]`: Zenoh ACL rules generated from a role table (default deny).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccessControl {
    /// Whether the ACL is on (default true once the table is present).
    #[serde(default = "enabled")]
    pub enabled: bool,
    /// Who holds which role.
    pub subjects: Vec<RoleSubject>,
}

fn enabled() -> bool {
    true
}

impl AccessControl {
    /// The table of `operator`, `supervisor` and `viewer` where each role's certificate common
    /// name and user name are the role's name (what `gen-certs` and `demo --secure` issue).
    pub fn by_role_name() -> Self {
        Self {
            enabled: true,
            subjects: ZenohRole::ALL
                .into_iter()
                .map(|role| RoleSubject {
                    role,
                    cert_common_names: vec![role.as_str().to_owned()],
                    usernames: vec![role.as_str().to_owned()],
                })
                .collect(),
        }
    }

    /// The role of a connection whose certificate common name is `cn`, if any subject names it.
    pub fn role_of_common_name(&self, cn: &str) -> Option<ZenohRole> {
        self.subjects
            .iter()
            .find(|subject| subject.cert_common_names.iter().any(|name| name == cn))
            .map(|subject| subject.role)
    }
}

fn default_mode() -> ZenohMode {
    ZenohMode::Peer
}

impl ZenohSettings {
    /// Whether access control is on (the robot then knows each connection's role).
    pub fn access_control_on(&self) -> bool {
        self.access_control
            .as_ref()
            .is_some_and(|access_control| access_control.enabled)
    }
}

impl Default for ZenohSettings {
    fn default() -> Self {
        Self {
            mode: ZenohMode::Peer,
            listen: vec!["tcp/127.0.0.1:7447".to_owned()],
            connect: Vec::new(),
            multicast_scouting: false,
            credentials: None,
            tls: None,
            users_file: None,
            access_control: None,
        }
    }
}
