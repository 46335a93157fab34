//! The Jacquard grasping dataset layout (Depierre et al. 2018), read and written. A dataset is
//! a directory tree (the distribution's parts `Jacquard_Dataset_N/`, then one directory per
//! object) of images `<scene>_<object>`: the depth `<scene>_<object>_perfect_depth.tiff`
//! (float32 metres, 1024×1024; the rendered, noise-free depth the GG-CNN reference trains on) or,
//! when that is absent, `<scene>_<object>_stereo_depth.tiff`, and the grasps
//! `<scene>_<object>_grasps.txt`: one grasp per line, `x;y;theta;opening;jaw` in pixels and
//! degrees, the angle measured clockwise on screen (x right, y down), which is the negative of
//! this crate's counter-clockwise angle (the reference's `load_jacquard_file` flips it the same
//! way). Every image of one object has the same object id (object-wise splits hold out objects).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{Sample, bad, depth_file, read_dir, read_text};
use crate::GraspError;
use crate::geometry::{Grasp, GraspRect, wrap_half_turn};
use crate::preprocess::DepthImage;

/// Jacquard images are 1024×1024.
pub const SIDE: usize = 1024;

const GRASPS: &str = "_grasps.txt";
const PERFECT: &str = "_perfect_depth.tiff";
const STEREO: &str = "_stereo_depth.tiff";

/// Parses a `_grasps.txt` file's text into rectangles (Cornell corner order).
pub fn parse_grasps(text: &str, path: &Path) -> Result<Vec<GraspRect>, GraspError> {
    let mut rects = Vec::new();
    for (line_idx, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let values: Vec<f32> = line
            .split(';')
            .map(|field| field.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .map_err(|_| {
                bad(
                    path,
                    format!(
                        "line {}: `{line}` is not five numbers x;y;theta;opening;jaw",
                        line_idx + 1
                    ),
                )
            })?;
        let &[x, y, theta_deg, opening, jaw] = values.as_slice() else {
            return Err(bad(
                path,
                format!(
                    "line {}: {} fields (x;y;theta;opening;jaw has five)",
                    line_idx + 1,
                    values.len()
                ),
            ));
        };
        let finite = values.iter().all(|v| v.is_finite() && v.abs() < 1e5);
        if !finite || opening <= 0.0 || jaw <= 0.0 {
            return Err(bad(
                path,
                format!(
                    "line {}: `{line}` must be finite with a positive opening and jaw",
                    line_idx + 1
                ),
            ));
        }
        let grasp = Grasp {
            x,
            y,
            angle_rad: wrap_half_turn(-theta_deg.to_radians()),
            length_px: opening,
            width_px: jaw,
            quality: 1.0,
        };
        rects.push(grasp.rect());
    }
    Ok(rects)
}

/// Formats rectangles as a `_grasps.txt`.
pub fn format_grasps(rects: &[GraspRect]) -> String {
    rects
        .iter()
        .map(|rect| {
            let grasp = rect.grasp();
            format!(
                "{:.2};{:.2};{:.2};{:.2};{:.2}\n",
                grasp.x,
                grasp.y,
                -grasp.angle_rad.to_degrees(),
                grasp.length_px,
                grasp.width_px
            )
        })
        .collect()
}

/// One image of a dataset on disk.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// The image's name, `<scene>_<object>`.
    pub name: String,
    /// The grasps file.
    pub grasps: PathBuf,
    /// The depth file (perfect depth, else stereo depth).
    pub depth: PathBuf,
    /// Object id: the object's rank among the dataset's object names.
    pub object_id: usize,
}

/// Lists a dataset's images (up to three directory levels below `root`), sorted by object and
/// scene. No `_grasps.txt` anywhere is an error; so is a grasps file without its depth.
pub fn list(root: &Path) -> Result<Vec<Entry>, GraspError> {
    let mut found: Vec<(String, String, PathBuf)> = Vec::new();
    let mut dirs = vec![(root.to_path_buf(), 0)];
    while let Some((dir, level)) = dirs.pop() {
        for path in read_dir(&dir)? {
            if path.is_dir() {
                if level < 3 {
                    dirs.push((path, level + 1));
                }
                continue;
            }
            let Some(name) = path
                .file_name()
                .and_then(|name| name.to_str())
                .and_then(|name| name.strip_suffix(GRASPS))
            else {
                continue;
            };
            let Some((_, object)) = name.split_once('_') else {
                return Err(bad(&path, "not named <scene>_<object>_grasps.txt"));
            };
            found.push((object.to_owned(), name.to_owned(), path.clone()));
        }
    }
    if found.is_empty() {
        return Err(bad(
            root,
            "no Jacquard images (<scene>_<object>_grasps.txt) here or in its sub-directories",
        ));
    }
    found.sort();
    let mut ids = BTreeMap::new();
    for (object, ..) in &found {
        let next = ids.len();
        ids.entry(object.clone()).or_insert(next);
    }
    found
        .into_iter()
        .map(|(object, name, grasps)| {
            let dir = grasps.parent().unwrap_or(root);
            let perfect = dir.join(format!("{name}{PERFECT}"));
            let stereo = dir.join(format!("{name}{STEREO}"));
            let depth = if perfect.exists() {
                perfect
            } else if stereo.exists() {
                stereo
            } else {
                return Err(bad(
                    &grasps,
                    format!("no depth for image {name} ({name}{PERFECT} or {name}{STEREO})"),
                ));
            };
            Ok(Entry {
                object_id: ids[&object],
                name,
                grasps,
                depth,
            })
        })
        .collect()
}

/// Loads one image.
pub fn load(entry: &Entry) -> Result<Sample, GraspError> {
    Ok(Sample {
        depth: depth_file::read(&entry.depth)?,
        rects: parse_grasps(&read_text(&entry.grasps)?, &entry.grasps)?,
        center: None,
        object_id: entry.object_id,
    })
}

/// Writes an image as `<scene>_<object>` in the object's directory: its perfect depth and its
/// grasps.
pub fn write_image(
    root: &Path,
    scene: usize,
    object: &str,
    depth: &DepthImage,
    rects: &[GraspRect],
) -> Result<(), GraspError> {
    let dir = root.join(object);
    let io = |path: &Path, source| GraspError::Io {
        path: path.display().to_string(),
        source,
    };
    std::fs::create_dir_all(&dir).map_err(|source| io(&dir, source))?;
    let name = format!("{scene}_{object}");
    let depth_path = dir.join(format!("{name}{PERFECT}"));
    std::fs::write(&depth_path, depth_file::encode_tiff(depth)?)
        .map_err(|source| io(&depth_path, source))?;
    let grasps_path = dir.join(format!("{name}{GRASPS}"));
    std::fs::write(&grasps_path, format_grasps(rects)).map_err(|source| io(&grasps_path, source))
}
