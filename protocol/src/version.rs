//! The protocol version and its compatibility rule.
//!
//! A receiver accepts any message whose major version equals its own; minor versions only add
//! optional fields, which older receivers ignore.
//! A changed golden vector means a change of the wire format and a version bump.

use serde::{Deserialize, Serialize};

/// A protocol version, `major.minor`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ProtocolVersion {
    /// Incompatible changes bump the major version.
    pub major: u16,
    /// Backward-compatible additions bump the minor version.
    pub minor: u16,
}

/// The version this crate speaks.
pub const VERSION: ProtocolVersion = ProtocolVersion { major: 1, minor: 2 };

impl ProtocolVersion {
    /// Whether a receiver speaking `self` can read a message written with `other`.
    pub fn accepts(self, other: ProtocolVersion) -> bool {
        self.major == other.major
    }
}

impl std::fmt::Display for ProtocolVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.major, self.minor)
    }
}
