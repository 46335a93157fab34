//! Media: cameras (capture, H.264, depth, JPEG preview), audio and lip sync. Everything runs on its own threads; nothing here is on the control thread's path, and
//! the control thread never waits for it.
//!
//! [`Media::start`] opens every `[[camera]]` of `robot.toml`: a camera whose device is missing
//! (or whose source this build lacks) is logged, named in the status and skipped, and the rest
//! of the robot keeps running. `request_keyframe` commands reach the cameras through
//! [`crate::transport::inputs::KeyframeSink`].
//!
//! [`lips`] is pure (viseme estimation from decoded speech); [`audio`] (feature `media`) runs the
//! robot's microphone → Opus → `robot/audio` and `operator/audio` → jitter buffer → speaker, and
//! feeds lip sync into the control thread's latest-value slot.

// Always compiled: `audio::settings` is the `[audio]` table; `audio::robot` needs `media`.
pub mod audio;
pub mod lips;
pub mod settings;
pub mod video;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
#[cfg(feature = "media")]
use std::sync::atomic::Ordering;

use asha_protocol::KeySpace;
use asha_protocol::robot_to_operator::CameraStatus;

use crate::clock::Clock;
use crate::transport::inputs::{KeyframeRefusal, KeyframeSink};
pub use settings::{CameraSettings, CameraSource, MediaSettings};

/// One camera as the status sees it.
#[derive(Debug)]
enum CameraState {
    #[cfg(feature = "media")]
    Running(Arc<video::pipeline::CameraShared>),
    Failed {
        name: String,
        error: String,
    },
}

/// The running cameras; stops their threads on drop.
#[derive(Debug)]
pub struct Media {
    cameras: Arc<Vec<CameraState>>,
    stop: Arc<AtomicBool>,
    #[cfg(feature = "media")]
    threads: Vec<video::pipeline::CameraThreads>,
}

/// A cheap handle for the status and the command path.
#[derive(Debug, Clone)]
pub struct MediaHandle {
    cameras: Arc<Vec<CameraState>>,
}

impl MediaHandle {
    /// Per camera counters (fps and encode time over the time since the previous call).
    pub fn reports(&self) -> Vec<CameraStatus> {
        self.cameras
            .iter()
            .map(|camera| match camera {
                #[cfg(feature = "media")]
                CameraState::Running(shared) => shared.report(),
                CameraState::Failed { name, error } => CameraStatus {
                    name: name.clone(),
                    running: false,
                    captured: 0,
                    published: 0,
                    keyframes: 0,
                    dropped: 0,
                    errors: 1,
                    fps: 0.0,
                    encode_ms: 0.0,
                    depth_published: 0,
                    preview_published: 0,
                    error: Some(error.clone()),
                },
            })
            .collect()
    }
}

impl MediaHandle {
    /// Per camera, every encode time (ms) since the previous call (for benchmarks).
    pub fn take_encode_times(&self) -> Vec<(String, Vec<f32>)> {
        self.cameras
            .iter()
            .filter_map(|camera| match camera {
                #[cfg(feature = "media")]
                CameraState::Running(shared) => {
                    Some((shared.settings.name.clone(), shared.take_encode_times()))
                }
                CameraState::Failed { .. } => None,
            })
            .collect()
    }
}

impl MediaHandle {
    /// The in-process tap of `camera`'s depth frames (none for a camera that is not running).
    pub fn depth_tap(&self, camera: &str) -> Option<Arc<video::depth_tap::DepthTap>> {
        self.cameras.iter().find_map(|state| match state {
            #[cfg(feature = "media")]
            CameraState::Running(shared) if shared.settings.name == camera => Some(
                shared
                    .depth_tap
                    .get_or_init(|| Arc::new(video::depth_tap::DepthTap::default()))
                    .clone(),
            ),
            _ => {
                let _ = camera;
                None
            }
        })
    }
}

impl KeyframeSink for MediaHandle {
    fn request_keyframe(&self, camera: &str) -> Result<(), KeyframeRefusal> {
        for state in self.cameras.iter() {
            match state {
                #[cfg(feature = "media")]
                CameraState::Running(shared) if shared.settings.name == camera => {
                    shared.keyframe_requested.store(true, Ordering::Relaxed);
                    return Ok(());
                }
                CameraState::Failed { name, error } if name == camera => {
                    return Err(KeyframeRefusal::NotRunning {
                        camera: camera.to_owned(),
                        reason: error.clone(),
                    });
                }
                _ => {}
            }
        }
        Err(KeyframeRefusal::UnknownCamera {
            camera: camera.to_owned(),
        })
    }

    fn request_every_keyframe(&self) {
        for state in self.cameras.iter() {
            #[cfg(feature = "media")]
            if let CameraState::Running(shared) = state {
                shared.keyframe_requested.store(true, Ordering::Relaxed);
            }
            #[cfg(not(feature = "media"))]
            let _ = state;
        }
    }
}

impl Media {
    /// Starts every camera of `settings`, publishing through `session`.
    pub async fn start(
        settings: &MediaSettings,
        session: &zenoh::Session,
        keys: &KeySpace,
        clock: Arc<dyn Clock>,
    ) -> Media {
        let stop = Arc::new(AtomicBool::new(false));
        let mut cameras = Vec::new();
        #[cfg(feature = "media")]
        let mut threads = Vec::new();
        for camera in &settings.cameras {
            #[cfg(feature = "media")]
            let placement = crate::placement::Placement {
                cpus: settings.cpus.clone(),
                realtime_priority: 0,
            };
            #[cfg(feature = "media")]
            match start_camera(
                camera,
                session,
                keys,
                clock.clone(),
                stop.clone(),
                placement,
            )
            .await
            {
                Ok((shared, camera_threads)) => {
                    tracing::info!(
                        camera = %camera.name,
                        width = camera.width,
                        height = camera.height,
                        fps = camera.fps,
                        "camera publishing on robot/video/{0}, robot/depth/{0}, robot/preview/{0}",
                        camera.name
                    );
                    cameras.push(CameraState::Running(shared));
                    threads.push(camera_threads);
                }
                Err(error) => {
                    tracing::error!("{error:#}; the robot runs without this camera");
                    cameras.push(CameraState::Failed {
                        name: camera.name.clone(),
                        error: format!("{error:#}"),
                    });
                }
            }
            #[cfg(not(feature = "media"))]
            {
                let _ = (session, keys, &clock);
                let error = format!(
                    "camera {}: this asha-server was built without the `media` feature",
                    camera.name
                );
                tracing::error!("{error}; the robot runs without this camera");
                cameras.push(CameraState::Failed {
                    name: camera.name.clone(),
                    error,
                });
            }
        }
        Media {
            cameras: Arc::new(cameras),
            stop,
            #[cfg(feature = "media")]
            threads,
        }
    }

    /// The handle for status and commands.
    pub fn handle(&self) -> MediaHandle {
        MediaHandle {
            cameras: self.cameras.clone(),
        }
    }

    /// Stops and joins every camera thread.
    pub fn stop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        #[cfg(feature = "media")]
        for threads in self.threads.drain(..) {
            threads.join();
        }
    }
}

impl Drop for Media {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(feature = "media")]
async fn start_camera(
    camera: &CameraSettings,
    session: &zenoh::Session,
    keys: &KeySpace,
    clock: Arc<dyn Clock>,
    stop: Arc<AtomicBool>,
    placement: crate::placement::Placement,
) -> anyhow::Result<(
    Arc<video::pipeline::CameraShared>,
    video::pipeline::CameraThreads,
)> {
    use anyhow::Context as _;
    let capture = video::source::open(camera, clock.clone())?;
    let shared = Arc::new(video::pipeline::CameraShared::new(camera.clone()));
    let on_subscriber = {
        let shared = shared.clone();
        Arc::new(move || shared.keyframe_requested.store(true, Ordering::Relaxed))
    };
    let publishers =
        crate::transport::declare_camera_publishers(session, keys, &camera.name, on_subscriber)
            .await?;
    let threads = video::pipeline::spawn(shared.clone(), capture, publishers, stop, placement)
        .with_context(|| format!("camera {}: spawning its threads", camera.name))?;
    Ok((shared, threads))
}
