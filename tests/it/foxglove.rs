//! The live Foxglove view end to end: the real `asha-server demo` on a free loopback port, the
//! real `asha-server foxglove` connected to it, and a WebSocket client speaking the Foxglove
//! protocol (the handshake, `advertise`, `subscribe`, binary message frames).

use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};

use asha_tests::{DEMO_ROBOT, Proc};
use futures_util::{SinkExt as _, StreamExt as _};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;

const WAIT: Duration = Duration::from_secs(30);

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap().port()
}

fn wait_listening(address: &str, process: &Proc) {
    let deadline = Instant::now() + WAIT;
    while std::net::TcpStream::connect(address).is_err() {
        assert!(
            Instant::now() < deadline,
            "nothing listens on {address}: {}",
            process.output()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// `asha-server foxglove` on a free port, once it serves.
fn start_foxglove(endpoint: &str) -> (Proc, String) {
    let listen = format!("127.0.0.1:{}", free_port());
    let server = Proc::spawn(
        "asha-server",
        &[
            "foxglove",
            "--connect",
            endpoint,
            "--robot",
            DEMO_ROBOT,
            "--listen",
            &listen,
            "--duration-s",
            "60",
        ],
    );
    wait_listening(&listen, &server);
    (server, listen)
}

/// One advertised channel.
#[derive(Debug, Clone)]
struct Advertised {
    id: u64,
    encoding: String,
    schema_name: String,
    schema_encoding: String,
}

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A Foxglove WebSocket client: the channels it saw advertised and what it received per topic.
struct FoxgloveClient {
    socket: Socket,
    channels: BTreeMap<String, Advertised>,
    /// Every channel id advertised per topic (a topic can have more than one channel, e.g. a
    /// raw one for samples that did not decode as its type): `subscribe` takes them all, as the
    /// Foxglove app shows them all.
    ids_by_topic: BTreeMap<String, Vec<u64>>,
    subscriptions: HashMap<u32, String>,
    /// Subscription id per subscribed channel id, to subscribe again.
    subscribed: HashMap<u64, u32>,
    /// Channels whose subscription the server refused as unknown, to be sent again.
    refused: Vec<u64>,
    /// Subscriptions sent again after such a refusal.
    resubscribed: usize,
    received: BTreeMap<String, Vec<Vec<u8>>>,
    next_subscription: u32,
}

impl FoxgloveClient {
    async fn connect(address: &str) -> FoxgloveClient {
        let mut request = format!("ws://{address}").into_client_request().unwrap();
        // Offer the original name and the Foxglove SDK's: the server picks the one it speaks.
        request.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            "foxglove.websocket.v1, foxglove.sdk.v1".parse().unwrap(),
        );
        let (socket, response) = tokio_tungstenite::connect_async(request).await.unwrap();
        let protocol = response
            .headers()
            .get("sec-websocket-protocol")
            .and_then(|value| value.to_str().ok())
            .unwrap_or_default()
            .to_owned();
        assert_eq!(protocol, "foxglove.sdk.v1");
        FoxgloveClient {
            socket,
            channels: BTreeMap::new(),
            ids_by_topic: BTreeMap::new(),
            subscriptions: HashMap::new(),
            subscribed: HashMap::new(),
            refused: Vec::new(),
            resubscribed: 0,
            received: BTreeMap::new(),
            next_subscription: 1,
        }
    }

    fn handle_text(&mut self, text: &str) {
        let value: serde_json::Value = serde_json::from_str(text).unwrap();
        match value["op"].as_str() {
            Some("advertise") => {
                for channel in value["channels"].as_array().cloned().unwrap_or_default() {
                    let text = |key: &str| channel[key].as_str().unwrap_or_default().to_owned();
                    self.ids_by_topic
                        .entry(text("topic"))
                        .or_default()
                        .push(channel["id"].as_u64().unwrap());
                    self.channels.insert(
                        text("topic"),
                        Advertised {
                            id: channel["id"].as_u64().unwrap(),
                            encoding: text("encoding"),
                            schema_name: text("schemaName"),
                            schema_encoding: text("schemaEncoding"),
                        },
                    );
                }
            }
            Some("unadvertise") => {
                let ids: Vec<u64> = value["channelIds"]
                    .as_array()
                    .cloned()
                    .unwrap_or_default()
                    .iter()
                    .filter_map(serde_json::Value::as_u64)
                    .collect();
                self.channels
                    .retain(|_, channel| !ids.contains(&channel.id));
                for topic_ids in self.ids_by_topic.values_mut() {
                    topic_ids.retain(|id| !ids.contains(id));
                }
            }
            // The foxglove crate (0.30) sends an advertisement before it records the channel
            // as advertised to this client, so a subscription sent at once can be refused as
            // unknown; a client then subscribes again (docs/recording.md "Live in Foxglove").
            Some("status") => {
                let message = value["message"].as_str().unwrap_or_default();
                if let Some(id) = message
                    .strip_prefix("Unknown channel ID: ")
                    .and_then(|id| id.trim().parse::<u64>().ok())
                    .filter(|id| self.subscribed.contains_key(id))
                {
                    self.refused.push(id);
                }
            }
            _ => {}
        }
    }

    /// Sends `subscriptions` (subscription id, channel id) in one `subscribe`.
    async fn send_subscribe(&mut self, subscriptions: &[(u32, u64)]) {
        let subscriptions: Vec<_> = subscriptions
            .iter()
            .map(|(id, channel)| serde_json::json!({ "id": id, "channelId": channel }))
            .collect();
        let message = serde_json::json!({ "op": "subscribe", "subscriptions": subscriptions });
        self.socket
            .send(Message::Text(message.to_string().into()))
            .await
            .unwrap();
    }

    fn handle_binary(&mut self, bytes: &[u8]) {
        // opcode 1: u32 LE subscription id, u64 LE log time, payload.
        if bytes.len() < 13 || bytes[0] != 0x01 {
            return;
        }
        let id = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
        if let Some(topic) = self.subscriptions.get(&id) {
            self.received
                .entry(topic.clone())
                .or_default()
                .push(bytes[13..].to_vec());
        }
    }

    /// Reads until `done` holds or `timeout` passes; returns whether it held.
    async fn read_until(&mut self, timeout: Duration, done: impl Fn(&Self) -> bool) -> bool {
        let deadline = tokio::time::Instant::now() + timeout;
        while !done(self) {
            let next = tokio::time::timeout_at(deadline, self.socket.next()).await;
            match next {
                Ok(Some(Ok(Message::Text(text)))) => {
                    self.handle_text(&text);
                    if !self.refused.is_empty() {
                        let again: Vec<_> = std::mem::take(&mut self.refused)
                            .into_iter()
                            .map(|channel| (self.subscribed[&channel], channel))
                            .collect();
                        self.resubscribed += again.len();
                        self.send_subscribe(&again).await;
                    }
                }
                Ok(Some(Ok(Message::Binary(bytes)))) => self.handle_binary(&bytes),
                Ok(Some(Ok(_))) => {}
                Ok(Some(Err(error))) => panic!("websocket error: {error}"),
                Ok(None) => panic!("the server closed the connection"),
                Err(_) => return false,
            }
        }
        true
    }

    async fn subscribe(&mut self, topics: &[&str]) {
        let mut subscriptions = Vec::new();
        for topic in topics {
            for channel in self.ids_by_topic[*topic].clone() {
                let id = self.next_subscription;
                self.next_subscription += 1;
                self.subscriptions.insert(id, (*topic).to_owned());
                self.subscribed.insert(channel, id);
                subscriptions.push((id, channel));
            }
        }
        self.send_subscribe(&subscriptions).await;
    }

    fn count(&self, topic: &str) -> usize {
        self.received.get(topic).map_or(0, Vec::len)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn foxglove_serves_the_recording_channels_live() {
    let _serial = asha_tests::serial().await;
    // The demo with its camera and its scripted station.
    let endpoint = asha_tests::free_endpoint();
    let demo = Proc::spawn(
        "asha-server",
        &["demo", "--listen", &endpoint, "--duration-s", "60"],
    );
    wait_listening(endpoint.trim_start_matches("tcp/"), &demo);
    let (server, listen) = start_foxglove(&endpoint);
    let mut client = FoxgloveClient::connect(&listen).await;
    let wanted = [
        "robot/joint_state",
        "robot/status",
        "robot/pressure",
        "robot/video/head_stereo",
        "derived/tf",
        "operator/trackers",
    ];
    let advertised = client
        .read_until(WAIT, |client| {
            wanted
                .iter()
                .all(|topic| client.channels.contains_key(*topic))
        })
        .await;
    assert!(
        advertised,
        "advertised {:?}; server: {}",
        client.channels.keys().collect::<Vec<_>>(),
        server.output()
    );
    let expect = |topic: &str, encoding: &str, schema: &str, schema_encoding: &str| {
        let channel = &client.channels[topic];
        assert_eq!(
            (
                channel.encoding.as_str(),
                channel.schema_name.as_str(),
                channel.schema_encoding.as_str()
            ),
            (encoding, schema, schema_encoding),
            "{topic}"
        );
    };
    expect("robot/joint_state", "json", "asha.JointState", "jsonschema");
    expect("robot/status", "json", "asha.Status", "jsonschema");
    expect(
        "robot/pressure",
        "json",
        "asha.FingertipPressure",
        "jsonschema",
    );
    expect(
        "robot/video/head_stereo",
        "protobuf",
        "foxglove.CompressedVideo",
        "protobuf",
    );
    expect(
        "derived/tf",
        "protobuf",
        "foxglove.FrameTransforms",
        "protobuf",
    );

    client
        .subscribe(&["robot/joint_state", "robot/video/head_stereo", "derived/tf"])
        .await;
    let received = client
        .read_until(WAIT, |client| {
            client.count("robot/joint_state") >= 20
                && client.count("robot/video/head_stereo") >= 5
                && client.count("derived/tf") >= 5
        })
        .await;
    assert!(
        received,
        "received {:?}",
        client
            .received
            .iter()
            .map(|(topic, messages)| (topic, messages.len()))
            .collect::<Vec<_>>()
    );
    // Joint states are the robot's JSON, as recorded.
    let state: serde_json::Value =
        serde_json::from_slice(client.received["robot/joint_state"].last().unwrap()).unwrap();
    assert!(state["header"]["stamp_us"].as_u64().unwrap() > 0, "{state}");
    let joints = state["joints"].as_array().unwrap();
    assert!(joints.len() > 10, "{state}");
    for field in ["name", "position", "velocity", "effort", "commanded"] {
        assert!(joints[0].get(field).is_some(), "{field} in {}", joints[0]);
    }
    assert!(
        client.received["robot/video/head_stereo"]
            .iter()
            .all(|frame| frame.len() > 100),
        "video messages carry access units"
    );
    // Nothing was dropped between Zenoh and the WebSocket server.
    drop(client);
    let mut server = server;
    let status = server.terminate(Duration::from_secs(10));
    assert!(
        status.is_some_and(|status| status.success()),
        "{}",
        server.output()
    );
    let report = server.output();
    // The JSON report is the last thing printed, from its own `{` line on.
    let start = report.rfind("\n{").map_or(0, |at| at + 1);
    let report: serde_json::Value = serde_json::from_str(report[start..].trim()).unwrap();
    assert!(report["published"].as_u64().unwrap() > 100, "{report}");
    assert_eq!(report["dropped"].as_u64(), Some(0), "{report}");
}

/// The order that once lost operator streams at a remote recorder: the watcher (here the live
/// server, a Zenoh client of the robot) subscribes first, and the station (a Zenoh *peer* of the
/// robot, the default of config/operator.toml) connects afterwards.
///
/// It failed now and then, one of the three streams never arriving (session 7: twice in
/// clean-clone CI; session 10: 2 of 40 runs, on a loaded machine or the first run of fresh
/// binaries).
/// Session 10's failures showed the cause: the foxglove server had refused the subscription of
/// the channel advertised last as `Unknown channel ID`, because the foxglove crate (0.30.3) sends
/// an advertisement before it records the channel for that client. The client now subscribes
/// again on that error, as a client must (session 10: 40 of 40 passed, 3 of them after a retry).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_started_before_the_station_gets_the_stations_streams() {
    let _serial = asha_tests::serial().await;
    let (robot, endpoint) = asha_tests::start_demo_robot(60);
    wait_listening(endpoint.trim_start_matches("tcp/"), &robot);
    let (_server, listen) = start_foxglove(&endpoint);
    let mut client = FoxgloveClient::connect(&listen).await;
    assert!(
        client
            .read_until(WAIT, |client| client.channels.contains_key("robot/status"))
            .await
    );
    let config = format!("{}/../config/operator.toml", env!("CARGO_MANIFEST_DIR"));
    let station = Proc::spawn(
        "asha-operator",
        &[
            "run",
            "--config",
            &config,
            "--connect",
            &endpoint,
            "--robot",
            DEMO_ROBOT,
            "--client-id",
            "fox-station",
            "--no-tui",
            "--source-all",
            "scripted",
            "--duration-s",
            "20",
        ],
    );
    let operator = ["operator/trackers", "operator/gloves", "operator/heartbeat"];
    let advertised = client
        .read_until(WAIT, |client| {
            operator
                .iter()
                .all(|topic| client.channels.contains_key(*topic))
        })
        .await;
    assert!(
        advertised,
        "advertised {:?}; station: {}",
        client.channels.keys().collect::<Vec<_>>(),
        station.output()
    );
    client.subscribe(&operator).await;
    let received = client
        .read_until(WAIT, |client| {
            operator.iter().all(|topic| client.count(topic) >= 10)
        })
        .await;
    if !received {
        // What each side saw, for the cause of the whole-suite failure (#15).
        let counts: Vec<_> = operator
            .iter()
            .map(|topic| (*topic, client.count(topic), client.ids_by_topic.get(*topic)))
            .collect();
        let mut server = _server;
        server.terminate(Duration::from_secs(10));
        panic!(
            "received (topic, messages, channel ids) {counts:?}; subscriptions {:?}, {} sent \
             again\nfoxglove server: {}\nstation: {}\nrobot: {}",
            client.subscriptions,
            client.resubscribed,
            server.output(),
            station.output(),
            robot.output()
        );
    }
    if client.resubscribed > 0 {
        eprintln!(
            "{} subscriptions refused as unknown and sent again",
            client.resubscribed
        );
    }
    let trackers: serde_json::Value =
        serde_json::from_slice(client.received["operator/trackers"].last().unwrap()).unwrap();
    assert!(trackers["header"]["seq"].as_u64().is_some(), "{trackers}");
}
