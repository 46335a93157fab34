//! asha wire protocol: every message, key expression, encoding and version.
//!
//! This crate does no I/O, knows nothing of tokio or sessions and never reads a clock.
//! Senders build a message, [`codec::encode`] it to bytes and publish the bytes on the key that
//! [`key::KeySpace`] builds; receivers [`codec::decode`] and get either a validated message or a typed
//! [`codec::DecodeError`].
//! Structured messages are JSON (Zenoh encoding `application/json`); video and audio use the compact
//! binary framing of [`media`]; every video frame carries a [`stamp`] in its pixels.
//! `docs/protocol.md` is the human-readable specification of the same contract.
#![warn(missing_docs)]

pub mod codec;
pub mod geometry;
pub mod header;
pub mod key;
pub mod media;
pub mod operator_to_robot;
pub mod qos;
pub mod robot_to_operator;
#[cfg(feature = "schema")]
pub mod schema;
pub mod stamp;
pub mod validate;
pub mod version;

pub use codec::{DecodeError, EncodeError, Message, decode, encode};
pub use header::Header;
pub use key::{ClientId, KeyError, KeySpace, RobotId, Stream};
pub use validate::ValidationError;
pub use version::{ProtocolVersion, VERSION};
