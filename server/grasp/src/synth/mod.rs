//! Synthetic grasping scenes: procedural objects of several shape families on a table, seen by a
//! noisy depth camera, with analytic antipodal grasp rectangles. Scene `idx` of seed `seed` is
//! always the same scene, so a held-out set is a seed and an index range.

pub mod grasps;
pub mod scene;
pub mod shape;

use grasps::{Gripper, object_grasps};
use scene::{Intrinsics, NoiseModel, PlacedObject, Scene, Table, Window};
use shape::Shape;

use crate::geometry::GraspRect;

/// A shape family of the generator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Family {
    /// Boxes.
    Box,
    /// Standing cylinders.
    Cylinder,
    /// Lying cylinders.
    LyingCylinder,
    /// Ellipsoids.
    Ellipsoid,
    /// Lying capsules (held out by default).
    Capsule,
    /// Flat rings (held out by default).
    Torus,
    /// Lying bottles (held out by default).
    Bottle,
}

impl Family {
    /// Every family.
    pub const ALL: [Family; 7] = [
        Family::Box,
        Family::Cylinder,
        Family::LyingCylinder,
        Family::Ellipsoid,
        Family::Capsule,
        Family::Torus,
        Family::Bottle,
    ];
    /// The families the committed weights are trained on.
    pub const TRAINING: [Family; 4] = [
        Family::Box,
        Family::Cylinder,
        Family::LyingCylinder,
        Family::Ellipsoid,
    ];
    /// The families held out of training (the object-wise analogue).
    pub const HELD_OUT: [Family; 3] = [Family::Capsule, Family::Torus, Family::Bottle];

    /// The family's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Family::Box => "box",
            Family::Cylinder => "cylinder",
            Family::LyingCylinder => "lying-cylinder",
            Family::Ellipsoid => "ellipsoid",
            Family::Capsule => "capsule",
            Family::Torus => "torus",
            Family::Bottle => "bottle",
        }
    }

    /// Parses a name.
    pub fn parse(name: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|family| family.name() == name)
    }

    /// Parses a comma-separated list; `training`, `held-out` and `all` name the sets.
    pub fn parse_list(list: &str) -> Result<Vec<Family>, String> {
        let mut families = Vec::new();
        for name in list
            .split(',')
            .map(str::trim)
            .filter(|name| !name.is_empty())
        {
            match name {
                "training" => families.extend(Family::TRAINING),
                "held-out" => families.extend(Family::HELD_OUT),
                "all" => families.extend(Family::ALL),
                _ => families.push(Family::parse(name).ok_or_else(|| {
                    let known: Vec<&str> = Family::ALL.iter().map(|family| family.name()).collect();
                    format!(
                        "unknown shape family `{name}` (known: {}, training, held-out, all)",
                        known.join(", ")
                    )
                })?),
            }
        }
        if families.is_empty() {
            return Err("the shape family list is empty".to_owned());
        }
        Ok(families)
    }

    fn sample(self, rng: &mut fastrand::Rng) -> Shape {
        let mut uniform = |lo: f32, hi: f32| lo + (hi - lo) * rng.f32();
        match self {
            Family::Box => {
                let length = uniform(0.04, 0.16);
                let width = uniform(0.025, 0.08).min(length);
                Shape::Box {
                    length,
                    width,
                    height: uniform(0.02, 0.10),
                }
            }
            Family::Cylinder => Shape::Cylinder {
                radius: uniform(0.015, 0.045),
                height: uniform(0.03, 0.15),
            },
            Family::LyingCylinder => Shape::LyingCylinder {
                radius: uniform(0.012, 0.04),
                length: uniform(0.06, 0.18),
            },
            Family::Ellipsoid => {
                let a = uniform(0.025, 0.08);
                let b = uniform(0.02, a.max(0.021));
                Shape::Ellipsoid {
                    a,
                    b,
                    c: uniform(0.015, 0.05),
                }
            }
            Family::Capsule => Shape::Capsule {
                radius: uniform(0.012, 0.035),
                length: uniform(0.04, 0.14),
            },
            Family::Torus => Shape::Torus {
                major: uniform(0.025, 0.04),
                minor: uniform(0.008, 0.015),
            },
            Family::Bottle => Shape::Bottle {
                body_radius: uniform(0.025, 0.04),
                body_length: uniform(0.08, 0.14),
                shoulder: uniform(0.02, 0.04),
                neck_radius: uniform(0.01, 0.015),
                neck_length: uniform(0.03, 0.05),
            },
        }
    }
}

/// What the generator draws.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    /// Families objects are drawn from (uniformly).
    pub families: Vec<Family>,
    /// At most this many objects per scene (at least one).
    pub max_objects: usize,
    /// The camera.
    pub intrinsics: Intrinsics,
    /// Noise and holes.
    pub noise: NoiseModel,
    /// The gripper the labels are for.
    pub gripper: Gripper,
    /// Objects are placed within this radius of the optical axis (metres).
    pub placement_radius_m: f32,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            families: Family::TRAINING.to_vec(),
            max_objects: 3,
            intrinsics: Intrinsics::cornell(),
            noise: NoiseModel::default(),
            gripper: Gripper::default(),
            placement_radius_m: 0.09,
        }
    }
}

/// A generated scene with its labels.
#[derive(Clone, Debug)]
pub struct SynthScene {
    /// Geometry and camera.
    pub scene: Scene,
    /// The family of each object.
    pub families: Vec<Family>,
    /// Positive grasp rectangles in full-image pixels, each with its object's index.
    pub rects: Vec<(GraspRect, usize)>,
    /// Seed of the noise draw.
    noise_seed: u64,
}

impl SynthScene {
    /// The rectangles without object indices.
    pub fn grasp_rects(&self) -> Vec<GraspRect> {
        self.rects.iter().map(|(rect, _)| *rect).collect()
    }

    /// The noisy range image of a window (0 = missing), as the camera would deliver it.
    pub fn depth(&self, window: Window, noise: &NoiseModel) -> Vec<f32> {
        let mut depth = self.scene.render(window);
        let mut rng = fastrand::Rng::with_seed(self.noise_seed);
        scene::add_noise(&mut depth, window.width, noise, &mut rng);
        depth
    }

    /// The noisy range image of the whole frame.
    pub fn depth_image(&self, noise: &NoiseModel) -> crate::preprocess::DepthImage {
        let intrinsics = self.scene.intrinsics;
        let window = Window {
            x0: 0,
            y0: 0,
            width: intrinsics.width,
            height: intrinsics.height,
        };
        crate::preprocess::DepthImage {
            width: window.width,
            height: window.height,
            data: self.depth(window, noise),
        }
    }
}

/// The seed of scene `idx` of a generator seed (splitmix64 of both).
fn scene_seed(seed: u64, idx: u64) -> u64 {
    let mut z = seed
        ^ idx
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Generates scene `idx` of `seed`: a scene with at least one grasp.
pub fn generate(config: &SynthConfig, seed: u64, idx: u64) -> SynthScene {
    let mut rng = fastrand::Rng::with_seed(scene_seed(seed, idx));
    loop {
        let table = Table {
            distance: 0.6 + 0.1 * rng.f32(),
            tilt_x: (rng.f32() - 0.5) * 0.06,
            tilt_y: (rng.f32() - 0.5) * 0.06,
        };
        let n_objects = rng.usize(1..=config.max_objects.max(1));
        let mut objects: Vec<PlacedObject> = Vec::new();
        let mut families = Vec::new();
        for _ in 0..n_objects {
            let family = config.families[rng
                .usize(0..config.families.len().max(1))
                .min(config.families.len() - 1)];
            let shape = family.sample(&mut rng);
            let footprint = shape.footprint_radius();
            for _attempt in 0..40 {
                let radius = config.placement_radius_m * rng.f32().sqrt();
                let phi = std::f32::consts::TAU * rng.f32();
                let (x, y) = (radius * phi.cos(), radius * phi.sin());
                let clear = objects.iter().all(|other| {
                    let dx = other.origin[0] - x;
                    let dy = other.origin[1] - y;
                    (dx * dx + dy * dy).sqrt() > footprint + other.shape.footprint_radius() + 0.005
                });
                if clear {
                    objects.push(PlacedObject {
                        shape,
                        origin: [x, y, table.z_at(x, y)],
                        yaw_rad: std::f32::consts::TAU * rng.f32(),
                    });
                    families.push(family);
                    break;
                }
            }
        }
        let scene = Scene {
            intrinsics: config.intrinsics,
            table,
            objects,
        };
        let mut rects = Vec::new();
        for (object_idx, object) in scene.objects.iter().enumerate() {
            for rect in object_grasps(&scene, object, &config.gripper) {
                rects.push((rect, object_idx));
            }
        }
        if !rects.is_empty() {
            return SynthScene {
                scene,
                families,
                rects,
                noise_seed: rng.u64(..),
            };
        }
    }
}
