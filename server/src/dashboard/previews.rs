//! The newest JPEG preview of each camera (`robot/preview/<camera>`: the 40-byte media header
//! with codec 2 = JPEG, docs/protocol.md §8), fed by the transport's subscription; anything
//! else is rejected and counted.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

use asha_protocol::media::{VideoCodec, VideoFrame};
use axum::body::Bytes;

/// Cameras remembered (a flood of camera names cannot grow the store past this).
pub const MAX_CAMERAS: usize = 16;

/// One camera's newest preview.
#[derive(Debug, Clone)]
pub struct Preview {
    /// Frame sequence number.
    pub seq: u64,
    /// Capture time, µs since the epoch.
    pub stamp_us: u64,
    /// Width, px.
    pub width: u16,
    /// Height, px.
    pub height: u16,
    /// The JPEG.
    pub jpeg: Bytes,
}

/// What the page's preview panel lists for a camera.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PreviewSummary {
    /// Camera name.
    pub camera: String,
    /// Frame sequence number (the page reloads the image when it changes).
    pub seq: u64,
    /// Capture time, µs since the epoch.
    pub stamp_us: u64,
    /// Width, px.
    pub width: u16,
    /// Height, px.
    pub height: u16,
}

/// The store.
#[derive(Debug, Default)]
pub struct Previews {
    cameras: std::sync::Mutex<BTreeMap<String, Preview>>,
    /// Payloads that were not a JPEG media frame, or from one camera too many.
    pub rejected: AtomicU64,
}

impl Previews {
    fn table(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, Preview>> {
        self.cameras
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Keeps `payload` as `camera`'s newest preview if it is a JPEG media frame.
    pub fn ingest(&self, camera: &str, payload: &[u8]) {
        let frame = match VideoFrame::decode(payload) {
            Ok(frame) if frame.codec == VideoCodec::Jpeg => frame,
            _ => {
                self.rejected.fetch_add(1, Ordering::Relaxed);
                return;
            }
        };
        let mut table = self.table();
        if !table.contains_key(camera) && table.len() >= MAX_CAMERAS {
            self.rejected.fetch_add(1, Ordering::Relaxed);
            return;
        }
        table.insert(
            camera.to_owned(),
            Preview {
                seq: frame.seq,
                stamp_us: frame.stamp_us,
                width: frame.width,
                height: frame.height,
                jpeg: Bytes::from(frame.payload),
            },
        );
    }

    /// The newest JPEG of `camera`.
    pub fn jpeg(&self, camera: &str) -> Option<Bytes> {
        self.table().get(camera).map(|preview| preview.jpeg.clone())
    }

    /// Every camera's newest frame, for the live stream.
    pub fn summaries(&self) -> Vec<PreviewSummary> {
        self.table()
            .iter()
            .map(|(camera, preview)| PreviewSummary {
                camera: camera.clone(),
                seq: preview.seq,
                stamp_us: preview.stamp_us,
                width: preview.width,
                height: preview.height,
            })
            .collect()
    }
}
