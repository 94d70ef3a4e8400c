//! A URDF robot checked and reduced to a planar multibody description: rigid bodies
//! with their mass properties and the movable joints between them. Plain data, no
//! rapier state, so a plant can rebuild its world from it at any time (on `reset`,
//! in `clone_plant`) without touching the file system again.

use ebpilco_api::{Error, Result};
use rapier2d_f64::prelude::{Pose, Vector};
use urdf_rs::{JointType, Robot};

use crate::planar::{
    Mat3, PLANE_TOLERANCE, inertia_about_normal, norm, planar_pose, plane_violation, project, rpy_matrix,
};
use crate::tree::Tree;

/// Largest mass (kg) or inertia entry (kg·m²) a URDF may give: beyond it, products
/// with lengths and velocities in the simulation and the mass-matrix check lose the
/// precision (or overflow) that a physical robot's numbers never need.
const MAX_MAGNITUDE: f64 = 1e12;

/// One rigid body of the multibody: a URDF link together with every link welded to it
/// by fixed joints. Body 0 is the root, welded to the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// The URDF link whose frame is the body frame (the child of the movable joint
    /// that moves the body, or the root link).
    pub link: String,
    /// Total mass in kg.
    pub mass: f64,
    /// Centre of mass in the body frame.
    pub com: Vector,
    /// Moment of inertia about the centre of mass and the plane normal, kg·m².
    pub inertia: f64,
}

/// The kinds of joint a planar chain can have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// A slider: its coordinate is a length in m.
    Prismatic,
    /// A hinge with position limits: its coordinate is an angle in rad.
    Revolute,
    /// A hinge without limits.
    Continuous,
}

impl JointKind {
    /// Whether the coordinate is an angle.
    pub fn is_angular(self) -> bool {
        !matches!(self, JointKind::Prismatic)
    }
}

/// A movable joint, ready to become a rapier multibody joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The URDF name.
    pub name: String,
    /// Slider or hinge.
    pub kind: JointKind,
    /// Index of the parent body in [`Model::bodies`].
    pub parent_body: usize,
    /// Index of the child body in [`Model::bodies`].
    pub child_body: usize,
    /// The joint frame in the parent body frame. For a slider it is turned so that
    /// its x axis is the sliding axis: rapier's prismatic DOF is always local x.
    pub frame1: Pose,
    /// The joint frame in the child body frame (the identity for a hinge, the same
    /// turn as in `frame1` for a slider, so that the child keeps the URDF frame).
    pub frame2: Pose,
    /// `q_urdf = sign · q_rapier`: −1 for a hinge about +y, +1 otherwise.
    pub sign: f64,
    /// Position limits `[lower, upper]` in URDF convention, if the joint has any.
    pub limits: Option<[f64; 2]>,
    /// `<limit effort>` (0 when the URDF gives none, ∞ under URDF 1.2 when omitted).
    pub effort: f64,
    /// `<dynamics damping>`: viscous damping, N·s/m or N·m·s/rad.
    pub damping: f64,
    /// `<dynamics friction>`: dry (Coulomb) friction, N or N·m.
    pub friction: f64,
}

/// A URDF robot as a planar multibody.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Where the URDF came from (file name), used in every error message.
    pub source: String,
    /// Rigid bodies; `bodies[0]` is the root, fixed to the world.
    pub bodies: Vec<Body>,
    /// Movable joints in tree order (depth first from the root, children in file
    /// order); every parent body comes before its children.
    pub joints: Vec<Joint>,
    /// Names of the fixed joints (folded away), kept for error messages.
    pub fixed_joints: Vec<String>,
    /// Every URDF link: its name, the body it belongs to and its frame in the body
    /// frame (links on fixed joints, such as a massless `tip`, included).
    pub links: Vec<LinkPlace>,
}

/// Where a URDF link sits: in which body, at which pose in the body frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkPlace {
    /// The URDF link name.
    pub name: String,
    /// Index of its body in [`Model::bodies`].
    pub body: usize,
    /// The link frame in the body frame.
    pub pose: Pose,
}

/// Mass, first moment and second moment about the body origin, summed over links.
#[derive(Debug, Clone, Copy, Default)]
struct MassSum {
    mass: f64,
    moment: Vector,
    inertia_origin: f64,
}

impl MassSum {
    fn add(&mut self, mass: f64, com: Vector, inertia_com: f64) {
        self.mass += mass;
        self.moment += com * mass;
        // Parallel axis theorem: the body origin is the common reference point.
        self.inertia_origin += inertia_com + mass * com.length_squared();
    }

    fn body(&self, link: String) -> Body {
        let com = if self.mass > 0.0 {
            self.moment / self.mass
        } else {
            Vector::ZERO
        };
        let inertia = (self.inertia_origin - self.mass * com.length_squared()).max(0.0);
        Body {
            link,
            mass: self.mass,
            com,
            inertia,
        }
    }
}

pub(crate) fn joint_error(source: &str, joint: &str, reason: impl Into<String>) -> Error {
    Error::invalid(format!("{source}: joint '{joint}'"), reason)
}

pub(crate) fn link_error(source: &str, link: &str, reason: impl Into<String>) -> Error {
    Error::invalid(format!("{source}: link '{link}'"), reason)
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Model {
    /// Checks `robot` and reduces it to a planar multibody. `source` names the file in
    /// errors.
    pub fn from_robot(robot: &Robot, source: &str) -> Result<Model> {
        let tree = Tree::new(robot, source)?;
        let mut builder = Builder {
            robot,
            source,
            place: vec![None; robot.links.len()],
            bodies: vec![(robot.links[tree.root].name.clone(), MassSum::default())],
            joints: Vec::new(),
            fixed_joints: Vec::new(),
        };
        builder.place[tree.root] = Some((0, Pose::IDENTITY));
        for &j in &tree.order {
            builder.add_joint(&robot.joints[j], &tree)?;
        }
        builder.finish()
    }
}

/// Walks the tree, placing every link in a body and collecting the movable joints.
struct Builder<'a> {
    robot: &'a Robot,
    source: &'a str,
    /// (body index, link frame in the body frame) per link, once reached.
    place: Vec<Option<(usize, Pose)>>,
    bodies: Vec<(String, MassSum)>,
    joints: Vec<Joint>,
    fixed_joints: Vec<String>,
}

impl Builder<'_> {
    fn add_joint(&mut self, joint: &urdf_rs::Joint, tree: &Tree) -> Result<()> {
        let src = self.source;
        let name = joint.name.as_str();
        let err = |reason: String| joint_error(src, name, reason);
        let (Some(&parent), Some(&child)) = (
            tree.links.get(&joint.parent.link),
            tree.links.get(&joint.child.link),
        ) else {
            return Err(err("refers to a missing link".into()));
        };
        let (parent_body, parent_pose) = self.place[parent]
            .ok_or_else(|| err("was reached before its parent link (internal error)".into()))?;

        let xyz = *joint.origin.xyz;
        let rpy = *joint.origin.rpy;
        if !all_finite(&xyz) || !all_finite(&rpy) {
            return Err(err(format!("origin xyz={xyz:?} rpy={rpy:?} is not finite")));
        }
        let rot = rpy_matrix(rpy);
        if let Some(normal) = plane_violation(&rot) {
            return Err(err(format!(
                "origin rpy={rpy:?} does not keep the x–z motion plane: it turns the \
                 plane normal y into {normal:?}; only a pitch (rotation about y) is allowed"
            )));
        }
        if joint.mimic.is_some() {
            return Err(err(
                "is a mimic joint; coupled joints are not supported (the state would \
                 not be minimal)"
                    .into(),
            ));
        }
        let origin = parent_pose * planar_pose(xyz, &rot);

        let kind = match joint.joint_type {
            JointType::Fixed => {
                self.place[child] = Some((parent_body, origin));
                self.add_mass(child, parent_body, origin)?;
                self.fixed_joints.push(name.to_string());
                return Ok(());
            }
            JointType::Prismatic => JointKind::Prismatic,
            JointType::Revolute => JointKind::Revolute,
            JointType::Continuous => JointKind::Continuous,
            ref other => {
                return Err(err(format!(
                    "has type {other:?}, which a planar chain cannot simulate; use \
                     prismatic, revolute, continuous or fixed joints"
                )));
            }
        };

        let axis = *joint.axis.xyz;
        let length = norm(axis);
        if !(length.is_finite() && length > 0.0) {
            return Err(err(format!("axis {axis:?} has no direction")));
        }
        let unit = axis.map(|a| a / length);
        let (frame1, frame2, sign) = if kind == JointKind::Prismatic {
            if unit[1].abs() > PLANE_TOLERANCE {
                return Err(err(format!(
                    "prismatic axis {axis:?} is not in the x–z motion plane (its y \
                     component must be 0)"
                )));
            }
            // Turn both joint frames so that rapier's sliding axis (local x) is the
            // URDF axis; the child body keeps the URDF link frame.
            let turn = Pose::rotation(unit[2].atan2(unit[0]));
            (origin * turn, turn, 1.0)
        } else {
            if unit[0].abs() > PLANE_TOLERANCE || unit[2].abs() > PLANE_TOLERANCE {
                return Err(err(format!(
                    "revolute axis {axis:?} is not along ±y, the normal of the x–z \
                     motion plane"
                )));
            }
            // rapier's angle turns about −y (see `planar`).
            (origin, Pose::IDENTITY, -unit[1].signum())
        };

        let limit = &joint.limit;
        let limits = match kind {
            JointKind::Continuous => None,
            _ if limit.lower.is_nan() || limit.upper.is_nan() => {
                return Err(err("has a NaN position limit".into()));
            }
            _ if limit.lower > limit.upper => {
                return Err(err(format!(
                    "<limit lower=\"{}\" upper=\"{}\">: lower is above upper; swap them (or give neither, for no limit)",
                    limit.lower, limit.upper
                )));
            }
            // Equal bounds: urdf-rs's reading of a <limit> without lower and upper.
            _ => (limit.lower < limit.upper).then_some([limit.lower, limit.upper]),
        };
        let (damping, friction) = joint
            .dynamics
            .as_ref()
            .map(|d| (d.damping, d.friction))
            .unwrap_or((0.0, 0.0));
        for (what, v) in [("damping", damping), ("friction", friction)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(err(format!(
                    "<dynamics {what}=\"{v}\"> must be finite and non-negative"
                )));
            }
        }

        let child_body = self.bodies.len();
        self.bodies.push((joint.child.link.clone(), MassSum::default()));
        self.place[child] = Some((child_body, Pose::IDENTITY));
        self.add_mass(child, child_body, Pose::IDENTITY)?;
        self.joints.push(Joint {
            name: name.to_string(),
            kind,
            parent_body,
            child_body,
            frame1,
            frame2,
            sign,
            limits,
            effort: limit.effort,
            damping,
            friction,
        });
        Ok(())
    }

    /// Adds the `<inertial>` of link `l`, whose frame is `pose` in body `body`.
    fn add_mass(&mut self, l: usize, body: usize, pose: Pose) -> Result<()> {
        if body == 0 {
            return Ok(()); // welded to the world: its mass never moves
        }
        let link = &self.robot.links[l];
        let inertial = &link.inertial;
        let err = |reason: String| link_error(self.source, &link.name, reason);
        let mass = inertial.mass.value;
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(err(format!("mass {mass} must be finite and non-negative")));
        }
        if mass > MAX_MAGNITUDE {
            return Err(err(format!(
                "mass {mass:e} kg is above {MAX_MAGNITUDE:e} kg: the simulation cannot resolve it in double precision (check the URDF's units)"
            )));
        }
        let xyz = *inertial.origin.xyz;
        let rpy = *inertial.origin.rpy;
        let i = &inertial.inertia;
        let tensor: Mat3 = [
            [i.ixx, i.ixy, i.ixz],
            [i.ixy, i.iyy, i.iyz],
            [i.ixz, i.iyz, i.izz],
        ];
        if !all_finite(&xyz) || !all_finite(&rpy) || !tensor.iter().all(|r| all_finite(r)) {
            return Err(err("its <inertial> has a non-finite value".into()));
        }
        if tensor.iter().flatten().any(|v| v.abs() > MAX_MAGNITUDE) {
            return Err(err(format!(
                "its <inertia> has an entry above {MAX_MAGNITUDE:e} kg·m²: the simulation cannot resolve it in double precision (check the URDF's units)"
            )));
        }
        let inertia = inertia_about_normal(&tensor, &rpy_matrix(rpy));
        if inertia < -PLANE_TOLERANCE * (1.0 + tensor[1][1].abs()) {
            return Err(err(format!(
                "its moment of inertia about y is {inertia}, it must not be negative"
            )));
        }
        self.bodies[body]
            .1
            .add(mass, pose * project(xyz), inertia.max(0.0));
        Ok(())
    }

    fn finish(self) -> Result<Model> {
        let mut bodies = Vec::with_capacity(self.bodies.len());
        for (b, (link, sum)) in self.bodies.into_iter().enumerate() {
            if b > 0 && sum.mass <= 0.0 {
                let joint = self
                    .joints
                    .iter()
                    .find(|j| j.child_body == b)
                    .map(|j| j.name.as_str())
                    .unwrap_or("?");
                return Err(link_error(
                    self.source,
                    &link,
                    format!(
                        "is moved by joint '{joint}' but has no mass (together with the \
                         links fixed to it); give it an <inertial> with a positive <mass>"
                    ),
                ));
            }
            bodies.push(sum.body(link));
        }
        if self.joints.is_empty() {
            return Err(Error::invalid(
                self.source,
                "the robot has no prismatic, revolute or continuous joint, so it has no state",
            ));
        }
        let links = self
            .robot
            .links
            .iter()
            .zip(&self.place)
            .filter_map(|(link, place)| {
                place.map(|(body, pose)| LinkPlace {
                    name: link.name.clone(),
                    body,
                    pose,
                })
            })
            .collect();
        Ok(Model {
            source: self.source.to_string(),
            bodies,
            joints: self.joints,
            fixed_joints: self.fixed_joints,
            links,
        })
    }
}
