//! The MC-PILCO cart-pole as an ODE plant.

use ebpilco_api::error::check_vector;
use ebpilco_api::kinematics::{ChainJoint, ChainLink, JointMotion, PlanarChain, PlanarPose};
use ebpilco_api::{Bounds, Error, Plant, PositionVelocity, Result, SystemSpec};
use num_dual::{Dual64, DualNum};
use serde::{Deserialize, Serialize};

use crate::integrate::rk4_step;

/// Physical and numerical parameters of [`CartPoleOde`] — its config table.
///
/// The defaults are the MC-PILCO reference's cart-pole: a 0.5 kg cart with viscous
/// friction 0.1 N·s/m carrying a uniform 0.5 kg, 0.5 m rod, pushed by a force of at
/// most 10 N, sampled every 0.05 s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CartPoleParams {
    /// Cart mass `m1` in kg.
    pub cart_mass: f64,
    /// Pole mass `m2` in kg (a uniform rod).
    pub pole_mass: f64,
    /// Pole length `l` in m (the hinge is at one end).
    pub pole_length: f64,
    /// Viscous cart friction `b` in N·s/m.
    pub friction: f64,
    /// Gravitational acceleration `g` in m/s².
    pub gravity: f64,
    /// Bound on the force: inputs are saturated into `[-max_force, max_force]` N.
    pub max_force: f64,
    /// Sample time in s; the force is held constant over it.
    pub dt: f64,
    /// RK4 substeps per sample time. The default 50 (h = 1 ms) keeps the error of a
    /// 3 s rollout near 1e-9 from rest and 3e-7 with the pole spinning at 8 rad/s.
    pub substeps: usize,
    /// Names of `[position, velocity, angle, angular velocity]`.
    pub state_names: [String; 4],
    /// Name of the force input.
    pub input_name: String,
}

impl Default for CartPoleParams {
    fn default() -> Self {
        CartPoleParams {
            cart_mass: 0.5,
            pole_mass: 0.5,
            pole_length: 0.5,
            friction: 0.1,
            gravity: 9.81,
            max_force: 10.0,
            dt: 0.05,
            substeps: 50,
            state_names: ["p", "p_dot", "theta", "theta_dot"].map(String::from),
            input_name: "u".into(),
        }
    }
}

impl CartPoleParams {
    /// Checks every parameter once, so the plant never meets an invalid one.
    pub fn check(&self) -> Result<()> {
        let positive = [
            ("cart_mass", self.cart_mass),
            ("pole_mass", self.pole_mass),
            ("pole_length", self.pole_length),
            ("gravity", self.gravity),
            ("max_force", self.max_force),
            ("dt", self.dt),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(key, format!("must be a positive number, got {v}")));
            }
        }
        if !(self.friction.is_finite() && self.friction >= 0.0) {
            return Err(Error::invalid(
                "friction",
                format!("must be a non-negative number, got {}", self.friction),
            ));
        }
        if self.substeps == 0 || self.substeps > 100_000 {
            return Err(Error::invalid(
                "substeps",
                format!("must be between 1 and 100000, got {}", self.substeps),
            ));
        }
        self.spec().check()
    }

    fn spec(&self) -> SystemSpec {
        SystemSpec {
            state_names: self.state_names.to_vec(),
            input_names: vec![self.input_name.clone()],
            dt: self.dt,
            input_bounds: vec![Bounds::symmetric(self.max_force)],
            angles: vec![2],
            position_velocity: vec![
                PositionVelocity {
                    position: 0,
                    velocity: 1,
                },
                PositionVelocity {
                    position: 2,
                    velocity: 3,
                },
            ],
            chain: Some(self.chain()),
        }
    }

    /// The cart on its rail and the pole on the cart, with links named as in
    /// `models/cartpole/cartpole.urdf`: `cart`, `pole` (hinge frame) and `tip` (the
    /// pole's free end, `pole_length` below the hinge at θ = 0).
    fn chain(&self) -> PlanarChain {
        let link = |name: &str, joint: usize, z: f64| ChainLink {
            name: name.into(),
            joint: Some(joint),
            pose: PlanarPose {
                x: 0.0,
                z,
                angle: 0.0,
            },
        };
        PlanarChain {
            joints: vec![
                ChainJoint {
                    name: "cart".into(),
                    parent: None,
                    origin: PlanarPose::default(),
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
            ],
            links: vec![
                link("cart", 0, 0.0),
                link("pole", 1, 0.0),
                link("tip", 1, -self.pole_length),
            ],
        }
    }
}

/// The cart-pole of MC-PILCO and EB-MC-PILCO, integrated exactly enough to serve as
/// the reference for every other cart-pole (the rapier one included).
///
/// State `[p, ṗ, θ, θ̇]`: cart position (m) and velocity, pole angle (rad, unwrapped;
/// θ = 0 hanging down, ±π upright, positive θ moves the tip toward +p) and angular
/// velocity. Input: the horizontal force on the cart (N). With `den = 4(m1+m2) − 3 m2
/// cos²θ` the equations of motion are
///
/// ```text
/// p̈ = ( 2 m2 l θ̇² sinθ + 3 m2 g sinθ cosθ + 4u − 4 b ṗ ) / den
/// θ̈ = ( −3 m2 l θ̇² sinθ cosθ − 6 (m1+m2) g sinθ − 6 (u − b ṗ) cosθ ) / (l · den)
/// ```
///
/// The force is held over `dt` (zero-order hold) and the ODE integrated with
/// classical RK4 at `dt / substeps`. The reference uses LSODA (scipy's `odeint`); a
/// fixed-step scheme is deterministic, allocation-free and differentiable, and at the
/// default h = 1 ms it agrees with a 3/8-rule RK4 solution at h = 1e-5 to 1e-9 over 3 s
/// from rest and to 3e-7 with the pole spinning at 8 rad/s (see the tests).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "CartPoleParams", into = "CartPoleParams")]
pub struct CartPoleOde {
    params: CartPoleParams,
    /// Derived from `params` once, so `step` builds nothing.
    spec: SystemSpec,
    state: [f64; 4],
}

impl TryFrom<CartPoleParams> for CartPoleOde {
    type Error = Error;
    fn try_from(params: CartPoleParams) -> Result<Self> {
        params.check()?;
        Ok(CartPoleOde {
            spec: params.spec(),
            params,
            state: [0.0; 4],
        })
    }
}

impl From<CartPoleOde> for CartPoleParams {
    fn from(plant: CartPoleOde) -> Self {
        plant.params
    }
}

impl Default for CartPoleOde {
    fn default() -> Self {
        Self::try_from(CartPoleParams::default()).expect("the default parameters are valid")
    }
}

impl CartPoleOde {
    /// A cart-pole with `params`, checked.
    pub fn new(params: CartPoleParams) -> Result<Self> {
        Self::try_from(params)
    }

    /// The parameters.
    pub fn params(&self) -> &CartPoleParams {
        &self.params
    }

    /// The spec, without a copy.
    pub fn spec_ref(&self) -> &SystemSpec {
        &self.spec
    }

    /// Time derivative of the state under force `u` (the equations above), for any
    /// scalar type.
    pub fn derivative<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 4], u: D) -> [D; 4] {
        let p = &self.params;
        let (m1, m2, l, b, g) = (p.cart_mass, p.pole_mass, p.pole_length, p.friction, p.gravity);
        let (sin, cos) = x[2].sin_cos();
        let (p_dot, w) = (x[1], x[3]);
        let den = (cos * cos * (-3.0 * m2)) + 4.0 * (m1 + m2);
        let p_ddot =
            (sin * w * w * (2.0 * m2 * l) + sin * cos * (3.0 * m2 * g) + u * 4.0 - p_dot * (4.0 * b)) / den;
        let theta_ddot =
            (sin * cos * w * w * (-3.0 * m2 * l) - sin * (6.0 * (m1 + m2) * g) - (u - p_dot * b) * cos * 6.0)
                / (den * l);
        [p_dot, p_ddot, w, theta_ddot]
    }

    /// The state after holding force `u` (already saturated) for one `dt` from `x`,
    /// for any scalar type.
    pub fn flow<D: DualNum<Primitive = f64> + Copy>(&self, x: &[D; 4], u: D) -> [D; 4] {
        let h = self.params.dt / self.params.substeps as f64;
        let mut y = *x;
        for _ in 0..self.params.substeps {
            y = rk4_step(|s| self.derivative(s, u), &y, h);
        }
        y
    }

    /// Exact Jacobians of the sample-time map at `(x, u)` by forward-mode dual numbers
    /// through the integrator: `(next state, ∂next/∂x (row-major 4×4), ∂next/∂u)`.
    /// `u` is used as given (no saturation), so the derivative is that of the smooth map.
    pub fn jacobians(&self, x: &[f64; 4], u: f64) -> ([f64; 4], [[f64; 4]; 4], [f64; 4]) {
        let seed = |j: usize| -> ([Dual64; 4], Dual64) {
            let xs = std::array::from_fn(|i| Dual64::new(x[i], if i == j { 1.0 } else { 0.0 }));
            (xs, Dual64::new(u, if j == 4 { 1.0 } else { 0.0 }))
        };
        let mut f_x = [[0.0; 4]; 4];
        let mut f_u = [0.0; 4];
        let mut next = [0.0; 4];
        for j in 0..5 {
            let (xs, us) = seed(j);
            let y = self.flow(&xs, us);
            for i in 0..4 {
                next[i] = y[i].re;
                if j < 4 {
                    f_x[i][j] = y[i].eps;
                } else {
                    f_u[i] = y[i].eps;
                }
            }
        }
        (next, f_x, f_u)
    }
}

#[ebpilco_api::plugin(
    summary = "the MC-PILCO cart-pole (cart 0.5 kg, rod 0.5 kg × 0.5 m, friction 0.1) as an ODE, RK4",
    example = "type = \"CartPoleOde\"\ncart_mass = 0.5\npole_mass = 0.5\npole_length = 0.5\nfriction = 0.1\nmax_force = 10.0\ndt = 0.05\n"
)]
impl Plant for CartPoleOde {
    fn spec(&self) -> SystemSpec {
        self.spec.clone()
    }

    fn reset(&mut self, x0: &[f64]) -> Result<()> {
        check_vector("initial state of CartPoleOde", x0, 4)?;
        self.state.copy_from_slice(x0);
        Ok(())
    }

    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    fn step(&mut self, u: &[f64]) -> Result<Vec<f64>> {
        let mut force = [0.0];
        self.spec
            .saturate_input("input of CartPoleOde::step", u, &mut force)?;
        self.state = self.flow(&self.state, force[0]);
        Ok(self.state.to_vec())
    }

    fn clone_plant(&self) -> Box<dyn Plant> {
        Box::new(self.clone())
    }
}
