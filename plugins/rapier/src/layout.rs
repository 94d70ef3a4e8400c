//! How a config maps a [`Model`]'s joints onto the state and the inputs.

use std::collections::BTreeMap;

use ebpilco_api::kinematics::{ChainJoint, ChainLink, JointMotion, PlanarChain, PlanarPose};
use ebpilco_api::{Bounds, Error, PositionVelocity, Result, SystemSpec};
use rapier2d_f64::prelude::{Pose, Vector};

use crate::config::UrdfPlantConfig;
use crate::model::{JointKind, Model};

/// The state and input layout of a plant, checked against its model.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Model joint index of each state joint, in state order.
    pub order: Vec<usize>,
    /// Model joint index of each input, in input order.
    pub actuated: Vec<usize>,
    /// Input bound (±effort) per input.
    pub efforts: Vec<f64>,
    /// Viscous damping per model joint, after the config's overrides.
    pub damping: Vec<f64>,
    /// The spec the plant reports.
    pub spec: SystemSpec,
}

impl Layout {
    /// Matches `config` against `model`.
    pub fn new(model: &Model, config: &UrdfPlantConfig) -> Result<Layout> {
        let source = model.source.as_str();
        let key_error =
            |key: &str, reason: String| Error::invalid(format!("{source}: UrdfPlant `{key}`"), reason);
        let movable: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
        let find = |key: &str, name: &str| -> Result<usize> {
            if let Some(i) = movable.iter().position(|m| *m == name) {
                return Ok(i);
            }
            let why = if model.fixed_joints.iter().any(|f| f == name) {
                format!("joint '{name}' is a fixed joint, it has no coordinate")
            } else {
                format!("there is no joint '{name}'")
            };
            Err(key_error(
                key,
                format!("{why} (movable joints: {})", movable.join(", ")),
            ))
        };
        let unique = |key: &str, names: &[String]| -> Result<Vec<usize>> {
            let mut out: Vec<usize> = Vec::with_capacity(names.len());
            for name in names {
                let i = find(key, name)?;
                if out.contains(&i) {
                    return Err(key_error(key, format!("names joint '{name}' twice")));
                }
                out.push(i);
            }
            Ok(out)
        };

        let order = match &config.joints {
            None => (0..model.joints.len()).collect(),
            Some(names) => {
                let order = unique("joints", names)?;
                let missing: Vec<&str> = (0..movable.len())
                    .filter(|i| !order.contains(i))
                    .map(|i| movable[i])
                    .collect();
                if !missing.is_empty() {
                    return Err(key_error(
                        "joints",
                        format!(
                            "does not list the movable joint(s) {}: the state must contain \
                             every movable joint",
                            missing.join(", ")
                        ),
                    ));
                }
                order
            }
        };

        let actuated = match &config.actuated {
            None => vec![order[0]],
            Some(names) if names.is_empty() => {
                return Err(key_error("actuated", "must name at least one joint".into()));
            }
            Some(names) => unique("actuated", names)?,
        };

        for name in config.damping.keys() {
            find("damping", name)?;
        }
        let mut damping: Vec<f64> = model.joints.iter().map(|j| j.damping).collect();
        for (name, &d) in &config.damping {
            damping[find("damping", name)?] = d;
        }

        for name in config.effort_limits.keys() {
            let i = find("effort_limits", name)?;
            if !actuated.contains(&i) {
                return Err(key_error(
                    "effort_limits",
                    format!("joint '{name}' is not actuated, so it takes no input"),
                ));
            }
        }
        let efforts = efforts(model, &actuated, &config.effort_limits)?;

        let state_names = names(
            "state_names",
            config.state_names.as_deref(),
            order.len() * 2,
            || {
                order
                    .iter()
                    .flat_map(|&j| {
                        let n = &model.joints[j].name;
                        [n.clone(), format!("{n}_dot")]
                    })
                    .collect()
            },
        )
        .map_err(|r| key_error("state_names", r))?;
        let input_names = names(
            "input_names",
            config.input_names.as_deref(),
            actuated.len(),
            || {
                actuated
                    .iter()
                    .map(|&j| format!("{}_effort", model.joints[j].name))
                    .collect()
            },
        )
        .map_err(|r| key_error("input_names", r))?;

        let spec = SystemSpec {
            state_names,
            input_names,
            dt: config.dt,
            input_bounds: efforts.iter().map(|&e| Bounds::symmetric(e)).collect(),
            angles: order
                .iter()
                .enumerate()
                .filter(|(_, j)| model.joints[**j].kind.is_angular())
                .map(|(k, _)| 2 * k)
                .collect(),
            position_velocity: (0..order.len())
                .map(|k| PositionVelocity {
                    position: 2 * k,
                    velocity: 2 * k + 1,
                })
                .collect(),
            chain: Some(chain(model, &order)),
        };
        spec.check()?;
        Ok(Layout {
            order,
            actuated,
            efforts,
            damping,
            spec,
        })
    }
}

/// The input bound of each actuated joint: the config's override, else the URDF's.
fn efforts(model: &Model, actuated: &[usize], overrides: &BTreeMap<String, f64>) -> Result<Vec<f64>> {
    actuated
        .iter()
        .map(|&j| {
            let joint = &model.joints[j];
            let effort = overrides.get(&joint.name).copied().unwrap_or(joint.effort);
            if effort.is_finite() && effort > 0.0 {
                Ok(effort)
            } else {
                Err(Error::invalid(
                    format!("{}: joint '{}'", model.source, joint.name),
                    format!(
                        "is actuated but has no finite positive effort bound (URDF \
                         <limit effort> gives {}); set `effort_limits.{} = ...` in the \
                         config or an effort in the URDF",
                        joint.effort, joint.name
                    ),
                ))
            }
        })
        .collect()
}

/// The given names if there are `expected` of them, else the defaults.
fn names(
    key: &str,
    given: Option<&[String]>,
    expected: usize,
    defaults: impl FnOnce() -> Vec<String>,
) -> std::result::Result<Vec<String>, String> {
    match given {
        None => Ok(defaults()),
        Some(names) if names.len() == expected => Ok(names.to_vec()),
        Some(names) => Err(format!(
            "has {} names, expected {expected} (defaults would be {:?}); `{key}` must \
             match the joints one to one",
            names.len(),
            defaults()
        )),
    }
}

fn planar_pose(pose: Pose) -> PlanarPose {
    PlanarPose {
        x: pose.translation.x,
        z: pose.translation.y,
        angle: pose.rotation.angle(),
    }
}

/// The kinematic chain of `model` with joint coordinates at state indices `2 k` for
/// the `k`-th joint of `order`. rapier's 2D world is the URDF x–z plane with rapier's
/// counter-clockwise angle, which is the chain's convention (see `planar`).
fn chain(model: &Model, order: &[usize]) -> PlanarChain {
    let moving_joint = |body: usize| model.joints.iter().position(|j| j.child_body == body);
    let joints = model
        .joints
        .iter()
        .enumerate()
        .map(|(k, j)| {
            // The child body frame is frame1 · motion · frame2⁻¹; for a hinge frame2 is
            // the identity, for a slider the turn that aligns rapier's local x with the
            // URDF axis.
            let origin = j.frame1 * j.frame2.inverse();
            let motion = match j.kind {
                JointKind::Prismatic => {
                    let axis = j.frame2.transform_vector(Vector::X);
                    JointMotion::Slide {
                        axis: [axis.x, axis.y],
                    }
                }
                JointKind::Revolute | JointKind::Continuous => JointMotion::Turn { sign: j.sign },
            };
            ChainJoint {
                name: j.name.clone(),
                parent: moving_joint(j.parent_body),
                origin: planar_pose(origin),
                motion,
                state: 2 * order.iter().position(|&o| o == k).unwrap_or(0),
            }
        })
        .collect();
    let links = model
        .links
        .iter()
        .map(|l| ChainLink {
            name: l.name.clone(),
            joint: moving_joint(l.body),
            pose: planar_pose(l.pose),
        })
        .collect();
    PlanarChain { joints, links }
}
