//! Tests of the live server's queue and channels.

use super::*;

#[test]
fn a_full_queue_drops_and_counts_new_samples() {
    let (sender, receiver) = std::sync::mpsc::sync_channel(2);
    let counters = Arc::new(Counters::default());
    let sink = LiveSink {
        sender,
        counters: counters.clone(),
    };
    for _ in 0..5 {
        sink.offer("asha/asha-1/robot/status", b"{}", 1);
    }
    assert_eq!(counters.received.load(Ordering::Relaxed), 5);
    assert_eq!(counters.dropped.load(Ordering::Relaxed), 3);
    assert_eq!(receiver.try_iter().count(), 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn samples_become_channels_of_the_recording() {
    let keys = KeySpace::new(asha_protocol::RobotId::new("asha-1").unwrap());
    let settings = FoxgloveSettings::new("127.0.0.1:0".parse().unwrap());
    let server = LiveServer::start(
        &settings,
        keys,
        Some(crate::config::robot::DEFAULT_URDF.to_owned()),
        "test",
    )
    .await
    .unwrap();
    assert_ne!(server.local_addr().port(), 0);
    let sink = server.sink().unwrap();
    sink.offer("asha/asha-1/robot/events", br#"{"not":"a header"}"#, 5);
    sink.offer("asha/other/robot/events", b"{}", 5);
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while (server.report().published < 1 || server.report().foreign_keys < 1)
        && std::time::Instant::now() < deadline
    {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let report = server.stop().await;
    assert_eq!(report.received, 2);
    assert_eq!(report.published, 1);
    assert_eq!(report.channels, 1);
    assert_eq!(report.foreign_keys, 1);
    assert_eq!(report.dropped, 0);
}
