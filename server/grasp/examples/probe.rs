//! Label ceiling, untrained floor and generation time of the synthetic scenes:
//! `cargo run --release -p asha-grasp --example probe -- [N] [FAMILIES]`.

#![allow(clippy::print_stdout)]

use asha_grasp::metric::RectangleMetric;
use asha_grasp::model::{GgrCnn, ModelConfig};
use asha_grasp::synth::{Family, SynthConfig};
use asha_grasp::train::{evaluate, label_ceiling, synth_sample};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(200);
    let mut synth = SynthConfig::default();
    if let Some(list) = args.get(2) {
        synth.families = Family::parse_list(list)?;
    }
    let model = ModelConfig::small();
    let start = std::time::Instant::now();
    let samples: Vec<_> = (0..n)
        .map(|idx| synth_sample(&synth, &model, 99, idx))
        .collect();
    println!("generated {n} in {:.2}s", start.elapsed().as_secs_f64());
    let rects: usize = samples.iter().map(|s| s.rects.len()).sum();
    println!("rects per scene {:.1}", rects as f64 / n as f64);
    let metric = RectangleMetric::default();
    println!("ceiling {}", label_ceiling(&samples, &model, &metric));
    let detector = asha_grasp::GraspDetector::new(GgrCnn::new(model)?);
    let start = std::time::Instant::now();
    println!(
        "untrained {} ({:.1} ms/scene)",
        evaluate(&detector, &samples, &metric)?,
        start.elapsed().as_secs_f64() * 1e3 / n as f64
    );
    Ok(())
}
