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

use super::bench_runtime::{RuntimeBenchOptions, run as run_runtime};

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

/// Runs both passes and returns the combined JSON report.
pub async fn run(
    duration: Duration,
    operator: Option<PathBuf>,
) -> anyhow::Result<serde_json::Value> {
    let options = |media| RuntimeBenchOptions {
        duration,
        operator: operator.clone(),
        lookahead_steps: None,
        elbow_follow: false,
        best_effort_orientation_m_per_rad: None,
        media,
        dashboard_clients: 0,
        record: false,
        record_to: None,
    };
    let off = run_runtime(options(false)).await?;
    let on = run_runtime(options(true)).await?;
    let video = &on["operator_video"]["cameras"][0];
    Ok(serde_json::json!({
        "measured_s_per_run": duration.as_secs_f64(),
        "video": {
            "glass_to_glass_ms": video["glass_to_glass_ms"],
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
        "control_media_off": {
            "period_jitter": stage(&off, "period_jitter"),
            "input_to_write": stage(&off, "input_to_write"),
        },
        "control_media_on": {
            "period_jitter": stage(&on, "period_jitter"),
            "input_to_write": stage(&on, "input_to_write"),
        },
        "p99_ratio_on_over_off": {
            "period_jitter": ratio(&on, &off, "period_jitter"),
            "input_to_write": ratio(&on, &off, "input_to_write"),
        },
        "server_cpu_percent_media_on": on["cpu_percent_of_one_core"],
        "server_cpu_percent_media_off": off["cpu_percent_of_one_core"],
        "operator_cpu_percent_media_on": on["operator_cpu_percent_of_one_core"],
        "operator_cpu_percent_media_off": off["operator_cpu_percent_of_one_core"],
    }))
}
