//! Tests of the replay plan: patterns, what is republishable, the window, bad files.

use std::collections::BTreeMap;

use super::*;
use crate::record::writer::{RecordingFiles, WriterOptions};
use asha_protocol::{KeySpace, RobotId};

#[test]
fn patterns_match_whole_segments_and_alternatives() {
    let pattern = TopicPattern::parse("robot/joint_state").unwrap();
    assert!(pattern.matches("robot/joint_state"));
    assert!(!pattern.matches("robot/joint_state/x"));
    assert!(!pattern.matches("robot/joint"));
    let pattern = TopicPattern::parse("robot/*").unwrap();
    assert!(pattern.matches("robot/status"));
    assert!(!pattern.matches("robot/video/head"));
    let pattern = TopicPattern::parse("robot/**, operator/trackers").unwrap();
    assert!(pattern.matches("robot/video/head"));
    assert!(pattern.matches("robot"));
    assert!(pattern.matches("operator/trackers"));
    assert!(!pattern.matches("operator/hmd"));
    for bad in ["", "a,,b", "robot//x", "asha/asha-1/robot/status"] {
        assert!(TopicPattern::parse(bad).is_err(), "{bad:?}");
    }
}

fn write_recording(path: &std::path::Path) {
    let metadata = BTreeMap::from([
        ("robot_id".to_owned(), "asha-1".to_owned()),
        (
            "protocol_version".to_owned(),
            asha_protocol::VERSION.to_string(),
        ),
    ]);
    let mut files = RecordingFiles::create(path, WriterOptions::default(), metadata).unwrap();
    let mut classifier = crate::record::classify::Classifier::new(
        KeySpace::new(RobotId::new("asha-1").unwrap()),
        None,
    );
    let mut entries = Vec::new();
    for index in 0..10u64 {
        let t = 1_000_000_000 + index * 100_000_000;
        for (key, payload) in [
            ("asha/asha-1/robot/custom", format!("{{\"n\":{index}}}")),
            ("asha/asha-1/operator/custom", format!("{{\"op\":{index}}}")),
        ] {
            entries.clear();
            classifier.classify(key, payload.as_bytes(), t, &mut entries);
            for entry in &entries {
                let spec = classifier.channel(entry.channel).clone();
                files.write(&spec, entry).unwrap();
            }
        }
    }
    files.finish().unwrap();
}

#[test]
fn a_timeline_keeps_the_selected_window_with_the_recorded_bytes() {
    let path = std::env::temp_dir().join(format!("asha-plan-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    write_recording(&path);
    let bytes = std::fs::read(&path).unwrap();
    let timeline = load(
        &path,
        &bytes,
        |topic| topic.starts_with("robot/"),
        200_000_000,
        Some(500_000_000),
    )
    .unwrap();
    assert_eq!(timeline.robot_id.as_deref(), Some("asha-1"));
    assert!(timeline.complete);
    assert_eq!(timeline.span_ns, 900_000_000);
    let offsets: Vec<u64> = timeline
        .messages
        .iter()
        .map(|message| message.offset_ns)
        .collect();
    assert_eq!(
        offsets,
        [200_000_000, 300_000_000, 400_000_000, 500_000_000]
    );
    assert!(
        timeline
            .messages
            .iter()
            .all(|message| &*message.topic == "robot/custom")
    );
    assert_eq!(timeline.messages[0].data, b"{\"n\":2}");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn bad_files_are_errors_not_panics() {
    let path = std::path::Path::new("bad.mcap");
    assert!(matches!(
        load(path, b"", |_| true, 0, None),
        Err(ReadError::Empty { .. })
    ));
    assert!(matches!(
        load(path, b"not an mcap file at all", |_| true, 0, None),
        Err(ReadError::NotMcap { .. })
    ));
    let mut corrupt = b"\x89MCAP0\r\n".to_vec();
    corrupt.extend_from_slice(&[0xff; 64]);
    assert!(load(path, &corrupt, |_| true, 0, None).is_err());
}
