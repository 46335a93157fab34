//! `[grasp]` of robot.toml, resolved: live grasp detection on one camera's depth stream
//! (docs/grasp.md §8). [`crate::config`] reads and validates it; [`super::runtime`] runs it.

use std::path::PathBuf;

/// The live grasp detector's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspSettings {
    /// The network's weights.
    pub weights: GraspWeights,
    /// The camera whose depth is used (a `[[camera]]` with `depth_hz > 0`).
    pub camera: String,
    /// Detections per second at most.
    pub rate_hz: f64,
    /// Grasps per message at most (1 to [`asha_protocol::robot_to_operator::MAX_GRASPS`]).
    pub max_grasps: usize,
    /// Grasps below this quality are not published.
    pub min_quality: f64,
    /// The robot-frame root link the `grasp_robot` poses are in.
    pub robot_frame: String,
    /// The URDF link of the depth image's optical frame (x right, y down, z forward).
    pub camera_link: String,
}

/// Where the network's weights come from.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspWeights {
    /// A safetensors file (resolved against robot.toml's folder; readable at start).
    File(PathBuf),
    /// Compiled into the binary (the built-in demo: `config/grasp/ggrcnn-small-synth.safetensors`).
    Builtin {
        /// The file name it was compiled from.
        name: &'static str,
        /// Its bytes.
        bytes: &'static [u8],
    },
}

impl GraspWeights {
    /// The file name (no directories) for messages.
    pub fn name(&self) -> String {
        match self {
            GraspWeights::File(path) => path.file_name().map_or_else(
                || path.display().to_string(),
                |name| name.to_string_lossy().into_owned(),
            ),
            GraspWeights::Builtin { name, .. } => (*name).to_owned(),
        }
    }

    /// The bytes.
    pub fn read(&self) -> std::io::Result<std::borrow::Cow<'static, [u8]>> {
        match self {
            GraspWeights::File(path) => std::fs::read(path).map(std::borrow::Cow::Owned),
            GraspWeights::Builtin { bytes, .. } => Ok(std::borrow::Cow::Borrowed(bytes)),
        }
    }
}
