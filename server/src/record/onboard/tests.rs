//! Tests of the robot's session recorder: names, start and stop, a second start, read back.

use super::*;
use crate::record::reader;
use asha_protocol::RobotId;

fn recorder(dir: &std::path::Path) -> OnboardRecorder {
    OnboardRecorder::new(
        RecordSettings {
            dir: dir.to_path_buf(),
            ..RecordSettings::default()
        },
        KeySpace::new(RobotId::new("asha-1").unwrap()),
        crate::config::robot::DEFAULT_URDF.to_owned(),
        br#"{"server_version":"0.0.0"}"#.to_vec(),
    )
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("asha-onboard-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn names_get_mcap_appended_and_bad_names_are_refused_with_a_reason() {
    assert_eq!(file_name(Some("run-1"), 0).unwrap(), "run-1.mcap");
    assert_eq!(file_name(Some("run_1.mcap"), 0).unwrap(), "run_1.mcap");
    assert_eq!(
        file_name(None, 1_700_000_000_000_000_000).unwrap(),
        "session-1700000000.mcap"
    );
    for (name, reason) in [
        ("", "empty"),
        (".mcap", "empty"),
        ("../x", "separators"),
        ("a/b", "separators"),
        ("a\\b", "separators"),
        ("..", "`..`"),
        ("a..b", "`..`"),
        ("a b", "only letters"),
        ("x.txt", "only letters"),
    ] {
        let error = file_name(Some(name), 0).unwrap_err();
        assert!(
            matches!(&error, RecordingRefusal::BadName { .. })
                && error.to_string().contains(reason),
            "{name:?}: {error}"
        );
    }
    let long = "a".repeat(MAX_NAME_LEN + 1);
    assert!(
        file_name(Some(&long), 0)
            .unwrap_err()
            .to_string()
            .contains("at most")
    );
    assert!(file_name(Some(&"a".repeat(MAX_NAME_LEN)), 0).is_ok());
}

#[test]
fn a_recording_starts_refuses_a_second_start_stops_and_reads_back() {
    let dir = temp_dir("cycle");
    let recorder = recorder(&dir);
    recorder.offer("asha/asha-1/robot/status", b"{}"); // not recording: ignored
    assert_eq!(recorder.status().file, None);
    assert!(matches!(
        recorder.stop(),
        Err(RecordingRefusal::NotRecording)
    ));
    let file = recorder.start(Some("cycle")).unwrap();
    assert_eq!(file, "cycle.mcap");
    assert!(matches!(
        recorder.start(Some("other")),
        Err(RecordingRefusal::AlreadyRecording { ref file }) if file == "cycle.mcap"
    ));
    for seq in 0..50 {
        recorder.offer(
            "asha/asha-1/robot/unknown_stream",
            format!("{{\"n\":{seq}}}").as_bytes(),
        );
    }
    assert_eq!(recorder.status().file.as_deref(), Some("cycle.mcap"));
    assert_eq!(recorder.status().received, 50);
    assert_eq!(recorder.stop().unwrap(), "cycle.mcap");
    recorder.shutdown();
    let status = recorder.status();
    assert_eq!(
        (
            status.file,
            status.finished,
            status.received,
            status.dropped
        ),
        (None, 1, 50, 0)
    );
    let path = dir.join("cycle.mcap");
    let bytes = reader::read_file(&path).unwrap();
    let mut messages = 0;
    let scan = reader::scan(&path, &bytes, |_, _| messages += 1).unwrap();
    assert!(scan.complete);
    assert_eq!(messages, 50);
    assert_eq!(scan.metadata["asha"]["robot_id"], "asha-1");
    // Never overwritten.
    assert!(matches!(
        recorder.start(Some("cycle")),
        Err(RecordingRefusal::Failed { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}
