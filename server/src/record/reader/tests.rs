//! Tests of the reader: bad files, truncation and corruption never panic.

use std::collections::BTreeMap;

use super::super::classify::{ChannelSpec, Entry};
use super::super::writer::tests::tempdir;
use super::super::writer::{RecordingFiles, WriterOptions};
use super::*;

fn recording(version: &str, messages: u64) -> (PathBuf, Vec<u8>) {
    let path = tempdir().join("r.mcap");
    let metadata = BTreeMap::from([("protocol_version".to_owned(), version.to_owned())]);
    let mut files = RecordingFiles::create(&path, WriterOptions::default(), metadata).unwrap();
    let spec = ChannelSpec {
        topic: "robot/status".to_owned(),
        message_encoding: "json".to_owned(),
        schema: None,
        metadata: BTreeMap::new(),
    };
    for i in 0..messages {
        let entry = Entry {
            channel: 0,
            sequence: i as u32,
            log_time_ns: i,
            publish_time_ns: i,
            data: vec![b'{', b'}'],
        };
        files.write(&spec, &entry).unwrap();
    }
    files.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes)
}

fn error(path: &Path, bytes: &[u8]) -> String {
    let error = scan(path, bytes, |_, _| {}).unwrap_err();
    let text = error.to_string();
    assert!(text.contains(&path.display().to_string()), "{text}");
    assert!(!text.contains('\n'), "{text}");
    text
}

#[test]
fn bad_files_are_refused_with_one_line_naming_them() {
    let path = Path::new("/tmp/bad.mcap");
    assert!(error(path, b"").contains("empty"));
    assert!(error(path, b"hello, not a recording").contains("not an MCAP file"));
    // The magic, then garbage.
    let mut garbage = MAGIC.to_vec();
    garbage.extend_from_slice(&[0xff; 64]);
    assert!(error(path, &garbage).contains("corrupt"));
    let (path, bytes) = recording("2.0", 3);
    assert!(error(&path, &bytes).contains("protocol version 2.0"));
}

#[test]
fn a_truncated_file_reads_its_prefix_and_says_where_it_stopped() {
    let (path, bytes) = recording(&asha_protocol::VERSION.to_string(), 5000);
    for cut in [bytes.len() / 2, 30] {
        let result = scan(&path, &bytes[..cut], |_, _| {});
        match result {
            Ok(scan) => {
                assert!(!scan.complete, "cut at {cut}");
                assert!(scan.stopped.is_some(), "cut at {cut}");
            }
            Err(error) => assert!(matches!(error, ReadError::Corrupt { .. }), "{error}"),
        }
    }
}

#[test]
fn any_cut_never_panics() {
    let (path, bytes) = recording(&asha_protocol::VERSION.to_string(), 300);
    for cut in 0..bytes.len() {
        let _ = scan(&path, &bytes[..cut], |_, _| {});
    }
}

#[test]
fn corrupt_bytes_in_the_middle_never_panic() {
    let (path, mut bytes) = recording(&asha_protocol::VERSION.to_string(), 2000);
    let middle = bytes.len() / 2;
    for offset in (8..bytes.len() - 8).step_by(97) {
        let mut broken = bytes.clone();
        for byte in &mut broken[offset..offset + 8] {
            *byte ^= 0xff;
        }
        let _ = scan(&path, &broken, |_, _| {});
    }
    for byte in &mut bytes[middle..middle + 40] {
        *byte ^= 0x5a;
    }
    let _ = scan(&path, &bytes, |_, _| {});
}
