//! Rapier against an independent model of the same robots: the equations of motion of
//! a planar chain of uniform rods, on a cart or hinged to the world, written in
//! absolute link angles and integrated with fine RK4 steps. Covers the pendubot of
//! `models/pendubot/` and the double cart-pole of `models/double_cartpole/`.

mod common;

use common::*;
use ebpilco_api::rollout;
use ebpilco_rapier::{UrdfPlant, UrdfPlantConfig};
use rand::{RngExt, SeedableRng};

/// A chain of uniform rods (mass, length), the first hinged to a cart on a rail
/// (mass, viscous friction) or to the world. The input is the force on the cart, or
/// the torque at the first hinge.
struct Chain {
    cart: Option<(f64, f64)>,
    rods: Vec<(f64, f64)>,
    gravity: f64,
}

impl Chain {
    /// Generalised coordinates: `[p]` (with a cart) then each rod's absolute angle from
    /// hanging down, positive toward +x.
    fn dof(&self) -> usize {
        self.rods.len() + usize::from(self.cart.is_some())
    }

    /// `q̈` at `(q, q̇)` under input `u`: `M(q) q̈ = Q − Σ m_k J_kᵀ (J̇_k q̇ + g ẑ)`, with
    /// `J_k` the Jacobian of rod k's centre of mass and `M = Σ m_k J_kᵀJ_k + I_k e_k e_kᵀ`.
    fn acceleration(&self, q: &[f64], qd: &[f64], u: f64) -> Vec<f64> {
        let n = self.dof();
        let off = usize::from(self.cart.is_some());
        let mut m = vec![vec![0.0; n]; n];
        let mut rhs = vec![0.0; n];
        match self.cart {
            Some((mass, friction)) => {
                m[0][0] += mass;
                rhs[0] += u - friction * qd[0];
            }
            None => rhs[0] += u,
        }
        for (k, &(mass, length)) in self.rods.iter().enumerate() {
            // Centre-of-mass Jacobian columns (x, z) and the velocity-product term.
            let mut jac = vec![[0.0f64; 2]; n];
            let mut bias = [0.0f64; 2];
            if off == 1 {
                jac[0] = [1.0, 0.0];
            }
            for j in 0..=k {
                let a = q[off + j];
                let arm = if j == k { 0.5 * length } else { self.rods[j].1 };
                jac[off + j] = [arm * a.cos(), arm * a.sin()];
                let w = qd[off + j];
                bias[0] -= arm * a.sin() * w * w;
                bias[1] += arm * a.cos() * w * w;
            }
            let inertia = mass * length * length / 12.0;
            for r in 0..n {
                for c in 0..n {
                    m[r][c] += mass * (jac[r][0] * jac[c][0] + jac[r][1] * jac[c][1]);
                }
                rhs[r] -= mass * (jac[r][0] * bias[0] + jac[r][1] * (bias[1] + self.gravity));
            }
            m[off + k][off + k] += inertia;
        }
        solve(m, rhs)
    }

    /// One zero-order-hold step of `dt` as `sub` RK4 steps of `(q, q̇)`.
    fn step(&self, x: &[f64], u: f64, dt: f64, sub: usize) -> Vec<f64> {
        let n = self.dof();
        let f = |x: &[f64]| -> Vec<f64> {
            let acc = self.acceleration(&x[..n], &x[n..], u);
            x[n..].iter().copied().chain(acc).collect()
        };
        let h = dt / sub as f64;
        let mut x = x.to_vec();
        for _ in 0..sub {
            let add = |a: &[f64], b: &[f64], s: f64| -> Vec<f64> {
                a.iter().zip(b).map(|(a, b)| a + s * b).collect()
            };
            let k1 = f(&x);
            let k2 = f(&add(&x, &k1, h / 2.0));
            let k3 = f(&add(&x, &k2, h / 2.0));
            let k4 = f(&add(&x, &k3, h));
            for i in 0..x.len() {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        x
    }
}

/// Gaussian elimination with partial pivoting (the mass matrix is SPD and small).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap();
        a.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..n {
            let f = a[row][col] / a[col][col];
            for c in col..n {
                a[row][c] -= f * a[col][c];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|c| a[row][c] * x[c]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x
}

/// The plant's interleaved state `[p, ṗ,] θ1, θ̇1, θ2, θ̇2, …` (each angle relative to
/// the link before) as the chain's `(q, q̇)` in absolute angles.
fn to_chain(state: &[f64], cart: bool) -> Vec<f64> {
    let pairs: Vec<(f64, f64)> = state.chunks(2).map(|c| (c[0], c[1])).collect();
    let (mut q, mut qd) = (Vec::new(), Vec::new());
    let (mut angle, mut rate) = (0.0, 0.0);
    for (i, &(x, v)) in pairs.iter().enumerate() {
        if cart && i == 0 {
            q.push(x);
            qd.push(v);
        } else {
            angle += x;
            rate += v;
            q.push(angle);
            qd.push(rate);
        }
    }
    q.extend(qd);
    q
}

/// Max |rapier − chain| over 3 s of random inputs in `[−u_max, u_max]` from `x0`
/// (plant state), per chain coordinate: positions and angles, then velocities.
fn max_errors(plant: &mut UrdfPlant, chain: &Chain, x0: &[f64], u_max: f64, seed: u64) -> (f64, f64) {
    let dt = 0.05;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let inputs: Vec<f64> = (0..60).map(|_| rng.random_range(-u_max..u_max)).collect();
    let rows: Vec<Vec<f64>> = inputs.iter().map(|&u| vec![u]).collect();
    let got = rollout(plant, x0, &rows).unwrap();
    let cart = chain.cart.is_some();
    let mut want = to_chain(x0, cart);
    let n = chain.dof();
    let (mut pos, mut vel) = (0.0f64, 0.0f64);
    for (k, &u) in inputs.iter().enumerate() {
        want = chain.step(&want, u, dt, 400);
        let have = to_chain(&got[k + 1], cart);
        for i in 0..n {
            pos = pos.max((have[i] - want[i]).abs());
            vel = vel.max((have[n + i] - want[n + i]).abs());
        }
    }
    (pos, vel)
}

fn pendubot(substeps: usize) -> UrdfPlant {
    let mut config = UrdfPlantConfig::new(model("pendubot/pendubot.urdf"));
    config.joints = Some(vec!["shoulder".into(), "elbow".into()]);
    config.actuated = Some(vec!["shoulder".into()]);
    config.substeps = substeps;
    UrdfPlant::new(config).unwrap()
}

fn double_cartpole(substeps: usize) -> UrdfPlant {
    let mut config = UrdfPlantConfig::new(model("double_cartpole/double_cartpole.urdf"));
    config.gravity = 9.82;
    config.substeps = substeps;
    UrdfPlant::new(config).unwrap()
}

/// For each start (seed 1, 2, …): the errors at 25 (printed), 50, 100 and 200 substeps (Richardson
/// on). Each doubling divides them by about four — both models converge to the same
/// motion, at second order, however much the chaotic swing amplifies the
/// discretisation error — and at 200 substeps they are below `fine`.
fn converges(
    plant: impl Fn(usize) -> UrdfPlant,
    chain: &Chain,
    starts: &[Vec<f64>],
    u_max: f64,
    fine: (f64, f64),
) {
    for (seed, x0) in (1..).zip(starts) {
        let all: Vec<(f64, f64)> = [25, 50, 100, 200]
            .iter()
            .map(|&sub| max_errors(&mut plant(sub), chain, x0, u_max, seed))
            .collect();
        println!(
            "seed {seed}, x0 {x0:?}: max errors (positions, velocities) at 25/50/100/200 substeps {}",
            all.iter()
                .map(|(p, v)| format!("({p:.2e}, {v:.2e})"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        // The default 25 substeps are printed, not checked: the coarsest step is where
        // the swing's amplification can bend the ratio.
        let errs = &all[1..];
        for w in errs.windows(2) {
            for (coarse, finer) in [(w[0].0, w[1].0), (w[0].1, w[1].1)] {
                let ratio = coarse / finer;
                assert!(
                    (3.5..4.5).contains(&ratio),
                    "seed {seed}: error ratio {ratio} per doubling: {errs:?}"
                );
            }
        }
        assert!(errs[2].0 < fine.0 && errs[2].1 < fine.1, "seed {seed}: {errs:?}");
    }
}

#[test]
fn the_pendubot_matches_its_equations_of_motion() {
    // Two rods of 0.5 kg and 0.5 m, torque within ±3.5 N·m at the shoulder, 3 s of
    // random torques. Measured at 200 substeps: at most 1.6e-3 rad and 1.6e-2 rad/s
    // (from near upright, seed 3); from rest 2.1e-3 rad at the default 25 substeps.
    let chain = Chain {
        cart: None,
        rods: vec![(0.5, 0.5), (0.5, 0.5)],
        gravity: 9.81,
    };
    let starts = [vec![0.0; 4], vec![0.3, -1.0, 0.5, 2.0], vec![3.0, 0.0, 0.1, 0.0]];
    converges(pendubot, &chain, &starts, 3.5, (3e-3, 3e-2));
}

#[test]
fn the_double_cartpole_matches_its_equations_of_motion() {
    // PILCO's cart-double-pendulum: cart 0.5 kg with friction 0.1 N·s/m, two rods of
    // 0.5 kg and 0.6 m, g = 9.82, 3 s of random forces within ±20 N. Measured at 200
    // substeps: at most 3.4e-3 and 4.7e-2 per s (seed 2); from rest 1.1e-2 at the
    // default 25 substeps, 2.9e-3 at 50.
    let chain = Chain {
        cart: Some((0.5, 0.1)),
        rods: vec![(0.5, 0.6), (0.5, 0.6)],
        gravity: 9.82,
    };
    let starts = [
        vec![0.0; 6],
        vec![0.2, -0.5, 0.4, 1.0, -0.3, 0.5],
        vec![0.0, 0.0, 3.0, 0.0, 0.2, 0.0],
    ];
    converges(double_cartpole, &chain, &starts, 20.0, (6e-3, 8e-2));
}
