//! Which channel a received sample goes to and which bytes are written for it (pure: no I/O, no
//! clock; the caller passes the receive time).
//!
//! Every key under `asha/<robot>/` becomes a topic (the key without the prefix). Structured
//! messages are written as received (JSON, message encoding `json`) with the JSON Schema of their
//! protocol type; media frames (the 40-byte ASHM header of [`asha_protocol::media`]) become
//! Foxglove's message types (protobuf): H.264 video `foxglove.CompressedVideo`, JPEG previews
//! `foxglove.CompressedImage`, Opus `foxglove.CompressedAudio`, PCM `foxglove.RawAudio`. Frames
//! of other codecs (depth, raw video) and frames that do not decode are kept byte for byte
//! (message encoding `asha.media`, no schema). Joint states also produce
//! `foxglove.FrameTransforms` on the derived topic [`TF_TOPIC`], computed from the URDF.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use asha_protocol::key::KeyKind;
use asha_protocol::media::{AudioCodec, AudioPacket, MAGIC, StereoLayout, VideoCodec, VideoFrame};
use asha_protocol::robot_to_operator::JointState;
use asha_protocol::{KeySpace, ProtocolVersion, Stream};
use foxglove::Encode;
use foxglove::messages::{
    CompressedAudio, CompressedImage, CompressedVideo, FrameTransform, FrameTransforms, Quaternion,
    RawAudio, Timestamp, Vector3,
};

use crate::ik::RobotModel;

/// The derived topic of the URDF link transforms computed from `robot/joint_state`.
pub const TF_TOPIC: &str = "derived/tf";
/// Message encoding of media frames kept as received (ASHM header and payload).
pub const MEDIA_ENCODING: &str = "asha.media";
/// Message encoding of payloads that are neither JSON nor media.
pub const BINARY_ENCODING: &str = "application/octet-stream";
/// Topics under this prefix are computed by the recorder, not received (replay skips them).
pub const DERIVED_PREFIX: &str = "derived/";

/// A channel's schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaSpec {
    /// Schema name (`asha.JointState`, `foxglove.CompressedVideo`).
    pub name: String,
    /// `jsonschema` or `protobuf`.
    pub encoding: String,
    /// The schema document.
    pub data: Vec<u8>,
}

/// A channel of the recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    /// The topic: the key relative to `asha/<robot>/`.
    pub topic: String,
    /// `json`, `protobuf`, [`MEDIA_ENCODING`] or [`BINARY_ENCODING`].
    pub message_encoding: String,
    /// `None` for schemaless channels.
    pub schema: Option<SchemaSpec>,
    /// Channel metadata (`asha.stream`, media parameters).
    pub metadata: BTreeMap<String, String>,
}

/// One message to write.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// Index into [`Classifier::channel`].
    pub channel: usize,
    /// The source sequence number (truncated to 32 bits), or a per-channel count.
    pub sequence: u32,
    /// Receive time, ns since the Unix epoch.
    pub log_time_ns: u64,
    /// The message's source stamp, ns since the Unix epoch (the receive time when it has none).
    pub publish_time_ns: u64,
    /// The bytes written.
    pub data: Vec<u8>,
}

/// Counters of what the classifier did with its input.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClassifyCounts {
    /// Samples outside `asha/<robot>/`.
    pub foreign_keys: u64,
    /// Media frames kept raw because their header did not decode.
    pub undecoded_media: u64,
    /// JSON messages of a known stream with another major protocol version (kept as received).
    pub other_version: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Kind {
    Json,
    Binary,
    Video,
    Image,
    Opus,
    Pcm,
    Media,
    Tf,
}

/// Turns samples into channels and entries.
pub struct Classifier {
    keys: KeySpace,
    prefix: String,
    channels: Vec<Arc<ChannelSpec>>,
    by_topic: HashMap<(String, Kind), usize>,
    counters: HashMap<usize, u32>,
    model: Option<RobotModel>,
    counts: ClassifyCounts,
}

#[derive(serde::Deserialize)]
struct Probe {
    header: Option<HeaderProbe>,
}

#[derive(serde::Deserialize)]
struct HeaderProbe {
    version: Option<ProtocolVersion>,
    seq: Option<u64>,
    stamp_us: Option<u64>,
}

fn timestamp(stamp_us: u64) -> Timestamp {
    let sec = u32::try_from(stamp_us / 1_000_000).unwrap_or(u32::MAX);
    // Below 10^9, so it fits.
    let nsec = u32::try_from((stamp_us % 1_000_000) * 1000).unwrap_or(0);
    Timestamp::new(sec, nsec)
}

fn foxglove_schema<T: Encode>() -> Option<SchemaSpec> {
    T::get_schema().map(|schema| SchemaSpec {
        name: schema.name,
        encoding: schema.encoding,
        data: schema.data.into_owned(),
    })
}

fn protobuf<T: Encode>(message: &T) -> Vec<u8> {
    let mut out = Vec::new();
    // Encoding into a growable Vec cannot run out of space.
    let _ = message.encode(&mut out);
    out
}

fn layout_name(layout: StereoLayout) -> &'static str {
    match layout {
        StereoLayout::Mono => "mono",
        StereoLayout::SideBySide => "side_by_side",
        StereoLayout::TopBottom => "top_bottom",
        _ => "unknown",
    }
}

/// The layout a channel's `asha.layout` metadata names (the inverse of [`layout_name`]).
pub(crate) fn layout_from_name(name: &str) -> Option<StereoLayout> {
    [
        StereoLayout::Mono,
        StereoLayout::SideBySide,
        StereoLayout::TopBottom,
    ]
    .into_iter()
    .find(|layout| layout_name(*layout) == name)
}

impl Classifier {
    /// A classifier for robot `keys`; `urdf` enables the link transforms of joint states.
    pub fn new(keys: KeySpace, urdf: Option<&str>) -> Self {
        let prefix = format!("{}/{}/", asha_protocol::key::ROOT, keys.robot().as_str());
        Self {
            keys,
            prefix,
            channels: Vec::new(),
            by_topic: HashMap::new(),
            counters: HashMap::new(),
            model: urdf.and_then(|urdf| RobotModel::from_urdf_str(urdf).ok()),
            counts: ClassifyCounts::default(),
        }
    }

    /// The channel an entry refers to.
    pub fn channel(&self, index: usize) -> &Arc<ChannelSpec> {
        &self.channels[index]
    }

    /// Every channel created so far.
    pub fn channels(&self) -> &[Arc<ChannelSpec>] {
        &self.channels
    }

    /// What was counted so far.
    pub fn counts(&self) -> ClassifyCounts {
        self.counts
    }

    fn channel_for(
        &mut self,
        topic: &str,
        kind: Kind,
        make: impl FnOnce() -> ChannelSpec,
    ) -> usize {
        if let Some(index) = self.by_topic.get(&(topic.to_owned(), kind.clone())) {
            return *index;
        }
        let index = self.channels.len();
        self.channels.push(Arc::new(make()));
        self.by_topic.insert((topic.to_owned(), kind), index);
        index
    }

    fn next_count(&mut self, channel: usize) -> u32 {
        let counter = self.counters.entry(channel).or_insert(0);
        let value = *counter;
        *counter = counter.wrapping_add(1);
        value
    }

    /// Classifies one sample of `key` received at `rx_ns` and appends its entries to `out`
    /// (none for a key of another robot, two for a joint state with a URDF).
    pub fn classify(&mut self, key: &str, payload: &[u8], rx_ns: u64, out: &mut Vec<Entry>) {
        let Some(topic) = key.strip_prefix(self.prefix.as_str()) else {
            self.counts.foreign_keys += 1;
            return;
        };
        let stream = match self.keys.parse(key) {
            Ok(KeyKind::Stream { stream, .. }) => Some(stream),
            _ => None,
        };
        let media_key = matches!(
            stream,
            Some(Stream::Video | Stream::RobotAudio | Stream::OperatorAudio)
        ) || topic.starts_with("robot/depth/")
            || topic.starts_with("robot/preview/");
        if media_key || payload.starts_with(&MAGIC) {
            self.media(topic, stream, payload, rx_ns, out);
        } else {
            self.structured(topic, stream, payload, rx_ns, out);
        }
    }

    fn structured(
        &mut self,
        topic: &str,
        stream: Option<Stream>,
        payload: &[u8],
        rx_ns: u64,
        out: &mut Vec<Entry>,
    ) {
        let Ok(probe) = serde_json::from_slice::<Probe>(payload) else {
            let channel = self.channel_for(topic, Kind::Binary, || ChannelSpec {
                topic: topic.to_owned(),
                message_encoding: BINARY_ENCODING.to_owned(),
                schema: None,
                metadata: BTreeMap::new(),
            });
            let sequence = self.next_count(channel);
            out.push(Entry {
                channel,
                sequence,
                log_time_ns: rx_ns,
                publish_time_ns: rx_ns,
                data: payload.to_vec(),
            });
            return;
        };
        let header = probe.header;
        if let Some(version) = header.as_ref().and_then(|header| header.version)
            && !asha_protocol::VERSION.accepts(version)
        {
            self.counts.other_version += 1;
        }
        let channel = self.channel_for(topic, Kind::Json, || {
            let mut metadata = BTreeMap::new();
            if let Some(stream) = stream {
                metadata.insert("asha.stream".to_owned(), stream.suffix().to_owned());
            }
            ChannelSpec {
                topic: topic.to_owned(),
                message_encoding: "json".to_owned(),
                schema: stream
                    .and_then(asha_protocol::schema::for_stream)
                    .map(|schema| SchemaSpec {
                        name: schema.name,
                        encoding: "jsonschema".to_owned(),
                        data: schema.json.into_bytes(),
                    }),
                metadata,
            }
        });
        let sequence = match header.as_ref().and_then(|header| header.seq) {
            Some(seq) => seq as u32,
            None => self.next_count(channel),
        };
        let publish_time_ns = header
            .as_ref()
            .and_then(|header| header.stamp_us)
            .map_or(rx_ns, |stamp| stamp.saturating_mul(1000));
        out.push(Entry {
            channel,
            sequence,
            log_time_ns: rx_ns,
            publish_time_ns,
            data: payload.to_vec(),
        });
        if stream == Some(Stream::JointState) {
            self.transforms(payload, rx_ns, publish_time_ns, sequence, out);
        }
    }

    fn transforms(
        &mut self,
        payload: &[u8],
        rx_ns: u64,
        publish_time_ns: u64,
        sequence: u32,
        out: &mut Vec<Entry>,
    ) {
        let Some(model) = &self.model else {
            return;
        };
        let Ok(state) = serde_json::from_slice::<JointState>(payload) else {
            return;
        };
        let stamp = timestamp(state.header.stamp_us);
        let position = |name: &str| {
            state
                .joints
                .iter()
                .find(|joint| joint.name == name)
                .map(|joint| joint.position)
        };
        let transforms = model
            .link_transforms(position)
            .into_iter()
            .map(|link| {
                let t = link.transform.translation.vector;
                let q = link.transform.rotation;
                FrameTransform {
                    timestamp: Some(stamp),
                    parent_frame_id: link.parent,
                    child_frame_id: link.child,
                    translation: Some(Vector3 {
                        x: t.x,
                        y: t.y,
                        z: t.z,
                    }),
                    rotation: Some(Quaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    }),
                }
            })
            .collect();
        let data = protobuf(&FrameTransforms { transforms });
        let channel = self.channel_for(TF_TOPIC, Kind::Tf, || ChannelSpec {
            topic: TF_TOPIC.to_owned(),
            message_encoding: FrameTransforms::get_message_encoding(),
            schema: foxglove_schema::<FrameTransforms>(),
            metadata: BTreeMap::from([(
                "asha.derived_from".to_owned(),
                Stream::JointState.suffix().to_owned(),
            )]),
        });
        out.push(Entry {
            channel,
            sequence,
            log_time_ns: rx_ns,
            publish_time_ns,
            data,
        });
    }

    fn media(
        &mut self,
        topic: &str,
        stream: Option<Stream>,
        payload: &[u8],
        rx_ns: u64,
        out: &mut Vec<Entry>,
    ) {
        let frame_id = topic.rsplit('/').next().unwrap_or(topic).to_owned();
        let kind_byte = payload.get(6).copied();
        if payload.starts_with(&MAGIC) && kind_byte == Some(1) {
            if let Ok(frame) = VideoFrame::decode(payload) {
                match frame.codec {
                    VideoCodec::H264 => {
                        return self.video(topic, frame, frame_id, rx_ns, out);
                    }
                    VideoCodec::Jpeg => {
                        return self.image(topic, frame, frame_id, rx_ns, out);
                    }
                    _ => {}
                }
                return self.raw_media(topic, stream, payload, rx_ns, out, false);
            }
        } else if payload.starts_with(&MAGIC)
            && kind_byte == Some(2)
            && let Ok(packet) = AudioPacket::decode(payload)
        {
            return self.audio(topic, stream, packet, rx_ns, out);
        }
        self.raw_media(topic, stream, payload, rx_ns, out, true);
    }

    fn video(
        &mut self,
        topic: &str,
        frame: VideoFrame,
        frame_id: String,
        rx_ns: u64,
        out: &mut Vec<Entry>,
    ) {
        let channel = self.channel_for(topic, Kind::Video, || ChannelSpec {
            topic: topic.to_owned(),
            message_encoding: CompressedVideo::get_message_encoding(),
            schema: foxglove_schema::<CompressedVideo>(),
            metadata: media_metadata(topic, "h264", &frame),
        });
        let data = protobuf(&CompressedVideo {
            timestamp: Some(timestamp(frame.stamp_us)),
            frame_id,
            data: frame.payload.into(),
            format: "h264".to_owned(),
        });
        out.push(Entry {
            channel,
            sequence: frame.seq as u32,
            log_time_ns: rx_ns,
            publish_time_ns: frame.stamp_us.saturating_mul(1000),
            data,
        });
    }

    fn image(
        &mut self,
        topic: &str,
        frame: VideoFrame,
        frame_id: String,
        rx_ns: u64,
        out: &mut Vec<Entry>,
    ) {
        let channel = self.channel_for(topic, Kind::Image, || ChannelSpec {
            topic: topic.to_owned(),
            message_encoding: CompressedImage::get_message_encoding(),
            schema: foxglove_schema::<CompressedImage>(),
            metadata: media_metadata(topic, "jpeg", &frame),
        });
        let data = protobuf(&CompressedImage {
            timestamp: Some(timestamp(frame.stamp_us)),
            frame_id,
            data: frame.payload.into(),
            format: "jpeg".to_owned(),
        });
        out.push(Entry {
            channel,
            sequence: frame.seq as u32,
            log_time_ns: rx_ns,
            publish_time_ns: frame.stamp_us.saturating_mul(1000),
            data,
        });
    }

    fn audio(
        &mut self,
        topic: &str,
        stream: Option<Stream>,
        packet: AudioPacket,
        rx_ns: u64,
        out: &mut Vec<Entry>,
    ) {
        let stamp = Some(timestamp(packet.stamp_us));
        let mut metadata = BTreeMap::from([
            (
                "asha.sample_rate_hz".to_owned(),
                packet.sample_rate_hz.to_string(),
            ),
            ("asha.channels".to_owned(), packet.channels.to_string()),
        ]);
        if let Some(stream) = stream {
            metadata.insert("asha.stream".to_owned(), stream.suffix().to_owned());
        }
        let (kind, data, spec) = match packet.codec {
            AudioCodec::Opus => {
                metadata.insert("asha.codec".to_owned(), "opus".to_owned());
                (
                    Kind::Opus,
                    protobuf(&CompressedAudio {
                        timestamp: stamp,
                        data: packet.payload.into(),
                        format: "opus".to_owned(),
                    }),
                    (
                        CompressedAudio::get_message_encoding(),
                        foxglove_schema::<CompressedAudio>(),
                    ),
                )
            }
            _ => {
                metadata.insert("asha.codec".to_owned(), "pcm-s16".to_owned());
                (
                    Kind::Pcm,
                    protobuf(&RawAudio {
                        timestamp: stamp,
                        data: packet.payload.into(),
                        format: "pcm-s16".to_owned(),
                        sample_rate: packet.sample_rate_hz,
                        number_of_channels: u32::from(packet.channels),
                    }),
                    (
                        RawAudio::get_message_encoding(),
                        foxglove_schema::<RawAudio>(),
                    ),
                )
            }
        };
        let channel = self.channel_for(topic, kind, || ChannelSpec {
            topic: topic.to_owned(),
            message_encoding: spec.0,
            schema: spec.1,
            metadata,
        });
        out.push(Entry {
            channel,
            sequence: packet.seq as u32,
            log_time_ns: rx_ns,
            publish_time_ns: packet.stamp_us.saturating_mul(1000),
            data,
        });
    }

    fn raw_media(
        &mut self,
        topic: &str,
        stream: Option<Stream>,
        payload: &[u8],
        rx_ns: u64,
        out: &mut Vec<Entry>,
        undecoded: bool,
    ) {
        if undecoded {
            self.counts.undecoded_media += 1;
        }
        let channel = self.channel_for(topic, Kind::Media, || {
            let mut metadata = BTreeMap::new();
            if let Some(stream) = stream {
                metadata.insert("asha.stream".to_owned(), stream.suffix().to_owned());
            }
            ChannelSpec {
                topic: topic.to_owned(),
                message_encoding: MEDIA_ENCODING.to_owned(),
                schema: None,
                metadata,
            }
        });
        let field = |range: std::ops::Range<usize>| {
            payload
                .get(range)
                .and_then(|bytes| <[u8; 8]>::try_from(bytes).ok())
                .map(u64::from_le_bytes)
        };
        let (seq, stamp_us) = if payload.starts_with(&MAGIC) {
            (field(12..20), field(20..28))
        } else {
            (None, None)
        };
        let sequence = match seq {
            Some(seq) => seq as u32,
            None => self.next_count(channel),
        };
        out.push(Entry {
            channel,
            sequence,
            log_time_ns: rx_ns,
            publish_time_ns: stamp_us.map_or(rx_ns, |stamp| stamp.saturating_mul(1000)),
            data: payload.to_vec(),
        });
    }
}

fn media_metadata(topic: &str, codec: &str, frame: &VideoFrame) -> BTreeMap<String, String> {
    let family = topic.rsplit_once('/').map_or(topic, |(family, _)| family);
    BTreeMap::from([
        ("asha.stream".to_owned(), family.to_owned()),
        ("asha.codec".to_owned(), codec.to_owned()),
        ("asha.width".to_owned(), frame.width.to_string()),
        ("asha.height".to_owned(), frame.height.to_string()),
        (
            "asha.layout".to_owned(),
            layout_name(frame.layout).to_owned(),
        ),
    ])
}

#[cfg(test)]
mod tests;
