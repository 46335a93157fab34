//! Router tests (tower `oneshot`): every endpoint, role and error; the live stream over channels.

use std::sync::Arc;

use asha_protocol::Header;
use asha_protocol::media::{StereoLayout, VideoCodec, VideoFrame};
use asha_protocol::robot_to_operator::{CommandOutcome, CommandReply, RobotMode, Status};
use axum::body::Body;
use axum::extract::ws::Message;
use axum::http::{Request, StatusCode, header};
use tokio_util::sync::CancellationToken;
use tower::ServiceExt as _;

use super::settings::{DashboardSettings, Role, TokenHash};
use super::{AppState, DashboardParts, live, router};
use crate::clock::SystemClock;
use crate::telemetry::{EventSender, ExternalEvent, Latest};
use crate::transport::inputs::InputHub;

const VIEWER: &str = "viewer-token-1";
const SUPERVISOR: &str = "supervisor-token-1";
const STAMP_US: u64 = 1_700_000_000_000_000;

struct Fixture {
    state: Arc<AppState>,
    latest: tokio::sync::watch::Sender<Latest>,
    events: std::sync::mpsc::Receiver<ExternalEvent>,
}

fn status() -> Status {
    Status {
        header: Header::new(1, STAMP_US),
        robot_id: "asha-1".to_owned(),
        mode: RobotMode::Teleop,
        pilot: None,
        watchdogs: Vec::new(),
        faults: Vec::new(),
        buses: Vec::new(),
        latency: Vec::new(),
        echoes: Vec::new(),
        recording: false,
        cameras: Vec::new(),
        recorder: None,
        security: Default::default(),
        control: None,
        audio: None,
    }
}

fn fixture_with(settings: impl FnOnce(&mut DashboardSettings)) -> Fixture {
    let mut dashboard = DashboardSettings::new("127.0.0.1:0".parse().unwrap());
    dashboard.max_body_bytes = 1024;
    dashboard
        .tokens
        .push((Role::Viewer, TokenHash::new(VIEWER).unwrap()));
    dashboard
        .tokens
        .push((Role::Supervisor, TokenHash::new(SUPERVISOR).unwrap()));
    settings(&mut dashboard);
    let (latest, latest_rx) = tokio::sync::watch::channel(Latest::default());
    let (sender, events) = EventSender::channel();
    let parts = DashboardParts {
        settings: dashboard,
        hub: Arc::new(InputHub::new()),
        clock: Arc::new(SystemClock::new()),
        latest: latest_rx,
        events: sender,
        config: serde_json::json!({ "robot_id": "asha-1", "zenoh": { "credentials": "<redacted>" } }),
        urdf: Arc::from("<robot name=\"test\"/>"),
    };
    Fixture {
        state: AppState::new(parts, CancellationToken::new()),
        latest,
        events,
    }
}

fn fixture() -> Fixture {
    fixture_with(|_| {})
}

fn get(path: &str, token: Option<&str>) -> Request<Body> {
    let mut request = Request::get(path);
    if let Some(token) = token {
        request = request.header(header::AUTHORIZATION, format!("Bearer {token}"));
    }
    request.body(Body::empty()).unwrap()
}

fn post_json(path: &str, token: Option<&str>, body: impl Into<Body>) -> Request<Body> {
    let mut request = Request::post(path).header(header::CONTENT_TYPE, "application/json");
    if let Some(token) = token {
        request = request.header(header::AUTHORIZATION, format!("Bearer {token}"));
    }
    request.body(body.into()).unwrap()
}

async fn send(
    fixture: &Fixture,
    request: Request<Body>,
) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let response = router(fixture.state.clone())
        .oneshot(request)
        .await
        .unwrap();
    let status = response.status();
    let headers = response.headers().clone();
    let body = axum::body::to_bytes(response.into_body(), 1 << 24)
        .await
        .unwrap()
        .to_vec();
    (status, headers, body)
}

async fn check(fixture: &Fixture, request: Request<Body>, expected: StatusCode) -> Vec<u8> {
    let (status, _, body) = send(fixture, request).await;
    assert_eq!(status, expected, "{}", String::from_utf8_lossy(&body));
    body
}

fn command_body(command: &str) -> String {
    format!(
        r#"{{"header":{{"seq":1,"stamp_us":{STAMP_US},"version":{{"major":1,"minor":1}}}},"client_id":"dashboard-test","request_id":7,"command":{command}}}"#
    )
}

/// Answers every queued command as the control thread would (accepted).
fn answer_commands(hub: &InputHub) {
    let receiver = hub.take_command_receiver().expect("command receiver");
    std::thread::spawn(move || {
        while let Ok(queued) = receiver.recv() {
            queued.answer(CommandOutcome::Accepted);
        }
    });
}

#[tokio::test]
async fn every_route_but_the_login_page_is_401_without_a_token() {
    let fixture = fixture();
    for path in [
        "/",
        "/ws",
        "/api/status",
        "/api/config",
        "/api/urdf",
        "/api/recordings",
        "/api/recordings/a.mcap",
        "/api/preview/head_stereo",
        "/assets/app.js",
        "/no/such/route",
    ] {
        check(&fixture, get(path, None), StatusCode::UNAUTHORIZED).await;
    }
    check(
        &fixture,
        post_json("/api/command", None, command_body(r#"{"type":"e_stop"}"#)),
        StatusCode::UNAUTHORIZED,
    )
    .await;
    check(&fixture, get("/login", None), StatusCode::OK).await;
}

#[tokio::test]
async fn a_wrong_token_is_401_and_a_browser_gets_the_login_form() {
    let fixture = fixture();
    check(
        &fixture,
        get("/api/status", Some("nope")),
        StatusCode::UNAUTHORIZED,
    )
    .await;
    let request = Request::get("/")
        .header(header::ACCEPT, "text/html")
        .body(Body::empty())
        .unwrap();
    let body = check(&fixture, request, StatusCode::UNAUTHORIZED).await;
    assert!(String::from_utf8_lossy(&body).contains("<form method=\"post\" action=\"/login\">"));
}

#[tokio::test]
async fn repeated_wrong_tokens_are_rate_limited_even_with_the_right_one_after() {
    let fixture = fixture_with(|settings| settings.max_failed_logins = 3);
    for _ in 0..3 {
        check(
            &fixture,
            get("/api/config", Some("guess")),
            StatusCode::UNAUTHORIZED,
        )
        .await;
    }
    let (status, headers, _) = send(&fixture, get("/api/config", Some(VIEWER))).await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS);
    assert!(headers.contains_key(header::RETRY_AFTER));
    let login = Request::post("/login")
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from(format!("token={VIEWER}")))
        .unwrap();
    check(&fixture, login, StatusCode::TOO_MANY_REQUESTS).await;
}

#[tokio::test]
async fn login_sets_an_http_only_same_site_cookie_that_authenticates() {
    let fixture = fixture();
    let login = Request::post("/login")
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from(format!("token={SUPERVISOR}")))
        .unwrap();
    let (status, headers, _) = send(&fixture, login).await;
    assert_eq!(status, StatusCode::SEE_OTHER);
    let cookie = headers[header::SET_COOKIE].to_str().unwrap().to_owned();
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );
    let pair = cookie.split(';').next().unwrap().to_owned();
    let request = Request::get("/api/config")
        .header(header::COOKIE, pair)
        .body(Body::empty())
        .unwrap();
    check(&fixture, request, StatusCode::OK).await;

    let wrong = Request::post("/login")
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from("token=wrong"))
        .unwrap();
    check(&fixture, wrong, StatusCode::UNAUTHORIZED).await;
    let malformed = Request::post("/login")
        .header(header::CONTENT_TYPE, "application/x-www-form-urlencoded")
        .body(Body::from("tok%%en"))
        .unwrap();
    let (status, _, _) = send(&fixture, malformed).await;
    assert!(status.is_client_error(), "{status}");
}

#[tokio::test]
async fn status_is_503_until_telemetry_then_the_protocol_status_json() {
    let fixture = fixture();
    check(
        &fixture,
        get("/api/status", Some(VIEWER)),
        StatusCode::SERVICE_UNAVAILABLE,
    )
    .await;
    fixture
        .latest
        .send_modify(|latest| latest.status = Some(status()));
    let body = check(&fixture, get("/api/status", Some(VIEWER)), StatusCode::OK).await;
    let decoded: Status = asha_protocol::decode(&body).unwrap();
    assert_eq!(decoded.robot_id, "asha-1");
    assert_eq!(decoded.mode, RobotMode::Teleop);
}

#[tokio::test]
async fn config_urdf_page_and_assets_are_served_to_a_viewer() {
    let fixture = fixture();
    let body = check(&fixture, get("/api/config", Some(VIEWER)), StatusCode::OK).await;
    assert!(String::from_utf8_lossy(&body).contains("<redacted>"));
    let body = check(&fixture, get("/api/urdf", Some(VIEWER)), StatusCode::OK).await;
    assert!(String::from_utf8_lossy(&body).contains("<robot"));
    check(&fixture, get("/", Some(VIEWER)), StatusCode::OK).await;
    let (status, headers, _) =
        send(&fixture, get("/assets/vendor/three.min.js", Some(VIEWER))).await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        headers[header::CONTENT_TYPE]
            .to_str()
            .unwrap()
            .starts_with("text/javascript")
    );
    check(
        &fixture,
        get("/assets/nope.js", Some(VIEWER)),
        StatusCode::NOT_FOUND,
    )
    .await;
    check(
        &fixture,
        get("/no/such/route", Some(VIEWER)),
        StatusCode::NOT_FOUND,
    )
    .await;
}

#[tokio::test]
async fn path_traversal_in_assets_and_downloads_is_400() {
    let fixture = fixture();
    for path in [
        "/assets/%2e%2e/%2e%2e/etc/passwd",
        "/assets/vendor/%2e%2e/app.js",
        "/assets/..%5capp.js",
        "/api/recordings/%2e%2e%2fconfig.toml",
        "/api/recordings/../../etc/passwd",
        "/api/preview/..%2fx",
    ] {
        let (status, _, _) = send(&fixture, get(path, Some(VIEWER))).await;
        assert!(
            status == StatusCode::BAD_REQUEST || status == StatusCode::NOT_FOUND,
            "{path}: {status}"
        );
        assert_ne!(status, StatusCode::OK, "{path}");
    }
    check(
        &fixture,
        get("/assets/%2e%2e/app.js", Some(VIEWER)),
        StatusCode::BAD_REQUEST,
    )
    .await;
    check(
        &fixture,
        get("/api/recordings/%2e%2e%2fx", Some(VIEWER)),
        StatusCode::BAD_REQUEST,
    )
    .await;
}

#[tokio::test]
async fn recordings_are_an_empty_list_and_downloads_404_without_a_recorder() {
    let fixture = fixture();
    let body = check(
        &fixture,
        get("/api/recordings", Some(VIEWER)),
        StatusCode::OK,
    )
    .await;
    let value: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(value["recorder"], false);
    assert_eq!(value["recordings"], serde_json::json!([]));
    check(
        &fixture,
        get("/api/recordings/session-1.mcap", Some(VIEWER)),
        StatusCode::NOT_FOUND,
    )
    .await;
}

/// A session recorder over a folder, with a fixed set of unfinished files.
#[derive(Debug)]
struct FolderRecorder {
    dir: std::path::PathBuf,
    unfinished: Vec<String>,
}

impl crate::transport::inputs::SessionRecorder for FolderRecorder {
    fn start(&self, _: Option<&str>) -> Result<String, crate::transport::inputs::RecordingRefusal> {
        Err(crate::transport::inputs::RecordingRefusal::NoRecorder)
    }
    fn stop(&self) -> Result<String, crate::transport::inputs::RecordingRefusal> {
        Err(crate::transport::inputs::RecordingRefusal::NotRecording)
    }
    fn status(&self) -> asha_protocol::robot_to_operator::RecorderStatus {
        asha_protocol::robot_to_operator::RecorderStatus {
            file: self.unfinished.first().cloned(),
            received: 0,
            dropped: 0,
            refused: 0,
            finished: 1,
        }
    }
    fn folder(&self) -> &std::path::Path {
        &self.dir
    }
    fn unfinished(&self) -> Vec<String> {
        self.unfinished.clone()
    }
}

/// The fixture with a [`FolderRecorder`] over `dir` registered.
fn fixture_with_recorder(dir: &std::path::Path, unfinished: &[&str]) -> Fixture {
    let fixture = fixture();
    fixture
        .state
        .parts
        .hub
        .recording
        .register(Arc::new(FolderRecorder {
            dir: dir.to_owned(),
            unfinished: unfinished.iter().map(|file| (*file).to_owned()).collect(),
        }));
    fixture
}

#[tokio::test]
async fn recordings_are_listed_and_finished_ones_download_with_ranges() {
    let dir = tempfile::tempdir().unwrap();
    let bytes: Vec<u8> = (0..=255u8).cycle().take(10_000).collect();
    std::fs::write(dir.path().join("done.mcap"), &bytes).unwrap();
    std::fs::write(dir.path().join("live.mcap"), b"partial").unwrap();
    std::fs::write(dir.path().join("live-001.mcap"), b"partial").unwrap();
    std::fs::write(dir.path().join("readme.txt"), b"x").unwrap();
    std::os::unix::fs::symlink(dir.path().join("done.mcap"), dir.path().join("alias.mcap"))
        .unwrap();
    let fixture = fixture_with_recorder(dir.path(), &["live.mcap"]);
    let body = check(
        &fixture,
        get("/api/recordings", Some(VIEWER)),
        StatusCode::OK,
    )
    .await;
    let value: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(value["recorder"], true);
    assert_eq!(value["recording"], "live.mcap");
    assert_eq!(value["skipped"], 2, "{value}");
    let files = value["recordings"].as_array().unwrap();
    let entry = |name: &str| {
        files
            .iter()
            .find(|file| file["name"] == name)
            .unwrap_or_else(|| panic!("{name} not in {value}"))
    };
    assert_eq!(files.len(), 3, "{value}");
    assert_eq!(entry("done.mcap")["size_bytes"], 10_000);
    assert_eq!(entry("done.mcap")["active"], false);
    assert_eq!(entry("live.mcap")["active"], true);
    assert_eq!(entry("live-001.mcap")["active"], true);
    assert!(entry("done.mcap")["modified_unix_ms"].as_u64().unwrap() > 1_700_000_000_000);

    // A viewer downloads a finished file, whole or by range; the name may omit `.mcap`.
    let (status, headers, body) =
        send(&fixture, get("/api/recordings/done.mcap", Some(VIEWER))).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(body, bytes);
    assert_eq!(headers[header::CONTENT_TYPE], "application/octet-stream");
    assert_eq!(
        headers[header::CONTENT_DISPOSITION],
        "attachment; filename=\"done.mcap\""
    );
    let mut ranged = get("/api/recordings/done", Some(VIEWER));
    ranged
        .headers_mut()
        .insert(header::RANGE, "bytes=9000-".parse().unwrap());
    let (status, _, body) = send(&fixture, ranged).await;
    assert_eq!(status, StatusCode::PARTIAL_CONTENT);
    assert_eq!(body, &bytes[9000..]);

    // Unfinished files, links, missing files.
    for (path, expected) in [
        ("/api/recordings/live.mcap", StatusCode::CONFLICT),
        ("/api/recordings/live-001.mcap", StatusCode::CONFLICT),
        ("/api/recordings/alias.mcap", StatusCode::NOT_FOUND),
        ("/api/recordings/missing.mcap", StatusCode::NOT_FOUND),
        ("/api/recordings/readme.txt", StatusCode::BAD_REQUEST),
    ] {
        check(&fixture, get(path, Some(VIEWER)), expected).await;
    }
    check(
        &fixture,
        get("/api/recordings/done.mcap", None),
        StatusCode::UNAUTHORIZED,
    )
    .await;
}

#[tokio::test]
async fn an_unreadable_recordings_folder_is_a_503_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not-a-folder");
    std::fs::write(&file, b"x").unwrap();
    let fixture = fixture_with_recorder(&file, &[]);
    let body = check(
        &fixture,
        get("/api/recordings", Some(VIEWER)),
        StatusCode::SERVICE_UNAVAILABLE,
    )
    .await;
    let value: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert!(
        value["message"].as_str().unwrap().contains("not-a-folder"),
        "{value}"
    );
}

#[tokio::test]
async fn a_viewer_command_is_403_and_logged() {
    let fixture = fixture();
    check(
        &fixture,
        post_json(
            "/api/command",
            Some(VIEWER),
            command_body(r#"{"type":"e_stop"}"#),
        ),
        StatusCode::FORBIDDEN,
    )
    .await;
    let event = fixture.events.try_recv().unwrap();
    assert_eq!(event.code, "dashboard_command_refused");
    assert!(
        event
            .fields
            .contains(&("role".to_owned(), "viewer".to_owned()))
    );
}

#[tokio::test]
async fn a_supervisor_e_stop_goes_through_the_command_path_and_is_logged() {
    let fixture = fixture();
    answer_commands(&fixture.state.parts.hub);
    let body = check(
        &fixture,
        post_json(
            "/api/command",
            Some(SUPERVISOR),
            command_body(r#"{"type":"e_stop"}"#),
        ),
        StatusCode::OK,
    )
    .await;
    let reply: CommandReply = asha_protocol::decode(&body).unwrap();
    assert_eq!(reply.request_id, 7);
    assert_eq!(reply.client_id, "dashboard-test");
    assert_eq!(reply.outcome, CommandOutcome::Accepted);
    let event = fixture.events.try_recv().unwrap();
    assert_eq!(event.code, "dashboard_command");
    assert!(
        event
            .fields
            .contains(&("role".to_owned(), "supervisor".to_owned()))
    );
    assert!(event.message.contains("e_stop"), "{}", event.message);
}

#[tokio::test]
async fn a_supervisor_needs_no_pilot_for_release_and_release_control_names_the_pilot() {
    let fixture = fixture();
    answer_commands(&fixture.state.parts.hub);
    let body = check(
        &fixture,
        post_json(
            "/api/command",
            Some(SUPERVISOR),
            command_body(r#"{"type":"release"}"#),
        ),
        StatusCode::OK,
    )
    .await;
    let reply: CommandReply = asha_protocol::decode(&body).unwrap();
    assert_eq!(reply.outcome, CommandOutcome::Accepted);
    // Nobody holds control: release_control is refused by the transport's arbitration.
    let body = check(
        &fixture,
        post_json(
            "/api/command",
            Some(SUPERVISOR),
            command_body(r#"{"type":"release_control"}"#),
        ),
        StatusCode::OK,
    )
    .await;
    let reply: CommandReply = asha_protocol::decode(&body).unwrap();
    assert!(
        matches!(reply.outcome, CommandOutcome::Rejected { ref code, .. } if code == "not_pilot")
    );
    // A remote pilot's control is released by the supervisor.
    let hub = &fixture.state.parts.hub;
    hub.operator_liveliness("station-1", true);
    hub.take_control("station-1").unwrap();
    let body = check(
        &fixture,
        post_json(
            "/api/command",
            Some(SUPERVISOR),
            command_body(r#"{"type":"release_control"}"#),
        ),
        StatusCode::OK,
    )
    .await;
    let reply: CommandReply = asha_protocol::decode(&body).unwrap();
    assert_eq!(reply.outcome, CommandOutcome::Accepted);
    assert_eq!(hub.pilot(), None);
}

#[tokio::test]
async fn malformed_and_oversized_command_bodies_are_refused() {
    let fixture = fixture();
    check(
        &fixture,
        post_json("/api/command", Some(SUPERVISOR), "{not json"),
        StatusCode::BAD_REQUEST,
    )
    .await;
    check(
        &fixture,
        post_json(
            "/api/command",
            Some(SUPERVISOR),
            command_body(r#"{"type":"fly"}"#).replace("dashboard-test", "bad id!"),
        ),
        StatusCode::BAD_REQUEST,
    )
    .await;
    let huge = format!("{{\"pad\":\"{}\"}}", "x".repeat(4096));
    check(
        &fixture,
        post_json("/api/command", Some(SUPERVISOR), huge),
        StatusCode::PAYLOAD_TOO_LARGE,
    )
    .await;
    check(
        &fixture,
        get("/api/command", Some(SUPERVISOR)),
        StatusCode::METHOD_NOT_ALLOWED,
    )
    .await;
}

fn jpeg_frame(seq: u64, codec: VideoCodec) -> Vec<u8> {
    VideoFrame {
        seq,
        stamp_us: STAMP_US,
        codec,
        keyframe: true,
        layout: StereoLayout::Mono,
        width: 2,
        height: 2,
        payload: vec![0xff, 0xd8, 0xff, 0xd9],
    }
    .encode()
    .unwrap()
}

#[tokio::test]
async fn the_newest_jpeg_preview_is_served_and_other_payloads_are_counted() {
    let fixture = fixture();
    check(
        &fixture,
        get("/api/preview/head_stereo", Some(VIEWER)),
        StatusCode::NOT_FOUND,
    )
    .await;
    let previews = &fixture.state.previews;
    previews.ingest("head_stereo", &jpeg_frame(1, VideoCodec::Jpeg));
    previews.ingest("head_stereo", &jpeg_frame(2, VideoCodec::H264));
    previews.ingest("head_stereo", b"garbage");
    assert_eq!(
        previews.rejected.load(std::sync::atomic::Ordering::Relaxed),
        2
    );
    let (status, headers, body) =
        send(&fixture, get("/api/preview/head_stereo", Some(VIEWER))).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(headers[header::CONTENT_TYPE], "image/jpeg");
    assert_eq!(body, vec![0xff, 0xd8, 0xff, 0xd9]);
    assert_eq!(previews.summaries()[0].seq, 1);
}

#[tokio::test]
async fn a_websocket_upgrade_needs_a_token_and_the_upgrade_headers() {
    let fixture = fixture();
    // Without the upgrade headers a valid token gets a client error, not a panic.
    let (status, _, _) = send(&fixture, get("/ws", Some(VIEWER))).await;
    assert!(status.is_client_error(), "{status}");
}

type ClientIn = Result<Message, std::convert::Infallible>;

/// A live-stream client over channels: what the server sends, and a sender for what it receives.
fn channel_client() -> (
    impl futures_util::Sink<Message> + Unpin,
    impl futures_util::Stream<Item = ClientIn> + Unpin,
    tokio::sync::mpsc::UnboundedReceiver<Message>,
    tokio::sync::mpsc::UnboundedSender<ClientIn>,
) {
    let (to_client, from_server) = tokio::sync::mpsc::unbounded_channel::<Message>();
    let (to_server, from_client) = tokio::sync::mpsc::unbounded_channel::<ClientIn>();
    let sink = Box::pin(futures_util::sink::unfold(
        to_client,
        |to_client, message: Message| async move {
            let _ = to_client.send(message);
            Ok::<_, std::convert::Infallible>(to_client)
        },
    ));
    let stream = Box::pin(futures_util::stream::unfold(
        from_client,
        |mut rx| async move { rx.recv().await.map(|message| (message, rx)) },
    ));
    (sink, stream, from_server, to_server)
}

async fn next_json(
    from_server: &mut tokio::sync::mpsc::UnboundedReceiver<Message>,
) -> serde_json::Value {
    let message = tokio::time::timeout(std::time::Duration::from_secs(10), from_server.recv())
        .await
        .expect("a frame within 10 s")
        .expect("the stream is open");
    match message {
        Message::Text(text) => serde_json::from_str(text.as_str()).unwrap(),
        other => panic!("expected text, got {other:?}"),
    }
}

#[tokio::test]
async fn the_live_stream_sends_frames_and_answers_rate_requests_and_malformed_messages() {
    let fixture = fixture();
    fixture
        .latest
        .send_modify(|latest| latest.status = Some(status()));
    let live = fixture.state.live.clone();
    let queue = live.connect();
    let (sink, stream, mut from_server, to_server) = channel_client();
    let shutdown = CancellationToken::new();
    let server = tokio::spawn({
        let (live, queue, shutdown) = (live.clone(), queue.clone(), shutdown.clone());
        async move { live::serve_client(sink, stream, &live, queue, shutdown).await }
    });
    live.fan_out(&live::build_frame(&fixture.state));
    let frame = next_json(&mut from_server).await;
    assert_eq!(frame["type"], "live");
    assert_eq!(frame["status"]["mode"], "teleop");
    assert_eq!(frame["dashboard"]["clients"], 1);

    to_server
        .send(Ok(Message::Text("not json".into())))
        .unwrap();
    let reply = next_json(&mut from_server).await;
    assert_eq!(reply["type"], "error");
    to_server
        .send(Ok(Message::Binary(vec![0u8; 16].into())))
        .unwrap();
    assert_eq!(next_json(&mut from_server).await["type"], "error");
    to_server
        .send(Ok(Message::Text(r#"{"rate_hz": 1e9}"#.into())))
        .unwrap();
    let ack = next_json(&mut from_server).await;
    assert_eq!(ack["type"], "rate");
    assert_eq!(ack["rate_hz"], 25.0);
    assert_eq!(live.malformed.load(std::sync::atomic::Ordering::Relaxed), 2);

    // The client closes: the server forgets it.
    to_server.send(Ok(Message::Close(None))).unwrap();
    server.await.unwrap();
    live.fan_out(&live::build_frame(&fixture.state));
    assert_eq!(live.clients(), 0);
}

#[tokio::test]
async fn a_stalled_client_loses_its_oldest_frames_and_others_are_not_delayed() {
    let fixture = fixture_with(|settings| settings.client_queue = 4);
    let live = fixture.state.live.clone();
    let stalled = live.connect();
    let healthy = live.connect();
    let frame = |n: usize| axum::extract::ws::Utf8Bytes::from(format!("{{\"n\":{n}}}"));
    for n in 0..10 {
        let _ = stalled.push(frame(n));
        // The healthy client keeps up.
        let _ = healthy.push(frame(n));
        assert_eq!(healthy.next().await.unwrap().as_str(), frame(n).as_str());
    }
    assert_eq!(stalled.len(), 4);
    assert_eq!(
        stalled.dropped.load(std::sync::atomic::Ordering::Relaxed),
        6
    );
    assert_eq!(stalled.next().await.unwrap().as_str(), frame(6).as_str());
    assert_eq!(
        healthy.dropped.load(std::sync::atomic::Ordering::Relaxed),
        0
    );
}

#[test]
fn token_hashes_round_trip_and_match_only_their_token() {
    let hash = TokenHash::new("secret").unwrap();
    let parsed = TokenHash::parse(&hash.to_string()).unwrap();
    assert!(parsed.matches("secret"));
    assert!(!parsed.matches("secreT"));
    assert!(!parsed.matches(""));
    for bad in [
        "",
        "sha3-256",
        "sha3-256:zz:00",
        "md5:00:00",
        "sha3-256:00:abcd",
        "sha3-256::",
    ] {
        assert!(TokenHash::parse(bad).is_err(), "{bad}");
    }
}

/// GraspDetections of `camera` for depth frame `frame_seq` with `count` grasps.
fn grasp_detections(camera: &str, frame_seq: u64, count: usize) -> Vec<u8> {
    use asha_protocol::robot_to_operator::{
        GraspDetection, GraspDetections, GraspDetectorInfo, ImageSize,
    };
    let stamp_us = 1_765_000_000_000_000 + frame_seq * 200_000;
    let grasps = (0..count)
        .map(|index| {
            let x = 100.0 + 20.0 * index as f64;
            GraspDetection {
                corners: [[x, 90.0], [x + 40.0, 90.0], [x + 40.0, 110.0], [x, 110.0]],
                center: [x + 20.0, 100.0],
                angle_rad: 0.0,
                width_px: 20.0,
                length_px: 40.0,
                quality: 0.9 - 0.05 * index as f64,
                grasp_3d: None,
                grasp_robot: None,
            }
        })
        .collect();
    asha_protocol::encode(&GraspDetections {
        header: asha_protocol::Header::new(frame_seq, stamp_us + 30_000),
        camera: camera.to_owned(),
        frame_stamp_us: stamp_us,
        frame_seq,
        image: ImageSize {
            width: 640,
            height: 360,
        },
        grasps,
        detector: GraspDetectorInfo {
            weights: "ggrcnn-small-synth.safetensors".to_owned(),
            inference_ms: 31.5,
        },
    })
    .unwrap()
}

#[tokio::test]
async fn the_newest_grasps_per_camera_go_into_the_live_frame_and_bad_payloads_are_counted() {
    let fixture = fixture();
    let grasps = &fixture.state.grasps;
    grasps.ingest(&grasp_detections("head_stereo", 2, 12));
    // An older depth frame does not replace a newer one.
    grasps.ingest(&grasp_detections("head_stereo", 1, 1));
    grasps.ingest(b"garbage");
    let mut out_of_range: serde_json::Value =
        serde_json::from_slice(&grasp_detections("head_stereo", 3, 1)).unwrap();
    out_of_range["grasps"][0]["quality"] = serde_json::json!(7.0);
    grasps.ingest(out_of_range.to_string().as_bytes());
    for index in 0..crate::dashboard::previews::MAX_CAMERAS {
        grasps.ingest(&grasp_detections(&format!("camera{index:02}"), 1, 0));
    }
    // The garbage, the out-of-range quality and the one camera too many.
    assert_eq!(
        grasps.rejected.load(std::sync::atomic::Ordering::Relaxed),
        3
    );
    let frame: serde_json::Value =
        serde_json::from_str(live::build_frame(&fixture.state).as_str()).unwrap();
    assert_eq!(frame["dashboard"]["rejected_grasps"], 3);
    let overlays = frame["grasps"].as_array().unwrap();
    assert_eq!(overlays.len(), crate::dashboard::previews::MAX_CAMERAS);
    let head = overlays
        .iter()
        .find(|overlay| overlay["camera"] == "head_stereo")
        .unwrap();
    assert_eq!(head["frame_seq"], 2);
    assert_eq!(head["found"], 12);
    assert_eq!(head["image"], serde_json::json!([640, 360]));
    assert_eq!(head["inference_ms"], 31.5);
    let drawn = head["grasps"].as_array().unwrap();
    assert_eq!(drawn.len(), crate::dashboard::grasps::MAX_OVERLAY_GRASPS);
    assert_eq!(drawn[0]["quality"], 0.9);
    assert_eq!(drawn[0]["corners"][1], serde_json::json!([140.0, 90.0]));
}
