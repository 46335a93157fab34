//! The command lines of `asha-server grasp …` (docs/grasp.md §CLI).

use std::path::PathBuf;

/// The default weights: the committed small network trained on synthetic scenes.
pub const DEFAULT_WEIGHTS: &str = "config/grasp/ggrcnn-small-synth.safetensors";

/// `asha-server grasp …`: GGR-CNN grasp detection from depth images.
#[derive(Debug, clap::Subcommand)]
pub enum GraspCommand {
    /// Write synthetic scenes (procedural objects, noisy depth, analytic grasps) in the Cornell
    /// layout: NN/pcdNNNNd.tiff, NN/pcdNNNNcpos.txt, z.txt.
    GenSynth {
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Number of scenes.
        #[arg(long, value_name = "N")]
        n: usize,
        /// Generator seed (scene i of a seed is always the same scene).
        #[arg(long, value_name = "S", default_value_t = 1000)]
        seed: u64,
        /// Shape families: names (box, cylinder, lying-cylinder, ellipsoid, capsule, torus,
        /// bottle) or the sets training, held-out, all; comma-separated.
        #[arg(long, value_name = "LIST", default_value = "training")]
        families: String,
        /// Also write the ASCII point clouds pcdNNNN.txt (about 10 MB per scene; Cornell only).
        #[arg(long)]
        point_clouds: bool,
        /// Dataset layout: cornell (`NN/pcdNNNNd.tiff`, `pcdNNNNcpos.txt`) or jacquard
        /// (`<object>/<scene>_<object>_perfect_depth.tiff`, `_grasps.txt`).
        #[arg(long, value_name = "LAYOUT", default_value = "cornell")]
        layout: String,
    },
    /// Train a network on synthetic scenes (or a Cornell- or Jacquard-layout dataset's training
    /// split).
    Train {
        /// Model preset: small or paper.
        #[arg(long, value_name = "PRESET", default_value = "small")]
        model: String,
        /// Network input size in pixels (a multiple of 8), instead of the preset's.
        #[arg(long, value_name = "PX")]
        input_size: Option<usize>,
        /// Square camera crop (pixels) resized to the input, instead of the preset's.
        #[arg(long, value_name = "PX")]
        crop_px: Option<usize>,
        /// Weights file to write (the best validation checkpoint), with a `.json` sidecar.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Optimiser steps.
        #[arg(long, value_name = "N", default_value_t = 3000)]
        steps: usize,
        /// Scenes per step.
        #[arg(long, value_name = "N", default_value_t = 4)]
        batch: usize,
        /// Peak learning rate (AdamW, warm-up then cosine decay).
        #[arg(long, value_name = "LR", default_value_t = 2e-3)]
        lr: f64,
        /// Generator seed of the training scenes and of the initial weights (validation uses seed + 1).
        #[arg(long, value_name = "S", default_value_t = 1)]
        seed: u64,
        /// Training shape families (as for gen-synth).
        #[arg(long, value_name = "LIST", default_value = "training")]
        families: String,
        /// Stop after this many minutes (the schedule follows the clock).
        #[arg(long, value_name = "M")]
        minutes: Option<f64>,
        /// Evaluate on the validation scenes every N steps.
        #[arg(long, value_name = "N", default_value_t = 100)]
        eval_every: usize,
        /// Validation scenes.
        #[arg(long, value_name = "N", default_value_t = 150)]
        validation: usize,
        /// Train on a dataset instead: the Cornell or Jacquard layout (the training part of
        /// --split).
        #[arg(long, value_name = "DIR", visible_alias = "data")]
        cornell: Option<PathBuf>,
        /// Split of --cornell: image or object.
        #[arg(long, value_name = "SPLIT", default_value = "image")]
        split: String,
    },
    /// Evaluate weights on a Cornell- or Jacquard-layout dataset by the rectangle metric (top-1, IoU > 25%,
    /// angle within 30°).
    Eval {
        /// The dataset (a Cornell or Jacquard copy, or gen-synth output).
        #[arg(long, value_name = "DIR")]
        data: PathBuf,
        /// Evaluate only the held-out fold of this split: image (shuffled, seeded) or object.
        #[arg(long, value_name = "SPLIT")]
        split: Option<String>,
        /// Number of folds of --split.
        #[arg(long, value_name = "K", default_value_t = 5)]
        folds: usize,
        /// Which fold is held out (0-based); --all-folds evaluates each in turn.
        #[arg(long, value_name = "I", default_value_t = 0)]
        fold: usize,
        /// Shuffle seed of the image-wise split.
        #[arg(long, value_name = "S", default_value_t = 123)]
        split_seed: u64,
        /// The weights.
        #[arg(long, value_name = "FILE", default_value = DEFAULT_WEIGHTS)]
        weights: PathBuf,
        /// Rasterised IoU, like the reference code (default: exact polygon IoU).
        #[arg(long)]
        raster_iou: bool,
        /// Crop around the labels' centre, as the reference does (it leaks the grasp position;
        /// default: the image centre).
        #[arg(long)]
        crop_on_labels: bool,
    },
    /// Detect grasps in one depth image.
    Detect {
        /// Depth image: Cornell pcdNNNNd.tiff (float32 metres) or a 16-bit PNG in millimetres.
        #[arg(long, value_name = "FILE")]
        depth: PathBuf,
        /// The weights.
        #[arg(long, value_name = "FILE", default_value = DEFAULT_WEIGHTS)]
        weights: PathBuf,
        /// Print JSON (otherwise one line per grasp).
        #[arg(long)]
        json: bool,
        /// Number of grasps.
        #[arg(long, value_name = "N", default_value_t = 5)]
        n: usize,
        /// Camera intrinsics `fx,fy,cx,cy` (pixels): adds each grasp's 3D pose in the camera frame.
        #[arg(long, value_name = "FX,FY,CX,CY")]
        intrinsics: Option<String>,
    },
    /// Milliseconds per inference on this machine.
    Bench {
        /// Model presets (comma-separated).
        #[arg(long, value_name = "LIST", default_value = "small,paper")]
        model: String,
        /// Input sizes (comma-separated multiples of 8).
        #[arg(long, value_name = "LIST", default_value = "224,400")]
        size: String,
        /// Timed inferences per case (after one warm-up).
        #[arg(long, value_name = "N", default_value_t = 10)]
        iterations: usize,
        /// Also time the unfused forward (the training model in eval mode) and print the ratio.
        #[arg(long)]
        baseline: bool,
        /// Also print the fused forward's time per layer.
        #[arg(long)]
        layers: bool,
    },
}
