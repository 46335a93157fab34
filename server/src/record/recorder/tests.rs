//! Tests of the recorder thread: offered samples end up in a finished file.

use std::collections::BTreeMap;

use asha_protocol::{KeySpace, RobotId};

use super::super::reader::scan;
use super::super::writer::tests::tempdir;
use super::*;

#[test]
fn offered_samples_are_written_and_the_file_is_finished_on_stop() {
    let path = tempdir().join("rec.mcap");
    let recorder = Recorder::start(
        &path,
        WriterOptions::default(),
        KeySpace::new(RobotId::new("r1").unwrap()),
        None,
        BTreeMap::from([("protocol_version".to_owned(), "1.1".to_owned())]),
    )
    .unwrap();
    // Readable from the first moment.
    let bytes = std::fs::read(&path).unwrap();
    assert!(scan(&path, &bytes, |_, _| {}).is_ok());
    let sink = recorder.sink().unwrap();
    for i in 0..200u64 {
        sink.offer("asha/r1/robot/events", br#"{"n":1}"#, 1_000 + i);
    }
    let report = recorder.stop();
    assert_eq!(report.error, None);
    assert_eq!(report.received, 200);
    assert_eq!(report.messages + report.dropped, 200);
    let bytes = std::fs::read(&path).unwrap();
    let mut n = 0;
    let scan = scan(&path, &bytes, |_, _| n += 1).unwrap();
    assert!(scan.complete);
    assert_eq!(n, report.messages);
    // A sink kept after the stop drops (and counts) instead of blocking.
    sink.offer("asha/r1/robot/events", b"{}", 0);
}
