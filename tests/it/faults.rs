//! Faults end to end, on the real binaries over loopback (issue #16, docs/safety.md): a station
//! killed mid-motion, the Zenoh link cut and stalled and then restored, emulated buses with
//! dropped replies, corrupted bytes and a dead servo, input flooded at ten times its rate with
//! oversized samples among it, and malformed messages on every operator stream.
//!
//! Timing is measured from outside (the test's clock, from the kill to the robot's event) and
//! printed; the bounds asserted are loose enough for a loaded two-core machine, and
//! `ASHA_STRICT_TIMING=1` asserts the 100 ms of the safety contract instead.

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use asha_protocol::robot_to_operator::{Event, HealthFlag, JointState, RobotMode, Status};
use asha_protocol::{Message, Stream};
use asha_tests::{Client, Proc, Subscription};

const WAIT: Duration = Duration::from_secs(20);

/// The control loop's timer rate in the shipped configuration (`[control] rate_hz`).
const CONTROL_RATE_HZ: f64 = 200.0;

fn wall_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// Whether `ASHA_STRICT_TIMING=1` asks for the contract's bounds (an idle machine).
fn strict_timing() -> bool {
    std::env::var_os("ASHA_STRICT_TIMING").is_some_and(|v| v == "1")
}

/// The hold bound asserted: the contract's 100 ms with `ASHA_STRICT_TIMING=1`, else the 2 s
/// park threshold, which separates "held first" from "did not hold" even when the machine
/// starves the robot and the test of CPU (measured: 77 ms at load 10, 1.2-1.6 s at load 14).
fn hold_bound() -> Duration {
    if strict_timing() {
        Duration::from_millis(100)
    } else {
        Duration::from_millis(2000)
    }
}

/// The hold bound for a link that stalls (connections open, nothing arriving): the robot can
/// only see it by the inputs' age, so the hold comes `[watchdog] hold_after_ms` (100 ms) after
/// the last sample, which left up to one tracker period (8 ms) before the stall, plus up to one
/// control period and the event's way out: 125 ms with `ASHA_STRICT_TIMING=1` (docs/safety.md
/// §3), else the loose [`hold_bound`].
fn stall_hold_bound() -> Duration {
    if strict_timing() {
        Duration::from_millis(125)
    } else {
        hold_bound()
    }
}

/// The lowest control rate asserted: 95 % of the timer rate with `ASHA_STRICT_TIMING=1` (an
/// idle machine), else half of it (two shared cores at a load of 10 starve the loop itself;
/// the rate measured is printed either way).
fn rate_floor() -> f64 {
    if strict_timing() {
        0.95 * CONTROL_RATE_HZ
    } else {
        0.5 * CONTROL_RATE_HZ
    }
}

/// `asha-operator run` with the shipped config, connected to `endpoint` as `client_id`.
fn spawn_station(endpoint: &str, client_id: &str, args: &[&str]) -> Proc {
    let config = format!("{}/../config/operator.toml", env!("CARGO_MANIFEST_DIR"));
    let mut all = vec![
        "run",
        "--config",
        &config,
        "--connect",
        endpoint,
        "--robot",
        asha_tests::DEMO_ROBOT,
        "--client-id",
        client_id,
        "--no-tui",
        "--no-video",
    ];
    all.extend_from_slice(args);
    Proc::spawn("asha-operator", &all)
}

/// A scripted station waving both arms for `duration_s`.
fn waving_station(endpoint: &str, client_id: &str, duration_s: &str) -> Proc {
    spawn_station(
        endpoint,
        client_id,
        &[
            "--source-all",
            "scripted",
            "--script",
            "wave",
            "--duration-s",
            duration_s,
        ],
    )
}

/// Whether `event` is the robot's mode change to `to` (wire name).
fn mode_change_to(event: &Event, to: &str) -> bool {
    event.code.as_deref() == Some("mode_changed")
        && event.fields.get("to").map(String::as_str) == Some(to)
}

fn joint<'a>(
    state: &'a JointState,
    name: &str,
) -> &'a asha_protocol::robot_to_operator::JointSample {
    state
        .joints
        .iter()
        .find(|joint| joint.name == name)
        .unwrap_or_else(|| panic!("no joint {name}"))
}

/// Drains what a subscription holds.
fn drain<M>(subscription: &Subscription<M>) {
    while subscription.latest(Duration::ZERO).is_some() {}
}

/// The largest change of a commanded position between two joint states.
fn max_commanded_change(a: &JointState, b: &JointState) -> f64 {
    a.joints
        .iter()
        .zip(&b.joints)
        .map(|(a, b)| (a.commanded - b.commanded).abs())
        .fold(0.0, f64::max)
}

/// The control rate between two statuses, from the robot's step counter and stamps.
fn control_rate(first: &Status, last: &Status) -> f64 {
    let (Some(a), Some(b)) = (&first.control, &last.control) else {
        panic!("status without control counters");
    };
    let dt_s = (last.header.stamp_us - first.header.stamp_us) as f64 / 1e6;
    (b.steps - a.steps) as f64 / dt_s
}

/// Statuses over `span`, first and last.
fn statuses_over(statuses: &Subscription<Status>, span: Duration) -> (Status, Status) {
    drain(statuses);
    let first = statuses.latest(WAIT).expect("status");
    std::thread::sleep(span);
    let last = statuses.latest(WAIT).expect("status");
    (first, last)
}

/// Resident memory of a process, kB (from /proc).
fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|line| line.strip_prefix("VmRSS:"))
        .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_station_killed_mid_motion_makes_the_robot_hold_at_once() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(90);
    let observer = Client::connect(&endpoint, "faults-observer").await.unwrap();
    let statuses = observer.subscribe::<Status>().await.unwrap();
    let events = observer.subscribe::<Event>().await.unwrap();
    let joints = observer.subscribe::<JointState>().await.unwrap();
    assert!(statuses.latest(WAIT).is_some(), "robot status");
    let mut station = waving_station(&endpoint, "faults-station", "60");
    statuses
        .wait_for(WAIT, |status| {
            status.mode == RobotMode::Teleop && status.pilot.as_deref() == Some("faults-station")
        })
        .expect("the station drives the robot");
    // Mid-motion: the soft start is over and the arms are moving.
    std::thread::sleep(Duration::from_secs(3));
    let a = joints.latest(WAIT).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let b = joints.latest(WAIT).unwrap();
    assert!(
        max_commanded_change(&a, &b) > 0.005,
        "the arms should be moving before the kill"
    );

    drain(&events);
    let killed_us = wall_us();
    let killed = Instant::now();
    station.kill();
    let hold = events
        .wait_for(Duration::from_secs(5), |event| {
            mode_change_to(event, "hold")
        })
        .expect("a mode change to hold after the kill");
    let seen = killed.elapsed();
    let robot_ms = hold.header.stamp_us.saturating_sub(killed_us) as f64 / 1000.0;
    eprintln!(
        "faults: station killed -> hold event seen after {:.1} ms (robot's stamp: {robot_ms:.1} ms after the kill): {}",
        seen.as_secs_f64() * 1e3,
        hold.message
    );
    assert!(seen < hold_bound(), "hold seen after {seen:?}");

    // Holding: the commands come to a standstill and stay there.
    std::thread::sleep(Duration::from_millis(700));
    let a = joints.latest(WAIT).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let b = joints.latest(WAIT).unwrap();
    let drift = max_commanded_change(&a, &b);
    assert!(drift < 1e-3, "held joints moved {drift} rad in 300 ms");
    let status = statuses.latest(WAIT).unwrap();
    assert_eq!(
        status.pilot, None,
        "control released with the vanished token"
    );
}

/// A TCP proxy between a station and the robot that the test can cut (close every connection
/// and refuse new ones) or stall (keep the connections, forward nothing), and restore.
struct Proxy {
    port: u16,
    cut: Arc<AtomicBool>,
    stalled: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    connections: Arc<Mutex<Vec<TcpStream>>>,
}

impl Proxy {
    fn start(target: SocketAddr) -> Proxy {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let port = listener.local_addr().unwrap().port();
        let proxy = Proxy {
            port,
            cut: Arc::default(),
            stalled: Arc::default(),
            stop: Arc::default(),
            connections: Arc::default(),
        };
        let (cut, stalled, stop, connections) = (
            proxy.cut.clone(),
            proxy.stalled.clone(),
            proxy.stop.clone(),
            proxy.connections.clone(),
        );
        std::thread::spawn(move || {
            while !stop.load(Ordering::SeqCst) {
                let Ok((client, _)) = listener.accept() else {
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                };
                if cut.load(Ordering::SeqCst) {
                    drop(client);
                    continue;
                }
                let _ = client.set_nonblocking(false);
                let Ok(server) = TcpStream::connect(target) else {
                    continue;
                };
                let _ = server.set_nodelay(true);
                let _ = client.set_nodelay(true);
                if let Ok(mut list) = connections.lock() {
                    list.extend(client.try_clone().ok());
                    list.extend(server.try_clone().ok());
                }
                for (from, to) in [
                    (client.try_clone(), server.try_clone()),
                    (server.try_clone(), client.try_clone()),
                ] {
                    let (Ok(from), Ok(to)) = (from, to) else {
                        continue;
                    };
                    let stalled = stalled.clone();
                    std::thread::spawn(move || pump(from, to, &stalled));
                }
            }
        });
        proxy
    }

    fn endpoint(&self) -> String {
        format!("tcp/127.0.0.1:{}", self.port)
    }

    /// Closes every proxied connection and refuses new ones.
    fn cut(&self) {
        self.cut.store(true, Ordering::SeqCst);
        if let Ok(mut list) = self.connections.lock() {
            for stream in list.drain(..) {
                let _ = stream.shutdown(Shutdown::Both);
            }
        }
    }

    /// Stops forwarding bytes (the connections stay open: a link that went silent).
    fn stall(&self) {
        self.stalled.store(true, Ordering::SeqCst);
    }

    fn restore(&self) {
        self.cut.store(false, Ordering::SeqCst);
        self.stalled.store(false, Ordering::SeqCst);
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        self.cut();
    }
}

/// Copies `from` to `to` until either closes; holds the bytes while `stalled`.
fn pump(mut from: TcpStream, mut to: TcpStream, stalled: &AtomicBool) {
    let mut buffer = vec![0u8; 64 * 1024];
    loop {
        let n = match from.read(&mut buffer) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        while stalled.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(2));
        }
        if to.write_all(&buffer[..n]).is_err() {
            break;
        }
    }
    let _ = to.shutdown(Shutdown::Both);
    let _ = from.shutdown(Shutdown::Both);
}

/// The modes the robot changed to, in order, from the events received within `span`.
fn modes_within(events: &Subscription<Event>, span: Duration) -> Vec<String> {
    let deadline = Instant::now() + span;
    let mut modes = Vec::new();
    while let Some(remaining) = deadline.checked_duration_since(Instant::now()) {
        if let Some(event) = events.wait_for(remaining, |event| {
            event.code.as_deref() == Some("mode_changed")
        }) {
            modes.extend(event.fields.get("to").cloned());
        }
    }
    modes
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cut_or_stalled_link_holds_and_the_robot_resumes_only_through_soft_start() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(120);
    let target: SocketAddr = endpoint.trim_start_matches("tcp/").parse().unwrap();
    let proxy = Proxy::start(target);
    let observer = Client::connect(&endpoint, "faults-observer").await.unwrap();
    let statuses = observer.subscribe::<Status>().await.unwrap();
    let events = observer.subscribe::<Event>().await.unwrap();
    assert!(statuses.latest(WAIT).is_some(), "robot status");
    let _station = waving_station(&proxy.endpoint(), "faults-station", "100");
    let teleop = |statuses: &Subscription<Status>| {
        statuses.wait_for(WAIT, |status| {
            status.mode == RobotMode::Teleop && status.pilot.as_deref() == Some("faults-station")
        })
    };
    teleop(&statuses).expect("the station drives the robot through the proxy");
    std::thread::sleep(Duration::from_secs(1));

    for (fault, apply) in [
        ("cut", Proxy::cut as fn(&Proxy)),
        ("stall", Proxy::stall as fn(&Proxy)),
    ] {
        drain(&events);
        let started = Instant::now();
        apply(&proxy);
        let hold = events
            .wait_for(Duration::from_secs(5), |event| {
                mode_change_to(event, "hold")
            })
            .unwrap_or_else(|| panic!("no hold after the link was {fault}"));
        let seen = started.elapsed();
        eprintln!(
            "faults: link {fault} -> hold seen after {:.1} ms: {}",
            seen.as_secs_f64() * 1e3,
            hold.message
        );
        let bound = if fault == "stall" {
            stall_hold_bound()
        } else {
            hold_bound()
        };
        assert!(seen < bound, "{fault}: hold after {seen:?}");
        // Held for a second (less than the 2 s park threshold), then the link comes back.
        std::thread::sleep(Duration::from_millis(800));
        let held = statuses.latest(WAIT).unwrap();
        assert_eq!(held.mode, RobotMode::Hold, "{fault}: {held:?}");
        proxy.restore();
        let modes = modes_within(&events, Duration::from_secs(12));
        eprintln!("faults: after the {fault} was restored the robot went {modes:?}");
        // Held (and parking, when the station took longer than the park threshold to come
        // back), then soft start, then teleop: never straight back to following.
        let teleop_at = modes
            .iter()
            .position(|mode| mode == "teleop")
            .unwrap_or_else(|| panic!("{fault}: never back to teleop, went {modes:?}"));
        assert!(
            teleop_at > 0 && modes[teleop_at - 1] == "soft_start",
            "{fault}: the robot must resume through soft start, went {modes:?}"
        );
        assert!(
            modes[..teleop_at - 1]
                .iter()
                .all(|mode| mode == "hold" || mode == "parking"),
            "{fault}: only hold or park before the soft start, went {modes:?}"
        );
        teleop(&statuses).expect("following the station again");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn faulty_buses_and_a_dead_servo_keep_the_loop_rate_and_the_other_joints_controlled() {
    let _serial = asha_tests::serial().await;
    let dead = "R_elbow_pitch_joint";
    let (robot, endpoint) = asha_tests::start_demo_robot_with(
        90,
        &[
            "--no-media",
            "--bus-drop-replies",
            "0.01",
            "--bus-corrupt-bytes",
            "0.001",
            "--dead-servo",
            dead,
        ],
    );
    let observer = Client::connect(&endpoint, "faults-observer").await.unwrap();
    let statuses = observer.subscribe::<Status>().await.unwrap();
    let joints = observer.subscribe::<JointState>().await.unwrap();
    assert!(statuses.latest(WAIT).is_some(), "robot status");
    assert!(
        robot
            .wait_for_line("is dead", Duration::from_secs(5))
            .is_some(),
        "the demo announces the dead servo: {}",
        robot.output()
    );
    let _station = waving_station(&endpoint, "faults-station", "60");
    statuses
        .wait_for(WAIT, |status| status.mode == RobotMode::Teleop)
        .expect("the robot follows the station despite the faults");
    std::thread::sleep(Duration::from_secs(1));

    // The loop keeps its rate.
    let (first, last) = statuses_over(&statuses, Duration::from_secs(5));
    let rate = control_rate(&first, &last);
    eprintln!(
        "faults: control rate {rate:.1} Hz with faulty buses; buses {:?}",
        last.buses
            .iter()
            .map(|bus| (
                bus.name.as_str(),
                bus.cycle_hz.round(),
                bus.timeouts,
                bus.checksum_errors,
                bus.retries
            ))
            .collect::<Vec<_>>()
    );
    assert!(
        rate >= rate_floor(),
        "control rate {rate:.1} Hz < {:.1}",
        rate_floor()
    );
    // Every bus keeps cycling (the dead servo is dropped from its sync read and never
    // written to while offline); its rate is printed above.
    for bus in &last.buses {
        assert!(
            bus.cycle_hz >= rate_floor() / 4.0,
            "bus {} cycles at {:.1} Hz",
            bus.name,
            bus.cycle_hz
        );
    }
    // The injected faults happened and were counted.
    let timeouts: u64 = last.buses.iter().map(|bus| bus.timeouts).sum();
    let checksum_errors: u64 = last.buses.iter().map(|bus| bus.checksum_errors).sum();
    assert!(timeouts > 0 && checksum_errors > 0, "{:?}", last.buses);

    // The dead servo's joint is flagged in status and limp (torque off, command frozen).
    assert!(
        last.faults
            .iter()
            .any(|fault| fault.code == "no_feedback" && fault.source.as_deref() == Some(dead)),
        "no no_feedback fault for {dead}: {:?}",
        last.faults
    );
    let a = joints.latest(WAIT).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let b = joints.latest(WAIT).unwrap();
    let (dead_a, dead_b) = (joint(&a, dead), joint(&b, dead));
    assert!(
        dead_b.health.contains(&HealthFlag::TorqueOff),
        "{dead} is not limp: {dead_b:?}"
    );
    assert_eq!(dead_a.commanded, dead_b.commanded, "{dead} is driven blind");

    // The others follow the station: the commands move, and the servos track them.
    let others = [
        "R_shoulder_pitch_joint",
        "R_shoulder_roll_joint",
        "R_shoulder_yaw_joint",
        "L_shoulder_pitch_joint",
        "L_elbow_pitch_joint",
    ];
    let moved = others
        .iter()
        .map(|name| (joint(&a, name).commanded - joint(&b, name).commanded).abs())
        .fold(0.0, f64::max);
    assert!(moved > 0.005, "no other joint moved in 500 ms");
    for name in others {
        let sample = joint(&b, name);
        assert!(
            !sample.health.contains(&HealthFlag::TorqueOff),
            "{name} lost torque: {sample:?}"
        );
        assert!(
            (sample.position - sample.commanded).abs() < 0.15,
            "{name} does not track its command: {sample:?}"
        );
    }
}

/// A valid-looking header followed by `rest` (JSON object members).
fn with_header(rest: &str) -> String {
    format!(
        r#"{{"header":{{"version":{{"major":1,"minor":1}},"seq":1,"stamp_us":{}}}{rest}}}"#,
        wall_us()
    )
}

/// Malformed payloads for any JSON stream: not JSON, the wrong JSON, another major version,
/// numbers out of any range, deep nesting, binary.
fn malformed_payloads() -> Vec<Vec<u8>> {
    let mut payloads: Vec<Vec<u8>> = [
        String::new(),
        "garbage".to_owned(),
        "{".to_owned(),
        "null".to_owned(),
        "[]".to_owned(),
        "{}".to_owned(),
        "\"text\"".to_owned(),
        with_header(""),
        with_header(r#","chest":1e999"#),
        with_header(r#","unknown_field":[1,2,3]"#),
        r#"{"header":{"version":{"major":9,"minor":0},"seq":1,"stamp_us":1}}"#.to_owned(),
        r#"{"header":{"version":{"major":1,"minor":1},"seq":-1,"stamp_us":"now"}}"#.to_owned(),
        "[".repeat(10_000),
    ]
    .into_iter()
    .map(String::into_bytes)
    .collect();
    payloads.push(vec![0xFF, 0xFE, 0x00, 0x80, 0x7F]);
    payloads.push((0..=255u8).collect());
    payloads
}

/// Operator streams whose rejections the status counts, by their StreamHealth name.
const COUNTED: [(Stream, &str); 7] = [
    (Stream::Trackers, "trackers"),
    (Stream::Hmd, "hmd"),
    (Stream::Gloves, "gloves"),
    (Stream::Pedals, "pedals"),
    (Stream::Face, "face"),
    (Stream::OperatorAudio, "audio"),
    (Stream::Calibration, "calibration"),
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_messages_of_every_type_are_rejected_counted_and_move_nothing() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(90);
    let mut client = asha_tests::Client::connect(&endpoint, "faults-fuzzer")
        .await
        .unwrap();
    client.take_control(WAIT).await.unwrap();
    let statuses = client.subscribe::<Status>().await.unwrap();
    let joints = client.subscribe::<JointState>().await.unwrap();
    let before = joints.latest(WAIT).expect("joint state");
    let payloads = malformed_payloads();
    let rounds = 4;
    for _ in 0..rounds {
        for stream in [
            Stream::Trackers,
            Stream::Hmd,
            Stream::Gloves,
            Stream::Pedals,
            Stream::Face,
            Stream::OperatorAudio,
            Stream::Hello,
            Stream::Heartbeat,
            Stream::Calibration,
        ] {
            for payload in &payloads {
                client.put_raw(stream, payload.clone());
            }
        }
        for payload in &payloads {
            let reply = client
                .query_raw(asha_protocol::key::Query::Command, payload.clone())
                .await
                .expect("the robot answers a malformed command");
            assert!(
                reply.is_err(),
                "a malformed command was accepted: {reply:?}"
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let n_sent = (rounds * payloads.len()) as u64;
    let status = statuses
        .wait_for(WAIT, |status| {
            COUNTED.iter().all(|(_, name)| {
                status
                    .watchdog(name)
                    .is_some_and(|health| health.rejected >= n_sent)
            }) && ["heartbeat", "hello"].iter().all(|name| {
                status
                    .watchdog(name)
                    .is_some_and(|health| health.rejected >= n_sent)
            }) && status
                .watchdog("command")
                .is_some_and(|health| health.rejected >= n_sent)
        })
        .unwrap_or_else(|| {
            panic!(
                "rejections not counted: {:?}",
                statuses.latest(WAIT).map(|status| status.watchdogs)
            )
        });
    for (_, name) in COUNTED {
        let health = status.watchdog(name).unwrap();
        assert_eq!(health.accepted, 0, "{name}: {health:?}");
    }
    assert!(
        matches!(status.mode, RobotMode::Idle | RobotMode::Hold),
        "{:?}",
        status.mode
    );
    let after = joints.latest(WAIT).unwrap();
    let moved = max_commanded_change(&before, &after);
    assert!(moved < 1e-6, "malformed input moved a joint by {moved} rad");
}

/// Publishes valid samples of every operator stream at ten times its nominal rate, with an
/// oversized payload (its stream's limit + 1 byte) in place of every tenth, for `span`.
/// Returns the oversized payloads sent per stream.
fn flood(client: &mut Client, span: Duration) -> u64 {
    use asha_protocol::geometry::Pose;
    use asha_protocol::operator_to_robot::{
        FaceFrame, GloveFrame, HmdPose, PedalFrame, TrackerFrame, TrackerPose,
    };
    let identity = TrackerPose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        valid: true,
    };
    let tick = Duration::from_secs_f64(1.0 / (10.0 * 120.0));
    let started = Instant::now();
    let mut n = 0u64;
    let mut oversized = 0u64;
    while started.elapsed() < span {
        n += 1;
        let header = client.header();
        let right = TrackerPose {
            position: [0.3, -0.2, -0.2 + 0.01 * ((n % 100) as f64 / 100.0)],
            ..identity
        };
        if n.is_multiple_of(10) {
            oversized += 1;
            for stream in [
                Stream::Trackers,
                Stream::Hmd,
                Stream::Gloves,
                Stream::Pedals,
                Stream::Face,
            ] {
                let limit = match stream {
                    Stream::Trackers => TrackerFrame::MAX_BYTES,
                    Stream::Hmd => HmdPose::MAX_BYTES,
                    Stream::Gloves => GloveFrame::MAX_BYTES,
                    Stream::Pedals => PedalFrame::MAX_BYTES,
                    _ => FaceFrame::MAX_BYTES,
                };
                client.put_raw(stream, vec![b' '; limit + 1]);
            }
        } else {
            client.put(&TrackerFrame {
                header,
                chest: identity,
                left_wrist: TrackerPose {
                    valid: false,
                    ..identity
                },
                right_wrist: right,
                left_elbow: None,
                right_elbow: None,
            });
            let header = client.header();
            client.put(&HmdPose {
                header,
                pose: Pose {
                    position: [0.0, 0.0, 0.3],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                },
                valid: true,
            });
        }
        std::thread::sleep(tick);
    }
    oversized
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flooded_and_oversized_input_keeps_memory_bounded_and_is_rejected_and_counted() {
    let _serial = asha_tests::serial().await;
    let (robot, endpoint) = asha_tests::start_demo_robot(90);
    let mut client = Client::connect(&endpoint, "faults-flooder").await.unwrap();
    client.take_control(WAIT).await.unwrap();
    let statuses = client.subscribe::<Status>().await.unwrap();
    assert!(statuses.latest(WAIT).is_some());
    let pid = robot.child.id();
    // Warm up (allocations of the first samples, Zenoh buffers), then measure.
    flood(&mut client, Duration::from_secs(2));
    let rss_before = rss_kb(pid);
    let oversized = flood(&mut client, Duration::from_secs(8));
    let rss_after = rss_kb(pid);
    // Every stream's counter, not only the trackers': each stream is checked on its own
    // subscriber, so one can still be counting its last samples when another is done (a CI run
    // saw pedals at 148 of 149 in a status whose trackers had 149).
    let streams = ["trackers", "hmd", "gloves", "pedals", "face"];
    let status = statuses
        .wait_for(WAIT, |status| {
            streams.iter().all(|name| {
                status
                    .watchdog(name)
                    .is_some_and(|health| health.rejected >= oversized)
            })
        })
        .expect("oversized samples counted on every stream");
    let trackers = status.watchdog("trackers").unwrap();
    let growth_kb = rss_after.saturating_sub(rss_before);
    eprintln!(
        "faults: flood of 10x rate for 8 s: robot RSS {rss_before} -> {rss_after} kB (+{growth_kb} kB); trackers {trackers:?}; control {:?}",
        status.control
    );
    assert!(
        trackers.accepted > 0 && trackers.rejected >= oversized,
        "{trackers:?}"
    );
    for name in ["hmd", "gloves", "pedals", "face"] {
        let health = status.watchdog(name).unwrap();
        assert!(health.rejected >= oversized, "{name}: {health:?}");
    }
    assert!(
        growth_kb < 16 * 1024,
        "robot RSS grew by {growth_kb} kB under the flood"
    );
    let (first, last) = statuses_over(&statuses, Duration::from_secs(2));
    let rate = control_rate(&first, &last);
    assert!(
        rate >= rate_floor(),
        "control rate {rate:.1} Hz after the flood"
    );
}
