//! GGR-CNN grasp detection from depth images (the grasping half of the Open Arms paper): the
//! network (`model`), its input and output processing (`preprocess`, `postprocess`), grasp
//! geometry and the Cornell rectangle metric (`geometry`, `metric`), training targets and the
//! training loop (`targets`, `train`), a synthetic scene generator with analytic grasp labels
//! (`synth`), and the Cornell-layout dataset reader and writer (`dataset`).
//!
//! Everything here is CPU code on plain values; the only I/O is reading and writing dataset and
//! weights files in `dataset` and at the caller's request. docs/grasp.md has the numbers.

pub mod dataset;
pub mod detector;
pub mod geometry;
pub mod inference;
pub mod metric;
pub mod model;
pub mod postprocess;
pub mod preprocess;
pub mod synth;
pub mod targets;
pub mod train;

#[cfg(test)]
mod tests;

/// The tensor library, for callers that build inputs themselves.
pub use candle_core as candle;
pub use detector::GraspDetector;
pub use geometry::{Grasp, GraspRect};
pub use model::{GgrCnn, ModelConfig};

/// The weights committed with the project, `config/grasp/ggrcnn-small-synth.safetensors` (the
/// small model trained on synthetic scenes, docs/grasp.md §7): the built-in demo's, and the
/// golden test's.
pub const COMMITTED_WEIGHTS: &[u8] =
    include_bytes!("../../../config/grasp/ggrcnn-small-synth.safetensors");

/// What can go wrong in grasp detection, training and dataset handling.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GraspError {
    /// The tensor library failed.
    #[error("tensor error: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A weights file is unusable.
    #[error("bad weights: {0}")]
    BadWeights(String),
    /// No such model preset.
    #[error("unknown model preset `{0}` (known: small, paper)")]
    UnknownPreset(String),
    /// A model config is out of range.
    #[error("bad model config: {0}")]
    BadConfig(String),
    /// An input image is unusable.
    #[error("bad input: {0}")]
    BadInput(String),
    /// A dataset or depth file is unreadable or malformed.
    #[error("{path}: {message}")]
    BadFile {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
}
