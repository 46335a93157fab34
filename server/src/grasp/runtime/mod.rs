//! Live grasp detection (feature `grasp`; docs/grasp.md §8): a `grasp` worker thread takes the
//! newest depth frame of the configured camera from its in-process tap
//! ([`crate::media::video::depth_tap`]), runs the detector at most `rate_hz` times a second,
//! converts the grasps to 3D (camera frame, and robot frame through the URDF chain from the root
//! link to the camera's optical frame at the newest measured joint positions) and publishes
//! `robot/grasp`. The control thread never waits for it: the worker only reads the telemetry's
//! latest joint state and the camera's tap, and nothing waits on the worker.
//!
//! [`mod@detections`] is the pure part.

pub mod detections;

#[cfg(test)]
mod tests;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use asha_grasp::GraspDetector;
use asha_protocol::Header;
use asha_protocol::robot_to_operator::{GraspDetections, GraspDetectorInfo, ImageSize, JointState};

use crate::clock::Clock;
use crate::ik::Chain;
use crate::media::video::depth_tap::{DepthTap, TappedDepth};
use detections::{CameraPose, Selection, depth_image, detections};

use super::settings::GraspSettings;

const POLL: Duration = Duration::from_millis(100);

/// Where the worker's messages go (a Zenoh publisher on `robot/grasp`, or a test's sink).
pub trait GraspSink: Send {
    /// Publishes one encoded [`GraspDetections`].
    fn publish(&mut self, bytes: Vec<u8>) -> anyhow::Result<()>;
}

/// The worker's counters.
#[derive(Debug, Default)]
pub struct GraspCounters {
    /// Detector runs.
    pub inferences: AtomicU64,
    /// Runs or publishes that failed.
    pub failures: AtomicU64,
    /// Messages published.
    pub published: AtomicU64,
    /// Detection time of all runs, µs.
    pub total_us: AtomicU64,
    /// Detection time of the last run, µs.
    pub last_us: AtomicU64,
}

impl GraspCounters {
    /// One line for the log.
    pub fn summary(&self, tap: &DepthTap) -> String {
        let inferences = self.inferences.load(Ordering::Relaxed);
        let (offered, dropped) = tap.counts();
        format!(
            "{inferences} inferences ({:.1} ms mean), {} published, {} failed; {offered} depth frames offered, {dropped} dropped unread",
            self.total_us.load(Ordering::Relaxed) as f64 / 1e3 / inferences.max(1) as f64,
            self.published.load(Ordering::Relaxed),
            self.failures.load(Ordering::Relaxed),
        )
    }
}

/// What the worker needs.
pub struct GraspWorkerParts {
    /// Settings.
    pub settings: GraspSettings,
    /// The detector (weights loaded).
    pub detector: GraspDetector,
    /// The weights file's name, for the messages.
    pub weights_name: String,
    /// The camera's depth tap.
    pub tap: Arc<DepthTap>,
    /// The chain root link → optical frame, when the URDF has one.
    pub chain: Option<Chain>,
    /// The newest measured joint state.
    pub joint_state: Box<dyn Fn() -> Option<JointState> + Send>,
    /// The sink.
    pub sink: Box<dyn GraspSink>,
    /// Wall clock for the headers.
    pub clock: Arc<dyn Clock>,
    /// Counters.
    pub counters: Arc<GraspCounters>,
}

/// The running worker; stops on drop.
pub struct GraspWorker {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// Its counters.
    pub counters: Arc<GraspCounters>,
    tap: Arc<DepthTap>,
}

impl GraspWorker {
    /// Spawns the `grasp` thread.
    pub fn spawn(parts: GraspWorkerParts) -> anyhow::Result<GraspWorker> {
        let stop = Arc::new(AtomicBool::new(false));
        let counters = parts.counters.clone();
        let tap = parts.tap.clone();
        let thread = std::thread::Builder::new()
            .name("grasp".to_owned())
            .spawn({
                let stop = stop.clone();
                move || run(parts, &stop)
            })
            .context("spawning the grasp thread")?;
        Ok(GraspWorker {
            stop,
            thread: Some(thread),
            counters,
            tap,
        })
    }

    /// Stops and joins the thread, logging the counters.
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
            tracing::info!("robot/grasp: {}", self.counters.summary(&self.tap));
        }
    }
}

impl Drop for GraspWorker {
    fn drop(&mut self) {
        self.stop();
    }
}

fn run(mut parts: GraspWorkerParts, stop: &AtomicBool) {
    let period = Duration::from_secs_f64(1.0 / parts.settings.rate_hz);
    let mut next = Instant::now();
    let mut seq = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now < next {
            std::thread::sleep((next - now).min(POLL));
            continue;
        }
        let Some(depth) = parts.tap.take(POLL) else {
            continue;
        };
        next = Instant::now() + period;
        let started = Instant::now();
        let message = detect(&parts, &depth, seq);
        let elapsed_us = started.elapsed().as_micros() as u64;
        parts.counters.inferences.fetch_add(1, Ordering::Relaxed);
        parts
            .counters
            .total_us
            .fetch_add(elapsed_us, Ordering::Relaxed);
        parts.counters.last_us.store(elapsed_us, Ordering::Relaxed);
        let published = message.and_then(|mut message| {
            message.detector.inference_ms = elapsed_us as f64 / 1e3;
            message.header = Header::new(seq, parts.clock.wall_us());
            let bytes = asha_protocol::encode(&message).context("encoding robot/grasp")?;
            parts.sink.publish(bytes)
        });
        match published {
            Ok(()) => {
                seq += 1;
                parts.counters.published.fetch_add(1, Ordering::Relaxed);
            }
            Err(error) => {
                if parts.counters.failures.fetch_add(1, Ordering::Relaxed) < 5 {
                    tracing::warn!("robot/grasp: {error:#}");
                }
            }
        }
    }
}

/// One frame's message (header and timing filled in by the caller).
fn detect(
    parts: &GraspWorkerParts,
    depth: &TappedDepth,
    seq: u64,
) -> anyhow::Result<GraspDetections> {
    let frame = &depth.frame;
    let image = depth_image(frame.width, frame.height, &frame.mm);
    let grasps = parts
        .detector
        .detect(&image, None)
        .context("running the grasp detector")?;
    let joint_state = (parts.joint_state)();
    let pose = parts
        .chain
        .as_ref()
        .and_then(|chain| camera_pose(chain, joint_state.as_ref()?, &parts.settings.robot_frame));
    let selection = Selection {
        max_grasps: parts.settings.max_grasps,
        min_quality: parts.settings.min_quality,
    };
    Ok(GraspDetections {
        header: Header::new(seq, frame.stamp_us),
        camera: parts.settings.camera.clone(),
        frame_stamp_us: frame.stamp_us,
        frame_seq: depth.seq,
        image: ImageSize {
            width: frame.width as u32,
            height: frame.height as u32,
        },
        grasps: detections(&grasps, &image, depth.intrinsics, pose.as_ref(), selection),
        detector: GraspDetectorInfo {
            weights: parts.weights_name.clone(),
            inference_ms: 0.0,
        },
    })
}

/// The optical frame's pose in the robot frame at the measured positions of the chain's joints
/// (none when the joint state lacks one of them).
pub fn camera_pose(chain: &Chain, joint_state: &JointState, frame: &str) -> Option<CameraPose> {
    let q: Option<Vec<f64>> = chain
        .joint_names()
        .iter()
        .map(|name| {
            joint_state
                .joints
                .iter()
                .find(|joint| &joint.name == name)
                .map(|joint| joint.position)
        })
        .collect();
    let camera_to_robot = chain.fk(&q?).ok()?;
    Some(CameraPose {
        frame: frame.to_owned(),
        camera_to_robot,
    })
}

impl GraspSink for crate::transport::StreamPublisher {
    fn publish(&mut self, bytes: Vec<u8>) -> anyhow::Result<()> {
        self.put(bytes)
    }
}

/// Starts live detection per `settings` on `media`'s camera, publishing through `session`
/// (none, logged, when the camera is not running).
pub async fn start(
    settings: &GraspSettings,
    urdf: &str,
    media: &crate::media::MediaHandle,
    session: &zenoh::Session,
    keys: &asha_protocol::KeySpace,
    latest: tokio::sync::watch::Receiver<crate::telemetry::Latest>,
    clock: Arc<dyn Clock>,
) -> anyhow::Result<Option<GraspWorker>> {
    let bytes = settings
        .weights
        .read()
        .with_context(|| format!("reading grasp weights {}", settings.weights.name()))?;
    let model = asha_grasp::GgrCnn::from_bytes(&bytes)
        .with_context(|| format!("loading grasp weights {}", settings.weights.name()))?;
    let Some(tap) = media.depth_tap(&settings.camera) else {
        tracing::error!(
            camera = %settings.camera,
            "grasp detection off: the camera is not running"
        );
        return Ok(None);
    };
    let chain = match Chain::from_urdf_str(urdf, &settings.robot_frame, &settings.camera_link) {
        Ok(chain) => Some(chain),
        Err(error) => {
            tracing::warn!("grasp_robot poses off: {error}");
            None
        }
    };
    let stream = asha_protocol::key::Stream::Grasp;
    let sink = crate::transport::declare_publisher(session, keys.stream(stream), stream).await?;
    let worker = GraspWorker::spawn(GraspWorkerParts {
        settings: settings.clone(),
        detector: GraspDetector::new(model),
        weights_name: settings.weights.name(),
        tap,
        chain,
        joint_state: Box::new(move || latest.borrow().joint_state.clone()),
        sink: Box::new(sink),
        clock,
        counters: Arc::new(GraspCounters::default()),
    })?;
    tracing::info!(
        camera = %settings.camera,
        rate_hz = settings.rate_hz,
        weights = %settings.weights.name(),
        "grasp detection publishing on robot/grasp"
    );
    Ok(Some(worker))
}
