//! Labelled depth images for training and evaluation: `Sample`, the Cornell-layout reader and
//! writer (`cornell`), depth files (`depth_file`: Cornell `pcdNNNNd.tiff`, 16-bit PNG in mm),
//! and the image-wise, object-wise and k-fold splits.

pub mod cornell;
pub mod depth_file;

use crate::geometry::GraspRect;
use crate::preprocess::DepthImage;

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
