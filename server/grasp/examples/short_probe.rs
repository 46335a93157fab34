//! A short training run of the small preset, scored every 50 steps on 32 held-out scenes (seed
//! 77): how the CI training test's recipe was chosen (docs/grasp.md §9):
//! `cargo run --release -p asha-grasp --example short_probe -- STEPS INPUT_SIZE CROP_PX MAX_OBJECTS
//! LR BATCH FAMILIES SEED`, e.g. `400 64 200 3 5e-3 4 box,cylinder 2`.

#![allow(clippy::print_stdout)]

use asha_grasp::model::ModelConfig;
use asha_grasp::synth::Family;
use asha_grasp::train::{TrainOptions, train};

const USAGE: &str =
    "usage: short_probe STEPS INPUT_SIZE CROP_PX MAX_OBJECTS LR BATCH FAMILIES SEED";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [steps, input, crop, objects, lr, batch, families, seed] = args.as_slice() else {
        return Err(USAGE.into());
    };
    let mut model = ModelConfig::small();
    model.input_size = input.parse()?;
    model.crop_px = crop.parse()?;
    let mut options = TrainOptions::new(model);
    options.steps = steps.parse()?;
    options.batch = batch.parse()?;
    options.learning_rate = lr.parse()?;
    options.seed = seed.parse()?;
    options.eval_every = 50;
    options.validation_scenes = 32;
    options.validation_seed = 77;
    options.synth.max_objects = objects.parse()?;
    options.synth.families = Family::parse_list(families)?;
    let start = std::time::Instant::now();
    train(
        &options,
        |progress| {
            println!(
                "step {} loss {:.4} val {} t {:.0}s",
                progress.step,
                progress.loss,
                progress
                    .validation
                    .map(|report| report.to_string())
                    .unwrap_or_default(),
                start.elapsed().as_secs_f64()
            );
        },
        |_, _| Ok(()),
    )?;
    Ok(())
}
