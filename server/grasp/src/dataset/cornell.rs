//! The Cornell grasping dataset layout, read and written. A dataset is a directory (with the
//! numbered sub-directories `01` … `10`, or flat) of images `pcdNNNN`: the depth as the original
//! ASCII point cloud `pcdNNNN.txt` (fields `x y z rgb index`, millimetres; pixel = index, value =
//! the Euclidean range, as the reference's `generate_cornell_depth.py` computes it) or as
//! `pcdNNNNd.tiff` (preferred when both exist), and the positive rectangles `pcdNNNNcpos.txt`
//! (four `x y` lines per rectangle, p0→p1 the closing edge; rectangles with NaN are skipped).
//! An optional `z.txt` maps images to objects (`NNNN OBJECT …` per line) for object-wise splits;
//! without it each image is its own object. The writer puts synthetic scenes in the same layout.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::{Sample, bad, depth_file, read_dir, read_text};
use crate::GraspError;
use crate::geometry::GraspRect;
use crate::preprocess::DepthImage;
use crate::synth::SynthScene;
use crate::synth::scene::NoiseModel;

/// Cornell frames are 640×480.
pub const WIDTH: usize = 640;
/// Cornell frames are 640×480.
pub const HEIGHT: usize = 480;

/// Parses a `cpos.txt` file's text.
pub fn parse_rects(text: &str, path: &Path) -> Result<Vec<GraspRect>, GraspError> {
    let mut points = Vec::new();
    for (line_idx, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let mut fields = line.split_whitespace();
        let mut coordinate = || -> Result<f32, GraspError> {
            let field = fields
                .next()
                .ok_or_else(|| bad(path, format!("line {}: expected `x y`", line_idx + 1)))?;
            field.parse::<f32>().map_err(|_| {
                bad(
                    path,
                    format!("line {}: `{field}` is not a number", line_idx + 1),
                )
            })
        };
        let (x, y) = (coordinate()?, coordinate()?);
        points.push([x, y]);
    }
    if points.len() % 4 != 0 {
        return Err(bad(
            path,
            format!("{} points (rectangles need four each)", points.len()),
        ));
    }
    Ok(points
        .chunks_exact(4)
        .map(|corners| GraspRect {
            corners: [corners[0], corners[1], corners[2], corners[3]],
        })
        .filter(|rect| rect.is_finite() && rect.corners.iter().flatten().all(|v| v.abs() < 1e5))
        .collect())
}

/// Parses an ASCII point cloud (`pcdNNNN.txt`) into a 640×480 range image.
pub fn parse_point_cloud(text: &str, path: &Path) -> Result<DepthImage, GraspError> {
    let mut lines = text.lines();
    let mut fields: Vec<String> = Vec::new();
    let mut in_data = false;
    for line in lines.by_ref() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix("FIELDS") {
            fields = rest.split_whitespace().map(str::to_owned).collect();
        } else if let Some(rest) = line.strip_prefix("DATA") {
            if rest.trim() != "ascii" {
                return Err(bad(
                    path,
                    format!("point cloud data is `{}` (only ascii is read)", rest.trim()),
                ));
            }
            in_data = true;
            break;
        }
    }
    if !in_data {
        return Err(bad(path, "no `DATA ascii` line (not a PCD point cloud)"));
    }
    let position = |name: &str| {
        fields
            .iter()
            .position(|field| field == name)
            .ok_or_else(|| bad(path, format!("no `{name}` field")))
    };
    let (xi, yi, zi, index_i) = (
        position("x")?,
        position("y")?,
        position("z")?,
        position("index")?,
    );
    let mut data = vec![0.0f32; WIDTH * HEIGHT];
    for (line_idx, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let values: Vec<&str> = line.split_whitespace().collect();
        if values.len() < fields.len() {
            return Err(bad(
                path,
                format!(
                    "point {}: {} values, {} fields",
                    line_idx + 1,
                    values.len(),
                    fields.len()
                ),
            ));
        }
        let number = |i: usize| {
            values[i].parse::<f64>().map_err(|_| {
                bad(
                    path,
                    format!("point {}: `{}` is not a number", line_idx + 1, values[i]),
                )
            })
        };
        let (x, y, z, index) = (number(xi)?, number(yi)?, number(zi)?, number(index_i)?);
        if !(index >= 0.0 && index < (WIDTH * HEIGHT) as f64) {
            return Err(bad(
                path,
                format!(
                    "point {}: pixel index {index} outside 640×480",
                    line_idx + 1
                ),
            ));
        }
        let range = (x * x + y * y + z * z).sqrt() / 1000.0;
        if range.is_finite() {
            data[index as usize] = range as f32;
        }
    }
    Ok(DepthImage {
        width: WIDTH,
        height: HEIGHT,
        data,
    })
}

/// Formats a range image as a Cornell ASCII point cloud (missing pixels are left out).
pub fn format_point_cloud(
    image: &DepthImage,
    intrinsics: &crate::synth::scene::Intrinsics,
) -> String {
    use std::fmt::Write;
    let points: Vec<(usize, [f32; 3])> = image
        .data
        .iter()
        .enumerate()
        .filter(|(_, range)| **range > 0.0 && range.is_finite())
        .map(|(idx, &range)| {
            let ray = intrinsics.ray((idx % image.width) as f32, (idx / image.width) as f32);
            (idx, ray.map(|v| v * range * 1000.0))
        })
        .collect();
    let mut text = String::new();
    let _ = write!(
        text,
        "# .PCD v.7 - Point Cloud Data file format\nFIELDS x y z rgb index\nSIZE 4 4 4 4 4\nTYPE F F F F U\nCOUNT 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n",
        n = points.len()
    );
    for (idx, [x, y, z]) in points {
        let _ = writeln!(text, "{x:.3} {y:.3} {z:.3} 0 {idx}");
    }
    text
}

/// Formats rectangles as a `cpos.txt`.
pub fn format_rects(rects: &[GraspRect]) -> String {
    rects
        .iter()
        .flat_map(|rect| rect.corners)
        .map(|[x, y]| format!("{x:.2} {y:.2}\n"))
        .collect()
}

/// One image of a dataset on disk.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Image number (`NNNN`).
    pub number: usize,
    /// The rectangles file.
    pub cpos: PathBuf,
    /// The depth file (`d.tiff`, else the point cloud).
    pub depth: PathBuf,
    /// Object id (from `z.txt`, else the image number).
    pub object_id: usize,
}

fn image_number(name: &str) -> Option<usize> {
    let digits = name.strip_prefix("pcd")?.strip_suffix("cpos.txt")?;
    (digits.len() >= 4 && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())?
}

/// Lists a dataset's images, sorted by number.
pub fn list(root: &Path) -> Result<Vec<Entry>, GraspError> {
    let mut dirs = vec![root.to_path_buf()];
    dirs.extend(read_dir(root)?.into_iter().filter(|path| path.is_dir()));
    let objects = match std::fs::read_to_string(root.join("z.txt")) {
        Ok(text) => parse_object_ids(&text),
        Err(_) => HashMap::new(),
    };
    let mut entries = Vec::new();
    for dir in dirs {
        for path in read_dir(&dir)? {
            let Some(number) = path
                .file_name()
                .and_then(|name| name.to_str())
                .and_then(image_number)
            else {
                continue;
            };
            let tiff = dir.join(format!("pcd{number:04}d.tiff"));
            let cloud = dir.join(format!("pcd{number:04}.txt"));
            let depth = if tiff.exists() {
                tiff
            } else if cloud.exists() {
                cloud
            } else {
                return Err(bad(
                    &path,
                    format!(
                        "no depth for image {number:04} (pcd{number:04}d.tiff or pcd{number:04}.txt)"
                    ),
                ));
            };
            entries.push(Entry {
                number,
                cpos: path,
                depth,
                object_id: objects.get(&number).copied().unwrap_or(number),
            });
        }
    }
    if entries.is_empty() {
        return Err(bad(
            root,
            "no Cornell images (pcdNNNNcpos.txt) here or in its sub-directories",
        ));
    }
    entries.sort_by_key(|entry| entry.number);
    Ok(entries)
}

fn parse_object_ids(text: &str) -> HashMap<usize, usize> {
    text.lines()
        .filter_map(|line| {
            let mut fields = line.split_whitespace();
            Some((fields.next()?.parse().ok()?, fields.next()?.parse().ok()?))
        })
        .collect()
}

/// Loads one image.
pub fn load(entry: &Entry) -> Result<Sample, GraspError> {
    let rects = parse_rects(&read_text(&entry.cpos)?, &entry.cpos)?;
    let is_cloud = entry.depth.extension().is_some_and(|ext| ext == "txt");
    let depth = if is_cloud {
        parse_point_cloud(&read_text(&entry.depth)?, &entry.depth)?
    } else {
        depth_file::read(&entry.depth)?
    };
    Ok(Sample {
        depth,
        rects,
        center: None,
        object_id: entry.object_id,
    })
}

/// What the writer puts on disk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriteOptions {
    /// Write `pcdNNNN.txt` point clouds (about 10 MB each) besides the TIFFs.
    pub point_clouds: bool,
    /// Write `pcdNNNNd.tiff`.
    pub tiff: bool,
}

/// Writes synthetic scene `idx` as image `100 + idx` in sub-directory `01 + idx / 100`, and
/// returns its `z.txt` line.
pub fn write_scene(
    root: &Path,
    idx: usize,
    scene: &SynthScene,
    noise: &NoiseModel,
    options: WriteOptions,
) -> Result<String, GraspError> {
    let number = 100 + idx;
    let dir = root.join(format!("{:02}", idx / 100 + 1));
    std::fs::create_dir_all(&dir).map_err(|source| GraspError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let write = |name: String, bytes: &[u8]| -> Result<(), GraspError> {
        let path = dir.join(name);
        std::fs::write(&path, bytes).map_err(|source| GraspError::Io {
            path: path.display().to_string(),
            source,
        })
    };
    let intrinsics = scene.scene.intrinsics;
    let depth = scene.depth_image(noise);
    write(
        format!("pcd{number:04}cpos.txt"),
        format_rects(&scene.grasp_rects()).as_bytes(),
    )?;
    if options.tiff {
        write(
            format!("pcd{number:04}d.tiff"),
            &depth_file::encode_tiff(&depth)?,
        )?;
    }
    if options.point_clouds || !options.tiff {
        write(
            format!("pcd{number:04}.txt"),
            format_point_cloud(&depth, &intrinsics).as_bytes(),
        )?;
    }
    let families: Vec<&str> = scene.families.iter().map(|family| family.name()).collect();
    Ok(format!("{number:04} {idx} {}\n", families.join("+")))
}
