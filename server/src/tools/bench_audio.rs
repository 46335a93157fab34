//! `asha-server bench-audio`: audio mouth-to-ear latency through the jitter buffer, robot ↔ a
//! separate `asha-operator` process over loopback (release build).
//!
//! The station sends a tone on `operator/audio` (and plays `robot/audio` into nothing); the
//! robot's playback thread records, per played packet, capture stamp → frame handed to the sink:
//! 20 ms of framing, encode, Zenoh, the jitter buffer and decode. Device buffers are excluded
//! (no sound card), and so is the codec's 6.5 ms algorithmic delay (lookahead), added in the
//! report's `mouth_to_ear_ms` lines. Also reported: encode and decode time per frame and CPU per
//! thread.

use std::time::{Duration, Instant};

use anyhow::Context as _;

use super::bench_runtime::{free_endpoint, thread_cpu};
use crate::app::RobotServer;
use crate::config::robot::RobotConfig;

/// The codec's lookahead (`Application::Voip`), ms.
const LOOKAHEAD_MS: f64 = 6.5;

/// Runs the benchmark for `duration` and returns its JSON report.
pub async fn run(
    duration: Duration,
    operator: Option<std::path::PathBuf>,
) -> anyhow::Result<serde_json::Value> {
    let endpoint = free_endpoint()?;
    let mut config = RobotConfig::builtin_demo()?;
    let robot_id = config.robot_id.clone();
    config.zenoh.listen = vec![endpoint.clone()];
    config.audio.source = "tone:440".to_owned();
    let server = RobotServer::start(config, crate::app::shutdown::Shutdown::new()).await?;
    let operator = match operator {
        Some(path) => path,
        None => std::env::current_exe()?.with_file_name("asha-operator"),
    };
    // The shipped station config, as bench-runtime gives it (server/ has no config/ of its own).
    let operator_config = super::bench_runtime::operator_config_file("audio")?;
    let total_s = (duration + Duration::from_secs(5)).as_secs_f64();
    let mut child = std::process::Command::new(&operator)
        .args(["run", "--config"])
        .arg(&operator_config)
        .args([
            "--connect",
            &endpoint,
            "--robot",
            robot_id.as_str(),
            "--client-id",
            "bench-audio",
            "--source-all",
            "scripted",
            "--source",
            "face=off",
            "--no-tui",
            "--audio-in",
            "tone:300",
            "--audio-out",
            "none",
            "--duration-s",
            &format!("{total_s}"),
        ])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .with_context(|| format!("starting {}", operator.display()))?;
    tokio::time::sleep(Duration::from_secs(4)).await;
    let (outgoing, incoming) = server
        .audio_stats()
        .context("the robot's audio is not running")?;
    let cpu_start = thread_cpu();
    let wall_start = Instant::now();
    tokio::time::sleep(duration).await;
    let wall_s = wall_start.elapsed().as_secs_f64();
    let cpu_end = thread_cpu();
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_file(&operator_config);
    let latency = incoming.latency_ms();
    let encode = outgoing.encode_ms();
    let decode = incoming.decode_ms();
    server.shutdown();
    let mut cpu = serde_json::Map::new();
    for (name, end) in &cpu_end {
        let start = cpu_start.get(name).copied().unwrap_or(0.0);
        cpu.insert(
            name.clone(),
            serde_json::json!((100.0 * (end - start) / wall_s * 10.0).round() / 10.0),
        );
    }
    let round = |value: f64| (value * 1000.0).round() / 1000.0;
    Ok(serde_json::json!({
        "duration_s": round(wall_s),
        "operator_audio_to_robot_sink_ms": {
            "what": "capture stamp of a 20 ms frame to the decoded frame handed to the robot's sink: framing, encode, zenoh loopback, jitter buffer ([audio] jitter_depth_packets, default 1), decode; device buffers excluded",
            "p50": round(latency.p50), "p99": round(latency.p99), "max": round(latency.max),
            "packets": latency.count,
        },
        "mouth_to_ear_ms": {
            "what": "the line above plus the codec's 6.5 ms lookahead",
            "p50": round(latency.p50 + LOOKAHEAD_MS), "p99": round(latency.p99 + LOOKAHEAD_MS),
            "max": round(latency.max + LOOKAHEAD_MS),
            "target_p99": 60.0,
        },
        "robot_encode_ms_per_frame": {"p50": round(encode.p50), "p99": round(encode.p99), "max": round(encode.max)},
        "robot_decode_ms_per_frame": {"p50": round(decode.p50), "p99": round(decode.p99), "max": round(decode.max)},
        "operator_audio": incoming.summary(),
        "robot_audio": outgoing.summary(),
        "robot_cpu_percent_per_thread": cpu,
    }))
}
