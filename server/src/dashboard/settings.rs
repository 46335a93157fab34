//! The dashboard's settings (built by `config` from `robot.toml` `[dashboard]`) and its access
//! tokens: roles, and tokens stored as salted SHA3-256 hashes, never in the clear.

use std::net::SocketAddr;

use sha3::{Digest as _, Sha3_256};

/// What a token lets its holder do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// Read only: the page, the live stream and the read endpoints.
    Viewer,
    /// Also commands: e-stop, release, torque, mode, recording, releasing a remote pilot.
    Supervisor,
}

impl Role {
    /// The role's name as shown and logged.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Supervisor => "supervisor",
        }
    }
}

/// The prefix of a stored token hash.
const HASH_SCHEME: &str = "sha3-256";
/// Salt length, bytes.
const SALT_LEN: usize = 16;

/// A token as stored in the configuration: `sha3-256:<salt hex>:<SHA3-256(salt ‖ token) hex>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TokenHash {
    salt: Vec<u8>,
    hash: [u8; 32],
}

/// Why a stored token hash is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TokenHashError {
    /// Not `sha3-256:<salt hex>:<hash hex>`.
    #[error(
        "expected sha3-256:<salt hex>:<64 hex digits> (make one with `asha-server dashboard-token`)"
    )]
    Format,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|byte| format!("{byte:02x}")).collect()
}

fn unhex(text: &str) -> Option<Vec<u8>> {
    if !text.len().is_multiple_of(2) || !text.is_ascii() {
        return None;
    }
    (0..text.len())
        .step_by(2)
        .map(|idx| u8::from_str_radix(&text[idx..idx + 2], 16).ok())
        .collect()
}

fn digest(salt: &[u8], token: &str) -> [u8; 32] {
    let mut hasher = Sha3_256::new();
    hasher.update(salt);
    hasher.update(token.as_bytes());
    hasher.finalize().into()
}

/// Random bytes from the operating system.
fn random_bytes<const N: usize>() -> Result<[u8; N], getrandom::Error> {
    let mut bytes = [0u8; N];
    getrandom::getrandom(&mut bytes)?;
    Ok(bytes)
}

/// A fresh random token (32 hex digits, 128 bits).
pub fn generate_token() -> Result<String, getrandom::Error> {
    Ok(hex(&random_bytes::<16>()?))
}

impl TokenHash {
    /// Hashes `token` with a fresh random salt.
    pub fn new(token: &str) -> Result<TokenHash, getrandom::Error> {
        let salt = random_bytes::<SALT_LEN>()?.to_vec();
        let hash = digest(&salt, token);
        Ok(TokenHash { salt, hash })
    }

    /// Parses the stored form.
    pub fn parse(text: &str) -> Result<TokenHash, TokenHashError> {
        let mut parts = text.split(':');
        let (Some(HASH_SCHEME), Some(salt), Some(hash), None) =
            (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return Err(TokenHashError::Format);
        };
        let salt = unhex(salt)
            .filter(|salt| !salt.is_empty())
            .ok_or(TokenHashError::Format)?;
        let hash = unhex(hash)
            .and_then(|hash| <[u8; 32]>::try_from(hash).ok())
            .ok_or(TokenHashError::Format)?;
        Ok(TokenHash { salt, hash })
    }

    /// Whether `token` is the token this hash was made from.
    pub fn matches(&self, token: &str) -> bool {
        let candidate = digest(&self.salt, token);
        // Compare every byte, so the time does not depend on where they differ.
        candidate
            .iter()
            .zip(&self.hash)
            .fold(0u8, |acc, (a, b)| acc | (a ^ b))
            == 0
    }
}

impl std::fmt::Display for TokenHash {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{HASH_SCHEME}:{}:{}", hex(&self.salt), hex(&self.hash))
    }
}

/// The resolved `[dashboard]` table.
#[derive(Debug, Clone)]
pub struct DashboardSettings {
    /// Where the HTTP server listens.
    pub listen: SocketAddr,
    /// When `listen`'s port is taken, try this many following ports (the demo: 20).
    pub fallback_ports: u16,
    /// Live frames per second sent to each WebSocket client (a client may ask for fewer).
    pub rate_hz: f64,
    /// Frames queued per WebSocket client; when full, the oldest is dropped and counted.
    pub client_queue: usize,
    /// Largest accepted request body, bytes (larger: 413).
    pub max_body_bytes: usize,
    /// Wrong tokens accepted per client address within `lockout_window_s` before 429.
    pub max_failed_logins: u32,
    /// The window of `max_failed_logins`, seconds.
    pub lockout_window_s: f64,
    /// Tokens and the role each grants.
    pub tokens: Vec<(Role, TokenHash)>,
}

impl DashboardSettings {
    /// The defaults of `[dashboard]` with no tokens.
    pub fn new(listen: SocketAddr) -> DashboardSettings {
        DashboardSettings {
            listen,
            fallback_ports: 0,
            rate_hz: 25.0,
            client_queue: 8,
            max_body_bytes: 16 * 1024,
            max_failed_logins: 5,
            lockout_window_s: 30.0,
            tokens: Vec::new(),
        }
    }

    /// The role `token` grants, if any (the highest, should it be listed twice).
    pub fn role_of(&self, token: &str) -> Option<Role> {
        self.tokens
            .iter()
            .filter(|(_, hash)| hash.matches(token))
            .map(|(role, _)| *role)
            .max()
    }

    /// How many tokens grant `role` (for the redacted configuration).
    pub fn count(&self, role: Role) -> usize {
        self.tokens.iter().filter(|(r, _)| *r == role).count()
    }
}
