//! Which samples of a peer station reach a client that watches the robot (the recorder, the live
//! Foxglove view), by start order: three Zenoh sessions in this process on loopback, configured
//! as the robot, the station and the watcher are (docs/recording.md "Which samples reach a remote
//! recorder").

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

fn config(mode: &str, listen: &[String], connect: &[String]) -> zenoh::Config {
    let mut config = zenoh::Config::default();
    let json = |value: &[String]| serde_json::to_string(value).unwrap();
    config.insert_json5("mode", &format!("\"{mode}\"")).unwrap();
    config
        .insert_json5("listen/endpoints", &json(listen))
        .unwrap();
    config
        .insert_json5("connect/endpoints", &json(connect))
        .unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    config
        .insert_json5("scouting/gossip/enabled", "false")
        .unwrap();
    config
}

struct Robot {
    _session: zenoh::Session,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    received: Arc<AtomicU64>,
}

async fn robot(endpoint: &str) -> Robot {
    let session = zenoh::open(config("peer", &[endpoint.to_owned()], &[]))
        .await
        .unwrap();
    let received = Arc::new(AtomicU64::new(0));
    let count = received.clone();
    let subscriber = session
        .declare_subscriber("r/operator/**")
        .callback(move |_| {
            count.fetch_add(1, Ordering::Relaxed);
        })
        .await
        .unwrap();
    Robot {
        _session: session,
        _subscriber: subscriber,
        received,
    }
}

struct Watcher {
    _session: zenoh::Session,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    received: Arc<AtomicU64>,
}

async fn watcher(endpoint: &str) -> Watcher {
    let session = zenoh::open(config("client", &[], &[endpoint.to_owned()]))
        .await
        .unwrap();
    let received = Arc::new(AtomicU64::new(0));
    let count = received.clone();
    let subscriber = session
        .declare_subscriber("r/**")
        .callback(move |sample| {
            if sample.key_expr().as_str().starts_with("r/operator/") {
                count.fetch_add(1, Ordering::Relaxed);
            }
        })
        .await
        .unwrap();
    Watcher {
        _session: session,
        _subscriber: subscriber,
        received,
    }
}

async fn station(mode: &str, endpoint: &str) -> zenoh::Session {
    zenoh::open(config(mode, &[], &[endpoint.to_owned()]))
        .await
        .unwrap()
}

async fn publish(station: &zenoh::Session, count: u64) {
    let publisher = station
        .declare_publisher("r/operator/trackers")
        .await
        .unwrap();
    // Declarations settle first.
    tokio::time::sleep(Duration::from_millis(500)).await;
    for _ in 0..count {
        publisher.put("x").await.unwrap();
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
}

/// (robot received, watcher received) of 100 station samples; `watcher_first: None` opens the
/// watcher and the station at the same time.
async fn run(mode: &str, watcher_first: Option<bool>) -> (u64, u64) {
    let endpoint = asha_tests::free_endpoint();
    let robot = robot(&endpoint).await;
    let (watcher, station) = if watcher_first.is_none() {
        tokio::join!(watcher(&endpoint), station(mode, &endpoint))
    } else if watcher_first == Some(true) {
        let watcher = watcher(&endpoint).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        (watcher, station(mode, &endpoint).await)
    } else {
        let station = station(mode, &endpoint).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        (watcher(&endpoint).await, station)
    };
    publish(&station, 100).await;
    (
        robot.received.load(Ordering::Relaxed),
        watcher.received.load(Ordering::Relaxed),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_watcher_gets_a_peer_stations_samples_in_either_start_order() {
    let mut results = Vec::new();
    for (mode, watcher_first) in [
        ("peer", Some(true)),
        ("peer", Some(false)),
        ("peer", None),
        ("peer", None),
        ("peer", None),
        ("peer", None),
        ("peer", None),
        ("client", Some(true)),
        ("client", Some(false)),
        ("client", None),
        ("client", None),
        ("client", None),
    ] {
        results.push((mode, watcher_first, run(mode, watcher_first).await));
    }
    eprintln!("(station mode, watcher first, (robot, watcher)): {results:?}");
    for (mode, watcher_first, (robot, watcher)) in results {
        assert_eq!(
            robot, 100,
            "{mode} station, watcher first: {watcher_first:?}"
        );
        assert_eq!(
            watcher, 100,
            "{mode} station, watcher first: {watcher_first:?}"
        );
    }
}
