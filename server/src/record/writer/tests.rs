//! Tests of the writer: finished, flushed-but-killed and split files.

use std::collections::BTreeMap;

use super::super::classify::{ChannelSpec, Entry, SchemaSpec};
use super::super::reader::scan;
use super::*;

fn spec(topic: &str) -> ChannelSpec {
    ChannelSpec {
        topic: topic.to_owned(),
        message_encoding: "json".to_owned(),
        schema: Some(SchemaSpec {
            name: "asha.Test".to_owned(),
            encoding: "jsonschema".to_owned(),
            data: br#"{"type":"object"}"#.to_vec(),
        }),
        metadata: BTreeMap::new(),
    }
}

fn entry(channel: usize, i: u64) -> Entry {
    Entry {
        channel,
        sequence: i as u32,
        log_time_ns: 1_000_000_000 + i * 10_000_000,
        publish_time_ns: 999_000_000 + i * 10_000_000,
        data: format!(r#"{{"i":{i}}}"#).into_bytes(),
    }
}

fn metadata() -> BTreeMap<String, String> {
    BTreeMap::from([(
        "protocol_version".to_owned(),
        asha_protocol::VERSION.to_string(),
    )])
}

#[test]
fn a_finished_file_reads_back_complete() {
    let dir = tempdir();
    let path = dir.join("a.mcap");
    let mut files = RecordingFiles::create(&path, WriterOptions::default(), metadata()).unwrap();
    let (a, b) = (spec("robot/a"), spec("robot/b"));
    for i in 0..100 {
        files.write(&a, &entry(0, i)).unwrap();
        if i % 10 == 0 {
            files.write(&b, &entry(1, i)).unwrap();
        }
    }
    let reports = files.finish().unwrap();
    assert_eq!(reports.len(), 1);
    assert_eq!(reports[0].messages, 110);
    let bytes = std::fs::read(&path).unwrap();
    let mut counts = BTreeMap::new();
    let mut publish = Vec::new();
    let scan = scan(&path, &bytes, |scan, message| {
        *counts
            .entry(scan.channels[&message.channel].topic.clone())
            .or_insert(0) += 1;
        publish.push(message.publish_time_ns);
    })
    .unwrap();
    assert!(scan.complete);
    assert_eq!(scan.stopped, None);
    assert_eq!(counts["robot/a"], 100);
    assert_eq!(counts["robot/b"], 10);
    assert_eq!(publish[0], 999_000_000);
    assert_eq!(scan.metadata[METADATA_NAME]["split_index"], "0");
    let channel = scan.channels.values().next().unwrap();
    assert_eq!(channel.schema_name.as_deref(), Some("asha.Test"));
    assert!(mcap::Summary::read(&bytes).unwrap().is_some());
}

#[test]
fn a_flushed_but_unfinished_file_reads_up_to_the_flush() {
    let dir = tempdir();
    let path = dir.join("killed.mcap");
    let mut files = RecordingFiles::create(&path, WriterOptions::default(), metadata()).unwrap();
    let a = spec("robot/a");
    for i in 0..50 {
        files.write(&a, &entry(0, i)).unwrap();
    }
    files.flush().unwrap();
    for i in 50..60 {
        files.write(&a, &entry(0, i)).unwrap();
    }
    // What a `kill -9` leaves: the bytes the kernel has, no summary, an open chunk maybe.
    let bytes = std::fs::read(&path).unwrap();
    let mut n = 0;
    let scan = scan(&path, &bytes, |_, _| n += 1).unwrap();
    assert!(!scan.complete);
    assert_eq!(n, 50);
    std::mem::forget(files);
}

#[test]
fn splits_by_duration_into_numbered_files() {
    let dir = tempdir();
    let path = dir.join("run.mcap");
    let options = WriterOptions {
        split_duration_ns: Some(200_000_000),
        ..WriterOptions::default()
    };
    let mut files = RecordingFiles::create(&path, options, metadata()).unwrap();
    let a = spec("robot/a");
    for i in 0..100 {
        files.write(&a, &entry(0, i)).unwrap();
    }
    let reports = files.finish().unwrap();
    assert_eq!(reports.len(), 5, "{reports:?}");
    assert_eq!(reports[1].path, dir.join("run-001.mcap"));
    assert_eq!(reports.iter().map(|r| r.messages).sum::<u64>(), 100);
    for report in &reports {
        let bytes = std::fs::read(&report.path).unwrap();
        let scan = scan(&report.path, &bytes, |_, _| {}).unwrap();
        assert!(scan.complete);
        assert_eq!(
            scan.channels.len(),
            1,
            "every file has its own channel records"
        );
    }
}

#[test]
fn refuses_to_overwrite() {
    let dir = tempdir();
    let path = dir.join("x.mcap");
    std::fs::write(&path, b"keep").unwrap();
    let error = RecordingFiles::create(&path, WriterOptions::default(), metadata())
        .err()
        .unwrap();
    assert!(matches!(error, WriteError::Exists { .. }), "{error}");
    assert_eq!(std::fs::read(&path).unwrap(), b"keep");
}

#[test]
fn split_paths() {
    assert_eq!(
        split_path(Path::new("/d/run.mcap"), 0),
        Path::new("/d/run.mcap")
    );
    assert_eq!(
        split_path(Path::new("/d/run.mcap"), 12),
        Path::new("/d/run-012.mcap")
    );
}

pub(crate) fn tempdir() -> PathBuf {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!(
        "asha-record-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
