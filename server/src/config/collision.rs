//! The collision config file (`[ik] collision = "open_arms_collision.toml"`): the pairs of links
//! that may touch, shape overrides for links whose URDF geometry does not fit, and the
//! avoidance's margin, activation distance and barrier weight. The SRDF of this robot, in TOML.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

use super::ConfigError;
use crate::ik::{Capsule, CollisionConfig, Cuboid, Shape};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCollision {
    #[serde(default = "default_margin")]
    margin_m: f64,
    #[serde(default = "default_activation")]
    activation_m: f64,
    #[serde(default = "default_weight")]
    barrier_weight: f64,
    #[serde(default = "default_fitted_radius")]
    fitted_radius_m: f64,
    #[serde(default)]
    ignore: Vec<String>,
    #[serde(default)]
    allow: Vec<RawAllow>,
    #[serde(default, rename = "override")]
    overrides: Vec<RawOverride>,
}

fn default_margin() -> f64 {
    CollisionConfig::default().margin_m
}
fn default_activation() -> f64 {
    CollisionConfig::default().activation_m
}
fn default_weight() -> f64 {
    CollisionConfig::default().barrier_weight
}
fn default_fitted_radius() -> f64 {
    CollisionConfig::default().fitted_radius_m
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAllow {
    links: [String; 2],
    /// Why (documentation only).
    #[serde(default)]
    #[allow(dead_code)]
    reason: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOverride {
    link: String,
    #[serde(default)]
    capsules: Vec<RawCapsule>,
    #[serde(default)]
    boxes: Vec<RawBox>,
    /// Why (documentation only).
    #[serde(default)]
    #[allow(dead_code)]
    reason: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCapsule {
    a: [f64; 3],
    b: [f64; 3],
    radius: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBox {
    center: [f64; 3],
    half_extents: [f64; 3],
}

fn invalid(file: &Path, key: String, message: &str) -> ConfigError {
    ConfigError::Invalid {
        path: file.to_owned(),
        key,
        message: message.to_owned(),
    }
}

/// Parses the collision config `text` (read from `file`, named in errors). The link names are
/// checked against the URDF when the model is built.
pub fn parse(file: &Path, text: &str) -> Result<CollisionConfig, ConfigError> {
    let raw: RawCollision = toml::from_str(text).map_err(|error| ConfigError::Parse {
        path: file.to_owned(),
        message: error.to_string(),
    })?;
    let finite = |values: &[f64]| values.iter().all(|value| value.is_finite());
    let mut overrides = Vec::new();
    for (index, entry) in raw.overrides.iter().enumerate() {
        let mut shapes = Vec::new();
        for (shape_idx, capsule) in entry.capsules.iter().enumerate() {
            let usable = finite(&capsule.a)
                && finite(&capsule.b)
                && capsule.radius.is_finite()
                && capsule.radius > 0.0;
            if !usable {
                return Err(invalid(
                    file,
                    format!("override[{index}].capsules[{shape_idx}]"),
                    "needs finite ends and a positive radius",
                ));
            }
            shapes.push(Shape::Capsule(Capsule {
                a: Vector3::from(capsule.a),
                b: Vector3::from(capsule.b),
                radius: capsule.radius,
            }));
        }
        for (shape_idx, cuboid) in entry.boxes.iter().enumerate() {
            if !finite(&cuboid.center)
                || !cuboid
                    .half_extents
                    .iter()
                    .all(|h| h.is_finite() && *h > 0.0)
            {
                return Err(invalid(
                    file,
                    format!("override[{index}].boxes[{shape_idx}]"),
                    "needs a finite centre and positive half extents",
                ));
            }
            shapes.push(Shape::Cuboid(Cuboid {
                center: Vector3::from(cuboid.center),
                rotation: Matrix3::identity(),
                half_extents: Vector3::from(cuboid.half_extents),
            }));
        }
        overrides.push((entry.link.clone(), shapes));
    }
    let config = CollisionConfig {
        margin_m: raw.margin_m,
        activation_m: raw.activation_m,
        barrier_weight: raw.barrier_weight,
        fitted_radius_m: raw.fitted_radius_m,
        allowed: raw.allow.into_iter().map(|allow| allow.links).collect(),
        overrides,
        ignored: raw.ignore,
    };
    if !(config.margin_m.is_finite() && config.margin_m >= 0.0) {
        return Err(invalid(file, "margin_m".into(), "must be finite and >= 0"));
    }
    if !(config.activation_m.is_finite() && config.activation_m > config.margin_m) {
        return Err(invalid(
            file,
            "activation_m".into(),
            "must be finite and > margin_m",
        ));
    }
    if !(config.barrier_weight.is_finite() && config.barrier_weight >= 0.0) {
        return Err(invalid(
            file,
            "barrier_weight".into(),
            "must be finite and >= 0",
        ));
    }
    if !(config.fitted_radius_m.is_finite() && config.fitted_radius_m > 0.0) {
        return Err(invalid(
            file,
            "fitted_radius_m".into(),
            "must be finite and > 0",
        ));
    }
    Ok(config)
}
