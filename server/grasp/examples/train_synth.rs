//! Trains a preset on synthetic scenes and writes the best weights (the committed small weights
//! come from `asha-server grasp train`; this example runs the same library call):
//! `cargo run --release -p asha-grasp --example train_synth -- OUT.safetensors STEPS [PRESET [MINUTES
//! [INPUT_SIZE CROP_PX [BATCH [VALIDATION]]]]]`.

#![allow(clippy::print_stdout)]

use asha_grasp::model::ModelConfig;
use asha_grasp::train::{TrainOptions, train};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args
        .get(1)
        .cloned()
        .unwrap_or_else(|| "grasp.safetensors".into());
    let steps: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(4000);
    let preset = args.get(3).cloned().unwrap_or_else(|| "small".into());
    let mut options = TrainOptions::new(ModelConfig::preset(&preset)?);
    options.steps = steps;
    if let Some(minutes) = args.get(4) {
        options.time_budget = Some(std::time::Duration::from_secs_f64(
            minutes.parse::<f64>()? * 60.0,
        ));
    }
    options.eval_every = 100;
    options.batch = 4;
    options.validation_scenes = 150;
    if let (Some(input), Some(crop)) = (args.get(5), args.get(6)) {
        options.model.input_size = input.parse()?;
        options.model.crop_px = crop.parse()?;
    }
    if let Some(batch) = args.get(7) {
        options.batch = batch.parse()?;
    }
    if let Some(validation) = args.get(8) {
        options.validation_scenes = validation.parse()?;
    }
    println!("{options:?}");
    let start = std::time::Instant::now();
    train(
        &options,
        |progress| {
            println!(
                "step {} loss {:.4} lr {:.2e} val {} best {} t {:.0}s",
                progress.step,
                progress.loss,
                progress.learning_rate,
                progress
                    .validation
                    .map(|r| r.to_string())
                    .unwrap_or_default(),
                progress.best,
                start.elapsed().as_secs_f64()
            );
        },
        |model, progress| {
            std::fs::write(&out, model.to_bytes()?).map_err(|source| {
                asha_grasp::GraspError::Io {
                    path: out.clone(),
                    source,
                }
            })?;
            println!("saved {out} at step {}", progress.step);
            Ok(())
        },
    )?;
    Ok(())
}
