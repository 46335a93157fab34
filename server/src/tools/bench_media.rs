//! `asha-server bench-media`: the camera path end to end, and what it costs the control loop.
//!
//! Runs [`bench_runtime`](super::bench_runtime) twice on the emulated robot with the scripted
//! operator in a separate `asha-operator` process: first with no camera (the operator with
//! `--no-video`), then with the demo's pattern camera (`head_stereo`, 2 × 1280×720 side by
//! side, 30 fps, 6 Mbit/s) decoded by that operator process. Reports the glass-to-glass latency
//! (capture time from the frame stamp in the decoded pixels → decoded at the operator, same
//! clock), encode and decode times, CPU per thread, and the control loop's period jitter and
//! input → write latency with media off and on.

use std::path::PathBuf;
use std::time::Duration;

use super::bench_runtime::{RuntimeBenchOptions, ThreadOverrides, run as run_runtime};

fn stage(report: &serde_json::Value, name: &str) -> serde_json::Value {
    report["latency"][name].clone()
}

fn ratio(on: &serde_json::Value, off: &serde_json::Value, name: &str) -> serde_json::Value {
    match (
        on["latency"][name]["p99_us"].as_f64(),
        off["latency"][name]["p99_us"].as_f64(),
    ) {
        (Some(on), Some(off)) if off > 0.0 => serde_json::json!(on / off),
        _ => serde_json::Value::Null,
    }
}

/// Options of `bench-media`.
#[derive(Debug, Clone, Default)]
pub struct MediaBenchOptions {
    /// Measurement time of each pass.
    pub duration: Duration,
    /// The operator binary (default: next to this executable).
    pub operator: Option<PathBuf>,
    /// Thread placement for both passes instead of the configured one.
    pub threads: ThreadOverrides,
    /// Rounds of (media off, media on), at least 1: the ratios of each round come from passes
    /// run back to back, under the same load.
    pub rounds: usize,
}

/// Runs `rounds` × (media off, media on) and returns the combined JSON report (the video
/// numbers are those of the last pass with media).
pub async fn run(options: MediaBenchOptions) -> anyhow::Result<serde_json::Value> {
    let pass = |media| RuntimeBenchOptions {
        duration: options.duration,
        operator: options.operator.clone(),
        lookahead_steps: None,
        elbow_follow: false,
        best_effort_orientation_m_per_rad: None,
        media,
        grasp: true,
        collision: true,
        dashboard_clients: 0,
        record: false,
        record_to: None,
        threads: options.threads.clone(),
    };
    let mut rounds = Vec::new();
    let mut last = None;
    for _ in 0..options.rounds.max(1) {
        let off = run_runtime(pass(false)).await?;
        let on = run_runtime(pass(true)).await?;
        rounds.push(serde_json::json!({
            "load_average_at_start": off["load_average_at_start"],
            "control_media_off": {
                "period_jitter": stage(&off, "period_jitter"),
                "input_to_write": stage(&off, "input_to_write"),
                "input_to_goal": stage(&off, "input_to_goal"),
            },
            "control_media_on": {
                "period_jitter": stage(&on, "period_jitter"),
                "input_to_write": stage(&on, "input_to_write"),
                "input_to_goal": stage(&on, "input_to_goal"),
            },
            "p99_ratio_on_over_off": {
                "period_jitter": ratio(&on, &off, "period_jitter"),
                "input_to_write": ratio(&on, &off, "input_to_write"),
            },
            "glass_to_glass_ms": on["operator_video"]["cameras"][0]["glass_to_glass_ms"],
            "glass_to_glass_keyframes_ms": on["operator_video"]["cameras"][0]["glass_to_glass_keyframes_ms"],
        }));
        last = Some((off, on));
    }
    let (off, on) = last.expect("at least one round");
    let video = &on["operator_video"]["cameras"][0];
    Ok(serde_json::json!({
        "measured_s_per_run": options.duration.as_secs_f64(),
        "placement": on["placement"],
        "rounds": rounds,
        "video": {
            "glass_to_glass_ms": video["glass_to_glass_ms"],
            "glass_to_glass_keyframes_ms": video["glass_to_glass_keyframes_ms"],
            "encode_ms": on["encode_ms"],
            "decode_ms": video["decode_ms"],
            "decoded": video["decoded"],
            "received": video["received"],
            "keyframes": video["keyframes"],
            "bad_frames": video["bad_frames"],
            "decode_errors": video["decode_errors"],
            "dropped_at_operator": video["dropped"],
            "robot_camera_status": on["cameras"],
        },
        "server_cpu_percent_media_on": on["cpu_percent_of_one_core"],
        "server_cpu_percent_media_off": off["cpu_percent_of_one_core"],
        "operator_cpu_percent_media_on": on["operator_cpu_percent_of_one_core"],
        "operator_cpu_percent_media_off": off["operator_cpu_percent_of_one_core"],
    }))
}
