//! Tests of reading the operator streams of MCAP recordings.

use std::collections::BTreeMap;
use std::io::Cursor;

use asha_protocol::Header;
use mcap::records::MessageHeader;

use super::*;
use crate::script::{Script, ScriptKind};

const T0_NS: u64 = 1_700_000_000_000_000_000;

/// An MCAP file like the recorder's: JSON channels named by topic; `messages` are
/// (topic, log time offset ns, bytes).
fn recording(messages: &[(&str, u64, Vec<u8>)]) -> Vec<u8> {
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(4096))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let mut channels = BTreeMap::new();
    for (index, (topic, offset, data)) in messages.iter().enumerate() {
        let id = *channels.entry(*topic).or_insert_with(|| {
            writer
                .add_channel(0, topic, "json", &BTreeMap::new())
                .unwrap()
        });
        writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: id,
                    sequence: index as u32,
                    log_time: T0_NS + offset,
                    publish_time: T0_NS + offset,
                },
                data,
            )
            .unwrap();
    }
    writer.finish().unwrap();
    writer.into_inner().into_inner()
}

fn trackers(t_s: f64, seq: u64) -> Vec<u8> {
    let script = Script::new(ScriptKind::Reach);
    let header = Header::new(seq, 1_700_000_000_000_000 + seq);
    asha_protocol::encode(&script.trackers_at(t_s, header)).unwrap()
}

fn pedals(seq: u64) -> Vec<u8> {
    let script = Script::new(ScriptKind::Drive);
    asha_protocol::encode(&script.pedals_at(0.5, Header::new(seq, 1_700_000_000_000_000))).unwrap()
}

#[test]
fn operator_channels_replay_with_their_log_time_spacing() {
    let bytes = recording(&[
        ("robot/joint_state", 0, br#"{"header":{}}"#.to_vec()),
        ("operator/trackers", 1_000_000, trackers(0.0, 0)),
        ("operator/pedals", 5_000_000, pedals(0)),
        ("operator/trackers", 11_000_000, trackers(0.01, 1)),
        ("operator/audio", 12_000_000, vec![1, 2, 3]),
    ]);
    assert!(is_mcap(&bytes));
    let (entries, notes) = parse(&bytes).unwrap();
    assert_eq!(notes, RecordingNotes::default());
    let streams: Vec<Stream> = entries.iter().map(|entry| entry.stream).collect();
    assert_eq!(
        streams,
        [Stream::Trackers, Stream::Pedals, Stream::Trackers]
    );
    let offsets: Vec<Duration> = entries.iter().map(|entry| entry.offset).collect();
    assert_eq!(
        offsets,
        [
            Duration::ZERO,
            Duration::from_millis(4),
            Duration::from_millis(10)
        ]
    );
    let replay = super::super::Replay::parse_mcap(&bytes, crate::config::BridgeFrame::Rep103)
        .unwrap()
        .0;
    let Some(OperatorSample::Trackers(frame)) = replay.sample(2, 1_800_000_000_000_000) else {
        panic!("not trackers")
    };
    assert_eq!(frame.header.stamp_us, 1_800_000_000_000_000);
}

#[test]
fn undecodable_operator_messages_are_skipped_and_counted() {
    let mut other_major = String::from_utf8(trackers(0.0, 0)).unwrap();
    other_major = other_major.replacen("\"major\":1", "\"major\":9", 1);
    assert!(other_major.contains("\"major\":9"));
    let bytes = recording(&[
        ("operator/trackers", 0, other_major.into_bytes()),
        ("operator/pedals", 1, br#"{"axes":[7]}"#.to_vec()),
        ("operator/pedals", 2, pedals(1)),
    ]);
    let (entries, notes) = parse(&bytes).unwrap();
    assert_eq!(entries.len(), 1);
    assert_eq!(notes.skipped, 2);
}

#[test]
fn bad_recordings_are_refused_clearly() {
    let error = |bytes: &[u8]| parse(bytes).unwrap_err().to_string();
    assert!(
        error(b"").starts_with("MCAP recording unreadable"),
        "{}",
        error(b"")
    );
    let mut garbage = MCAP_MAGIC.to_vec();
    garbage.extend_from_slice(&[0xff; 64]);
    assert!(
        error(&garbage).starts_with("MCAP recording unreadable"),
        "{}",
        error(&garbage)
    );
    let robot_only = recording(&[("robot/status", 0, b"{}".to_vec())]);
    expect_test::expect!["MCAP recording has no replayable operator stream (operator/trackers, hmd, gloves, pedals, face): 1 messages read, 0 operator messages did not decode"]
        .assert_eq(&error(&robot_only));
}

#[test]
fn a_truncated_recording_replays_what_was_read() {
    let messages: Vec<(&str, u64, Vec<u8>)> = (0..400)
        .map(|seq| {
            (
                "operator/trackers",
                seq * 10_000_000,
                trackers(seq as f64 * 0.01, seq),
            )
        })
        .collect();
    let bytes = recording(&messages);
    // Cut off the summary, the footer and part of the data.
    let cut = &bytes[..bytes.len() * 2 / 3];
    let (entries, notes) = parse(cut).unwrap();
    assert!(
        !entries.is_empty() && entries.len() < 400,
        "{}",
        entries.len()
    );
    assert!(notes.truncated.is_some());
}
