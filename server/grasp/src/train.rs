//! Training on synthetic scenes: fresh scenes every step (scene `step·batch + k` of the training
//! seed), the sum of smooth-L1 losses of the four maps, AdamW with a linear warm-up and cosine
//! decay, periodic evaluation by the rectangle metric on a separate validation seed, and the best
//! network handed to a checkpoint callback (the caller writes files).

use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};

use crate::GraspError;
use crate::dataset::Sample;
use crate::detector::GraspDetector;
use crate::metric::{RectangleMetric, Report};
use crate::model::{GgrCnn, ModelConfig};
use crate::preprocess::{CropTransform, network_input};
use crate::synth::{SynthConfig, generate, scene::Window};
use crate::targets;

/// What to train.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// The network.
    pub model: ModelConfig,
    /// The generator.
    pub synth: SynthConfig,
    /// Generator seed of the training scenes and of the initial weights.
    pub seed: u64,
    /// Generator seed of the validation scenes.
    pub validation_seed: u64,
    /// Validation scenes per evaluation.
    pub validation_scenes: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Scenes per step.
    pub batch: usize,
    /// Peak learning rate.
    pub learning_rate: f64,
    /// AdamW weight decay.
    pub weight_decay: f64,
    /// Evaluate every this many steps (and at the end).
    pub eval_every: usize,
    /// Wall-clock budget: the schedule runs on `max(step / steps, elapsed / budget)` and training
    /// ends when that reaches 1 (for shared machines, where the step rate is unknown).
    pub time_budget: Option<std::time::Duration>,
}

impl TrainOptions {
    /// Defaults for a network.
    pub fn new(model: ModelConfig) -> TrainOptions {
        TrainOptions {
            model,
            synth: SynthConfig::default(),
            seed: 1,
            validation_seed: 2,
            validation_scenes: 200,
            steps: 4000,
            batch: 8,
            learning_rate: 2e-3,
            weight_decay: 1e-4,
            eval_every: 250,
            time_budget: None,
        }
    }
}

/// What the callbacks see.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Steps done.
    pub step: usize,
    /// Mean loss since the last report.
    pub loss: f32,
    /// Learning rate of the last step.
    pub learning_rate: f64,
    /// Validation result, when this report evaluated.
    pub validation: Option<Report>,
    /// Whether this is the best validation so far.
    pub best: bool,
}

/// A synthetic scene as a sample: the camera crop only (what the network sees) with its
/// rectangles in the crop's pixels.
pub fn synth_sample(synth: &SynthConfig, model: &ModelConfig, seed: u64, idx: u64) -> Sample {
    let scene = generate(synth, seed, idx);
    let intrinsics = synth.intrinsics;
    let full = CropTransform::new(
        intrinsics.width,
        intrinsics.height,
        model.crop_px,
        model.input_size,
        None,
    );
    let crop = (full.scale * model.input_size as f32).round() as usize;
    let window = Window {
        x0: full.x0 as usize,
        y0: full.y0 as usize,
        width: crop,
        height: crop,
    };
    let data = scene.depth(window, &synth.noise);
    let rects = scene
        .grasp_rects()
        .iter()
        .map(|rect| rect.map(|[x, y]| [x - full.x0, y - full.y0]))
        .collect();
    Sample {
        depth: crate::preprocess::DepthImage {
            width: crop,
            height: crop,
            data,
        },
        rects,
        center: None,
        object_id: idx as usize,
    }
}

/// Input and target tensors of a batch.
fn batch_tensors(samples: &[Sample], model: &ModelConfig) -> Result<(Tensor, Tensor), GraspError> {
    let size = model.input_size;
    let mut inputs = Vec::with_capacity(samples.len() * size * size);
    let mut targets_all = Vec::with_capacity(samples.len() * 4 * size * size);
    for sample in samples {
        let transform = CropTransform::new(
            sample.depth.width,
            sample.depth.height,
            model.crop_px,
            size,
            sample.center,
        );
        inputs.extend(network_input(&sample.depth, &transform));
        let rects: Vec<_> = sample
            .rects
            .iter()
            .map(|rect| rect.map(|p| transform.to_input(p)))
            .collect();
        let maps = targets::render(&rects, size);
        targets_all.extend(maps.quality);
        targets_all.extend(maps.cos);
        targets_all.extend(maps.sin);
        targets_all.extend(maps.width);
    }
    let n = samples.len();
    Ok((
        Tensor::from_vec(inputs, (n, 1, size, size), &Device::Cpu)?,
        Tensor::from_vec(targets_all, (n, 4, size, size), &Device::Cpu)?,
    ))
}

/// The training loss of a batch: Σ over the four maps of the mean smooth-L1.
pub fn loss(
    model: &GgrCnn,
    input: &Tensor,
    target: &Tensor,
    train: bool,
) -> Result<Tensor, GraspError> {
    let output = model.forward_t(input, train)?;
    Ok((candle_nn::loss::huber(&output, target, 1.0)? * 4.0)?)
}

/// Top-1 accuracy of a detector on samples.
pub fn evaluate<'a>(
    detector: &GraspDetector,
    samples: impl IntoIterator<Item = &'a Sample>,
    metric: &RectangleMetric,
) -> Result<Report, GraspError> {
    let mut report = Report::default();
    for sample in samples {
        let grasps = detector.detect(&sample.depth, sample.center)?;
        let predicted: Vec<_> = grasps.iter().take(1).map(|grasp| grasp.rect()).collect();
        report.add(metric.scene_correct(&predicted, &sample.rects, 1));
    }
    Ok(report)
}

/// Trains a fresh network on synthetic scenes, calling `on_progress` every evaluation and
/// `on_best` with each new best network. Returns the final network.
pub fn train(
    options: &TrainOptions,
    on_progress: impl FnMut(&Progress),
    on_best: impl FnMut(&GgrCnn, &Progress) -> Result<(), GraspError>,
) -> Result<GgrCnn, GraspError> {
    let validation: Vec<Sample> = (0..options.validation_scenes as u64)
        .map(|idx| synth_sample(&options.synth, &options.model, options.validation_seed, idx))
        .collect();
    let mut next = |idx: u64| synth_sample(&options.synth, &options.model, options.seed, idx);
    train_on(options, &mut next, &validation, on_progress, on_best)
}

/// Trains a fresh network on samples from `next_sample` (called with the running sample index)
/// and evaluates on `validation` (the synthetic settings of `options` are not used).
pub fn train_on(
    options: &TrainOptions,
    next_sample: &mut dyn FnMut(u64) -> Sample,
    validation: &[Sample],
    mut on_progress: impl FnMut(&Progress),
    mut on_best: impl FnMut(&GgrCnn, &Progress) -> Result<(), GraspError>,
) -> Result<GgrCnn, GraspError> {
    let model = GgrCnn::seeded(options.model.clone(), options.seed)?;
    let params = ParamsAdamW {
        lr: options.learning_rate,
        weight_decay: options.weight_decay,
        ..Default::default()
    };
    let mut optimizer = AdamW::new(model.varmap().all_vars(), params)?;
    let warmup = (options.steps / 20).clamp(1, 200);
    let metric = RectangleMetric::default();
    let (mut loss_sum, mut loss_count) = (0.0f32, 0usize);
    let mut best = -1.0f64;
    let mut detector = GraspDetector::new(model);
    let start = std::time::Instant::now();
    for step in 0..options.steps {
        let by_time = options.time_budget.map_or(0.0, |budget| {
            start.elapsed().as_secs_f64() / budget.as_secs_f64().max(1e-9)
        });
        let fraction = (step as f64 / options.steps as f64).max(by_time);
        let last = fraction >= 1.0 || step + 1 == options.steps;
        let lr = if step < warmup {
            options.learning_rate * (step + 1) as f64 / warmup as f64
        } else {
            let t = ((fraction * options.steps as f64 - warmup as f64)
                / (options.steps - warmup).max(1) as f64)
                .clamp(0.0, 1.0);
            options.learning_rate * (0.02 + 0.98 * 0.5 * (1.0 + (std::f64::consts::PI * t).cos()))
        };
        optimizer.set_learning_rate(lr);
        let first = (step * options.batch) as u64;
        let samples: Vec<Sample> = (0..options.batch as u64)
            .map(|k| next_sample(first + k))
            .collect();
        let (input, target) = batch_tensors(&samples, &options.model)?;
        let loss = loss(detector.model(), &input, &target, true)?;
        optimizer.backward_step(&loss)?;
        loss_sum += loss.to_scalar::<f32>()?;
        loss_count += 1;
        let done = step + 1;
        if done % options.eval_every.max(1) == 0 || last {
            let report = if validation.is_empty() {
                None
            } else {
                detector.refresh();
                Some(evaluate(&detector, validation, &metric)?)
            };
            let is_best = report.is_some_and(|r| r.percent() > best);
            if let Some(report) = report
                && is_best
            {
                best = report.percent();
            }
            let progress = Progress {
                step: done,
                loss: loss_sum / loss_count.max(1) as f32,
                learning_rate: lr,
                validation: report,
                best: is_best,
            };
            on_progress(&progress);
            if is_best {
                on_best(detector.model(), &progress)?;
            }
            (loss_sum, loss_count) = (0.0, 0);
        }
        if last {
            break;
        }
    }
    Ok(detector.into_model())
}

/// The ceiling of the labels: the rendered targets of each sample pushed through the
/// post-processing and the metric, as if the network were perfect.
pub fn label_ceiling<'a>(
    samples: impl IntoIterator<Item = &'a Sample>,
    model: &ModelConfig,
    metric: &RectangleMetric,
) -> Report {
    let size = model.input_size;
    let post = crate::postprocess::PostConfig::for_size(size);
    let mut report = Report::default();
    for sample in samples {
        let transform = CropTransform::new(
            sample.depth.width,
            sample.depth.height,
            model.crop_px,
            size,
            sample.center,
        );
        let rects: Vec<_> = sample
            .rects
            .iter()
            .map(|rect| rect.map(|p| transform.to_input(p)))
            .collect();
        let maps = targets::render(&rects, size);
        let output = crate::postprocess::OutputMaps {
            size,
            quality: maps.quality,
            cos: maps.cos,
            sin: maps.sin,
            width: maps.width,
        };
        let predicted: Vec<_> = crate::postprocess::grasps(&output, &post)
            .iter()
            .take(1)
            .map(|grasp| crate::detector::to_image(grasp, &transform).rect())
            .collect();
        report.add(metric.scene_correct(&predicted, &sample.rects, 1));
    }
    report
}
