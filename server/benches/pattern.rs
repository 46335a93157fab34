//! The demo camera's renderer: one 2 × 1280×720 side-by-side frame of the pattern scene (what
//! `video-capture` does 30 times a second in the demo and in `bench-media`).
//!
//! Run with `cargo bench -p asha-server --bench pattern`.

use asha_protocol::media::StereoLayout;
use asha_server::media::video::frame::I420Frame;
use asha_server::media::video::pattern::PatternScene;
use criterion::{Criterion, criterion_group, criterion_main};

fn render(c: &mut Criterion) {
    let scene = PatternScene::new(2560, 720, StereoLayout::SideBySide);
    let mut frame = I420Frame::new(2560, 720);
    let mut counter = 0u32;
    c.bench_function("pattern_render_2560x720", |b| {
        b.iter(|| {
            counter = counter.wrapping_add(1);
            scene.render(counter, u64::from(counter) * 33_333, &mut frame);
            std::hint::black_box(&frame);
        })
    });
}

criterion_group!(benches, render);
criterion_main!(benches);
