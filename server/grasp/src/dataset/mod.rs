//! Labelled depth images for training and evaluation: `Sample`, the Cornell- and
//! Jacquard-layout readers and writers (`cornell`, `jacquard`, and `Dataset`, which opens
//! either), depth files (`depth_file`: Cornell `pcdNNNNd.tiff`, 16-bit PNG in mm), and the
//! image-wise, object-wise and k-fold splits.

pub mod cornell;
pub mod depth_file;
pub mod jacquard;

use std::path::{Path, PathBuf};

use crate::GraspError;
use crate::geometry::GraspRect;
use crate::preprocess::DepthImage;

fn bad(path: &Path, message: impl Into<String>) -> GraspError {
    GraspError::BadFile {
        path: path.display().to_string(),
        message: message.into(),
    }
}

fn read_text(path: &Path) -> Result<String, GraspError> {
    std::fs::read_to_string(path).map_err(|source| GraspError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn read_dir(dir: &Path) -> Result<Vec<PathBuf>, GraspError> {
    let entries = std::fs::read_dir(dir).map_err(|source| GraspError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    Ok(entries
        .filter_map(|entry| entry.ok().map(|entry| entry.path()))
        .collect())
}

/// A labelled dataset on disk, in either layout.
#[derive(Clone, Debug, PartialEq)]
pub enum Dataset {
    /// The Cornell layout (`pcdNNNNcpos.txt` and its depth).
    Cornell(Vec<cornell::Entry>),
    /// The Jacquard layout (`<scene>_<object>_grasps.txt` and its depth).
    Jacquard(Vec<jacquard::Entry>),
}

impl Dataset {
    /// Opens the dataset under `root`: the Cornell layout when it has Cornell images, else the
    /// Jacquard layout; neither is an error naming both.
    pub fn open(root: &Path) -> Result<Dataset, GraspError> {
        match cornell::list(root) {
            Ok(entries) => return Ok(Dataset::Cornell(entries)),
            Err(GraspError::BadFile { message, .. }) if message.starts_with("no Cornell") => {}
            Err(error) => return Err(error),
        }
        match jacquard::list(root) {
            Ok(entries) => Ok(Dataset::Jacquard(entries)),
            Err(GraspError::BadFile { message, .. }) if message.starts_with("no Jacquard") => {
                Err(bad(
                    root,
                    "no Cornell images (pcdNNNNcpos.txt) and no Jacquard images \
                     (<scene>_<object>_grasps.txt) here or in its sub-directories",
                ))
            }
            Err(error) => Err(error),
        }
    }

    /// The layout's name.
    pub fn layout(&self) -> &'static str {
        match self {
            Dataset::Cornell(_) => "Cornell",
            Dataset::Jacquard(_) => "Jacquard",
        }
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        match self {
            Dataset::Cornell(entries) => entries.len(),
            Dataset::Jacquard(entries) => entries.len(),
        }
    }

    /// Whether there are no images (never, for an opened dataset).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Each image's object id, in image order (for `held_out`).
    pub fn object_ids(&self) -> Vec<usize> {
        match self {
            Dataset::Cornell(entries) => entries.iter().map(|entry| entry.object_id).collect(),
            Dataset::Jacquard(entries) => entries.iter().map(|entry| entry.object_id).collect(),
        }
    }

    /// Loads image `idx` (below `len`).
    pub fn load(&self, idx: usize) -> Result<Sample, GraspError> {
        match self {
            Dataset::Cornell(entries) => cornell::load(&entries[idx]),
            Dataset::Jacquard(entries) => jacquard::load(&entries[idx]),
        }
    }
}

/// One labelled depth image.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Range image (metres, 0 = missing).
    pub depth: DepthImage,
    /// Positive grasp rectangles in the image's pixels.
    pub rects: Vec<GraspRect>,
    /// Crop centre, when not the image centre.
    pub center: Option<[f32; 2]>,
    /// The object shown (for object-wise splits).
    pub object_id: usize,
}

/// How a dataset is split into training and held-out parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// Shuffle the images (seeded), then hold out a block: unseen views of seen objects.
    ImageWise {
        /// Shuffle seed.
        seed: u64,
    },
    /// Hold out whole objects (by object id): unseen objects.
    ObjectWise,
}

/// Indices of the held-out part of fold `fold` of `n_folds` (the training part is the rest).
/// Image-wise shuffles the indices; object-wise assigns objects, in id order, to contiguous folds.
pub fn held_out(object_ids: &[usize], split: Split, n_folds: usize, fold: usize) -> Vec<usize> {
    let n_folds = n_folds.max(1);
    let fold = fold % n_folds;
    match split {
        Split::ImageWise { seed } => {
            let mut order: Vec<usize> = (0..object_ids.len()).collect();
            fastrand::Rng::with_seed(seed).shuffle(&mut order);
            let (start, end) = (
                fold * order.len() / n_folds,
                (fold + 1) * order.len() / n_folds,
            );
            let mut part = order[start..end].to_vec();
            part.sort_unstable();
            part
        }
        Split::ObjectWise => {
            let mut objects: Vec<usize> = object_ids.to_vec();
            objects.sort_unstable();
            objects.dedup();
            let (start, end) = (
                fold * objects.len() / n_folds,
                (fold + 1) * objects.len() / n_folds,
            );
            let chosen = &objects[start..end];
            (0..object_ids.len())
                .filter(|&idx| chosen.binary_search(&object_ids[idx]).is_ok())
                .collect()
        }
    }
}
