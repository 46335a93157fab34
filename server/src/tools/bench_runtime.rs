//! `asha-server bench-runtime`: the end-to-end latency benchmark of the robot server.
//!
//! Runs the emulated Open Arms robot in this process and a separate `asha-operator` process
//! publishing the scripted operator at 120 Hz over Zenoh on loopback, then reports, from the
//! server's own windows: operator publish → sync-write bytes written for the bus (wall clock,
//! same machine), control-period jitter, step and IK times, and this process's CPU and RSS.
//! CPU is split by thread: the bus and Maestro workers also run the in-process emulators (their
//! wire-time pacing spins), so their share is reported apart from the server proper.
//! A measuring tool: it reads clocks and `/proc`, and is not part of the control path.

/// The shipped operator configuration the benchmark's station starts from.
const OPERATOR_TOML: &str = include_str!("../../../config/operator.toml");

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use asha_protocol::robot_to_operator::Status;

use crate::app::RobotServer;
use crate::config::robot::RobotConfig;

/// Benchmark options.
#[derive(Debug, Clone)]
pub struct RuntimeBenchOptions {
    /// Measurement time after the warm-up.
    pub duration: Duration,
    /// The operator binary (default: `asha-operator` next to this executable).
    pub operator: Option<PathBuf>,
    /// Overrides `[ik] lookahead_steps`.
    pub lookahead_steps: Option<usize>,
    /// True overrides `[retarget] follow_operator_elbow`.
    pub elbow_follow: bool,
    /// Overrides `[ik] best_effort_orientation_m_per_rad`.
    pub best_effort_orientation_m_per_rad: Option<f64>,
    /// Run the demo's camera and decode it at the operator (false: no camera, `--no-video`).
    pub media: bool,
    /// Self-collision avoidance as configured (false: `[ik] collision` off).
    pub collision: bool,
    /// Run the demo's grasp worker on the camera's depth (false: `[grasp]` off; without the
    /// camera it has nothing to run on either way).
    pub grasp: bool,
    /// WebSocket clients reading the dashboard's live stream at its full rate (0: no dashboard).
    pub dashboard_clients: usize,
    /// Measure twice in the same run: recording off, then the robot recording itself
    /// (`start_recording`, every stream, video included), and report both and their ratio.
    pub record: bool,
    /// Record everything the robot publishes into this MCAP file with `asha-server record`
    /// beside the robot (a separate process, like a recorder on the operator's side).
    pub record_to: Option<PathBuf>,
    /// Thread placement instead of the configured one.
    pub threads: ThreadOverrides,
}

/// How often the soak part of the report samples memory and counters.
const SAMPLE_EVERY: Duration = Duration::from_secs(10);

/// One sample of the soak part: process memory and the robot's counters.
#[derive(Debug, Clone)]
struct SoakSample {
    at_s: f64,
    rss_mb: f64,
    steps: u64,
    trackers_accepted: u64,
    bus_transactions: u64,
    video_published: u64,
}

impl SoakSample {
    fn take(at_s: f64, status: Option<&Status>) -> Self {
        let (rss_mb, _) = rss_mb();
        let steps = status
            .and_then(|status| status.control.as_ref())
            .map_or(0, |control| control.steps);
        let trackers_accepted = status
            .and_then(|status| status.watchdog("trackers"))
            .map_or(0, |health| health.accepted);
        let bus_transactions = status.map_or(0, |status| {
            status.buses.iter().map(|bus| bus.transactions).sum()
        });
        let video_published = status.map_or(0, |status| {
            status.cameras.iter().map(|camera| camera.published).sum()
        });
        Self {
            at_s,
            rss_mb,
            steps,
            trackers_accepted,
            bus_transactions,
            video_published,
        }
    }

    fn counters(&self) -> [(&'static str, u64); 4] {
        [
            ("control_steps", self.steps),
            ("trackers_accepted", self.trackers_accepted),
            ("bus_transactions", self.bus_transactions),
            ("video_published", self.video_published),
        ]
    }
}

/// The soak part of the report: RSS at 1 min and at the end, its growth after the first
/// minute, per-minute rates, and whether every counter only grew (no wrap, no reset) with the
/// time left before it would overflow at its current rate.
fn soak_report(samples: &[SoakSample]) -> serde_json::Value {
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
        return serde_json::Value::Null;
    };
    let at_minute = samples
        .iter()
        .find(|sample| sample.at_s >= 60.0 - 1.0)
        .unwrap_or(first);
    let growth_percent = if at_minute.rss_mb > 0.0 {
        100.0 * (last.rss_mb - at_minute.rss_mb) / at_minute.rss_mb
    } else {
        0.0
    };
    let mut per_minute = Vec::new();
    let mut start = first;
    for sample in samples {
        if sample.at_s - start.at_s >= 60.0 - 1.0 || std::ptr::eq(sample, last) {
            let dt_s = sample.at_s - start.at_s;
            if dt_s > 1.0 {
                per_minute.push(serde_json::json!({
                    "from_s": start.at_s.round(),
                    "to_s": sample.at_s.round(),
                    "control_hz": (sample.steps.saturating_sub(start.steps)) as f64 / dt_s,
                    "trackers_hz": (sample.trackers_accepted.saturating_sub(start.trackers_accepted)) as f64 / dt_s,
                    "bus_transactions_per_s": (sample.bus_transactions.saturating_sub(start.bus_transactions)) as f64 / dt_s,
                    "video_fps": (sample.video_published.saturating_sub(start.video_published)) as f64 / dt_s,
                    "rss_mb": sample.rss_mb,
                }));
            }
            start = sample;
        }
    }
    let monotonic = samples.windows(2).all(|pair| {
        pair[0]
            .counters()
            .iter()
            .zip(pair[1].counters())
            .all(|((_, before), (_, after))| after >= *before)
    });
    let span_s = (last.at_s - first.at_s).max(1e-9);
    let overflow_years: serde_json::Map<String, serde_json::Value> = first
        .counters()
        .iter()
        .zip(last.counters())
        .map(|((name, before), (_, after))| {
            let per_s = after.saturating_sub(*before) as f64 / span_s;
            let years = if per_s > 0.0 {
                (u64::MAX - after) as f64 / per_s / (365.25 * 86_400.0)
            } else {
                f64::INFINITY
            };
            ((*name).to_owned(), serde_json::json!(years))
        })
        .collect();
    serde_json::json!({
        "samples": samples.len(),
        "rss_mb_at_1_min": at_minute.rss_mb,
        "rss_mb_at_end": last.rss_mb,
        "rss_growth_percent_after_1_min": growth_percent,
        "per_minute": per_minute,
        "counters_monotonic": monotonic,
        "years_to_counter_overflow": overflow_years,
    })
}

/// Overrides of `[control] cpu`, `[control] realtime_priority` and `[media] cpus` for a run.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ThreadOverrides {
    /// `[control] cpu` (`Some(None)`: not pinned).
    pub control_cpu: Option<Option<usize>>,
    /// `[control] realtime_priority`.
    pub realtime_priority: Option<u8>,
    /// `[media] cpus`.
    pub media_cpus: Option<Vec<usize>>,
}

impl ThreadOverrides {
    fn apply(&self, config: &mut RobotConfig) {
        if let Some(cpu) = self.control_cpu {
            config.control.cpu = cpu;
        }
        if let Some(priority) = self.realtime_priority {
            config.control.realtime_priority = priority;
        }
        if let Some(cpus) = &self.media_cpus {
            config.media.cpus = cpus.clone();
        }
    }
}

/// The 1-, 5- and 15-minute load averages (`/proc/loadavg`), for the report.
pub(crate) fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut fields = text.split_whitespace().map(str::parse::<f64>);
    Some([
        fields.next()?.ok()?,
        fields.next()?.ok()?,
        fields.next()?.ok()?,
    ])
}

/// Frames the benchmark's dashboard clients received.
#[derive(Debug, Default)]
struct ClientCounts {
    frames: std::sync::atomic::AtomicU64,
    bytes: std::sync::atomic::AtomicU64,
    failed: std::sync::atomic::AtomicU64,
}

/// Connects `n` WebSocket clients to the dashboard's `/ws` and reads every frame until
/// `stop` is cancelled.
fn spawn_dashboard_clients(
    n: usize,
    address: std::net::SocketAddr,
    token: &str,
    counts: std::sync::Arc<ClientCounts>,
    stop: tokio_util::sync::CancellationToken,
) {
    use futures_util::StreamExt as _;
    use std::sync::atomic::Ordering;
    use tokio_tungstenite::tungstenite::client::IntoClientRequest as _;
    for _ in 0..n {
        let (counts, stop) = (counts.clone(), stop.clone());
        let url = format!("ws://{address}/ws");
        let bearer = format!("Bearer {token}");
        tokio::spawn(async move {
            let Ok(mut request) = url.into_client_request() else {
                counts.failed.fetch_add(1, Ordering::Relaxed);
                return;
            };
            if let Ok(value) = bearer.parse() {
                request.headers_mut().insert("authorization", value);
            }
            let Ok((mut socket, _)) = tokio_tungstenite::connect_async(request).await else {
                counts.failed.fetch_add(1, Ordering::Relaxed);
                return;
            };
            loop {
                tokio::select! {
                    () = stop.cancelled() => break,
                    message = socket.next() => match message {
                        Some(Ok(message)) => {
                            counts.frames.fetch_add(1, Ordering::Relaxed);
                            counts.bytes.fetch_add(message.len() as u64, Ordering::Relaxed);
                        }
                        _ => break,
                    },
                }
            }
        });
    }
}

/// CPU seconds per thread group of this process (from `/proc/self/task/*/stat`, in the
/// kernel's clock ticks).
pub(crate) fn thread_cpu() -> BTreeMap<String, f64> {
    process_thread_cpu(procfs::process::Process::myself())
}

/// CPU seconds per thread group of process `process`.
fn process_thread_cpu(
    process: procfs::ProcResult<procfs::process::Process>,
) -> BTreeMap<String, f64> {
    let mut totals = BTreeMap::new();
    let ticks_per_s = procfs::ticks_per_second() as f64;
    let Ok(tasks) = process.and_then(|process| process.tasks()) else {
        return totals;
    };
    for task in tasks.flatten() {
        let Ok(stat) = task.stat() else {
            continue;
        };
        let group = if stat.comm.starts_with("bus-") || stat.comm == "maestro" {
            "bus workers + emulators".to_owned()
        } else if stat.comm == "control"
            || stat.comm == "telemetry"
            || stat.comm.starts_with("video-")
            || stat.comm.starts_with("recorder")
            || stat.comm == "grasp"
        {
            stat.comm.clone()
        } else {
            "zenoh + tokio + other".to_owned()
        };
        *totals.entry(group).or_insert(0.0) += (stat.utime + stat.stime) as f64 / ticks_per_s;
    }
    totals
}

/// The grasp worker's (inferences, detection µs, published, failed) so far; none when it is off.
fn grasp_counts(server: &RobotServer) -> Option<(u64, u64, u64, u64)> {
    #[cfg(feature = "grasp")]
    {
        server.grasp.as_ref().map(|worker| {
            let counters = &worker.counters;
            let load = |counter: &std::sync::atomic::AtomicU64| {
                counter.load(std::sync::atomic::Ordering::Relaxed)
            };
            (
                load(&counters.inferences),
                load(&counters.total_us),
                load(&counters.published),
                load(&counters.failures),
            )
        })
    }
    #[cfg(not(feature = "grasp"))]
    {
        let _ = server;
        None
    }
}

/// Resident set size and its peak (MB), from `/proc/self/status`.
fn rss_mb() -> (f64, f64) {
    let Ok(status) = procfs::process::Process::myself().and_then(|process| process.status()) else {
        return (0.0, 0.0);
    };
    let mb = |kb: Option<u64>| kb.map_or(0.0, |kb| kb as f64 / 1024.0);
    (mb(status.vmrss), mb(status.vmhwm))
}

/// Writes the shipped `config/operator.toml` (compiled in) to a temporary file for a spawned
/// `asha-operator`, so a benchmark works from any directory; the caller removes it.
pub(crate) fn operator_config_file(bench: &str) -> anyhow::Result<std::path::PathBuf> {
    let path = std::env::temp_dir().join(format!(
        "asha-bench-{bench}-operator-{}.toml",
        std::process::id()
    ));
    std::fs::write(&path, OPERATOR_TOML).context("writing the operator config")?;
    Ok(path)
}

pub(crate) fn free_endpoint() -> anyhow::Result<String> {
    crate::transport::free_loopback_endpoint().context("binding a loopback port")
}

/// Counts of the robot's IK reports: per arm, active steps and how many met the tight stage or
/// were jump-limited.
#[derive(Debug, Default, Clone)]
struct IkCounts {
    active: [u64; 2],
    tight: [u64; 2],
    limited: [u64; 2],
    collision_limited: [u64; 2],
    /// Smallest reported distance of the closest checked pair (metres), per arm.
    closest_m: [Option<f64>; 2],
    /// Position and orientation errors of the active reports that missed the tight stage.
    misses: [Vec<(f64, f64)>; 2],
}

/// Subscribes, over its own Zenoh session (the transport's), to the robot's `robot/ik` stream
/// and counts stages.
async fn watch_ik(
    endpoint: &str,
    robot: &asha_protocol::RobotId,
    counts: std::sync::Arc<std::sync::Mutex<IkCounts>>,
) -> anyhow::Result<crate::transport::StreamWatcher> {
    use asha_protocol::key::KeySpace;
    use asha_protocol::robot_to_operator::IkStatus;
    // It only connects: the default settings would also listen on the demo's 7447.
    let settings = crate::transport::ZenohSettings {
        connect: vec![endpoint.to_owned()],
        listen: Vec::new(),
        ..crate::transport::ZenohSettings::default()
    };
    let keys = KeySpace::new(robot.clone());
    crate::transport::watch_stream(&settings, &keys, move |status: IkStatus| {
        let Ok(mut counts) = counts.lock() else {
            return;
        };
        for (arm_idx, arm) in [&status.left, &status.right].into_iter().enumerate() {
            if arm.active {
                counts.active[arm_idx] += 1;
                counts.tight[arm_idx] += u64::from(arm.stage == crate::ik::Stage::Tight.as_u8());
                counts.limited[arm_idx] += u64::from(arm.limited);
                counts.collision_limited[arm_idx] += u64::from(arm.collision_limited);
                if let Some(distance) = arm.closest_distance_m {
                    let closest = &mut counts.closest_m[arm_idx];
                    *closest = Some(closest.map_or(distance, |c: f64| c.min(distance)));
                }
                if arm.stage != crate::ik::Stage::Tight.as_u8() {
                    counts.misses[arm_idx].push((arm.position_error_m, arm.orientation_error_rad));
                }
            }
        }
    })
    .await
}

/// The stages compared with recording off and on: p99 and max, µs.
fn stage_numbers(status: Option<&Status>) -> serde_json::Value {
    let Some(status) = status else {
        return serde_json::Value::Null;
    };
    status
        .latency
        .iter()
        .filter(|stage| matches!(
                stage.stage.as_str(),
                "period_jitter" | "input_to_write" | "input_to_goal" | "step"
            ))
        .map(|stage| {
            (
                stage.stage.clone(),
                serde_json::json!({ "p50_us": stage.p50_us, "p99_us": stage.p99_us, "max_us": stage.max_us }),
            )
        })
        .collect::<serde_json::Map<_, _>>()
        .into()
}

fn p99(status: Option<&Status>, stage: &str) -> Option<f64> {
    status?
        .latency
        .iter()
        .find(|entry| entry.stage == stage)
        .map(|entry| entry.p99_us)
}

/// After the first phase (recording off, `duration` since `off_start`): the robot records
/// itself for another `duration`; both phases' control-loop numbers (each the status's window
/// of the last 2048 samples, about 10 s at 200 Hz), their ratio, the recorder's drops, CPU and
/// file size.
async fn measure_recording(
    server: &RobotServer,
    duration: Duration,
    record_dir: &std::path::Path,
    cpu_off_start: BTreeMap<String, f64>,
    off_start: Instant,
) -> serde_json::Value {
    let decode = |bytes: Vec<u8>| asha_protocol::decode::<Status>(&bytes).ok();
    let off = decode(server.replies_status());
    let cpu_off_end = thread_cpu();
    let off_s = off_start.elapsed().as_secs_f64();
    let total = |start: &BTreeMap<String, f64>, end: &BTreeMap<String, f64>| -> f64 {
        end.iter()
            .map(|(group, end)| end - start.get(group).copied().unwrap_or(0.0))
            .sum()
    };
    let cpu_off = 100.0 * total(&cpu_off_start, &cpu_off_end) / off_s;
    let started = server.hub.recording.start(Some("bench-record"));
    let on_start = Instant::now();
    tokio::time::sleep(duration).await;
    let on = decode(server.replies_status());
    let cpu_on_end = thread_cpu();
    let on_s = on_start.elapsed().as_secs_f64();
    let cpu_on = 100.0 * total(&cpu_off_end, &cpu_on_end) / on_s;
    let recorder_cpu: f64 = cpu_on_end
        .iter()
        .filter(|(group, _)| group.starts_with("recorder"))
        .map(|(group, end)| end - cpu_off_end.get(group).copied().unwrap_or(0.0))
        .sum();
    let recorder = on.as_ref().and_then(|status| status.recorder.clone());
    let _ = server.hub.recording.stop();
    let file = started.as_ref().ok().map(|name| record_dir.join(name));
    // The stop finishes the file on its own thread: wait for the size to settle.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let bytes = file
        .as_ref()
        .and_then(|file| std::fs::metadata(file).ok())
        .map_or(0, |metadata| metadata.len());
    let ratio = |stage: &str| match (p99(on.as_ref(), stage), p99(off.as_ref(), stage)) {
        (Some(on), Some(off)) if off > 0.0 => Some(on / off),
        _ => None,
    };
    serde_json::json!({
        "started": started.as_ref().map_or_else(|error| error.to_string(), Clone::clone),
        "off": { "measured_s": off_s, "stages": stage_numbers(off.as_ref()), "cpu_percent_of_one_core": cpu_off },
        "on": { "measured_s": on_s, "stages": stage_numbers(on.as_ref()), "cpu_percent_of_one_core": cpu_on },
        "ratio_on_over_off_p99": {
            "period_jitter": ratio("period_jitter"),
            "input_to_write": ratio("input_to_write"),
            "step": ratio("step"),
        },
        "recorder": recorder,
        "recorder_threads_cpu_percent_of_one_core": 100.0 * recorder_cpu / on_s,
        "file_mb": bytes as f64 / 1e6,
        "mb_per_minute": bytes as f64 / 1e6 / on_s * 60.0,
        "load_average_after": load_average(),
    })
}

/// Runs the benchmark and returns its JSON report.
pub async fn run(options: RuntimeBenchOptions) -> anyhow::Result<serde_json::Value> {
    let endpoint = free_endpoint()?;
    let mut config = RobotConfig::builtin_demo()?;
    let robot_id = config.robot_id.clone();
    config.zenoh.listen = vec![endpoint.clone()];
    if let Some(steps) = options.lookahead_steps {
        config.ik.lookahead_steps = steps;
    }
    config.retarget.follow_operator_elbow |= options.elbow_follow;
    if let Some(weight) = options.best_effort_orientation_m_per_rad {
        config.ik.best_effort_orientation_m_per_rad = weight;
    }
    if !options.media {
        config.media.cameras.clear();
    }
    if !options.media || !options.grasp {
        config.grasp = None;
    }
    if !options.collision {
        config.ik.collision = None;
    }
    let collision_on = config.ik.collision.is_some();
    let record_dir = std::env::temp_dir().join(format!("asha-bench-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&record_dir);
    #[cfg(feature = "record")]
    {
        config.record.dir = record_dir.clone();
    }
    #[cfg(not(feature = "record"))]
    if options.record {
        anyhow::bail!("--record: this asha-server was built without the `record` feature");
    }
    let phases: u32 = if options.record { 2 } else { 1 };
    options.threads.apply(&mut config);
    let placement = serde_json::json!({
        "control_cpu": config.control.cpu,
        "control_realtime_priority": config.control.realtime_priority,
        "media_cpus": config.media.cpus,
    });
    let load_at_start = load_average();
    let media_report =
        std::env::temp_dir().join(format!("asha-bench-media-{}.json", std::process::id()));
    let _ = std::fs::remove_file(&media_report);
    let video_args: Vec<String> = if options.media {
        vec![
            "--media-report".to_owned(),
            media_report.display().to_string(),
        ]
    } else {
        vec!["--no-video".to_owned()]
    };
    let token = crate::dashboard::settings::generate_token().context("dashboard token")?;
    if options.dashboard_clients > 0 {
        let mut dashboard = crate::dashboard::DashboardSettings::new(std::net::SocketAddr::from((
            [127, 0, 0, 1],
            0,
        )));
        dashboard.tokens.push((
            crate::dashboard::Role::Viewer,
            crate::dashboard::TokenHash::new(&token).context("dashboard token")?,
        ));
        config.dashboard = Some(dashboard);
    }
    let server = RobotServer::start(config, crate::app::shutdown::Shutdown::new()).await?;
    let client_counts = std::sync::Arc::new(ClientCounts::default());
    let stop_clients = tokio_util::sync::CancellationToken::new();
    if let Some(dashboard) = &server.dashboard {
        spawn_dashboard_clients(
            options.dashboard_clients,
            dashboard.local_addr,
            &token,
            client_counts.clone(),
            stop_clients.clone(),
        );
    }
    let operator = match options.operator {
        Some(path) => path,
        None => std::env::current_exe()?.with_file_name("asha-operator"),
    };
    let operator_config = operator_config_file("runtime")?;
    let total_s = (options.duration * phases + Duration::from_secs(5)).as_secs_f64();
    let mut child = std::process::Command::new(&operator)
        .args(["run", "--config"])
        .arg(&operator_config)
        .args([
            "--connect",
            &endpoint,
            "--robot",
            robot_id.as_str(),
            "--client-id",
            "bench-operator",
        ])
        .args([
            "--source-all",
            "scripted",
            "--script",
            "demo",
            "--no-tui",
            "--duration-s",
            &format!("{total_s}"),
        ])
        .args(&video_args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .with_context(|| {
            format!(
                "starting {} (build it with cargo build --release -p asha-operator)",
                operator.display()
            )
        })?;

    let mut recorder = match &options.record_to {
        Some(file) => Some(
            std::process::Command::new(std::env::current_exe()?)
                .args([
                    "record",
                    "--connect",
                    &endpoint,
                    "--robot",
                    robot_id.as_str(),
                ])
                .arg("--out")
                .arg(file)
                .args(["--duration-s", &format!("{total_s}")])
                .stdin(std::process::Stdio::null())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .context("starting asha-server record")?,
        ),
        None => None,
    };
    let ik_counts = std::sync::Arc::new(std::sync::Mutex::new(IkCounts::default()));
    let watcher = watch_ik(&endpoint, &robot_id, ik_counts.clone()).await?;
    // Warm-up: connect, take control, soft start (2 s).
    tokio::time::sleep(Duration::from_secs(4)).await;
    if let Ok(mut counts) = ik_counts.lock() {
        *counts = IkCounts::default();
    }
    let child_process = || procfs::process::Process::new(child.id() as i32);
    let media = server.media.handle();
    let _ = media.take_encode_times();
    let frames_start = client_counts
        .frames
        .load(std::sync::atomic::Ordering::Relaxed);
    let bytes_start = client_counts
        .bytes
        .load(std::sync::atomic::Ordering::Relaxed);
    let cpu_start = thread_cpu();
    let operator_cpu_start = process_thread_cpu(child_process());
    let grasp_start = grasp_counts(&server);
    let wall_start = Instant::now();
    let decode_status = |bytes: Vec<u8>| asha_protocol::decode::<Status>(&bytes).ok();
    let mut soak = vec![SoakSample::take(
        0.0,
        decode_status(server.replies_status()).as_ref(),
    )];
    while wall_start.elapsed() < options.duration {
        let left = options.duration.saturating_sub(wall_start.elapsed());
        tokio::time::sleep(left.min(SAMPLE_EVERY)).await;
        soak.push(SoakSample::take(
            wall_start.elapsed().as_secs_f64(),
            decode_status(server.replies_status()).as_ref(),
        ));
    }
    let record_report = if options.record {
        Some(
            measure_recording(
                &server,
                options.duration,
                &record_dir,
                cpu_start.clone(),
                wall_start,
            )
            .await,
        )
    } else {
        None
    };
    let wall_s = wall_start.elapsed().as_secs_f64();
    let grasp_report = grasp_start.zip(grasp_counts(&server)).map(|(start, end)| {
        let inferences = end.0 - start.0;
        serde_json::json!({
            "inferences": inferences,
            "rate_hz": inferences as f64 / wall_s,
            "mean_ms": (end.1 - start.1) as f64 / 1e3 / inferences.max(1) as f64,
            "published": end.2 - start.2,
            "failed": end.3 - start.3,
        })
    });
    let cpu_end = thread_cpu();
    let operator_cpu_end = process_thread_cpu(child_process());
    let encode_ms: Vec<serde_json::Value> = media
        .take_encode_times()
        .into_iter()
        .map(|(camera, times)| {
            let mut times: Vec<f64> = times.into_iter().map(f64::from).collect();
            times.sort_by(f64::total_cmp);
            serde_json::json!({
                "camera": camera,
                "frames": times.len(),
                "p50": crate::telemetry::latency::percentile(&times, 0.5),
                "p99": crate::telemetry::latency::percentile(&times, 0.99),
                "max": times.last(),
            })
        })
        .collect();
    let (rss, peak) = rss_mb();
    let status_bytes = server.replies_status();
    let frames = client_counts
        .frames
        .load(std::sync::atomic::Ordering::Relaxed)
        - frames_start;
    let bytes = client_counts
        .bytes
        .load(std::sync::atomic::Ordering::Relaxed)
        - bytes_start;
    let dashboard_report = server.dashboard.as_ref().map(|dashboard| {
        let live = &dashboard.state.live;
        serde_json::json!({
            "clients": options.dashboard_clients,
            "clients_failed": client_counts.failed.load(std::sync::atomic::Ordering::Relaxed),
            "frames_per_client_per_s": frames as f64 / options.dashboard_clients.max(1) as f64 / wall_s,
            "mb_per_s_all_clients": bytes as f64 / 1e6 / wall_s,
            "frames_dropped_for_slow_clients": live.dropped.load(std::sync::atomic::Ordering::Relaxed),
        })
    });
    stop_clients.cancel();
    let ik = ik_counts
        .lock()
        .map(|counts| counts.clone())
        .unwrap_or_default();
    drop(watcher);
    // The station ends by itself a second later and writes its media report.
    let deadline = Instant::now() + Duration::from_secs(10);
    while options.media && Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let _ = child.kill();
    let _ = child.wait();
    let recording = match (&mut recorder, &options.record_to) {
        (Some(recorder), Some(file)) => {
            let recorder_rss_mb = procfs::process::Process::new(recorder.id() as i32)
                .and_then(|process| process.status())
                .ok()
                .and_then(|status| status.vmrss)
                .map(|kb| kb as f64 / 1024.0);
            // SIGTERM: the recorder closes its file (a kill would leave it unfinished but
            // readable).
            let _ = std::process::Command::new("kill")
                .arg("-TERM")
                .arg(recorder.id().to_string())
                .status();
            let deadline = Instant::now() + Duration::from_secs(10);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = recorder.try_wait() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            let _ = recorder.kill();
            let _ = recorder.wait();
            serde_json::json!({
                "file": file.display().to_string(),
                "mb": std::fs::metadata(file).map(|meta| meta.len() as f64 / 1e6).ok(),
                "recorder_rss_mb": recorder_rss_mb,
            })
        }
        _ => serde_json::Value::Null,
    };
    let operator_video: serde_json::Value = std::fs::read(&media_report)
        .ok()
        .and_then(|bytes| serde_json::from_slice(&bytes).ok())
        .unwrap_or(serde_json::Value::Null);
    let _ = std::fs::remove_file(&media_report);
    let _ = std::fs::remove_file(&operator_config);
    server.shutdown();
    let _ = std::fs::remove_dir_all(&record_dir);

    let status: Status =
        asha_protocol::decode(&status_bytes).context("decoding the final status")?;
    let mut cpu = serde_json::Map::new();
    let mut total = 0.0;
    for (group, end) in &cpu_end {
        let used = end - cpu_start.get(group).copied().unwrap_or(0.0);
        total += used;
        cpu.insert(group.clone(), serde_json::json!(100.0 * used / wall_s));
    }
    let server_only = total
        - cpu
            .get("bus workers + emulators")
            .and_then(|v| v.as_f64())
            .unwrap_or(0.0)
            * wall_s
            / 100.0;
    let latency: serde_json::Map<String, serde_json::Value> = status
        .latency
        .iter()
        .map(|stage| {
            (stage.stage.clone(), serde_json::json!({ "p50_us": stage.p50_us, "p99_us": stage.p99_us, "max_us": stage.max_us }))
        })
        .collect();
    let trackers = status.watchdog("trackers");
    let operator_cpu: serde_json::Map<String, serde_json::Value> = operator_cpu_end
        .iter()
        .map(|(group, end)| {
            let used = end - operator_cpu_start.get(group).copied().unwrap_or(0.0);
            (group.clone(), serde_json::json!(100.0 * used / wall_s))
        })
        .collect();
    let ik_reports: Vec<serde_json::Value> = ["left", "right"]
        .iter()
        .enumerate()
        .map(|(arm_idx, arm)| {
            let active = ik.active[arm_idx].max(1) as f64;
            let spread = |value: fn(&(f64, f64)) -> f64| {
                let mut values: Vec<f64> = ik.misses[arm_idx].iter().map(value).collect();
                values.sort_by(f64::total_cmp);
                serde_json::json!({
                    "p50": crate::telemetry::latency::percentile(&values, 0.5),
                    "p99": crate::telemetry::latency::percentile(&values, 0.99),
                })
            };
            serde_json::json!({
                "arm": arm,
                "active_reports": ik.active[arm_idx],
                "tight_share": ik.tight[arm_idx] as f64 / active,
                "jump_limited_share": ik.limited[arm_idx] as f64 / active,
                "collision_limited_share": ik.collision_limited[arm_idx] as f64 / active,
                "closest_pair_distance_min_m": ik.closest_m[arm_idx],
                "missed_position_error_mm": spread(|(position, _)| position * 1e3),
                "missed_orientation_error_deg": spread(|(_, orientation)| orientation.to_degrees()),
            })
        })
        .collect();
    Ok(serde_json::json!({
        "measured_s": wall_s,
        "placement": placement,
        "collision_avoidance": collision_on,
        "grasp": grasp_report,
        "load_average_at_start": load_at_start,
        "load_average_at_end": load_average(),
        "mode": status.mode,
        "tracker_rate_hz": trackers.map(|w| w.rate_hz),
        "trackers_accepted": trackers.map(|w| w.accepted),
        "latency": latency,
        "cpu_percent_of_one_core": {
            "total": 100.0 * total / wall_s,
            "server_without_bus_workers": 100.0 * server_only / wall_s,
            "by_thread_group": cpu,
        },
        "ik_reports": ik_reports,
        "operator_cpu_percent_of_one_core": operator_cpu,
        "cameras": status.cameras,
        "encode_ms": encode_ms,
        "operator_video": operator_video,
        "dashboard": dashboard_report,
        "record": record_report,
        "load_average": load_average(),
        "rss_mb": rss,
        "peak_rss_mb": peak,
        "soak": soak_report(&soak),
        "recording": recording,
        "buses": status.buses.iter().map(|bus| serde_json::json!({"name": bus.name, "cycle_hz": bus.cycle_hz, "timeouts": bus.timeouts, "retries": bus.retries})).collect::<Vec<_>>(),
    }))
}
