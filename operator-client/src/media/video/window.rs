//! The station's desktop window (cargo feature `window`, minifb on X11): the newest decoded
//! picture of one camera at half size, both eyes side by side or the left eye, with the frame
//! rate, decode time and glass-to-glass latency in the title (updated twice a second).
//!
//! It runs on its own thread and only reads the decoder's latest-value slot and counters, so a
//! slow or closed window never holds up decoding; without a display (no `DISPLAY`, no X
//! server) it logs one error and the station runs headless.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::display::{PictureSlot, WindowView, title, to_window_pixels};
use super::stats::VideoStats;

/// The window's thread.
#[derive(Debug)]
pub struct VideoWindow {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl VideoWindow {
    /// Opens the window for `camera` on its own thread.
    pub fn start(
        camera: &str,
        view: WindowView,
        pictures: Arc<PictureSlot>,
        stats: Arc<Mutex<VideoStats>>,
        start: Instant,
    ) -> std::io::Result<VideoWindow> {
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (stop, camera) = (stop.clone(), camera.to_owned());
            std::thread::Builder::new()
                .name("video-window".to_owned())
                .spawn(move || window_loop(&camera, view, &pictures, &stats, &stop, start))?
        };
        Ok(VideoWindow {
            stop,
            thread: Some(thread),
        })
    }

    /// Closes the window.
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for VideoWindow {
    fn drop(&mut self) {
        self.stop();
    }
}

fn window_loop(
    camera: &str,
    view: WindowView,
    pictures: &PictureSlot,
    stats: &Mutex<VideoStats>,
    stop: &AtomicBool,
    start: Instant,
) {
    let mut pixels: Vec<u32> = Vec::new();
    let mut window: Option<minifb::Window> = None;
    let mut size = (0, 0);
    let mut last_title = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let Some(picture) = pictures.take() else {
            if let Some(window) = window.as_mut() {
                if !window.is_open() {
                    tracing::info!(camera, "video window closed; decoding goes on");
                    return;
                }
                window.update();
            }
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        let (width, height) = to_window_pixels(&picture, view, &mut pixels);
        pictures.recycle(picture);
        if width == 0 || height == 0 {
            continue;
        }
        if window.is_none() || size != (width, height) {
            match minifb::Window::new(
                &title(camera, 0.0, 0.0, None),
                width,
                height,
                minifb::WindowOptions::default(),
            ) {
                Ok(mut opened) => {
                    opened.set_target_fps(0);
                    tracing::info!(camera, width, height, ?view, "video window open");
                    window = Some(opened);
                    size = (width, height);
                }
                Err(error) => {
                    tracing::error!(
                        camera,
                        "cannot open the video window ({error}; is DISPLAY set?); the station runs without it"
                    );
                    return;
                }
            }
        }
        let Some(shown) = window.as_mut() else {
            continue;
        };
        if !shown.is_open() {
            tracing::info!(camera, "video window closed; decoding goes on");
            return;
        }
        if let Err(error) = shown.update_with_buffer(&pixels, width, height) {
            tracing::warn!(camera, "video window: {error}");
        }
        if last_title.elapsed() >= Duration::from_millis(500) {
            last_title = Instant::now();
            let snapshot = stats
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .peek(start.elapsed());
            shown.set_title(&title(
                camera,
                snapshot.fps,
                snapshot.decode_ms.p50,
                (snapshot.latency_ms.count > 0)
                    .then_some((snapshot.latency_ms.p50, snapshot.latency_ms.p99)),
            ));
        }
    }
}
