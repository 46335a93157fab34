//! JSON encoding and decoding of structured messages, with size, version and value checks.
//!
//! Zenoh encoding: `application/json` ([`JSON_ENCODING`]).
//! Decoding order: size limit, JSON parse, major version, then the message's value checks.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::header::Header;
use crate::key::Stream;
use crate::operator_to_robot::{
    Calibration, CommandRequest, FaceFrame, GloveFrame, Heartbeat, HmdPose, OperatorHello,
    PedalFrame, TrackerFrame,
};
use crate::robot_to_operator::{
    BaseCommand, BaseState, CommandReply, Event, FingertipPressure, GraspDetections, IkStatus,
    JointState, Status,
};
use crate::validate::ValidationError;
use crate::version::{ProtocolVersion, VERSION};

/// The Zenoh encoding of every structured message.
pub const JSON_ENCODING: &str = "application/json";

/// A structured (JSON) protocol message.
pub trait Message: Serialize + DeserializeOwned {
    /// The stream this message travels on.
    const STREAM: Stream;
    /// Largest accepted encoded size, bytes.
    const MAX_BYTES: usize;
    /// The message's header.
    fn header(&self) -> &Header;
    /// Checks every value against the protocol's rules.
    fn validate(&self) -> Result<(), ValidationError>;
}

/// Why bytes could not be decoded into a message.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The payload is larger than the stream allows.
    #[error("payload of {len} bytes exceeds the {max}-byte limit of stream {stream}")]
    Oversized {
        /// The stream.
        stream: Stream,
        /// Payload size.
        len: usize,
        /// Limit.
        max: usize,
    },
    /// The payload is not the message's JSON.
    #[error("malformed {stream} message: {source}")]
    Malformed {
        /// The stream.
        stream: Stream,
        /// Parser error.
        source: serde_json::Error,
    },
    /// The sender speaks another major version.
    #[error("unsupported protocol version {got} (this side speaks {VERSION})")]
    UnsupportedVersion {
        /// The version received.
        got: ProtocolVersion,
    },
    /// A value breaks the protocol's rules.
    #[error("invalid {stream} message: {source}")]
    Invalid {
        /// The stream.
        stream: Stream,
        /// The broken rule.
        source: ValidationError,
    },
}

/// Why a message could not be encoded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// A value breaks the protocol's rules; receivers would reject it.
    #[error("refusing to encode an invalid {stream} message: {source}")]
    Invalid {
        /// The stream.
        stream: Stream,
        /// The broken rule.
        source: ValidationError,
    },
    /// The encoded message is larger than the stream allows.
    #[error("encoded {stream} message of {len} bytes exceeds the {max}-byte limit")]
    Oversized {
        /// The stream.
        stream: Stream,
        /// Encoded size.
        len: usize,
        /// Limit.
        max: usize,
    },
    /// Serialization failed.
    #[error("cannot serialize {stream} message: {source}")]
    Serialize {
        /// The stream.
        stream: Stream,
        /// Serializer error.
        source: serde_json::Error,
    },
}

/// Validates and encodes a message as JSON bytes.
pub fn encode<M: Message>(message: &M) -> Result<Vec<u8>, EncodeError> {
    message.validate().map_err(|source| EncodeError::Invalid {
        stream: M::STREAM,
        source,
    })?;
    let bytes = serde_json::to_vec(message).map_err(|source| EncodeError::Serialize {
        stream: M::STREAM,
        source,
    })?;
    if bytes.len() > M::MAX_BYTES {
        return Err(EncodeError::Oversized {
            stream: M::STREAM,
            len: bytes.len(),
            max: M::MAX_BYTES,
        });
    }
    Ok(bytes)
}

/// Decodes and validates a message from JSON bytes.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    if bytes.len() > M::MAX_BYTES {
        return Err(DecodeError::Oversized {
            stream: M::STREAM,
            len: bytes.len(),
            max: M::MAX_BYTES,
        });
    }
    // The version is read first, so that a message of another major version is reported as such
    // even when its shape has changed.
    if let Ok(probe) = serde_json::from_slice::<VersionProbe>(bytes)
        && !VERSION.accepts(probe.header.version)
    {
        return Err(DecodeError::UnsupportedVersion {
            got: probe.header.version,
        });
    }
    let message: M = serde_json::from_slice(bytes).map_err(|source| DecodeError::Malformed {
        stream: M::STREAM,
        source,
    })?;
    message.validate().map_err(|source| DecodeError::Invalid {
        stream: M::STREAM,
        source,
    })?;
    Ok(message)
}

/// Who sent a command request and which one, read from bytes that may not decode as a whole
/// (another major version, a changed shape): enough to answer `version_mismatch`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RequestIdentity {
    /// The version the request declares.
    pub version: ProtocolVersion,
    /// Its `client_id` (a valid identifier).
    pub client_id: String,
    /// Its `request_id`.
    pub request_id: u64,
}

#[derive(serde::Deserialize)]
struct RequestProbe {
    header: HeaderVersion,
    client_id: String,
    request_id: u64,
}

/// Reads the version, `client_id` and `request_id` of a command request without decoding the
/// rest; `None` when the payload is oversized or these three are not readable and valid.
pub fn peek_request(bytes: &[u8]) -> Option<RequestIdentity> {
    if bytes.len() > CommandRequest::MAX_BYTES {
        return None;
    }
    let probe: RequestProbe = serde_json::from_slice(bytes).ok()?;
    crate::validate::is_identifier(&probe.client_id).then_some(RequestIdentity {
        version: probe.header.version,
        client_id: probe.client_id,
        request_id: probe.request_id,
    })
}

#[derive(serde::Deserialize)]
struct VersionProbe {
    header: HeaderVersion,
}

#[derive(serde::Deserialize)]
struct HeaderVersion {
    version: ProtocolVersion,
}

macro_rules! impl_message {
    ($($ty:ty => $stream:expr, $max:expr;)*) => {$(
        impl Message for $ty {
            const STREAM: Stream = $stream;
            const MAX_BYTES: usize = $max;
            fn header(&self) -> &Header {
                &self.header
            }
            fn validate(&self) -> Result<(), ValidationError> {
                <$ty>::validate(self)
            }
        }
    )*};
}

impl_message! {
    TrackerFrame => Stream::Trackers, 4 * 1024;
    HmdPose => Stream::Hmd, 2 * 1024;
    GloveFrame => Stream::Gloves, 4 * 1024;
    PedalFrame => Stream::Pedals, 1024;
    FaceFrame => Stream::Face, 4 * 1024;
    OperatorHello => Stream::Hello, 2 * 1024;
    Heartbeat => Stream::Heartbeat, 1024;
    Calibration => Stream::Calibration, 8 * 1024;
    CommandRequest => Stream::Command, 2 * 1024;
    JointState => Stream::JointState, 64 * 1024;
    FingertipPressure => Stream::Pressure, 4 * 1024;
    IkStatus => Stream::Ik, 4 * 1024;
    BaseState => Stream::Base, 2 * 1024;
    BaseCommand => Stream::BaseCommand, 1024;
    Status => Stream::Status, 256 * 1024;
    Event => Stream::Events, 4 * 1024;
    CommandReply => Stream::CommandReply, 4 * 1024;
    GraspDetections => Stream::Grasp, 32 * 1024;
}

#[cfg(test)]
mod tests;
