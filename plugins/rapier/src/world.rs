//! The rapier side: a [`Model`] built into a reduced-coordinate multibody, with
//! state read-out and write-in in URDF convention, one zero-order-hold step, and the
//! mechanical energy.

use ebpilco_api::{Error, Result};
use rapier2d_f64::prelude::{
    GenericJointBuilder, JointAxesMask, JointAxis, MassProperties, Multibody, MultibodyIndex, PhysicsWorld,
    Pose, RigidBodyBuilder, RigidBodyHandle, RigidBodySet, Vector,
};

use crate::model::{JointKind, Model};
use crate::planar::cross;

/// Index of a prismatic coordinate in rapier's 2D joint coordinates (lin x, lin y, angle).
const LINEAR_COORD: usize = 0;
/// Index of a revolute coordinate in rapier's 2D joint coordinates.
const ANGULAR_COORD: usize = 2;

/// A rapier world holding one multibody built from a [`Model`].
pub struct World {
    physics: PhysicsWorld,
    /// Rigid body per model body (`handles[0]` is the fixed root).
    handles: Vec<RigidBodyHandle>,
    multibody: MultibodyIndex,
    /// Multibody link id per model body.
    links: Vec<usize>,
    /// Assembly id (index into the generalised velocity) per model joint.
    dofs: Vec<usize>,
    /// Height of each body's centre of mass in the zero configuration, the reference
    /// of the potential energy.
    rest_heights: Vec<f64>,
    gravity: f64,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("bodies", &self.handles.len())
            .field("dofs", &self.dofs)
            .finish_non_exhaustive()
    }
}

/// Simulation settings that are not part of the model.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// Seconds per step.
    pub dt: f64,
    /// rapier substeps per step.
    pub substeps: usize,
    /// m/s², along −Y.
    pub gravity: f64,
}

impl World {
    /// Builds the multibody of `model` in its zero configuration, at rest, with the
    /// viscous damping `damping` per model joint.
    pub fn build(model: &Model, damping: &[f64], settings: Settings) -> Result<World> {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, -settings.gravity);
        physics.integration_parameters.dt = settings.dt;
        // rapier divides dt by this count and runs that many semi-implicit Euler
        // substeps, each with a fresh mass matrix: it is the substep count.
        physics.integration_parameters.num_solver_iterations = settings.substeps;

        let mut handles = vec![physics.bodies.insert(RigidBodyBuilder::fixed())];
        for body in &model.bodies[1..] {
            // No colliders: they would add their own mass, and a planar chain has
            // nothing to collide with. Sleeping is off so a resting pendulum keeps
            // being simulated.
            let rb = RigidBodyBuilder::dynamic()
                .additional_mass_properties(MassProperties::new(body.com, body.mass, body.inertia))
                .can_sleep(false);
            let h = physics.bodies.insert(rb);
            // rapier only folds the additional mass into the body at its next step;
            // do it now so that Jacobians, energies and the inertia check are right
            // before the first step too.
            physics.bodies[h].recompute_mass_properties_from_colliders(&physics.colliders);
            handles.push(h);
        }

        for joint in &model.joints {
            let (mask, axis) = match joint.kind {
                JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
                _ => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
            };
            let mut builder = GenericJointBuilder::new(mask)
                .local_frame1(joint.frame1)
                .local_frame2(joint.frame2);
            if let Some([lo, hi]) = joint.limits {
                let (a, b) = (joint.sign * lo, joint.sign * hi);
                builder = builder.limits(axis, [a.min(b), a.max(b)]);
            }
            physics
                .multibody_joints
                .insert(
                    handles[joint.parent_body],
                    handles[joint.child_body],
                    builder.build(),
                    true,
                )
                .ok_or_else(|| {
                    Error::Simulation(format!(
                        "{}: rapier refused the multibody joint '{}'",
                        model.source, joint.name
                    ))
                })?;
        }

        let root = *physics
            .multibody_joints
            .rigid_body_link(handles[0])
            .ok_or_else(|| Error::Simulation(format!("{}: no multibody was built", model.source)))?;
        let mut links = Vec::with_capacity(handles.len());
        for &h in &handles {
            let link = physics
                .multibody_joints
                .rigid_body_link(h)
                .filter(|l| l.multibody == root.multibody)
                .ok_or_else(|| {
                    Error::Simulation(format!("{}: a body is not part of the multibody", model.source))
                })?;
            links.push(link.id);
        }

        let mut world = World {
            physics,
            handles,
            multibody: root.multibody,
            links,
            dofs: Vec::new(),
            rest_heights: Vec::new(),
            gravity: settings.gravity,
        };
        let body_links = world.links.clone();
        let (mb, bodies) = world.parts_mut();
        // The fixed root counts as a free joint until this runs: the DOF count and
        // the assembly ids are only right afterwards.
        mb.forward_kinematics(bodies, true);
        // rapier gives every angular DOF a damping of 0.1 by default; the URDF's
        // damping (usually 0 for a hinge) replaces it everywhere.
        mb.damping_mut().fill(0.0);
        mb.frictions_mut().fill(0.0);
        let mut dofs = Vec::with_capacity(model.joints.len());
        for (j, joint) in model.joints.iter().enumerate() {
            let link = mb
                .link(body_links[joint.child_body])
                .ok_or_else(|| Error::Simulation("missing multibody link".into()))?;
            let dof = link.assembly_id();
            dofs.push(dof);
            mb.damping_mut()[dof] = damping[j];
            mb.frictions_mut()[dof] = joint.friction;
        }
        mb.update_rigid_bodies(bodies, true);
        world.dofs = dofs;
        world.rest_heights = (0..model.bodies.len()).map(|b| world.com(model, b).y).collect();
        Ok(world)
    }

    fn parts_mut(&mut self) -> (&mut Multibody, &mut RigidBodySet) {
        let mb = self
            .physics
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .expect("the multibody index is fixed once the world is built");
        (mb, &mut self.physics.bodies)
    }

    fn multibody(&self) -> &Multibody {
        self.physics
            .multibody_joints
            .get_multibody(self.multibody)
            .expect("the multibody index is fixed once the world is built")
    }

    /// The coordinate of model joint `j` in URDF convention.
    pub fn position(&self, model: &Model, j: usize) -> f64 {
        let joint = &model.joints[j];
        let axis = match joint.kind {
            JointKind::Prismatic => LINEAR_COORD,
            _ => ANGULAR_COORD,
        };
        let mb = self.multibody();
        let coords = mb
            .link(self.links[joint.child_body])
            .map(|l| l.joint().coords())
            .unwrap_or_default();
        joint.sign * coords[axis]
    }

    /// The velocity of model joint `j` in URDF convention.
    pub fn velocity(&self, model: &Model, j: usize) -> f64 {
        model.joints[j].sign * self.multibody().generalized_velocity()[self.dofs[j]]
    }

    /// Sets the coordinates `q` and velocities `qd` (URDF convention, one per model
    /// joint) and moves the bodies there.
    pub fn set_state(&mut self, model: &Model, q: &[f64], qd: &[f64]) {
        let current: Vec<f64> = (0..model.joints.len()).map(|j| self.position(model, j)).collect();
        let dofs = self.dofs.clone();
        let (mb, bodies) = self.parts_mut();
        // rapier's coordinates can only be moved by displacements, in assembly order.
        let mut disp = vec![0.0; mb.ndofs()];
        for (j, joint) in model.joints.iter().enumerate() {
            disp[dofs[j]] = joint.sign * (q[j] - current[j]);
        }
        mb.apply_displacements(&disp);
        let mut v = mb.generalized_velocity_mut();
        for (j, joint) in model.joints.iter().enumerate() {
            v[dofs[j]] = joint.sign * qd[j];
        }
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, true);
    }

    /// Holds the generalised forces `efforts` (model joint index, force or torque in
    /// URDF convention) for one step.
    pub fn step(&mut self, model: &Model, efforts: &[(usize, f64)]) {
        for &h in &self.handles[1..] {
            // User forces persist across steps in rapier: clear the previous input.
            let rb = &mut self.physics.bodies[h];
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
        for &(j, u) in efforts {
            self.apply_effort(model, j, u);
        }
        self.physics.step();
        let (mb, bodies) = self.parts_mut();
        // Keep the rigid bodies (poses, world centres of mass) in step with the joint
        // coordinates, for the next step's forces and for anyone reading them.
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, true);
    }

    /// Applies `u` on joint `j` as body forces whose generalised force is `u` on that
    /// joint's coordinate and zero on every other one.
    fn apply_effort(&mut self, model: &Model, j: usize, u: f64) {
        let joint = &model.joints[j];
        let (child, parent) = (joint.child_body, joint.parent_body);
        match joint.kind {
            JointKind::Revolute | JointKind::Continuous => {
                // Equal and opposite torques: in 2D they cancel on every other DOF
                // whatever the configuration.
                let torque = joint.sign * u;
                self.physics.bodies[self.handles[child]].add_torque(torque, true);
                if parent != 0 {
                    self.physics.bodies[self.handles[parent]].add_torque(-torque, true);
                }
            }
            JointKind::Prismatic => {
                let mb = self.multibody();
                let parent_pose = mb
                    .link(self.links[parent])
                    .map(|l| *l.local_to_world())
                    .unwrap_or(Pose::IDENTITY);
                let child_pose = mb
                    .link(self.links[child])
                    .map(|l| *l.local_to_world())
                    .unwrap_or(Pose::IDENTITY);
                let direction = (parent_pose.rotation * joint.frame1.rotation) * Vector::X;
                let force = direction * u;
                let point = child_pose * model.bodies[child].com;
                self.physics.bodies[self.handles[child]].add_force(force, true);
                if parent != 0 {
                    // The reaction acts at the same point, so the pair has no net
                    // force or moment on the joints above. rapier holds world-frame
                    // forces for the whole step: exact while the parent does not turn.
                    let lever = point - parent_pose * model.bodies[parent].com;
                    let rb = &mut self.physics.bodies[self.handles[parent]];
                    rb.add_force(-force, true);
                    rb.add_torque(cross(lever, -force), true);
                }
            }
        }
    }

    /// World position of the centre of mass of body `b`.
    fn com(&self, model: &Model, b: usize) -> Vector {
        let pose = self
            .multibody()
            .link(self.links[b])
            .map(|l| *l.local_to_world())
            .unwrap_or(Pose::IDENTITY);
        pose * model.bodies[b].com
    }

    /// Kinetic plus potential energy of the moving bodies, J; the potential is zero in
    /// the URDF's zero configuration.
    pub fn mechanical_energy(&self, model: &Model) -> f64 {
        let mb = self.multibody();
        let qd = mb.generalized_velocity();
        let mut energy = 0.0;
        for (b, body) in model.bodies.iter().enumerate().skip(1) {
            // The body Jacobian maps joint velocities to the centre-of-mass velocity
            // (rows 0, 1) and the angular velocity (row 2).
            let v = mb.body_jacobian(self.links[b]) * qd;
            let kinetic = 0.5 * body.mass * (v[0] * v[0] + v[1] * v[1]) + 0.5 * body.inertia * v[2] * v[2];
            let potential = body.mass * self.gravity * (self.com(model, b).y - self.rest_heights[b]);
            energy += kinetic + potential;
        }
        energy
    }

    /// The joint-space mass matrix `M = Σ_b J_bᵀ diag(m_b, m_b, I_b) J_b` in the
    /// current configuration, rows and columns per model joint.
    pub fn mass_matrix(&self, model: &Model) -> Vec<Vec<f64>> {
        let mb = self.multibody();
        let n = model.joints.len();
        let mut m = vec![vec![0.0; n]; n];
        for (b, body) in model.bodies.iter().enumerate().skip(1) {
            let jac = mb.body_jacobian(self.links[b]);
            let weights = [body.mass, body.mass, body.inertia];
            for (r, row) in m.iter_mut().enumerate() {
                for (c, entry) in row.iter_mut().enumerate() {
                    *entry += (0..3)
                        .map(|k| weights[k] * jac[(k, self.dofs[r])] * jac[(k, self.dofs[c])])
                        .sum::<f64>();
                }
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CARTPOLE: &str = include_str!("../../../models/cartpole/cartpole.urdf");

    fn cartpole_world() -> (Model, World) {
        let robot = urdf_rs::read_from_string(CARTPOLE).unwrap();
        let model = Model::from_robot(&robot, "cartpole.urdf").unwrap();
        let settings = Settings {
            dt: 0.05,
            substeps: 10,
            gravity: 9.81,
        };
        let world = World::build(&model, &[0.1, 0.0], settings).unwrap();
        (model, world)
    }

    #[test]
    fn mass_matrix_is_the_cart_poles() {
        let (model, mut world) = cartpole_world();
        let theta: f64 = 0.7;
        world.set_state(&model, &[0.3, theta], &[0.0, 0.0]);
        let m = world.mass_matrix(&model);
        // [[m1 + m2, m2 l/2 cos θ], [m2 l/2 cos θ, m2 l²/3]] with m1 = m2 = 0.5, l = 0.5.
        let want = [
            [1.0, 0.125 * theta.cos()],
            [0.125 * theta.cos(), 0.5 * 0.25 / 3.0],
        ];
        for r in 0..2 {
            for c in 0..2 {
                assert!((m[r][c] - want[r][c]).abs() < 1e-12, "{m:?}");
            }
        }
    }

    #[test]
    fn rapier_default_damping_is_replaced() {
        let (_, world) = cartpole_world();
        let damping: Vec<f64> = world.multibody().damping().iter().copied().collect();
        assert_eq!(damping, [0.1, 0.0]);
    }

    #[test]
    fn state_reads_back_exactly() {
        let (model, mut world) = cartpole_world();
        world.set_state(&model, &[0.3, -2.0], &[-1.0, 0.5]);
        assert_eq!(world.position(&model, 0), 0.3);
        assert_eq!(world.position(&model, 1), -2.0);
        assert_eq!(world.velocity(&model, 0), -1.0);
        assert_eq!(world.velocity(&model, 1), 0.5);
    }
}
