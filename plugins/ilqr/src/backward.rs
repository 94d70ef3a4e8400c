//! The backward pass: the quadratic expansion of the `Q`-function, backwards in time,
//! giving the feedforward terms `k_t` and gains `K_t` of the next forward rollout.

use crate::eigen::regularized_inverse;
use crate::expansion::Expansion;
use crate::linalg::{add_mul, add_mul_tn, all_finite, dot, symmetrize};

/// The local policy `δv_t = k_t + K_t δx_t` and the decrease it predicts.
#[derive(Debug, Clone)]
pub(crate) struct Policy {
    /// `k_t` (`nu`) per step.
    pub k: Vec<f64>,
    /// `K_t` (`nu × nx`, row-major) per step.
    pub gains: Vec<f64>,
    /// `Σ_t k_tᵀ Q_v,t`: with `Σ_t ½ k_tᵀ Q_vv,t k_t` (`curvature`), a step `α`
    /// changes the cost by about `α · slope + α² · curvature` (≤ 0 near convergence).
    pub slope: f64,
    /// `Σ_t ½ k_tᵀ Q_vv,t k_t`.
    pub curvature: f64,
}

impl Policy {
    /// Buffers for `steps` steps.
    pub(crate) fn new(nx: usize, nu: usize, steps: usize) -> Self {
        Policy {
            k: vec![0.0; steps * nu],
            gains: vec![0.0; steps * nu * nx],
            slope: 0.0,
            curvature: 0.0,
        }
    }
}

/// Every intermediate of one backward step, allocated once per optimisation.
#[derive(Debug, Clone)]
pub(crate) struct Scratch {
    nx: usize,
    nu: usize,
    v_x: Vec<f64>,
    v_xx: Vec<f64>,
    q_x: Vec<f64>,
    q_v: Vec<f64>,
    q_xx: Vec<f64>,
    q_vv: Vec<f64>,
    q_vx: Vec<f64>,
    /// `V'_xx f_x` (`nx × nx`).
    vxx_fx: Vec<f64>,
    /// `V'_xx f_v` (`nx × nu`).
    vxx_fv: Vec<f64>,
    /// Regularised `Q_vv⁻¹` (`nu × nu`).
    inverse: Vec<f64>,
    /// Eigen-solver scratch.
    eig_a: Vec<f64>,
    eig_vectors: Vec<f64>,
    eig_values: Vec<f64>,
    /// `Q_vv k + Q_v` (`nu`).
    qk: Vec<f64>,
    /// `Q_vv K + Q_vx` (`nu × nx`).
    qkx: Vec<f64>,
}

impl Scratch {
    /// Buffers for `nx` states and `nu` inputs.
    pub(crate) fn new(nx: usize, nu: usize) -> Self {
        Scratch {
            nx,
            nu,
            v_x: vec![0.0; nx],
            v_xx: vec![0.0; nx * nx],
            q_x: vec![0.0; nx],
            q_v: vec![0.0; nu],
            q_xx: vec![0.0; nx * nx],
            q_vv: vec![0.0; nu * nu],
            q_vx: vec![0.0; nu * nx],
            vxx_fx: vec![0.0; nx * nx],
            vxx_fv: vec![0.0; nx * nu],
            inverse: vec![0.0; nu * nu],
            eig_a: vec![0.0; nu * nu],
            eig_vectors: vec![0.0; nu * nu],
            eig_values: vec![0.0; nu],
            qk: vec![0.0; nu],
            qkx: vec![0.0; nu * nx],
        }
    }
}

/// Runs the backward pass over `exp` with regularisation `gamma`, writing `policy`.
/// Returns false if a non-finite value appeared (the pass failed).
///
/// Per step, from `V'` of the next step (the terminal cost's at `T`):
///
/// ```text
/// Q_x  = c_x  + f_xᵀ V'_x          Q_v  = c_v  + f_vᵀ V'_x
/// Q_xx = c_xx + f_xᵀ V'_xx f_x     Q_vv = c_vv + f_vᵀ V'_xx f_v
/// Q_vx = c_vx + f_vᵀ V'_xx f_x
/// k = −Q̃_vv⁻¹ Q_v                  K = −Q̃_vv⁻¹ Q_vx
/// V_x  = Q_x  + Kᵀ Q_vv k + Kᵀ Q_v  + Q_vxᵀ k
/// V_xx = Q_xx + Kᵀ Q_vv K + Kᵀ Q_vx + Q_vxᵀ K
/// ```
///
/// where `Q̃_vv` has the eigenvalues `λ < γ` of `Q_vv` replaced by `max(|λ|, γ)`. `V` is
/// updated with the unregularised `Q_vv`: it is then the exact quadratic model of the
/// cost-to-go under the policy actually used, whatever `γ` did to it (the paper's
/// shorter `V_x = Q_x − K ᵀQ_vv k` holds only without regularisation).
///
/// With `tail_steps > 0` the terminal `V_xx` first goes through that many steps of the
/// same recursion on the last step's linearisation and cost curvature (a Riccati
/// recursion: `V_x` and the recorded policy stay as they are), so the gains near the
/// plan's end are those of a plan that went on balancing rather than ones that fade
/// because nothing is left to balance for.
pub(crate) fn backward(
    exp: &Expansion,
    gamma: f64,
    tail_steps: usize,
    policy: &mut Policy,
    s: &mut Scratch,
) -> bool {
    let (nx, nu) = (s.nx, s.nu);
    let steps = policy.k.len() / nu.max(1);
    s.v_x.copy_from_slice(&exp.terminal_x);
    s.v_xx.copy_from_slice(&exp.terminal_xx);
    symmetrize(&mut s.v_xx, nx);
    if steps > 0 && tail_steps > 0 && !riccati_tail(exp, gamma, steps - 1, tail_steps, s) {
        return false;
    }
    policy.slope = 0.0;
    policy.curvature = 0.0;
    for t in (0..steps).rev() {
        let f_x = &exp.f_x[t * nx * nx..(t + 1) * nx * nx];
        let f_v = &exp.f_v[t * nx * nu..(t + 1) * nx * nu];

        s.q_x.copy_from_slice(&exp.c_x[t * nx..(t + 1) * nx]);
        add_mul_tn(f_x, &s.v_x, nx, nx, 1, &mut s.q_x);
        s.q_v.copy_from_slice(&exp.c_v[t * nu..(t + 1) * nu]);
        add_mul_tn(f_v, &s.v_x, nx, nu, 1, &mut s.q_v);

        second_order(exp, t, s);
        if !(all_finite(&s.q_vv) && all_finite(&s.q_v) && all_finite(&s.q_vx)) {
            return false;
        }

        let gains = &mut policy.gains[t * nu * nx..(t + 1) * nu * nx];
        regularized_gains(gamma, s, gains);
        let k = &mut policy.k[t * nu..(t + 1) * nu];
        k.fill(0.0);
        add_mul(&s.inverse, &s.q_v, nu, nu, 1, k);
        k.iter_mut().for_each(|v| *v = -*v);

        // qk = Q_vv k + Q_v, so that V_x = Q_x + Kᵀ qk + Q_vxᵀ k.
        s.qk.copy_from_slice(&s.q_v);
        add_mul(&s.q_vv, k, nu, nu, 1, &mut s.qk);
        policy.slope += dot(k, &s.q_v);
        policy.curvature += 0.5 * (dot(k, &s.qk) - dot(k, &s.q_v));

        s.v_x.copy_from_slice(&s.q_x);
        add_mul_tn(gains, &s.qk, nu, nx, 1, &mut s.v_x);
        add_mul_tn(&s.q_vx, k, nu, nx, 1, &mut s.v_x);
        update_v_xx(gains, s);
        if !(all_finite(k) && all_finite(gains) && all_finite(&s.v_x) && all_finite(&s.v_xx)) {
            return false;
        }
    }
    true
}

/// `tail_steps` steps of the `V_xx` recursion of [`backward`] on step `t`'s
/// linearisation and cost curvature, starting from `s.v_xx`. False if a non-finite
/// value appeared.
fn riccati_tail(exp: &Expansion, gamma: f64, t: usize, tail_steps: usize, s: &mut Scratch) -> bool {
    let (nx, nu) = (s.nx, s.nu);
    let mut gains = vec![0.0; nu * nx];
    for _ in 0..tail_steps {
        second_order(exp, t, s);
        if !(all_finite(&s.q_vv) && all_finite(&s.q_vx) && all_finite(&s.q_xx)) {
            return false;
        }
        regularized_gains(gamma, s, &mut gains);
        update_v_xx(&gains, s);
        if !all_finite(&s.v_xx) {
            return false;
        }
    }
    true
}

/// The second-order terms `Q_xx`, `Q_vv`, `Q_vx` of step `t` from `s.v_xx` (`V'_xx`).
fn second_order(exp: &Expansion, t: usize, s: &mut Scratch) {
    let (nx, nu) = (s.nx, s.nu);
    let f_x = &exp.f_x[t * nx * nx..(t + 1) * nx * nx];
    let f_v = &exp.f_v[t * nx * nu..(t + 1) * nx * nu];
    s.vxx_fx.fill(0.0);
    add_mul(&s.v_xx, f_x, nx, nx, nx, &mut s.vxx_fx);
    s.vxx_fv.fill(0.0);
    add_mul(&s.v_xx, f_v, nx, nx, nu, &mut s.vxx_fv);
    s.q_xx.copy_from_slice(&exp.c_xx[t * nx * nx..(t + 1) * nx * nx]);
    add_mul_tn(f_x, &s.vxx_fx, nx, nx, nx, &mut s.q_xx);
    s.q_vv.copy_from_slice(&exp.c_vv[t * nu * nu..(t + 1) * nu * nu]);
    add_mul_tn(f_v, &s.vxx_fv, nx, nu, nu, &mut s.q_vv);
    symmetrize(&mut s.q_vv, nu);
    s.q_vx.copy_from_slice(&exp.c_vx[t * nu * nx..(t + 1) * nu * nx]);
    add_mul_tn(f_v, &s.vxx_fx, nx, nu, nx, &mut s.q_vx);
}

/// `s.inverse` = the regularised `Q_vv⁻¹` (see [`backward`]) and `gains` = `K = −Q̃_vv⁻¹ Q_vx`.
fn regularized_gains(gamma: f64, s: &mut Scratch, gains: &mut [f64]) {
    let (nx, nu) = (s.nx, s.nu);
    regularized_inverse(
        &s.q_vv,
        nu,
        gamma,
        &mut s.eig_a,
        &mut s.eig_vectors,
        &mut s.eig_values,
        &mut s.inverse,
    );
    gains.fill(0.0);
    add_mul(&s.inverse, &s.q_vx, nu, nu, nx, gains);
    gains.iter_mut().for_each(|v| *v = -*v);
}

/// `V_xx = Q_xx + Kᵀ qkx + Q_vxᵀ K` with `qkx = Q_vv K + Q_vx`.
fn update_v_xx(gains: &[f64], s: &mut Scratch) {
    let (nx, nu) = (s.nx, s.nu);
    s.qkx.copy_from_slice(&s.q_vx);
    add_mul(&s.q_vv, gains, nu, nu, nx, &mut s.qkx);
    s.v_xx.copy_from_slice(&s.q_xx);
    add_mul_tn(gains, &s.qkx, nu, nx, nx, &mut s.v_xx);
    add_mul_tn(&s.q_vx, gains, nu, nx, nx, &mut s.v_xx);
    symmetrize(&mut s.v_xx, nx);
}
