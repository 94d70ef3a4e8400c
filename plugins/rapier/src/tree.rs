//! The link tree of a URDF robot: unique names, existing links, a single root,
//! every other link the child of exactly one joint (no kinematic loops), and the
//! joints in depth-first order from the root.

use std::collections::HashMap;

use ebpilco_api::{Error, Result};
use urdf_rs::Robot;

use crate::model::{joint_error, link_error};

/// The link tree: one root, every other link the child of exactly one joint.
pub struct Tree {
    /// Index of the root link in `robot.links`.
    pub root: usize,
    /// Link index by name.
    pub links: HashMap<String, usize>,
    /// Joint indices in depth-first order from the root.
    pub order: Vec<usize>,
}

impl Tree {
    /// Checks the tree of `robot`; `source` names the file in errors.
    pub fn new(robot: &Robot, source: &str) -> Result<Tree> {
        if robot.links.is_empty() {
            return Err(Error::invalid(source, "the robot has no links"));
        }
        let mut links = HashMap::new();
        for (i, link) in robot.links.iter().enumerate() {
            if links.insert(link.name.clone(), i).is_some() {
                return Err(link_error(source, &link.name, "is defined twice"));
            }
        }
        let mut joint_names = HashMap::new();
        // parent_joint[link] = the joint whose child it is.
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        for (j, joint) in robot.joints.iter().enumerate() {
            if joint_names.insert(joint.name.as_str(), j).is_some() {
                return Err(joint_error(source, &joint.name, "is defined twice"));
            }
            let find = |role: &str, name: &str| {
                links.get(name).copied().ok_or_else(|| {
                    joint_error(
                        source,
                        &joint.name,
                        format!("its {role} link '{name}' does not exist"),
                    )
                })
            };
            let parent = find("parent", &joint.parent.link)?;
            let child = find("child", &joint.child.link)?;
            if parent == child {
                return Err(joint_error(
                    source,
                    &joint.name,
                    format!("links '{}' to itself (a kinematic loop)", joint.parent.link),
                ));
            }
            if let Some(other) = parent_joint[child] {
                return Err(link_error(
                    source,
                    &joint.child.link,
                    format!(
                        "is the child of both joints '{}' and '{}': a kinematic loop, \
                         which a tree of multibody joints cannot represent",
                        robot.joints[other].name, joint.name
                    ),
                ));
            }
            parent_joint[child] = Some(j);
            children[parent].push(j);
        }
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&l| parent_joint[l].is_none())
            .collect();
        let root = match roots.as_slice() {
            [root] => *root,
            [] => {
                return Err(Error::invalid(
                    source,
                    "every link is the child of a joint, so there is no root link: \
                     the joints form a kinematic loop",
                ));
            }
            many => {
                let names: Vec<&str> = many.iter().map(|&l| robot.links[l].name.as_str()).collect();
                return Err(Error::invalid(
                    source,
                    format!(
                        "the links form {} separate trees (roots: '{}'); connect them \
                         with joints so that exactly one root link remains",
                        many.len(),
                        names.join("', '")
                    ),
                ));
            }
        };
        // Depth first, children in file order (a stack, so push them reversed).
        let mut order = Vec::with_capacity(robot.joints.len());
        let mut stack: Vec<usize> = children[root].iter().rev().copied().collect();
        while let Some(j) = stack.pop() {
            order.push(j);
            if let Some(&child) = links.get(&robot.joints[j].child.link) {
                stack.extend(children[child].iter().rev());
            }
        }
        if order.len() < robot.joints.len() {
            // Every link but the root has exactly one parent joint, so a joint that
            // cannot be reached from the root lies on a cycle.
            let reached: Vec<bool> = {
                let mut r = vec![false; robot.joints.len()];
                order.iter().for_each(|&j| r[j] = true);
                r
            };
            let lost = (0..robot.joints.len()).find(|&j| !reached[j]).unwrap_or(0);
            return Err(joint_error(
                source,
                &robot.joints[lost].name,
                "cannot be reached from the root link: it lies on a cycle of joints \
                 (a kinematic loop)",
            ));
        }
        Ok(Tree { root, links, order })
    }
}
