//! The `asha-server grasp …` commands (feature `grasp`): synthetic datasets, training, evaluation,
//! detection on a depth file, and the inference benchmark. Reports go to the given writer.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use asha_grasp::dataset::{self, Dataset, Sample, Split, cornell, depth_file, jacquard};
use asha_grasp::metric::{RectangleMetric, Report};
use asha_grasp::model::{GgrCnn, ModelConfig};
use asha_grasp::postprocess::grasp_3d;
use asha_grasp::preprocess::DepthImage;
use asha_grasp::synth::{Family, SynthConfig, generate};
use asha_grasp::train::{Progress, TrainOptions, train, train_on};
use asha_grasp::{GraspDetector, GraspError};

use super::args::GraspCommand;

/// Runs one command.
pub fn run(command: &GraspCommand, out: &mut dyn Write) -> anyhow::Result<()> {
    match command {
        GraspCommand::GenSynth {
            out: dir,
            n,
            seed,
            families,
            point_clouds,
            layout,
        } => gen_synth(dir, *n, *seed, families, *point_clouds, layout, out),
        GraspCommand::Train { .. } => run_train(command, out),
        GraspCommand::Eval {
            data,
            split,
            folds,
            fold,
            split_seed,
            weights,
            raster_iou,
            crop_on_labels,
        } => {
            let split = match split.as_deref() {
                None => None,
                Some("image") => Some(Split::ImageWise { seed: *split_seed }),
                Some("object") => Some(Split::ObjectWise),
                Some(other) => anyhow::bail!("--split must be image or object, not {other}"),
            };
            let detector = GraspDetector::new(load_weights(weights)?);
            let metric = RectangleMetric {
                raster_iou: *raster_iou,
                ..RectangleMetric::default()
            };
            eval(
                &detector,
                data,
                split,
                *folds,
                *fold,
                &metric,
                *crop_on_labels,
                out,
            )
        }
        GraspCommand::Detect {
            depth,
            weights,
            json,
            n,
            intrinsics,
        } => detect(depth, weights, *json, *n, intrinsics.as_deref(), out),
        GraspCommand::Bench {
            model,
            size,
            iterations,
            baseline,
            layers,
        } => bench(
            model,
            size,
            &BenchOptions {
                iterations: (*iterations).max(1),
                baseline: *baseline,
                layers: *layers,
            },
            out,
        ),
    }
}

/// Reads a weights file.
pub fn load_weights(path: &Path) -> anyhow::Result<GgrCnn> {
    let bytes =
        std::fs::read(path).with_context(|| format!("reading weights {}", path.display()))?;
    GgrCnn::from_bytes(&bytes).with_context(|| format!("loading weights {}", path.display()))
}

fn gen_synth(
    dir: &Path,
    n: usize,
    seed: u64,
    families: &str,
    point_clouds: bool,
    layout: &str,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let jacquard = match layout {
        "cornell" => false,
        "jacquard" => true,
        other => anyhow::bail!("--layout must be cornell or jacquard, not {other}"),
    };
    let families = Family::parse_list(families)
        .map_err(anyhow::Error::msg)
        .context("--families")?;
    let config = SynthConfig {
        families: families.clone(),
        ..SynthConfig::default()
    };
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let options = cornell::WriteOptions {
        point_clouds,
        tiff: true,
    };
    let mut z = String::new();
    let mut n_rects = 0;
    for idx in 0..n {
        let scene = generate(&config, seed, idx as u64);
        n_rects += scene.rects.len();
        if jacquard {
            let depth = scene.depth_image(&config.noise);
            let object = format!("synth{idx:05}");
            jacquard::write_image(dir, 0, &object, &depth, &scene.grasp_rects())?;
            continue;
        }
        z.push_str(&cornell::write_scene(
            dir,
            idx,
            &scene,
            &config.noise,
            options,
        )?);
    }
    if !jacquard {
        std::fs::write(dir.join("z.txt"), z)
            .with_context(|| format!("writing {}", dir.join("z.txt").display()))?;
    }
    let names: Vec<&str> = families.iter().map(|family| family.name()).collect();
    let info = serde_json::json!({ "generator": "asha-grasp synth", "seed": seed, "scenes": n, "families": names, "grasps": n_rects, "layout": layout });
    std::fs::write(
        dir.join("synth.json"),
        serde_json::to_string_pretty(&info)? + "\n",
    )?;
    writeln!(
        out,
        "wrote {n} scenes ({n_rects} grasps; families {}) to {}",
        names.join(","),
        dir.display()
    )?;
    Ok(())
}

fn run_train(command: &GraspCommand, out: &mut dyn Write) -> anyhow::Result<()> {
    let GraspCommand::Train {
        model,
        input_size,
        crop_px,
        out: weights_path,
        steps,
        batch,
        lr,
        seed,
        families,
        minutes,
        eval_every,
        validation,
        cornell: cornell_dir,
        split,
    } = command
    else {
        unreachable!("run_train is called with Train")
    };
    let families_list = Family::parse_list(families)
        .map_err(anyhow::Error::msg)
        .context("--families")?;
    let mut config = ModelConfig::preset(model)?;
    config.input_size = input_size.unwrap_or(config.input_size);
    config.crop_px = crop_px.unwrap_or(config.crop_px);
    let mut options = TrainOptions::new(config);
    options.synth.families = families_list.clone();
    options.steps = *steps;
    options.batch = (*batch).max(1);
    options.learning_rate = *lr;
    options.seed = *seed;
    options.validation_seed = seed.wrapping_add(1);
    options.validation_scenes = *validation;
    options.eval_every = *eval_every;
    if let Some(minutes) = minutes {
        anyhow::ensure!(
            minutes.is_finite() && *minutes > 0.0,
            "--minutes must be a positive number"
        );
        options.time_budget = Some(std::time::Duration::from_secs_f64(minutes * 60.0));
    }
    let start = std::time::Instant::now();
    let mut best: Option<(Progress, usize)> = None;
    let mut log = Vec::new();
    let mut on_progress = |progress: &Progress| {
        let line = format!(
            "step {} loss {:.4} lr {:.2e} validation {} {:.0}s",
            progress.step,
            progress.loss,
            progress.learning_rate,
            progress
                .validation
                .map(|report| report.to_string())
                .unwrap_or_else(|| "-".into()),
            start.elapsed().as_secs_f64()
        );
        log.push(line);
    };
    let write_best = |model: &GgrCnn| -> Result<(), GraspError> {
        std::fs::write(weights_path, model.to_bytes()?).map_err(|source| GraspError::Io {
            path: weights_path.display().to_string(),
            source,
        })
    };
    let flush = |log: &mut Vec<String>, out: &mut dyn Write| {
        for line in log.drain(..) {
            let _ = writeln!(out, "{line}");
        }
    };
    if let Some(parent) = weights_path
        .parent()
        .filter(|parent| !parent.as_os_str().is_empty())
    {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    let mut best_step = |model: &GgrCnn, progress: &Progress| {
        best = Some((*progress, model.n_parameters()));
        write_best(model)
    };
    let data_source = match cornell_dir {
        None => {
            train(&options, &mut on_progress, &mut best_step)?;
            serde_json::json!({ "synthetic": { "seed": seed, "validation_seed": options.validation_seed, "families": families_list.iter().map(|f| f.name()).collect::<Vec<_>>() } })
        }
        Some(dir) => {
            let split = match split.as_str() {
                "image" => Split::ImageWise { seed: 123 },
                "object" => Split::ObjectWise,
                other => anyhow::bail!("--split must be image or object, not {other}"),
            };
            let data = Dataset::open(dir)?;
            let held = dataset::held_out(&data.object_ids(), split, 5, 0);
            let mut train_samples = Vec::new();
            let mut validation = Vec::new();
            for idx in 0..data.len() {
                let sample = data.load(idx)?;
                if held.binary_search(&idx).is_ok() {
                    validation.push(sample)
                } else {
                    train_samples.push(sample)
                }
            }
            anyhow::ensure!(
                !train_samples.is_empty(),
                "{}: no training images after the split",
                dir.display()
            );
            let mut rng = fastrand::Rng::with_seed(*seed);
            let mut next = |_: u64| train_samples[rng.usize(0..train_samples.len())].clone();
            train_on(
                &options,
                &mut next,
                &validation,
                &mut on_progress,
                &mut best_step,
            )?;
            serde_json::json!({ data.layout().to_lowercase(): { "dir": dir.display().to_string(), "split": split_name(split), "held_out_fold": "0 of 5" } })
        }
    };
    flush(&mut log, out);
    let (progress, n_parameters) = best.context(
        "training ended before its first evaluation (raise --steps or lower --eval-every)",
    )?;
    let report = progress.validation.unwrap_or_default();
    let sidecar = serde_json::json!({
        "model": options.model,
        "n_parameters": n_parameters,
        "data": data_source,
        "steps": progress.step,
        "batch": options.batch,
        "learning_rate": options.learning_rate,
        "schedule": "linear warm-up, cosine decay (AdamW, weight decay 1e-4)",
        "validation": { "correct": report.correct, "total": report.total, "percent": report.percent(), "metric": "top-1, IoU > 0.25, angle <= 30 deg" },
        "train_seconds": start.elapsed().as_secs_f64(),
    });
    let sidecar_path = weights_path.with_extension("json");
    std::fs::write(
        &sidecar_path,
        serde_json::to_string_pretty(&sidecar)? + "\n",
    )
    .with_context(|| format!("writing {}", sidecar_path.display()))?;
    writeln!(
        out,
        "best: step {} validation {report}; wrote {} and {}",
        progress.step,
        weights_path.display(),
        sidecar_path.display()
    )?;
    Ok(())
}

fn split_name(split: Split) -> &'static str {
    match split {
        Split::ImageWise { .. } => "image-wise",
        Split::ObjectWise => "object-wise",
    }
}

#[allow(clippy::too_many_arguments)]
fn eval(
    detector: &GraspDetector,
    data: &Path,
    split: Option<Split>,
    folds: usize,
    fold: usize,
    metric: &RectangleMetric,
    crop_on_labels: bool,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let dataset = Dataset::open(data)?;
    anyhow::ensure!(folds >= 1 && fold < folds, "--fold must be below --folds");
    let chosen: Vec<usize> = match split {
        Some(split) => dataset::held_out(&dataset.object_ids(), split, folds, fold),
        None => (0..dataset.len()).collect(),
    };
    let mut report = Report::default();
    for idx in chosen {
        let mut sample: Sample = dataset.load(idx)?;
        if crop_on_labels && !sample.rects.is_empty() {
            let n = sample.rects.len() as f32;
            let sum = sample
                .rects
                .iter()
                .map(|rect| rect.center())
                .fold([0.0, 0.0], |a, c| [a[0] + c[0], a[1] + c[1]]);
            sample.center = Some([sum[0] / n, sum[1] / n]);
        }
        let grasps = detector.detect(&sample.depth, sample.center)?;
        let predicted: Vec<_> = grasps.iter().take(1).map(|grasp| grasp.rect()).collect();
        report.add(metric.scene_correct(&predicted, &sample.rects, 1));
    }
    let label = match split {
        Some(split) => format!("{} fold {}/{folds}", split_name(split), fold + 1),
        None => "all images".to_owned(),
    };
    let iou = if metric.raster_iou {
        "raster IoU"
    } else {
        "IoU"
    };
    writeln!(
        out,
        "{label}: {report} (top-1, {iou} > 0.25, angle <= 30 deg) on {} ({} layout)",
        data.display(),
        dataset.layout()
    )?;
    Ok(())
}

fn parse_intrinsics(text: &str) -> anyhow::Result<[f32; 4]> {
    let values: Vec<f32> = text
        .split(',')
        .map(|v| v.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .context("--intrinsics must be four numbers fx,fy,cx,cy")?;
    let values: [f32; 4] = values
        .try_into()
        .map_err(|_| anyhow::anyhow!("--intrinsics must be four numbers fx,fy,cx,cy"))?;
    anyhow::ensure!(
        values.iter().all(|v| v.is_finite()) && values[0] > 0.0 && values[1] > 0.0,
        "--intrinsics: fx and fy must be positive"
    );
    Ok(values)
}

fn detect(
    depth: &Path,
    weights: &Path,
    json: bool,
    n: usize,
    intrinsics: Option<&str>,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let intrinsics = intrinsics.map(parse_intrinsics).transpose()?;
    let image = depth_file::read(depth)?;
    let mut detector = GraspDetector::new(load_weights(weights)?);
    detector.post.n_grasps = n.max(1);
    let grasps = detector.detect(&image, None)?;
    if !json {
        for grasp in &grasps {
            writeln!(
                out,
                "x {:.1} y {:.1} angle {:.1} deg opening {:.1} px jaw {:.1} px quality {:.3}",
                grasp.x,
                grasp.y,
                grasp.angle_rad.to_degrees(),
                grasp.length_px,
                grasp.width_px,
                grasp.quality
            )?;
        }
        return Ok(());
    }
    let list: Vec<serde_json::Value> = grasps
        .iter()
        .map(|grasp| {
            let corners: Vec<[f32; 2]> = grasp.rect().corners.to_vec();
            let mut value = serde_json::json!({
                "corners": corners,
                "center": [grasp.x, grasp.y],
                "angle_rad": grasp.angle_rad,
                "width_px": grasp.width_px,
                "length_px": grasp.length_px,
                "quality": grasp.quality,
            });
            if let Some(intrinsics) = intrinsics {
                value["grasp_3d"] = match image.depth_near(grasp.x, grasp.y) {
                    Some(range_m) => {
                        let pose = grasp_3d(grasp, range_m, intrinsics);
                        serde_json::json!({ "frame": "camera", "position_m": pose.position_m, "closing_axis": pose.closing_axis, "opening_m": pose.opening_m })
                    }
                    None => serde_json::Value::Null,
                };
            }
            value
        })
        .collect();
    let report = serde_json::json!({
        "image": { "width": image.width, "height": image.height },
        "weights": weights.display().to_string(),
        "grasps": list,
    });
    writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
    Ok(())
}

/// What `grasp bench` measures besides the fused pipeline.
struct BenchOptions {
    iterations: usize,
    baseline: bool,
    layers: bool,
}

/// Mean milliseconds per stage over a bench case's iterations.
#[derive(Default)]
struct StageTimes {
    resample: f64,
    inpaint: f64,
    normalise: f64,
    forward: f64,
    blur: f64,
    peaks: f64,
}

impl StageTimes {
    fn total(&self) -> f64 {
        self.resample + self.inpaint + self.normalise + self.forward + self.blur + self.peaks
    }
}

fn elapsed_ms(start: std::time::Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

/// The whole pipeline on one image, each stage timed (fused network).
fn timed_pipeline(
    detector: &GraspDetector,
    image: &DepthImage,
    times: &mut StageTimes,
) -> anyhow::Result<()> {
    use asha_grasp::postprocess::{blurred, grasps_from_blurred};
    use asha_grasp::preprocess::{inpaint, normalise, resample};
    let transform = detector.transform(image, None);
    let start = std::time::Instant::now();
    let mut input = resample(image, &transform);
    times.resample += elapsed_ms(start);
    let start = std::time::Instant::now();
    inpaint(&mut input, transform.size);
    times.inpaint += elapsed_ms(start);
    let start = std::time::Instant::now();
    normalise(&mut input);
    times.normalise += elapsed_ms(start);
    let start = std::time::Instant::now();
    let maps = detector.network_maps(input, transform.size)?;
    times.forward += elapsed_ms(start);
    let start = std::time::Instant::now();
    let maps = blurred(&maps, &detector.post);
    times.blur += elapsed_ms(start);
    let start = std::time::Instant::now();
    let grasps = grasps_from_blurred(&maps, &detector.post);
    times.peaks += elapsed_ms(start);
    anyhow::ensure!(!grasps.is_empty(), "the pipeline found no grasp");
    Ok(())
}

fn bench(
    models: &str,
    sizes: &str,
    options: &BenchOptions,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let sizes: Vec<usize> = sizes
        .split(',')
        .map(|s| s.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .context("--size must be a comma-separated list of sizes")?;
    let threads = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .or_else(|| std::env::var("CANDLE_NUM_THREADS").ok())
        .unwrap_or_else(|| "all cores".into());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    // A synthetic scene (objects on a table, noise and holes) as the depth image.
    let synth = SynthConfig::default();
    let image = generate(&synth, 1, 0).depth_image(&synth.noise);
    let n = options.iterations;
    let mut rows = Vec::new();
    for preset in models.split(',').map(str::trim) {
        for &size in &sizes {
            let config = ModelConfig {
                input_size: size,
                crop_px: size,
                ..ModelConfig::preset(preset)?
            };
            let model = GgrCnn::new(config)?;
            let n_parameters = model.n_parameters();
            let detector = GraspDetector::new(model);
            anyhow::ensure!(detector.is_fused(), "the network could not be fused");
            let mut times = StageTimes::default();
            timed_pipeline(&detector, &image, &mut StageTimes::default())?;
            for _ in 0..n {
                timed_pipeline(&detector, &image, &mut times)?;
            }
            let mean = |total: f64| total / n as f64;
            let (forward_ms, total_ms) = (mean(times.forward), mean(times.total()));
            let pre_ms = mean(times.resample + times.inpaint + times.normalise);
            let share = |ms: f64| 100.0 * mean(ms) / total_ms.max(1e-9);
            let mut row = serde_json::json!({
                "model": preset,
                "size": size,
                "parameters": n_parameters,
                "forward_ms": forward_ms,
                "with_pre_and_post_ms": total_ms,
                "stages_ms": {
                    "resample": mean(times.resample),
                    "inpaint": mean(times.inpaint),
                    "normalise": mean(times.normalise),
                    "forward": forward_ms,
                    "blur": mean(times.blur),
                    "peaks": mean(times.peaks),
                },
            });
            writeln!(
                out,
                "{preset} {size}x{size}: {forward_ms:.1} ms per inference ({total_ms:.1} ms with \
                 pre- and post-processing: pre-processing {pre_ms:.1} ms = resample {:.0}% + \
                 inpaint {:.0}% + normalise {:.0}%, forward {:.0}%, blur {:.0}%, peaks {:.0}%)",
                share(times.resample),
                share(times.inpaint),
                share(times.normalise),
                share(times.forward),
                share(times.blur),
                share(times.peaks),
            )?;
            if options.layers {
                let fused = detector.fused().context("the network is not fused")?;
                let mut layer_ms: Vec<(String, f64)> = Vec::new();
                for iteration in 0..=n {
                    let input = vec![0.0f32; size * size];
                    let mut idx = 0;
                    fused.forward_timed(input, size, &mut |name, duration| {
                        if iteration > 0 {
                            if layer_ms.len() <= idx {
                                layer_ms.push((name.to_owned(), 0.0));
                            }
                            layer_ms[idx].1 += duration.as_secs_f64() * 1e3 / n as f64;
                        }
                        idx += 1;
                    })?;
                }
                let list: Vec<String> = layer_ms
                    .iter()
                    .map(|(name, ms)| format!("{name} {ms:.1}"))
                    .collect();
                writeln!(out, "  layers (ms): {}", list.join(", "))?;
                row["layers_ms"] = serde_json::Value::Object(
                    layer_ms
                        .into_iter()
                        .map(|(name, ms)| (name, serde_json::json!(ms)))
                        .collect(),
                );
            }
            if options.baseline {
                let unfused = GraspDetector::unfused(detector.into_model());
                let input = candle_core_input(size)?;
                unfused.model().forward_t(&input, false)?;
                let start = std::time::Instant::now();
                for _ in 0..n {
                    unfused.model().forward_t(&input, false)?;
                }
                let baseline_ms = elapsed_ms(start) / n as f64;
                writeln!(
                    out,
                    "  unfused baseline (candle conv2d/conv_transpose2d + batch norm): \
                     {baseline_ms:.1} ms per inference; fused is {:.2}x faster",
                    baseline_ms / forward_ms.max(1e-9)
                )?;
                row["baseline_forward_ms"] = serde_json::json!(baseline_ms);
                row["speedup"] = serde_json::json!(baseline_ms / forward_ms.max(1e-9));
            }
            rows.push(row);
        }
    }
    let report = serde_json::json!({ "threads": threads, "loadavg": load.trim(), "iterations": n, "results": rows });
    writeln!(out, "{}", serde_json::to_string(&report)?)?;
    Ok(())
}

fn candle_core_input(size: usize) -> anyhow::Result<asha_grasp::candle::Tensor> {
    Ok(asha_grasp::candle::Tensor::zeros(
        (1, 1, size, size),
        asha_grasp::candle::DType::F32,
        &asha_grasp::candle::Device::Cpu,
    )?)
}
