//! [`PlanarChain`]: the kinematic tree of a planar robot, as a plant describes itself
//! in its [`SystemSpec`](crate::SystemSpec), and its forward kinematics with exact
//! first and second derivatives.
//!
//! Generic costs and success conditions read a robot's geometry from here (where its
//! tip is, how a link is oriented) instead of from constants, so the same config
//! shape serves a cart-pole, a pendubot or any planar URDF robot.
//!
//! Conventions: planar coordinates are `(x, z)` of the URDF's x–z plane, `z` up;
//! angles are counter-clockwise in that plane (from `+x` toward `+z`), i.e. right-hand
//! rotations about `−y`. A hinge whose URDF axis is `0 -1 0` therefore turns by
//! `+q`, one with axis `0 1 0` by `−q`.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A rigid placement in the plane: translation `(x, z)` in m, then rotation `angle`
/// in rad.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanarPose {
    /// Translation along x, m.
    pub x: f64,
    /// Translation along z, m.
    pub z: f64,
    /// Rotation, rad (counter-clockwise in the x–z plane).
    pub angle: f64,
}

/// How a joint moves its child link relative to the joint frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum JointMotion {
    /// A slider: the child translates by `q · axis` (unit vector in the joint frame).
    Slide {
        /// Unit direction of the slide in the joint frame, `(x, z)`.
        axis: [f64; 2],
    },
    /// A hinge: the child turns by `sign · q` about the joint frame's origin.
    Turn {
        /// `+1` for a URDF axis `0 -1 0`, `−1` for `0 1 0`.
        sign: f64,
    },
}

/// One movable joint of a [`PlanarChain`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainJoint {
    /// The joint's name (the URDF joint name).
    pub name: String,
    /// Index of the joint that moves the parent link; `None` for a joint on the world.
    pub parent: Option<usize>,
    /// The joint frame in the parent link's frame (before the joint moves).
    pub origin: PlanarPose,
    /// Slide or turn.
    pub motion: JointMotion,
    /// Index of the joint coordinate `q` in the state vector.
    pub state: usize,
}

/// A named frame fixed to a link: a link's own frame, or a massless marker link (such
/// as `tip`) welded to one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainLink {
    /// The link's name (the URDF link name).
    pub name: String,
    /// Index of the joint that moves it; `None` for a link welded to the world.
    pub joint: Option<usize>,
    /// Its frame in the frame of that joint's child link.
    pub pose: PlanarPose,
}

/// The kinematic tree of a planar robot: joints in an order where every parent comes
/// before its children, and the named link frames.
///
/// ```
/// use ebpilco_api::kinematics::{ChainJoint, ChainLink, JointMotion, PlanarChain, PlanarPose};
/// // A pendulum of length 0.5 m hinged at the origin, hanging down at q = 0.
/// let chain = PlanarChain {
///     joints: vec![ChainJoint {
///         name: "hinge".into(),
///         parent: None,
///         origin: PlanarPose::default(),
///         motion: JointMotion::Turn { sign: 1.0 },
///         state: 0,
///     }],
///     links: vec![ChainLink {
///         name: "tip".into(),
///         joint: Some(0),
///         pose: PlanarPose { x: 0.0, z: -0.5, angle: 0.0 },
///     }],
/// };
/// chain.check(2).unwrap();
/// let up = chain.link_position(0, &[std::f64::consts::PI, 0.0]);
/// assert!((up[0] - 0.0).abs() < 1e-12 && (up[1] - 0.5).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanarChain {
    /// Movable joints, parents before children.
    pub joints: Vec<ChainJoint>,
    /// Named link frames.
    pub links: Vec<ChainLink>,
}

/// The world placement of one joint at a state.
#[derive(Debug, Clone, Copy, Default)]
struct JointFrame {
    /// The joint frame's origin before the joint moves (the hinge point).
    pivot: [f64; 2],
    /// The joint frame's rotation before the joint moves.
    angle_before: f64,
    /// The child link frame after the joint moved: origin and rotation.
    pos: [f64; 2],
    angle: f64,
}

/// Position and first and second derivatives of a point with respect to the state.
#[derive(Debug, Clone, PartialEq)]
pub struct PointExpansion {
    /// The point `(x, z)`.
    pub position: [f64; 2],
    /// `∂(x, z)/∂state`, row-major `2 × nx`.
    pub jacobian: Vec<f64>,
    /// `∂²x/∂state²` then `∂²z/∂state²`, each row-major `nx × nx`.
    pub hessian: [Vec<f64>; 2],
}

fn rotate(angle: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// `v` turned by +90°: the derivative of a rotation applied to `v`.
fn perp(v: [f64; 2]) -> [f64; 2] {
    [-v[1], v[0]]
}

fn place(pos: [f64; 2], angle: f64, pose: &PlanarPose) -> ([f64; 2], f64) {
    let d = rotate(angle, [pose.x, pose.z]);
    ([pos[0] + d[0], pos[1] + d[1]], angle + pose.angle)
}

impl PlanarChain {
    /// Checks indices and values against a state of `state_dim` entries: parents before
    /// children, distinct in-range state indices, unit slide axes, hinge signs ±1,
    /// finite poses, unique link names.
    pub fn check(&self, state_dim: usize) -> Result<()> {
        let finite = |p: &PlanarPose| p.x.is_finite() && p.z.is_finite() && p.angle.is_finite();
        let mut used = vec![false; state_dim];
        for (j, joint) in self.joints.iter().enumerate() {
            let what = format!("chain joint '{}'", joint.name);
            if joint.parent.is_some_and(|p| p >= j) {
                return Err(Error::invalid(what, "its parent joint must come before it"));
            }
            if joint.state >= state_dim || used[joint.state] {
                return Err(Error::invalid(
                    what,
                    format!(
                        "state index {} is out of range for {state_dim} states or used twice",
                        joint.state
                    ),
                ));
            }
            used[joint.state] = true;
            if !finite(&joint.origin) {
                return Err(Error::invalid(what, "its origin is not finite"));
            }
            match joint.motion {
                JointMotion::Slide { axis } => {
                    if ((axis[0] * axis[0] + axis[1] * axis[1]).sqrt() - 1.0).abs() > 1e-9 {
                        return Err(Error::invalid(
                            what,
                            format!("slide axis {axis:?} is not a unit vector"),
                        ));
                    }
                }
                JointMotion::Turn { sign } => {
                    if sign.abs() != 1.0 {
                        return Err(Error::invalid(what, format!("hinge sign must be ±1, got {sign}")));
                    }
                }
            }
        }
        for (i, link) in self.links.iter().enumerate() {
            let what = format!("chain link '{}'", link.name);
            if link.joint.is_some_and(|j| j >= self.joints.len()) {
                return Err(Error::invalid(what, "refers to a joint that does not exist"));
            }
            if !finite(&link.pose) {
                return Err(Error::invalid(what, "its pose is not finite"));
            }
            if self.links[..i].iter().any(|l| l.name == link.name) {
                return Err(Error::invalid(what, "appears twice"));
            }
        }
        Ok(())
    }

    /// Index of the link called `name`, or an error listing the links there are.
    pub fn link_index(&self, name: &str) -> Result<usize> {
        self.links.iter().position(|l| l.name == name).ok_or_else(|| {
            let names: Vec<&str> = self.links.iter().map(|l| l.name.as_str()).collect();
            Error::invalid(
                format!("link '{name}'"),
                format!("is not a link of the plant (links: {})", names.join(", ")),
            )
        })
    }

    /// World frames of every joint at state `x`.
    fn frames(&self, x: &[f64], out: &mut Vec<JointFrame>) {
        out.clear();
        for joint in &self.joints {
            let (pos, angle) = match joint.parent {
                Some(p) => (out[p].pos, out[p].angle),
                None => ([0.0, 0.0], 0.0),
            };
            let (pivot, angle_before) = place(pos, angle, &joint.origin);
            let q = x[joint.state];
            let frame = match joint.motion {
                JointMotion::Turn { sign } => JointFrame {
                    pivot,
                    angle_before,
                    pos: pivot,
                    angle: angle_before + sign * q,
                },
                JointMotion::Slide { axis } => {
                    let a = rotate(angle_before, axis);
                    JointFrame {
                        pivot,
                        angle_before,
                        pos: [pivot[0] + q * a[0], pivot[1] + q * a[1]],
                        angle: angle_before,
                    }
                }
            };
            out.push(frame);
        }
    }

    fn link_frame(&self, link: usize, frames: &[JointFrame]) -> ([f64; 2], f64) {
        let l = &self.links[link];
        let (pos, angle) = match l.joint {
            Some(j) => (frames[j].pos, frames[j].angle),
            None => ([0.0, 0.0], 0.0),
        };
        place(pos, angle, &l.pose)
    }

    /// World position `(x, z)` of link `link`'s frame origin at state `x`.
    pub fn link_position(&self, link: usize, x: &[f64]) -> [f64; 2] {
        let mut frames = Vec::with_capacity(self.joints.len());
        self.frames(x, &mut frames);
        self.link_frame(link, &frames).0
    }

    /// Absolute (world) angle of link `link`'s frame at state `x`, rad, unwrapped.
    pub fn link_angle(&self, link: usize, x: &[f64]) -> f64 {
        let mut frames = Vec::with_capacity(self.joints.len());
        self.frames(x, &mut frames);
        self.link_frame(link, &frames).1
    }

    /// The joints from the world to link `link`, root first.
    fn path(&self, link: usize) -> Vec<usize> {
        let mut path = Vec::new();
        let mut j = self.links[link].joint;
        while let Some(k) = j {
            path.push(k);
            j = self.joints[k].parent;
        }
        path.reverse();
        path
    }

    /// Position of link `link`'s origin and `∂(x, z)/∂state` (row-major `2 × nx`,
    /// added into `jacobian`, which must hold `2 nx` entries). `scratch` holds the
    /// joint frames between calls so that batched callers allocate once.
    pub fn link_position_jacobian(
        &self,
        link: usize,
        x: &[f64],
        scratch: &mut ChainScratch,
        jacobian: &mut [f64],
    ) -> [f64; 2] {
        let nx = x.len();
        self.frames(x, &mut scratch.frames);
        let (p, _) = self.link_frame(link, &scratch.frames);
        let mut j = self.links[link].joint;
        while let Some(k) = j {
            let joint = &self.joints[k];
            let col = self.joint_column(k, p, &scratch.frames);
            jacobian[joint.state] += col[0];
            jacobian[nx + joint.state] += col[1];
            j = joint.parent;
        }
        p
    }

    /// `∂p/∂q_k` for a point `p` moved by joint `k`.
    fn joint_column(&self, k: usize, p: [f64; 2], frames: &[JointFrame]) -> [f64; 2] {
        let f = &frames[k];
        match self.joints[k].motion {
            JointMotion::Turn { sign } => {
                let v = perp([p[0] - f.pivot[0], p[1] - f.pivot[1]]);
                [sign * v[0], sign * v[1]]
            }
            JointMotion::Slide { axis } => rotate(f.angle_before, axis),
        }
    }

    /// Position, Jacobian and Hessians of link `link`'s origin at state `x`.
    pub fn link_expansion(&self, link: usize, x: &[f64]) -> PointExpansion {
        let nx = x.len();
        let mut frames = Vec::with_capacity(self.joints.len());
        self.frames(x, &mut frames);
        let (p, _) = self.link_frame(link, &frames);
        let path = self.path(link);
        let mut jacobian = vec![0.0; 2 * nx];
        let mut hessian = [vec![0.0; nx * nx], vec![0.0; nx * nx]];
        for (ia, &a) in path.iter().enumerate() {
            let col = self.joint_column(a, p, &frames);
            let sa = self.joints[a].state;
            jacobian[sa] = col[0];
            jacobian[nx + sa] = col[1];
            let JointMotion::Turn { sign: s_a } = self.joints[a].motion else {
                // A slide moves everything after it rigidly: its second derivatives
                // with every later joint vanish.
                continue;
            };
            for &b in &path[ia..] {
                let sb = self.joints[b].state;
                let second = match self.joints[b].motion {
                    // ∂²p/∂q_a∂q_b = −s_a s_b (p − pivot_b) for a at or before b.
                    JointMotion::Turn { sign: s_b } => {
                        let pv = frames[b].pivot;
                        [-s_a * s_b * (p[0] - pv[0]), -s_a * s_b * (p[1] - pv[1])]
                    }
                    // The slide's world axis turns with joint a.
                    JointMotion::Slide { axis } => {
                        let v = perp(rotate(frames[b].angle_before, axis));
                        [s_a * v[0], s_a * v[1]]
                    }
                };
                for (h, s) in hessian.iter_mut().zip(second) {
                    h[sa * nx + sb] = s;
                    h[sb * nx + sa] = s;
                }
            }
        }
        PointExpansion {
            position: p,
            jacobian,
            hessian,
        }
    }

    /// `∂(absolute angle of link)/∂state`: `sign` at each hinge on the link's path.
    pub fn link_angle_gradient(&self, link: usize, nx: usize) -> Vec<f64> {
        let mut g = vec![0.0; nx];
        for k in self.path(link) {
            if let JointMotion::Turn { sign } = self.joints[k].motion {
                g[self.joints[k].state] = sign;
            }
        }
        g
    }
}

/// Reusable buffers for batched forward kinematics ([`PlanarChain::link_position_jacobian`]).
#[derive(Debug, Clone, Default)]
pub struct ChainScratch {
    frames: Vec<JointFrame>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cart (slide along x) carrying a pole (hinge) of length 0.5, tip at its end,
    /// with a second hinge at the tip carrying a 0.4 m link tilted by a fixed 0.3 rad.
    fn chain() -> PlanarChain {
        PlanarChain {
            joints: vec![
                ChainJoint {
                    name: "cart".into(),
                    parent: None,
                    origin: PlanarPose {
                        x: 0.1,
                        z: 0.2,
                        angle: 0.2,
                    },
                    motion: JointMotion::Slide { axis: [1.0, 0.0] },
                    state: 0,
                },
                ChainJoint {
                    name: "pole".into(),
                    parent: Some(0),
                    origin: PlanarPose::default(),
                    motion: JointMotion::Turn { sign: 1.0 },
                    state: 2,
                },
                ChainJoint {
                    name: "elbow".into(),
                    parent: Some(1),
                    origin: PlanarPose {
                        x: 0.0,
                        z: -0.5,
                        angle: 0.3,
                    },
                    motion: JointMotion::Turn { sign: -1.0 },
                    state: 4,
                },
            ],
            links: vec![ChainLink {
                name: "tip".into(),
                joint: Some(2),
                pose: PlanarPose {
                    x: 0.05,
                    z: -0.4,
                    angle: 0.0,
                },
            }],
        }
    }

    #[test]
    fn derivatives_match_central_differences() {
        let c = chain();
        c.check(6).unwrap();
        let x = [0.3, 0.0, 1.1, 0.0, -0.7, 0.0];
        let e = c.link_expansion(0, &x);
        let h = 1e-5;
        for i in 0..6 {
            let (mut xp, mut xm) = (x, x);
            xp[i] += h;
            xm[i] -= h;
            let (ep, em) = (c.link_expansion(0, &xp), c.link_expansion(0, &xm));
            for k in 0..2 {
                let fd = (ep.position[k] - em.position[k]) / (2.0 * h);
                assert!((fd - e.jacobian[k * 6 + i]).abs() < 1e-8, "J[{k}][{i}]");
                for j in 0..6 {
                    let fd2 = (ep.jacobian[k * 6 + j] - em.jacobian[k * 6 + j]) / (2.0 * h);
                    assert!((fd2 - e.hessian[k][i * 6 + j]).abs() < 1e-7, "H{k}[{i}][{j}]");
                }
            }
        }
        let mut scratch = ChainScratch::default();
        let mut jac = vec![0.0; 12];
        let p = c.link_position_jacobian(0, &x, &mut scratch, &mut jac);
        assert_eq!(p, e.position);
        assert_eq!(jac, e.jacobian);
        let g = c.link_angle_gradient(0, 6);
        assert_eq!(g, vec![0.0, 0.0, 1.0, 0.0, -1.0, 0.0]);
        let a = c.link_angle(0, &x);
        assert!((a - (0.2 + 1.1 + 0.3 + 0.7)).abs() < 1e-15);
    }

    #[test]
    fn bad_chains_are_refused() {
        let mut c = chain();
        c.joints[1].parent = Some(2);
        assert!(c.check(6).is_err());
        let mut c = chain();
        c.joints[2].state = 0;
        assert!(c.check(6).is_err());
        assert!(chain().check(4).is_err());
        let mut c = chain();
        c.joints[0].motion = JointMotion::Slide { axis: [1.0, 1.0] };
        assert!(c.check(6).is_err());
        assert!(
            chain()
                .link_index("nope")
                .unwrap_err()
                .to_string()
                .contains("tip")
        );
    }
}
