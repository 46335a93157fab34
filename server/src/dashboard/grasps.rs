//! The newest grasps of each camera (`robot/grasp`, GraspDetections, docs/protocol.md §7.9),
//! fed by the transport's subscription, for the overlay on the camera's preview. Whoever runs
//! the detector (the robot's own worker, or another machine publishing on the robot's key), the
//! page draws the same rectangles. Anything that does not decode is rejected and counted.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

use asha_protocol::robot_to_operator::GraspDetections;

use super::previews::MAX_CAMERAS;

/// Rectangles sent per camera in a live frame (the best ones).
pub const MAX_OVERLAY_GRASPS: usize = 8;

/// One rectangle of the overlay.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OverlayGrasp {
    /// Corners in the depth image's pixels (x right, y down); the first edge is the closing
    /// direction.
    pub corners: [[f64; 2]; 4],
    /// The network's grasp quality (nominally 0–1).
    pub quality: f64,
}

/// What the page draws over one camera's preview.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GraspOverlay {
    /// Camera name (the preview it belongs to).
    pub camera: String,
    /// The depth frame's sequence number.
    pub frame_seq: u64,
    /// The depth frame's capture time, µs since the epoch.
    pub frame_stamp_us: u64,
    /// Width and height of the depth image the corners refer to, px (the preview scales them).
    pub image: [u32; 2],
    /// Detection time of that frame, ms.
    pub inference_ms: f64,
    /// How many grasps the detector found (the overlay carries at most
    /// [`MAX_OVERLAY_GRASPS`]).
    pub found: usize,
    /// The best grasps, best first.
    pub grasps: Vec<OverlayGrasp>,
}

/// The store.
#[derive(Debug, Default)]
pub struct Grasps {
    cameras: std::sync::Mutex<BTreeMap<String, GraspOverlay>>,
    /// Payloads that did not decode as GraspDetections, or from one camera too many.
    pub rejected: AtomicU64,
}

impl Grasps {
    fn table(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, GraspOverlay>> {
        self.cameras
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Keeps `payload` as its camera's newest grasps if it decodes (and validates) as
    /// GraspDetections; an older depth frame than the one kept is ignored.
    pub fn ingest(&self, payload: &[u8]) {
        let Ok(detections) = asha_protocol::decode::<GraspDetections>(payload) else {
            self.rejected.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let mut table = self.table();
        match table.get(&detections.camera) {
            None if table.len() >= MAX_CAMERAS => {
                self.rejected.fetch_add(1, Ordering::Relaxed);
                return;
            }
            Some(kept) if kept.frame_stamp_us > detections.frame_stamp_us => return,
            _ => {}
        }
        let overlay = GraspOverlay {
            camera: detections.camera.clone(),
            frame_seq: detections.frame_seq,
            frame_stamp_us: detections.frame_stamp_us,
            image: [detections.image.width, detections.image.height],
            inference_ms: detections.detector.inference_ms,
            found: detections.grasps.len(),
            grasps: detections
                .grasps
                .iter()
                .take(MAX_OVERLAY_GRASPS)
                .map(|grasp| OverlayGrasp {
                    corners: grasp.corners,
                    quality: grasp.quality,
                })
                .collect(),
        };
        table.insert(detections.camera, overlay);
    }

    /// Every camera's newest grasps, for the live stream.
    pub fn overlays(&self) -> Vec<GraspOverlay> {
        self.table().values().cloned().collect()
    }
}
