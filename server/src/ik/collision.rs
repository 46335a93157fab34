//! Self-collision model of the robot's arms and body, built from the URDF: which convex shapes
//! each link carries, which pairs may touch (the allowed pairs, as MoveIt's SRDF lists them),
//! and the distance queries the tracking solver keeps above a margin.
//!
//! The body (every link that no arm chain moves: torso, chest, head, clavicles at the girdle's
//! zero) is posed once in the root frame. Each arm's links are capsules carried by the moving
//! frame of the last chain joint before them. A link's shapes come from its `<collision>`
//! elements (cylinders become capsules with the same core segment, spheres zero-length
//! capsules, boxes stay boxes on the body and become their enclosing capsule on an arm), from an
//! override in the collision config, or, for an arm link without any, a capsule fitted from its
//! origin to its child joint. Links behind movable joints outside the arm chain (the fingers)
//! are left out: the hand's shape should cover them (an override does so for Open Arms).
//!
//! Pure; the per-step queries allocate nothing.

use nalgebra::{Matrix3, Vector3};

use super::model::{Chain, ChainPoses, Frame, JointVector, RobotModel};

mod geometry;

pub use geometry::{
    Capsule, Closest, Cuboid, Shape, capsule_capsule, capsule_cuboid, capsule_shape,
    segment_segment,
};

/// Most shapes one arm carries.
pub const MAX_ARM_SHAPES: usize = 24;

/// Settings of the collision model and of the avoidance.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionConfig {
    /// The final check: no pose closer than this is sent (m); default 0.01.
    pub margin_m: f64,
    /// The barrier acts on pairs closer than this (m); default 0.05.
    pub activation_m: f64,
    /// Weight of the barrier `w · Σ ((activation − d) / (activation − margin))²`; default 1.
    pub barrier_weight: f64,
    /// Radius of the capsules fitted to arm links without collision geometry (m); default 0.03.
    pub fitted_radius_m: f64,
    /// Link pairs that may touch (adjacent links, links that overlap by design).
    pub allowed: Vec<[String; 2]>,
    /// Links whose URDF collision geometry is replaced (shapes in the link frame).
    pub overrides: Vec<(String, Vec<Shape>)>,
    /// Links without collision shapes, whatever the URDF says.
    pub ignored: Vec<String>,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            margin_m: 0.01,
            activation_m: 0.05,
            barrier_weight: 1.0,
            fitted_radius_m: 0.03,
            allowed: Vec::new(),
            overrides: Vec::new(),
            ignored: Vec::new(),
        }
    }
}

/// Why the collision model could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CollisionError {
    /// The URDF or a chain is unusable.
    #[error("collision model: {0}")]
    Model(#[from] super::ModelError),
    /// A setting is out of range.
    #[error("collision model: {0}")]
    InvalidConfig(&'static str),
    /// A link named in the config is not in the URDF.
    #[error("collision model: unknown link `{0}`")]
    UnknownLink(String),
    /// An arm carries more than [`MAX_ARM_SHAPES`] shapes.
    #[error("collision model: arm `{0}` has more than {MAX_ARM_SHAPES} shapes")]
    TooManyShapes(String),
}

/// A capsule carried by a chain joint's moving frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Attached {
    link: u16,
    /// Index into [`Chain::poses`].
    joint: usize,
    local: Capsule,
}

/// One arm's shapes.
#[derive(Debug, Clone)]
struct ArmBody {
    base: String,
    base_in_root: Frame,
    shapes: Vec<Attached>,
}

/// The closest pair a query found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPair {
    /// The two links (indices into [`CollisionModel::link_names`]); the first is on this arm.
    pub links: [u16; 2],
    /// Their surface distance (m; negative when they overlap).
    pub distance_m: f64,
}

/// The collision model of a robot.
#[derive(Debug, Clone)]
pub struct CollisionModel {
    links: Vec<String>,
    statics: Vec<(u16, Shape)>,
    arms: Vec<ArmBody>,
    allowed: Vec<(u16, u16)>,
    config: CollisionConfig,
}

fn frame_of(pose: &urdf_rs::Pose) -> Frame {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    Frame {
        rotation: *nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw).matrix(),
        translation: Vector3::new(x, y, z),
    }
}

/// The URDF collision shapes of `link`, in the link frame (meshes are skipped).
fn urdf_shapes(link: &urdf_rs::Link) -> Vec<Shape> {
    link.collision
        .iter()
        .filter_map(|collision| {
            let origin = frame_of(&collision.origin);
            let shape = match &collision.geometry {
                urdf_rs::Geometry::Cylinder { radius, length } => Shape::Capsule(Capsule {
                    a: Vector3::new(0.0, 0.0, -0.5 * length),
                    b: Vector3::new(0.0, 0.0, 0.5 * length),
                    radius: *radius,
                }),
                urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule(Capsule {
                    a: Vector3::new(0.0, 0.0, -0.5 * length),
                    b: Vector3::new(0.0, 0.0, 0.5 * length),
                    radius: *radius,
                }),
                urdf_rs::Geometry::Sphere { radius } => {
                    Shape::Capsule(Capsule::sphere(Vector3::zeros(), *radius))
                }
                urdf_rs::Geometry::Box { size } => Shape::Cuboid(Cuboid {
                    center: Vector3::zeros(),
                    rotation: Matrix3::identity(),
                    half_extents: Vector3::from(size.0) * 0.5,
                }),
                urdf_rs::Geometry::Mesh { .. } => return None,
            };
            Some(shape.transformed(&origin.rotation, &origin.translation))
        })
        .collect()
}

/// The capsule that encloses `shape` (a box: along its longest axis, radius the half-diagonal
/// of the cross-section).
fn enclosing_capsule(shape: &Shape) -> Capsule {
    match shape {
        Shape::Capsule(capsule) => *capsule,
        Shape::Cuboid(cuboid) => {
            let h = cuboid.half_extents;
            let long = if h.x >= h.y && h.x >= h.z {
                0
            } else if h.y >= h.z {
                1
            } else {
                2
            };
            let (i, j) = ((long + 1) % 3, (long + 2) % 3);
            let axis = cuboid.rotation.column(long) * h[long];
            Capsule {
                a: cuboid.center - axis,
                b: cuboid.center + axis,
                radius: (h[i] * h[i] + h[j] * h[j]).sqrt(),
            }
        }
    }
}

fn positive(value: f64) -> bool {
    value.is_finite() && value > 0.0
}

impl CollisionModel {
    /// Builds the model of `urdf` in the frame of link `root`, with one arm per `(base, tip)`
    /// chain (the same chains the IK solves).
    pub fn new(
        urdf: &str,
        root: &str,
        arms: &[(&str, &str)],
        config: CollisionConfig,
    ) -> Result<CollisionModel, CollisionError> {
        CollisionModel::of_model(&RobotModel::from_urdf_str(urdf)?, root, arms, config)
    }

    /// [`CollisionModel::new`] from an already parsed URDF.
    pub fn of_model(
        model: &RobotModel,
        root: &str,
        arms: &[(&str, &str)],
        config: CollisionConfig,
    ) -> Result<CollisionModel, CollisionError> {
        let usable = config.margin_m.is_finite()
            && config.margin_m >= 0.0
            && config.activation_m.is_finite()
            && config.activation_m > config.margin_m
            && config.barrier_weight.is_finite()
            && config.barrier_weight >= 0.0
            && positive(config.fitted_radius_m);
        if !usable {
            return Err(CollisionError::InvalidConfig(
                "need 0 <= margin_m < activation_m, barrier_weight >= 0 and fitted_radius_m > 0",
            ));
        }
        let robot = model.robot();
        let links: Vec<String> = robot.links.iter().map(|link| link.name.clone()).collect();
        let index = |name: &str| {
            links
                .iter()
                .position(|link| link == name)
                .map(|index| index as u16)
                .ok_or_else(|| CollisionError::UnknownLink(name.to_owned()))
        };
        for (link, _) in &config.overrides {
            index(link)?;
        }
        for link in &config.ignored {
            index(link)?;
        }
        let mut allowed = Vec::new();
        for [first, second] in &config.allowed {
            let (a, b) = (index(first)?, index(second)?);
            allowed.push((a.min(b), a.max(b)));
        }
        allowed.sort_unstable();
        allowed.dedup();
        let chains = arms
            .iter()
            .map(|(base, tip)| model.chain(base, tip))
            .collect::<Result<Vec<_>, _>>()?;
        let shapes_of = |link: &urdf_rs::Link| -> Vec<Shape> {
            if config.ignored.contains(&link.name) {
                return Vec::new();
            }
            match config.overrides.iter().find(|(name, _)| *name == link.name) {
                Some((_, shapes)) => shapes.clone(),
                None => urdf_shapes(link),
            }
        };
        let mut bodies: Vec<ArmBody> = Vec::new();
        for (base, _) in arms {
            let base_in_root = model.chain(root, base)?;
            let base_in_root =
                Frame::from_isometry(&base_in_root.fk(&vec![0.0; base_in_root.dof()])?);
            bodies.push(ArmBody {
                base: (*base).to_owned(),
                base_in_root,
                shapes: Vec::new(),
            });
        }
        let mut statics = Vec::new();
        for (link_idx, link) in robot.links.iter().enumerate() {
            let mut placed = false;
            for (arm_idx, ((base, _), chain)) in arms.iter().zip(&chains).enumerate() {
                let Ok(to_link) = model.chain(base, &link.name) else {
                    continue;
                };
                let names = to_link.joint_names();
                let on_arm = names.len() <= chain.dof()
                    && names.iter().zip(chain.joint_names()).all(|(a, b)| a == b);
                placed = true;
                if !on_arm {
                    // Behind a joint the arm chain does not drive (a finger): left out.
                    break;
                }
                let mut shapes = shapes_of(link);
                if names.is_empty() {
                    // Before the first arm joint: part of the body.
                    let pose = bodies[arm_idx]
                        .base_in_root
                        .compose(&Frame::from_isometry(&to_link.fk(&[])?));
                    statics.extend(shapes.iter().map(|shape| {
                        (
                            link_idx as u16,
                            shape.transformed(&pose.rotation, &pose.translation),
                        )
                    }));
                    break;
                }
                let zeros = JointVector::zeros();
                let mut poses = ChainPoses::new();
                chain.poses(&zeros, &mut poses);
                let joint = chain.moving_index_of_variable(names.len() - 1);
                let link_pose = Frame::from_isometry(&to_link.fk(&vec![0.0; names.len()])?);
                let carrier = poses.frames[joint];
                let offset = Frame {
                    rotation: carrier.rotation.transpose() * link_pose.rotation,
                    translation: carrier
                        .rotation
                        .tr_mul(&(link_pose.translation - carrier.translation)),
                };
                let towards_tip = model.chain(&link.name, chain.tip()).is_ok();
                if shapes.is_empty() && towards_tip && !config.ignored.contains(&link.name) {
                    // Fitted: from the link origin to its (single) child joint, for links
                    // between the base and the tip (not the finger bases beyond it).
                    let children: Vec<&urdf_rs::Joint> = robot
                        .joints
                        .iter()
                        .filter(|joint| joint.parent.link == link.name)
                        .collect();
                    if let [child] = children.as_slice() {
                        let end = Vector3::from(child.origin.xyz.0);
                        if end.norm() > 1e-6 {
                            shapes.push(Shape::Capsule(Capsule {
                                a: Vector3::zeros(),
                                b: end,
                                radius: config.fitted_radius_m,
                            }));
                        }
                    }
                }
                for shape in &shapes {
                    let capsule = enclosing_capsule(shape);
                    bodies[arm_idx].shapes.push(Attached {
                        link: link_idx as u16,
                        joint,
                        local: capsule.transformed(&offset.rotation, &offset.translation),
                    });
                }
                break;
            }
            if placed {
                continue;
            }
            // On no arm: part of the body, if it hangs below the root.
            let Ok(to_link) = model.chain(root, &link.name) else {
                continue;
            };
            let pose = Frame::from_isometry(&to_link.fk(&vec![0.0; to_link.dof()])?);
            statics.extend(shapes_of(link).iter().map(|shape| {
                (
                    link_idx as u16,
                    shape.transformed(&pose.rotation, &pose.translation),
                )
            }));
        }
        for body in &bodies {
            if body.shapes.len() > MAX_ARM_SHAPES {
                return Err(CollisionError::TooManyShapes(body.base.clone()));
            }
        }
        Ok(CollisionModel {
            links,
            statics,
            arms: bodies,
            allowed,
            config,
        })
    }

    /// Every link name (the indices of [`ClosestPair::links`]).
    pub fn link_names(&self) -> &[String] {
        &self.links
    }

    /// The settings.
    pub fn config(&self) -> &CollisionConfig {
        &self.config
    }

    fn is_allowed(&self, a: u16, b: u16) -> bool {
        self.allowed.binary_search(&(a.min(b), a.max(b))).is_ok()
    }

    /// The collision view of arm `arm` (an index of the `arms` given to
    /// [`CollisionModel::new`]) for its tracking solver: its shapes against the body's, its own
    /// and every other arm's, all in the arm's base frame.
    pub fn arm(&self, arm: usize) -> Option<ArmCollision> {
        let body = self.arms.get(arm)?;
        let to_base = body.base_in_root.inverse();
        let statics: Vec<(u16, Shape)> = self
            .statics
            .iter()
            .map(|(link, shape)| {
                (
                    *link,
                    shape.transformed(&to_base.rotation, &to_base.translation),
                )
            })
            .collect();
        let others: Vec<(u16, Capsule)> = self
            .arms
            .iter()
            .enumerate()
            .filter(|(index, _)| *index != arm)
            .flat_map(|(_, other)| other.shapes.iter().map(|shape| (shape.link, shape.local)))
            .collect();
        let mut static_pairs = Vec::new();
        let mut other_pairs = Vec::new();
        let mut self_pairs = Vec::new();
        for (own_idx, own) in body.shapes.iter().enumerate() {
            for (static_idx, (link, _)) in statics.iter().enumerate() {
                if !self.is_allowed(own.link, *link) {
                    static_pairs.push((own_idx as u16, static_idx as u16));
                }
            }
            for (other_idx, (link, _)) in others.iter().enumerate() {
                if !self.is_allowed(own.link, *link) {
                    other_pairs.push((own_idx as u16, other_idx as u16));
                }
            }
            for (second_idx, second) in body.shapes.iter().enumerate().skip(own_idx + 1) {
                if second.link != own.link && !self.is_allowed(own.link, second.link) {
                    self_pairs.push((own_idx as u16, second_idx as u16));
                }
            }
        }
        Some(ArmCollision {
            own: body.shapes.clone(),
            to_base,
            statics,
            // Until the other arm's pose is known, its shapes are far away.
            others: others
                .iter()
                .map(|(link, capsule)| (*link, far_away(capsule)))
                .collect(),
            static_pairs,
            other_pairs,
            self_pairs,
            margin_m: self.config.margin_m,
            activation_m: self.config.activation_m,
            barrier_weight: self.config.barrier_weight,
        })
    }

    /// Number of shapes arm `arm` carries.
    pub fn arm_shape_count(&self, arm: usize) -> usize {
        self.arms.get(arm).map_or(0, |body| body.shapes.len())
    }
}

fn far_away(capsule: &Capsule) -> Capsule {
    Capsule {
        a: Vector3::repeat(1e3),
        b: Vector3::repeat(1e3),
        radius: capsule.radius,
    }
}

/// One pair closer than the activation distance.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Contact {
    /// The arm's shape (index) and the point on it.
    pub(crate) own: usize,
    pub(crate) own_point: Vector3<f64>,
    /// The other shape when it is on the same arm, with its point.
    pub(crate) second: Option<(usize, Vector3<f64>)>,
    /// The query's result.
    pub(crate) closest: Closest,
    /// Links of the pair.
    pub(crate) links: [u16; 2],
}

/// One arm's view of the collision model, owned by its tracking solver.
#[derive(Debug, Clone)]
pub struct ArmCollision {
    own: Vec<Attached>,
    to_base: Frame,
    statics: Vec<(u16, Shape)>,
    others: Vec<(u16, Capsule)>,
    static_pairs: Vec<(u16, u16)>,
    other_pairs: Vec<(u16, u16)>,
    self_pairs: Vec<(u16, u16)>,
    margin_m: f64,
    activation_m: f64,
    barrier_weight: f64,
}

impl ArmCollision {
    /// Number of shapes on this arm.
    pub fn shape_count(&self) -> usize {
        self.own.len()
    }

    /// Number of shapes of the other arms ([`ArmCollision::set_other_arms`]).
    pub fn other_shape_count(&self) -> usize {
        self.others.len()
    }

    /// Pairs checked (body, other arms, own).
    pub fn pair_count(&self) -> usize {
        self.static_pairs.len() + self.other_pairs.len() + self.self_pairs.len()
    }

    /// The final check's margin (m).
    pub fn margin_m(&self) -> f64 {
        self.margin_m
    }

    /// The barrier's activation distance (m).
    pub fn activation_m(&self) -> f64 {
        self.activation_m
    }

    /// The barrier's weight.
    pub fn barrier_weight(&self) -> f64 {
        self.barrier_weight
    }

    /// This arm's shapes at `q`, in the root frame, written to `out` (up to its length); for the
    /// other arms' [`ArmCollision::set_other_arms`]. No allocation.
    pub fn posed_in_root(&self, chain: &Chain, q: &[f64], out: &mut [Capsule]) {
        let mut vector = JointVector::zeros();
        for (slot, value) in vector.iter_mut().zip(q) {
            *slot = *value;
        }
        let mut poses = ChainPoses::new();
        chain.poses(&vector, &mut poses);
        let to_root = self.to_base.inverse();
        for (slot, shape) in out.iter_mut().zip(&self.own) {
            let frame = to_root.compose(&poses.frames[shape.joint]);
            *slot = shape.local.transformed(&frame.rotation, &frame.translation);
        }
    }

    /// The other arms' shapes in the root frame, in model order (as
    /// [`ArmCollision::posed_in_root`] writes them); extra values are ignored, missing ones
    /// keep their previous pose. No allocation.
    pub fn set_other_arms(&mut self, capsules_in_root: &[Capsule]) {
        for ((_, slot), capsule) in self.others.iter_mut().zip(capsules_in_root) {
            *slot = capsule.transformed(&self.to_base.rotation, &self.to_base.translation);
        }
    }

    /// Poses this arm's shapes at `q` (base frame) into `posed`.
    fn pose(
        &self,
        chain: &Chain,
        q: &JointVector,
        poses: &mut ChainPoses,
        posed: &mut [Capsule; MAX_ARM_SHAPES],
    ) {
        chain.poses(q, poses);
        for (slot, shape) in posed.iter_mut().zip(&self.own) {
            let frame = &poses.frames[shape.joint];
            *slot = shape.local.transformed(&frame.rotation, &frame.translation);
        }
    }

    /// Visits every checked pair whose bounding spheres are closer than `within` at `q`, with
    /// its query result; returns the closest pair among them. `poses` is left at `q`.
    pub(crate) fn contacts(
        &self,
        chain: &Chain,
        q: &JointVector,
        within: f64,
        poses: &mut ChainPoses,
        mut visit: impl FnMut(&Contact),
    ) -> Option<ClosestPair> {
        let mut posed = [Capsule::sphere(Vector3::zeros(), 0.0); MAX_ARM_SHAPES];
        self.pose(chain, q, poses, &mut posed);
        let mut closest: Option<ClosestPair> = None;
        let mut consider = |contact: Contact| {
            if closest.is_none_or(|best| contact.closest.distance < best.distance_m) {
                closest = Some(ClosestPair {
                    links: contact.links,
                    distance_m: contact.closest.distance,
                });
            }
            if contact.closest.distance < within {
                visit(&contact);
            }
        };
        let near = |a: (Vector3<f64>, f64), b: (Vector3<f64>, f64)| {
            (a.0 - b.0).norm() - a.1 - b.1 < within
        };
        for (own, static_idx) in &self.static_pairs {
            let (own, static_idx) = (*own as usize, *static_idx as usize);
            let (link, shape) = &self.statics[static_idx];
            if !near(posed[own].bounding_sphere(), shape.bounding_sphere()) {
                continue;
            }
            let result = capsule_shape(&posed[own], shape);
            consider(Contact {
                own,
                own_point: result.on_a,
                second: None,
                closest: result,
                links: [self.own[own].link, *link],
            });
        }
        for (own, other_idx) in &self.other_pairs {
            let (own, other_idx) = (*own as usize, *other_idx as usize);
            let (link, capsule) = &self.others[other_idx];
            if !near(posed[own].bounding_sphere(), capsule.bounding_sphere()) {
                continue;
            }
            let result = capsule_capsule(&posed[own], capsule);
            consider(Contact {
                own,
                own_point: result.on_a,
                second: None,
                closest: result,
                links: [self.own[own].link, *link],
            });
        }
        for (first, second) in &self.self_pairs {
            let (first, second) = (*first as usize, *second as usize);
            if !near(
                posed[first].bounding_sphere(),
                posed[second].bounding_sphere(),
            ) {
                continue;
            }
            let result = capsule_capsule(&posed[first], &posed[second]);
            consider(Contact {
                own: first,
                own_point: result.on_a,
                second: Some((second, result.on_b)),
                closest: result,
                links: [self.own[first].link, self.own[second].link],
            });
        }
        closest
    }

    /// The closest checked pair at `q` among those within the activation distance (None when
    /// every pair is farther).
    pub fn closest(&self, chain: &Chain, q: &JointVector) -> Option<ClosestPair> {
        let mut poses = ChainPoses::new();
        self.contacts(chain, q, self.activation_m, &mut poses, |_| {})
            .filter(|pair| pair.distance_m < self.activation_m)
    }

    /// Gradient of the barrier `w · Σ ((a − d) / (a − m))²` over the pairs closer than the
    /// activation distance `a`, and its Gauss–Newton Hessian `Σ 2w/(a−m)² ∇d ∇dᵀ`, added to
    /// `gradient` and `hessian` (joint space). Returns whether any pair was active, and the
    /// closest pair.
    pub(crate) fn barrier(
        &self,
        chain: &Chain,
        q: &JointVector,
        gradient: &mut JointVector,
        hessian: &mut nalgebra::SMatrix<f64, { super::MAX_DOF }, { super::MAX_DOF }>,
    ) -> (bool, Option<ClosestPair>) {
        let mut poses = ChainPoses::new();
        let mut active = false;
        let span = self.activation_m - self.margin_m;
        let scale = self.barrier_weight / (span * span);
        let mut contacts = [None; 16];
        let mut count = 0;
        let closest = self.contacts(chain, q, self.activation_m, &mut poses, |contact| {
            if count < contacts.len() {
                contacts[count] = Some(*contact);
                count += 1;
            }
        });
        for contact in contacts.iter().take(count).flatten() {
            active = true;
            let normal = contact.closest.normal;
            let jacobian = chain.attached_point_jacobian(
                &poses,
                self.own[contact.own].joint,
                &contact.own_point,
            );
            let mut slope: JointVector = jacobian.transpose() * normal;
            if let Some((second, point)) = contact.second {
                let jacobian =
                    chain.attached_point_jacobian(&poses, self.own[second].joint, &point);
                slope -= jacobian.transpose() * normal;
            }
            let excess = self.activation_m - contact.closest.distance;
            *gradient -= slope * (2.0 * scale * excess);
            *hessian += slope * slope.transpose() * (2.0 * scale);
        }
        (active, closest)
    }
}

#[cfg(test)]
pub(crate) mod tests;
