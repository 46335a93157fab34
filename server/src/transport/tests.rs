//! Transport tests over real Zenoh sessions on 127.0.0.1.

use std::sync::Arc;
use std::time::Duration;

use arc_swap::ArcSwap;
use asha_protocol::Header;
use asha_protocol::operator_to_robot::{Command, CommandRequest, PedalFrame};
use asha_protocol::robot_to_operator::{CommandOutcome, CommandReply};
use asha_protocol::{ClientId, KeySpace, RobotId, Stream};
use zenoh::Wait as _;

use super::*;
use crate::clock::SystemClock;
use crate::transport::settings::{ZenohMode, ZenohSettings};

fn free_endpoint() -> String {
    crate::transport::free_loopback_endpoint().unwrap()
}

struct Rig {
    hub: Arc<InputHub>,
    keys: KeySpace,
    client: zenoh::Session,
    replies: Arc<QueryReplies>,
    _transport: Transport,
}

async fn rig() -> Rig {
    rig_with_status(b"{}".to_vec()).await
}

async fn rig_with_status(status: Vec<u8>) -> Rig {
    let endpoint = free_endpoint();
    let keys = KeySpace::new(RobotId::new("test-bot").unwrap());
    let hub = Arc::new(InputHub::new());
    let replies = Arc::new(QueryReplies {
        status: ArcSwap::from_pointee(status),
        config: b"{}".to_vec(),
    });
    let settings = ZenohSettings {
        listen: vec![endpoint.clone()],
        ..ZenohSettings::default()
    };
    let transport = Transport::open(
        &settings,
        keys.clone(),
        hub.clone(),
        replies.clone(),
        Arc::new(SystemClock::new()),
    )
    .await
    .unwrap();
    let client_settings = ZenohSettings {
        mode: ZenohMode::Peer,
        listen: vec![],
        connect: vec![endpoint],
        ..ZenohSettings::default()
    };
    let client = zenoh::open(zenoh_config(&client_settings).unwrap())
        .await
        .unwrap();
    Rig {
        hub,
        keys,
        client,
        replies,
        _transport: transport,
    }
}

/// The first reply of a `get` on `query/status` (the payload, or the error reply's text),
/// asking again while nothing answers (the client's link is still coming up).
async fn status_reply(rig: &Rig) -> Result<Vec<u8>, String> {
    for _ in 0..50 {
        let replies = rig
            .client
            .get(rig.keys.query(Query::Status))
            .timeout(Duration::from_millis(500))
            .await
            .unwrap();
        if let Ok(reply) = replies.recv_async().await {
            return match reply.result() {
                Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                Err(error) => {
                    Err(String::from_utf8_lossy(&error.payload().to_bytes()).into_owned())
                }
            };
        }
    }
    panic!("query/status never answered");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn status_before_the_first_one_is_an_error_reply_not_an_empty_payload() {
    let rig = rig_with_status(Vec::new()).await;
    assert_eq!(status_reply(&rig).await, Err(STATUS_NOT_READY.to_owned()));
    rig.replies.status.store(Arc::new(b"{\"x\":1}".to_vec()));
    assert_eq!(status_reply(&rig).await, Ok(b"{\"x\":1}".to_vec()));
}

async fn eventually(what: &str, mut check: impl FnMut() -> bool) {
    for _ in 0..200 {
        if check() {
            return;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("timed out waiting for {what}");
}

async fn command(rig: &Rig, client: &str, command: Command) -> CommandReply {
    command_as(rig, Query::Command, Some(client), client, command).await
}

/// A command on `query` with `attachment` and `client` in the body.
async fn command_as(
    rig: &Rig,
    query: Query,
    attachment: Option<&str>,
    client: &str,
    command: Command,
) -> CommandReply {
    let request = CommandRequest {
        header: Header::new(1, 1_765_000_000_000_000),
        client_id: client.into(),
        request_id: 42,
        command,
    };
    let mut get = rig
        .client
        .get(rig.keys.query(query))
        .payload(asha_protocol::encode(&request).unwrap());
    if let Some(attachment) = attachment {
        get = get.attachment(attachment.as_bytes().to_vec());
    }
    let replies = get.timeout(Duration::from_secs(5)).await.unwrap();
    let reply = replies.recv_async().await.unwrap();
    let bytes = reply.result().unwrap().payload().to_bytes().into_owned();
    asha_protocol::decode(&bytes).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pilot_streams_reach_the_hub_and_others_are_refused() {
    let rig = rig().await;
    let client = ClientId::new("station-1").unwrap();
    let _token = rig
        .client
        .liveliness()
        .declare_token(rig.keys.operator_alive(&client))
        .await
        .unwrap();
    eventually("liveliness", || {
        rig.hub
            .operators()
            .get("station-1")
            .is_some_and(|info| info.alive)
    })
    .await;

    let reply = command(&rig, "station-1", Command::TakeControl).await;
    assert_eq!(reply.outcome, CommandOutcome::Accepted);
    assert_eq!(reply.request_id, 42);
    // station-2 has no liveliness token: it cannot prove who it is.
    let reply = command(&rig, "station-2", Command::TorqueOff).await;
    assert!(
        matches!(reply.outcome, CommandOutcome::Rejected { ref code, .. } if code == "unauthenticated"),
        "{reply:?}"
    );

    let frame = PedalFrame {
        header: Header::new(1, 1_765_000_000_000_000),
        axes: [0.3, 0.0, 0.0],
        deadman: true,
        buttons: 0,
    };
    let bytes = asha_protocol::encode(&frame).unwrap();
    let key = rig.keys.stream(Stream::Pedals);
    rig.client
        .put(key.clone(), bytes.clone())
        .attachment("station-2")
        .wait()
        .unwrap();
    rig.client
        .put(key.clone(), b"garbage".to_vec())
        .attachment("station-1")
        .wait()
        .unwrap();
    rig.client
        .put(key, bytes)
        .attachment("station-1")
        .wait()
        .unwrap();
    eventually("pedal sample", || rig.hub.pedals.latest().is_some()).await;
    assert_eq!(
        rig.hub
            .pedals
            .counters
            .not_pilot
            .load(std::sync::atomic::Ordering::Relaxed),
        1
    );
    assert_eq!(
        rig.hub
            .pedals
            .counters
            .rejected
            .load(std::sync::atomic::Ordering::Relaxed),
        1
    );

    drop(_token);
    eventually("pilot loss", || rig.hub.pilot().is_none()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn queued_commands_are_answered_by_the_control_thread_with_its_outcome() {
    let rig = rig().await;
    let receiver = rig.hub.take_command_receiver().unwrap();
    // A stand-in control thread: refuses the first command, then goes silent.
    let control = std::thread::spawn(move || {
        let queued = receiver.recv().unwrap();
        assert_eq!(queued.request.command, Command::EStop);
        queued.answer(CommandOutcome::Rejected {
            code: "estop_latched".into(),
            reason: "test".into(),
        });
        receiver
    });
    let reply = command(&rig, "bystander", Command::EStop).await;
    assert!(
        matches!(reply.outcome, CommandOutcome::Rejected { ref code, .. } if code == "estop_latched"),
        "{reply:?}"
    );
    let _receiver = control.join().unwrap();
    let reply = command(&rig, "bystander", Command::EStop).await;
    assert!(
        matches!(reply.outcome, CommandOutcome::Rejected { ref code, .. } if code == "busy"),
        "a silent control thread: {reply:?}"
    );
    // The bystander has no liveliness token: it cannot prove who it is.
    let reply = command(&rig, "bystander", Command::StartRecording { name: None }).await;
    assert!(
        matches!(reply.outcome, CommandOutcome::Rejected { ref code, .. } if code == "unauthenticated"),
        "{reply:?}"
    );
}

fn major_2_request() -> Vec<u8> {
    br#"{"header":{"version":{"major":2,"minor":0},"seq":1,"stamp_us":1765000000000000},"client_id":"future-1","request_id":99,"command":{"type":"e_stop","scope":"all"}}"#.to_vec()
}

/// Issue 12, item 3: a readable request of another major version is answered
/// `version_mismatch` on both paths.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn another_major_version_is_answered_version_mismatch_on_both_paths() {
    let rig = rig().await;
    let replies = rig
        .client
        .get(rig.keys.query(Query::Command))
        .payload(major_2_request())
        .timeout(Duration::from_secs(5))
        .await
        .unwrap();
    let reply = replies.recv_async().await.unwrap();
    let bytes = reply.result().unwrap().payload().to_bytes().into_owned();
    let reply: CommandReply = asha_protocol::decode(&bytes).unwrap();
    assert_eq!(
        (reply.client_id.as_str(), reply.request_id),
        ("future-1", 99)
    );
    assert!(
        matches!(reply.outcome, CommandOutcome::Rejected { ref code, .. } if code == "version_mismatch")
    );

    let (tx, rx) = std::sync::mpsc::channel();
    let _subscriber = rig
        .client
        .declare_subscriber(rig.keys.stream(Stream::CommandReply))
        .callback(move |sample| {
            let _ = tx.send(sample.payload().to_bytes().into_owned());
        })
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    rig.client
        .put(rig.keys.stream(Stream::Command), major_2_request())
        .wait()
        .unwrap();
    let bytes = rx.recv_timeout(Duration::from_secs(5)).unwrap();
    let reply: CommandReply = asha_protocol::decode(&bytes).unwrap();
    assert_eq!(reply.request_id, 99);
    assert!(
        matches!(reply.outcome, CommandOutcome::Rejected { ref code, .. } if code == "version_mismatch")
    );
    assert_eq!(
        rig.hub
            .command
            .counters
            .rejected
            .load(std::sync::atomic::Ordering::Relaxed),
        2
    );
}

#[test]
fn calibrate_without_control_is_not_pilot_even_before_any_calibration() {
    let hub = InputHub::new();
    hub.operator_liveliness("station-1", true);
    hub.take_control("station-1").unwrap();
    let request = |client: &str| CommandRequest {
        header: Header::new(1, 1_765_000_000_000_000),
        client_id: client.to_owned(),
        request_id: 7,
        command: Command::Calibrate,
    };
    let code = |admission: Admission| match admission {
        Admission::Answered(CommandOutcome::Rejected { code, .. }) => code,
        other => panic!("expected a rejection, got {other:?}"),
    };
    assert_eq!(
        code(admit_command(&hub, request("station-2"), 1)),
        "not_pilot"
    );
    assert_eq!(
        code(admit_command(&hub, request("station-1"), 1)),
        "invalid"
    );
}

#[test]
fn take_control_without_a_token_is_not_alive() {
    let hub = InputHub::new();
    let request = CommandRequest {
        header: Header::new(1, 1_765_000_000_000_000),
        client_id: "ghost".to_owned(),
        request_id: 1,
        command: Command::TakeControl,
    };
    match admit_command(&hub, request, 1) {
        Admission::Answered(CommandOutcome::Rejected { code, .. }) => assert_eq!(code, "not_alive"),
        other => panic!("expected not_alive, got {other:?}"),
    }
}

fn code(reply: &CommandReply) -> &str {
    match &reply.outcome {
        CommandOutcome::Rejected { code, .. } => code,
        _ => "accepted",
    }
}

/// Issue 16: authority comes from the attachment matched against a live liveliness token, not
/// from the request's `client_id`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_command_naming_the_pilot_in_its_body_only_is_refused() {
    let rig = rig().await;
    let mut tokens = Vec::new();
    for client in ["station-1", "station-2"] {
        let id = ClientId::new(client).unwrap();
        tokens.push(
            rig.client
                .liveliness()
                .declare_token(rig.keys.operator_alive(&id))
                .await
                .unwrap(),
        );
    }
    eventually("liveliness", || {
        rig.hub.is_alive("station-1") && rig.hub.is_alive("station-2")
    })
    .await;
    let reply = command(&rig, "station-1", Command::TakeControl).await;
    assert_eq!(code(&reply), "accepted");
    for spoofed in [
        Command::ReleaseControl,
        Command::TorqueOff,
        Command::Release,
    ] {
        let reply = command_as(
            &rig,
            Query::Command,
            Some("station-2"),
            "station-1",
            spoofed.clone(),
        )
        .await;
        assert_eq!(code(&reply), "unauthenticated", "{spoofed:?}");
        let reply = command_as(&rig, Query::Command, None, "station-1", spoofed.clone()).await;
        assert_eq!(
            code(&reply),
            "unauthenticated",
            "{spoofed:?} without attachment"
        );
    }
    assert_eq!(rig.hub.pilot().as_deref(), Some("station-1"));
    assert_eq!(rig.hub.security.snapshot().unauthenticated_commands, 6);
    // A second operator's take_control is told who holds control.
    let reply = command(&rig, "station-2", Command::TakeControl).await;
    assert!(
        matches!(&reply.outcome, CommandOutcome::Rejected { code, reason } if code == "busy" && reason.contains("station-1")),
        "{reply:?}"
    );
    // Anyone may stop the robot.
    let reply = command_as(&rig, Query::Command, None, "anyone", Command::EStop).await;
    assert_ne!(code(&reply), "unauthenticated");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_supervisor_key_is_refused_without_access_control() {
    let rig = rig().await;
    let reply = command_as(
        &rig,
        Query::SupervisorCommand,
        Some("sup"),
        "sup",
        Command::ReleaseControl,
    )
    .await;
    assert_eq!(code(&reply), "forbidden");
    assert_eq!(rig.hub.security.snapshot().forbidden_commands, 1);
}
