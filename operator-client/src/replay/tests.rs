//! Tests of replay file parsing.

use super::*;

const PEDALS: &str =
    r#"{"type":"pedals","stamp_us":1700000000000000,"axes":[0,0,0.5],"deadman":true}"#;

fn line(rx_us: u64, datagram: &str) -> String {
    format!(r#"{{"rx_us":{rx_us},"datagram":{datagram}}}"#)
}

#[test]
fn entries_keep_their_spacing_and_lose_their_stamp() {
    let text = [
        line(1_700_000_000_000_000, PEDALS),
        line(1_700_000_000_010_000, PEDALS),
    ]
    .join("\n");
    let replay = Replay::parse(&text, BridgeFrame::Rep103).unwrap();
    assert_eq!(replay.entries().len(), 2);
    assert_eq!(replay.duration(), Duration::from_millis(10));
    let ReplayPayload::Datagram(datagram) = &replay.entries()[0].payload else {
        panic!("not a datagram")
    };
    assert!(datagram.get("stamp_us").is_none());
    let Some(OperatorSample::Pedals(frame)) = replay.sample(1, 1_800_000_000_000_000) else {
        panic!("not pedals")
    };
    assert_eq!(frame.header.stamp_us, 1_800_000_000_000_000);
    assert_eq!(frame.axes, [0.0, 0.0, 0.5]);
}

#[test]
fn bad_datagram_names_its_line() {
    let text = [
        line(1_700_000_000_000_000, PEDALS),
        line(
            1_700_000_000_000_001,
            r#"{"type":"pedals","axes":[0,0,7],"deadman":true}"#,
        ),
    ]
    .join("\n");
    let error = Replay::parse(&text, BridgeFrame::Rep103).unwrap_err();
    expect_test::expect!["replay line 2: invalid pedals message: field axes = 7 is outside [0, 1]"]
        .assert_eq(&error.to_string());
}

#[test]
fn malformed_lines_and_backwards_time_are_refused() {
    assert!(matches!(
        Replay::parse("{", BridgeFrame::Rep103),
        Err(ReplayError::BadLine { line: 1, .. })
    ));
    assert!(matches!(
        Replay::parse(r#"{"datagram":{}}"#, BridgeFrame::Rep103),
        Err(ReplayError::BadLine { line: 1, .. })
    ));
    let text = [
        line(1_700_000_000_000_010, PEDALS),
        line(1_700_000_000_000_000, PEDALS),
    ]
    .join("\n");
    assert!(matches!(
        Replay::parse(&text, BridgeFrame::Rep103),
        Err(ReplayError::Backwards { line: 2 })
    ));
    assert!(matches!(
        Replay::parse("\n\n", BridgeFrame::Rep103),
        Err(ReplayError::Empty)
    ));
}
