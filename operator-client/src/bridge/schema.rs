//! The UDP JSON bridge schema: parsing and validation of incoming datagrams, encoding of haptics.
//!
//! Pure: bytes and the station time in, a validated protocol message or a typed [`Rejection`] out.
//! Nothing out of range or malformed gets past [`parse_datagram`]; every message it returns has
//! passed the protocol's own validation, so the robot never sees what the bridge refused.
//! `docs/operator-bridge.md` documents the same schema for the VR-side authors.

use std::collections::BTreeMap;

use asha_protocol::codec::Message;
use asha_protocol::geometry::Pose;
use asha_protocol::key::Stream;
use asha_protocol::operator_to_robot::{
    FaceChannel, FaceFrame, GloveFrame, HandFlex, HmdPose, PedalFrame, TrackerFrame, TrackerPose,
};
use asha_protocol::{Header, ValidationError};
use serde::Deserialize;

use crate::config::BridgeFrame;
use crate::haptics::HapticFrame;

/// Largest accepted datagram, bytes.
pub const MAX_DATAGRAM_BYTES: usize = 8 * 1024;

/// A validated operator sample from the bridge (or a replay), ready to publish.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum OperatorSample {
    /// Trackers.
    Trackers(TrackerFrame),
    /// Headset.
    Hmd(HmdPose),
    /// Gloves.
    Gloves(GloveFrame),
    /// Pedals.
    Pedals(PedalFrame),
    /// Face weights.
    Face(FaceFrame),
}

impl OperatorSample {
    /// The stream it travels on.
    pub fn stream(&self) -> Stream {
        match self {
            OperatorSample::Trackers(_) => Stream::Trackers,
            OperatorSample::Hmd(_) => Stream::Hmd,
            OperatorSample::Gloves(_) => Stream::Gloves,
            OperatorSample::Pedals(_) => Stream::Pedals,
            OperatorSample::Face(_) => Stream::Face,
        }
    }

    /// The header.
    pub fn header_mut(&mut self) -> &mut Header {
        match self {
            OperatorSample::Trackers(frame) => &mut frame.header,
            OperatorSample::Hmd(frame) => &mut frame.header,
            OperatorSample::Gloves(frame) => &mut frame.header,
            OperatorSample::Pedals(frame) => &mut frame.header,
            OperatorSample::Face(frame) => &mut frame.header,
        }
    }

    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            OperatorSample::Trackers(frame) => Message::validate(frame),
            OperatorSample::Hmd(frame) => Message::validate(frame),
            OperatorSample::Gloves(frame) => Message::validate(frame),
            OperatorSample::Pedals(frame) => Message::validate(frame),
            OperatorSample::Face(frame) => Message::validate(frame),
        }
    }
}

/// Why a datagram was refused; [`Rejection::code`] names the counter it increments.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Rejection {
    /// Larger than [`MAX_DATAGRAM_BYTES`].
    #[error("datagram of {len} bytes exceeds {MAX_DATAGRAM_BYTES} bytes")]
    Oversized {
        /// Its size.
        len: usize,
    },
    /// Not a JSON object.
    #[error("not a JSON object: {reason}")]
    NotJson {
        /// Parser message.
        reason: String,
    },
    /// No string field `type`.
    #[error("missing string field \"type\"")]
    MissingType,
    /// `type` names no bridge message.
    #[error("unknown message type {name:?}")]
    UnknownType {
        /// The type given (truncated to 40 characters).
        name: String,
    },
    /// A field is missing, unknown or of the wrong type.
    #[error("bad {kind} message: {reason}")]
    BadField {
        /// The message type.
        kind: &'static str,
        /// Parser message (names the field).
        reason: String,
    },
    /// A value is out of range (e.g. a non-unit quaternion or flex above 1).
    #[error("invalid {kind} message: {source}")]
    OutOfRange {
        /// The message type.
        kind: &'static str,
        /// The broken rule.
        source: ValidationError,
    },
    /// `stamp_us` is too far from the station clock.
    #[error("stamp_us {stamp_us} is {skew_ms:.0} ms away from the station clock")]
    StampSkew {
        /// The stamp given.
        stamp_us: u64,
        /// Difference, milliseconds.
        skew_ms: f64,
    },
    /// The stream's configured source is not the bridge.
    #[error("stream {stream} is not configured to come from the bridge")]
    NotFromBridge {
        /// The stream.
        stream: Stream,
    },
}

impl Rejection {
    /// Stable counter name.
    pub fn code(&self) -> &'static str {
        match self {
            Rejection::Oversized { .. } => "oversized",
            Rejection::NotJson { .. } => "not_json",
            Rejection::MissingType => "missing_type",
            Rejection::UnknownType { .. } => "unknown_type",
            Rejection::BadField { .. } => "bad_field",
            Rejection::OutOfRange { .. } => "out_of_range",
            Rejection::StampSkew { .. } => "stamp_skew",
            Rejection::NotFromBridge { .. } => "not_from_bridge",
        }
    }
}

/// Station-side context of one parse.
#[derive(Debug, Clone, Copy)]
pub struct ParseContext {
    /// Pose convention of the sender.
    pub frame: BridgeFrame,
    /// Station clock now, µs since the epoch; used when `stamp_us` is absent and for the skew check.
    pub now_us: u64,
    /// Largest accepted `|stamp_us − now_us|`.
    pub max_skew_us: u64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WirePose {
    position: [f64; 3],
    orientation: [f64; 4],
    #[serde(default = "yes")]
    valid: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WireTrackers {
    #[serde(rename = "type")]
    _kind: String,
    stamp_us: Option<u64>,
    chest: WirePose,
    left_wrist: WirePose,
    right_wrist: WirePose,
    #[serde(default)]
    left_elbow: Option<WirePose>,
    #[serde(default)]
    right_elbow: Option<WirePose>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WireHmd {
    #[serde(rename = "type")]
    _kind: String,
    stamp_us: Option<u64>,
    position: [f64; 3],
    orientation: [f64; 4],
    #[serde(default = "yes")]
    valid: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WireHand {
    thumb: f64,
    index: f64,
    middle: f64,
    ring: f64,
    pinky: f64,
    #[serde(default)]
    thumb_roll: f64,
    #[serde(default)]
    spread: f64,
    #[serde(default = "yes")]
    valid: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WireGloves {
    #[serde(rename = "type")]
    _kind: String,
    stamp_us: Option<u64>,
    left: WireHand,
    right: WireHand,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WirePedals {
    #[serde(rename = "type")]
    _kind: String,
    stamp_us: Option<u64>,
    axes: [f64; 3],
    deadman: bool,
    #[serde(default)]
    buttons: u32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WireFace {
    #[serde(rename = "type")]
    _kind: String,
    stamp_us: Option<u64>,
    weights: BTreeMap<KnownChannel, f64>,
}

/// The wire names of the face channels this station knows.
const FACE_CHANNEL_NAMES: &[&str] = &[
    "jaw_open",
    "lip_corner_left",
    "lip_corner_right",
    "lip_pucker",
    "upper_lip_raise",
    "lower_lip_depress",
    "blink_left",
    "blink_right",
    "brow_left",
    "brow_right",
    "brow_frown",
    "gaze_yaw",
    "gaze_pitch",
];

/// A face channel the bridge knows. The protocol reads unknown channel names as
/// `FaceChannel::Unknown` (for newer senders); the bridge input is this station's own schema, so
/// an unknown name there is a mistake and is refused.
#[derive(PartialEq, Eq, PartialOrd, Ord)]
struct KnownChannel(FaceChannel);

impl<'de> Deserialize<'de> for KnownChannel {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = String::deserialize(deserializer)?;
        match serde_json::from_value::<FaceChannel>(serde_json::Value::String(name.clone())) {
            Ok(FaceChannel::Unknown) | Err(_) => {
                Err(serde::de::Error::unknown_variant(&name, FACE_CHANNEL_NAMES))
            }
            Ok(channel) => Ok(KnownChannel(channel)),
        }
    }
}

fn yes() -> bool {
    true
}

/// Parses and validates one datagram; the returned sample's `seq` is 0 (the publisher numbers it).
pub fn parse_datagram(bytes: &[u8], context: &ParseContext) -> Result<OperatorSample, Rejection> {
    if bytes.len() > MAX_DATAGRAM_BYTES {
        return Err(Rejection::Oversized { len: bytes.len() });
    }
    let value: serde_json::Value =
        serde_json::from_slice(bytes).map_err(|error| Rejection::NotJson {
            reason: error.to_string(),
        })?;
    parse_value(value, context)
}

/// Like [`parse_datagram`], from an already parsed JSON value (replay files hold these).
pub fn parse_value(
    value: serde_json::Value,
    context: &ParseContext,
) -> Result<OperatorSample, Rejection> {
    let object = value.as_object().ok_or_else(|| Rejection::NotJson {
        reason: "expected an object".into(),
    })?;
    let kind = object
        .get("type")
        .and_then(|kind| kind.as_str())
        .ok_or(Rejection::MissingType)?;
    let kind: &'static str = match kind {
        "trackers" => "trackers",
        "hmd" => "hmd",
        "gloves" => "gloves",
        "pedals" => "pedals",
        "face" => "face",
        other => {
            return Err(Rejection::UnknownType {
                name: other.chars().take(40).collect(),
            });
        }
    };
    let bad_field = |error: serde_json::Error| Rejection::BadField {
        kind,
        reason: error.to_string(),
    };
    let convert = |pose: WirePose| TrackerPose {
        position: convert_position(context.frame, pose.position),
        orientation: convert_orientation(context.frame, pose.orientation),
        valid: pose.valid,
    };
    let (stamp_us, sample) = match kind {
        "trackers" => {
            let wire: WireTrackers = serde_json::from_value(value).map_err(bad_field)?;
            let header = Header::new(0, 0);
            (
                wire.stamp_us,
                OperatorSample::Trackers(TrackerFrame {
                    header,
                    chest: convert(wire.chest),
                    left_wrist: convert(wire.left_wrist),
                    right_wrist: convert(wire.right_wrist),
                    left_elbow: wire.left_elbow.map(convert),
                    right_elbow: wire.right_elbow.map(convert),
                }),
            )
        }
        "hmd" => {
            let wire: WireHmd = serde_json::from_value(value).map_err(bad_field)?;
            (
                wire.stamp_us,
                OperatorSample::Hmd(HmdPose {
                    header: Header::new(0, 0),
                    pose: Pose {
                        position: convert_position(context.frame, wire.position),
                        orientation: convert_orientation(context.frame, wire.orientation),
                    },
                    valid: wire.valid,
                }),
            )
        }
        "gloves" => {
            let wire: WireGloves = serde_json::from_value(value).map_err(bad_field)?;
            let hand = |hand: WireHand| HandFlex {
                thumb: hand.thumb,
                index: hand.index,
                middle: hand.middle,
                ring: hand.ring,
                pinky: hand.pinky,
                thumb_roll: hand.thumb_roll,
                spread: hand.spread,
                valid: hand.valid,
            };
            (
                wire.stamp_us,
                OperatorSample::Gloves(GloveFrame {
                    header: Header::new(0, 0),
                    left: hand(wire.left),
                    right: hand(wire.right),
                }),
            )
        }
        "pedals" => {
            let wire: WirePedals = serde_json::from_value(value).map_err(bad_field)?;
            (
                wire.stamp_us,
                OperatorSample::Pedals(PedalFrame {
                    header: Header::new(0, 0),
                    axes: wire.axes,
                    deadman: wire.deadman,
                    buttons: wire.buttons,
                }),
            )
        }
        _ => {
            let wire: WireFace = serde_json::from_value(value).map_err(bad_field)?;
            (
                wire.stamp_us,
                OperatorSample::Face(FaceFrame {
                    header: Header::new(0, 0),
                    weights: wire
                        .weights
                        .into_iter()
                        .map(|(channel, weight)| (channel.0, weight))
                        .collect(),
                }),
            )
        }
    };
    let stamp_us = match stamp_us {
        Some(stamp_us) => {
            let skew_us = stamp_us.abs_diff(context.now_us);
            if skew_us > context.max_skew_us {
                return Err(Rejection::StampSkew {
                    stamp_us,
                    skew_ms: skew_us as f64 / 1000.0,
                });
            }
            stamp_us
        }
        None => context.now_us,
    };
    let mut sample = sample;
    *sample.header_mut() = Header::new(0, stamp_us);
    sample
        .validate()
        .map_err(|source| Rejection::OutOfRange { kind, source })?;
    Ok(sample)
}

/// OpenXR (x right, y up, z back) to REP-103 (x forward, y left, z up): `(−z, −x, y)`.
fn convert_position(frame: BridgeFrame, [x, y, z]: [f64; 3]) -> [f64; 3] {
    match frame {
        BridgeFrame::Rep103 => [x, y, z],
        BridgeFrame::Openxr => [-z, -x, y],
    }
}

/// The same change of basis on a quaternion's vector part (a proper rotation, so `w` is kept).
fn convert_orientation(frame: BridgeFrame, [x, y, z, w]: [f64; 4]) -> [f64; 4] {
    match frame {
        BridgeFrame::Rep103 => [x, y, z, w],
        BridgeFrame::Openxr => [-z, -x, y, w],
    }
}

/// Per-reason rejection counts and accepted counts per stream.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BridgeCounters {
    /// Accepted datagrams per stream name.
    pub accepted: BTreeMap<&'static str, u64>,
    /// Rejected datagrams per [`Rejection::code`].
    pub rejected: BTreeMap<&'static str, u64>,
}

impl BridgeCounters {
    /// Counts an accepted sample.
    pub fn accept(&mut self, stream: Stream) {
        *self.accepted.entry(stream_name(stream)).or_default() += 1;
    }

    /// Counts a rejection and returns the new count of its reason.
    pub fn reject(&mut self, rejection: &Rejection) -> u64 {
        let count = self.rejected.entry(rejection.code()).or_default();
        *count += 1;
        *count
    }

    /// Total rejected datagrams.
    pub fn total_rejected(&self) -> u64 {
        self.rejected.values().sum()
    }

    /// Total accepted datagrams.
    pub fn total_accepted(&self) -> u64 {
        self.accepted.values().sum()
    }
}

/// The last path segment of a stream's key (`trackers`, `hmd`, …).
pub fn stream_name(stream: Stream) -> &'static str {
    let suffix = stream.suffix();
    suffix.rsplit('/').next().unwrap_or(suffix)
}

/// Encodes the haptics datagram sent back to the gloves.
pub fn haptics_datagram(frame: &HapticFrame, seq: u64, stamp_us: u64) -> Vec<u8> {
    let round = |values: [f64; 5]| values.map(|value| (value * 1000.0).round() / 1000.0);
    let value = serde_json::json!({
        "type": "haptics",
        "seq": seq,
        "stamp_us": stamp_us,
        "fresh": frame.fresh,
        "left": round(frame.left),
        "right": round(frame.right),
    });
    value.to_string().into_bytes()
}

#[cfg(test)]
mod tests;
