//! Sweeps the post-processing's blur widths for a weights file on synthetic validation scenes
//! (the network runs once per scene; only the post-processing is repeated), to choose
//! `PostConfig` on validation data, never on the scenes an accuracy is reported on:
//! `cargo run --release -p asha-grasp --example post_sweep -- WEIGHTS [SEED [N [FAMILIES]]]`.

#![allow(clippy::print_stdout)]

use asha_grasp::GraspDetector;
use asha_grasp::detector::to_image;
use asha_grasp::metric::{RectangleMetric, Report};
use asha_grasp::model::GgrCnn;
use asha_grasp::postprocess::{PostConfig, grasps};
use asha_grasp::synth::{Family, SynthConfig};
use asha_grasp::train::synth_sample;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let weights = args
        .get(1)
        .ok_or("usage: post_sweep WEIGHTS [SEED [N [FAMILIES]]]")?;
    let seed: u64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(2);
    let n: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(600);
    let families = args.get(4).map_or("training", String::as_str);
    let detector = GraspDetector::new(GgrCnn::from_bytes(&std::fs::read(weights)?)?);
    let model = detector.model().config().clone();
    let synth = SynthConfig {
        families: Family::parse_list(families)?,
        ..SynthConfig::default()
    };
    let metric = RectangleMetric::default();
    let mut scenes = Vec::new();
    for idx in 0..n {
        let sample = synth_sample(&synth, &model, seed, idx);
        let transform = detector.transform(&sample.depth, sample.center);
        let maps = detector.maps(&sample.depth, &transform)?;
        scenes.push((sample, transform, maps));
    }
    let base = PostConfig::for_size(model.input_size);
    println!(
        "{weights}: {n} scenes of seed {seed} ({families}), input {}",
        model.input_size
    );
    for quality_sigma in [0.5f32, 1.0, 1.5, 2.0, 3.0] {
        for angle_sigma in [1.0f32, 2.0, 3.0] {
            for width_sigma in [0.5f32, 1.0, 2.0] {
                let post = PostConfig {
                    quality_sigma,
                    angle_sigma,
                    width_sigma,
                    ..base
                };
                let mut report = Report::default();
                for (sample, transform, maps) in &scenes {
                    let best: Vec<_> = grasps(maps, &post)
                        .iter()
                        .take(1)
                        .map(|grasp| to_image(grasp, transform).rect())
                        .collect();
                    report.add(metric.scene_correct(&best, &sample.rects, 1));
                }
                println!(
                    "quality σ {quality_sigma} angle σ {angle_sigma} width σ {width_sigma}: {report}"
                );
            }
        }
    }
    Ok(())
}
