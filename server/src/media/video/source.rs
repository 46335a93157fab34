//! Frame sources behind one narrow trait: the synthetic [`pattern`](super::pattern) camera and
//! V4L2 devices ([`super::v4l2`], cargo feature `v4l2`, Linux; without it a `v4l2` camera
//! reports "built without v4l2" and the robot runs without it).

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::clock::Clock;
use crate::media::settings::{CameraSettings, CameraSource};

use super::frame::I420Frame;
use super::pattern::PatternScene;

/// Why a camera gives no frames.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// The device node does not exist.
    #[error("camera {camera}: device {device} not found (is the camera plugged in?)")]
    DeviceMissing {
        /// Camera name.
        camera: String,
        /// Device path.
        device: String,
    },
    /// The device is there but cannot give the configured stream (or stopped giving it).
    #[error("camera {camera}: device {device}: {message}")]
    Device {
        /// Camera name.
        camera: String,
        /// Device path.
        device: String,
        /// What failed, with the system's answer.
        message: String,
    },
    /// The source kind needs a cargo feature this build lacks.
    #[error(
        "camera {camera}: source {source_kind} ({device}): this asha-server was built without v4l2 (cargo feature `v4l2`, Linux only; docs/media.md)"
    )]
    NotBuilt {
        /// Camera name.
        camera: String,
        /// Source kind.
        source_kind: &'static str,
        /// Device path.
        device: String,
    },
}

impl CaptureError {
    /// Whether the camera cannot go on (the device is gone or was never usable), as opposed to
    /// one bad frame.
    pub fn is_fatal(&self) -> bool {
        match self {
            CaptureError::Device { message, .. } => {
                !(message.starts_with("frame ") || message.starts_with("driver returned"))
            }
            _ => true,
        }
    }
}

/// A camera: waits (a bounded time) for its next frame and writes it into `frame`.
pub trait Capture: Send {
    /// The next frame (capture time and counter set): `Ok(true)` when `frame` holds a new
    /// picture, `Ok(false)` when none came within the source's wait (the caller looks at its
    /// stop flag and asks again).
    fn next(&mut self, frame: &mut I420Frame) -> Result<bool, CaptureError>;
    /// The synthetic scene, for sources that can also give depth.
    fn scene(&self) -> Option<PatternScene>;
}

/// The pattern camera, paced at its frame rate on the wall clock.
pub struct PatternCapture {
    scene: PatternScene,
    clock: Arc<dyn Clock>,
    period: Duration,
    next_due: Option<Instant>,
    counter: u32,
}

impl Capture for PatternCapture {
    fn next(&mut self, frame: &mut I420Frame) -> Result<bool, CaptureError> {
        let now = Instant::now();
        let due = self.next_due.unwrap_or(now);
        if due > now {
            std::thread::sleep(due - now);
        }
        // A late frame does not make the next ones early: never more than one period behind.
        let after = Instant::now();
        self.next_due = Some(if after > due + self.period {
            after + self.period
        } else {
            due + self.period
        });
        self.counter = self.counter.wrapping_add(1);
        self.scene.render(self.counter, self.clock.wall_us(), frame);
        Ok(true)
    }

    fn scene(&self) -> Option<PatternScene> {
        Some(self.scene.clone())
    }
}

/// Opens the source of `camera`.
pub fn open(
    camera: &CameraSettings,
    clock: Arc<dyn Clock>,
) -> Result<Box<dyn Capture>, CaptureError> {
    match &camera.source {
        CameraSource::Pattern => Ok(Box::new(PatternCapture {
            scene: PatternScene::new(
                usize::from(camera.width),
                usize::from(camera.height),
                camera.layout,
            ),
            clock,
            period: Duration::from_secs_f64(1.0 / camera.fps),
            next_due: None,
            counter: 0,
        })),
        CameraSource::V4l2 { device } => {
            let device_text = device.display().to_string();
            if !device.exists() {
                return Err(CaptureError::DeviceMissing {
                    camera: camera.name.clone(),
                    device: device_text,
                });
            }
            #[cfg(all(feature = "v4l2", target_os = "linux"))]
            {
                let _ = device_text;
                Ok(Box::new(super::v4l2::V4l2Capture::open(
                    camera, device, clock,
                )?))
            }
            #[cfg(not(all(feature = "v4l2", target_os = "linux")))]
            {
                let _ = clock;
                Err(CaptureError::NotBuilt {
                    camera: camera.name.clone(),
                    source_kind: "v4l2",
                    device: device_text,
                })
            }
        }
    }
}
