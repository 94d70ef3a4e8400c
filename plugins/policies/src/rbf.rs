//! The squashed RBF-network policy of MC-PILCO.

use std::time::Instant;

use ebpilco_api::squash::Squashing;
use ebpilco_api::{
    Bounds, Demonstrations, Dropout, Error, Observer, Policy, PretrainMethod, PretrainReport, Result,
    SystemSpec, Tape,
};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use ebpilco_api::fastexp::exp_nonpositive;

use crate::pretrain::{BayesianObjective, design_matrix, least_squares_weights};
use crate::rbf_batch::{DropoutDraws, RbfTape, run_backward, run_forward};

/// The largest `|u − c|/h` a demonstrated input is unsquashed from: `atanh` of an
/// input on (or within round-off of) a bound is unbounded, and one saturated iLQR
/// input would then dominate the fit. 0.995 maps to `2.99 h` before squashing.
const MAX_SQUASHED_FRACTION: f64 = 0.995;

/// The pre-squash value `a` with `s(a) = u` (the paper's `u_max atanh(u/u_max)` for
/// symmetric bounds), `u` pulled inside [`MAX_SQUASHED_FRACTION`] of the half-range.
fn unsquash_target(u: f64, b: &Bounds) -> f64 {
    Squashing::from_bounds(b).inverse_within(u, MAX_SQUASHED_FRACTION)
}

/// `u = s(Σ_i w_i D_i φ_i(z))` with `φ_i(z) = exp(−Σ_d (z_d − c_id)²/ℓ_d²)` (no ½, as
/// the reference), `s` the tanh squashing into the input bounds (`u_max tanh(·/u_max)`
/// for symmetric bounds), `D_i` dropout during optimisation, and the policy input
/// `z` = non-angle states raw, then `cos` of every angle, then `sin` (the reference's
/// order). Trainable: log-lengthscales, centres, weights (1205 for the cart-pole).
///
/// Initialisation as the reference: angle centres `2π(U − ½)` mapped to (cos, sin),
/// other centres `U(−π, π)`, lengthscales 1, weights `u_max (U − ½)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RbfPolicyFields")]
pub struct RbfPolicy {
    /// Number of basis functions.
    pub basis: usize,
    /// The learned parameters (absent until initialised).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learned: Option<RbfParameters>,
}

/// What an [`RbfPolicy`] has learned, and the layout it was initialised for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RbfParameters {
    /// State indices used raw.
    pub raw: Vec<usize>,
    /// State indices that enter as (cos, sin).
    pub angles: Vec<usize>,
    /// State dimension.
    pub nx: usize,
    /// Input bounds.
    pub bounds: Vec<Bounds>,
    /// `log ℓ_d`, one per policy input.
    pub log_lengthscales: Vec<f64>,
    /// Centres, `basis × D` row-major.
    pub centres: Vec<f64>,
    /// Weights, `nu × basis` row-major.
    pub weights: Vec<f64>,
}

impl Default for RbfPolicy {
    fn default() -> Self {
        RbfPolicy {
            basis: 200,
            learned: None,
        }
    }
}

/// The policy as read from a config table or a policy file, before its learned
/// parameters are checked against their layout ([`RbfParameters::check`]): an edited
/// `policy.json` is refused on load, not by an index panic when it acts.
#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RbfPolicyFields {
    basis: usize,
    learned: Option<RbfParameters>,
}

impl Default for RbfPolicyFields {
    fn default() -> Self {
        let RbfPolicy { basis, learned } = RbfPolicy::default();
        RbfPolicyFields { basis, learned }
    }
}

impl TryFrom<RbfPolicyFields> for RbfPolicy {
    type Error = Error;

    fn try_from(f: RbfPolicyFields) -> Result<Self> {
        if let Some(p) = &f.learned {
            p.check(f.basis)?;
        }
        Ok(RbfPolicy {
            basis: f.basis,
            learned: f.learned,
        })
    }
}

impl RbfParameters {
    /// `1/ℓ_d²` per policy input (zero beyond the inputs; at most 16 of them).
    pub(crate) fn inv_sq_lengthscales(&self) -> [f64; 16] {
        let mut inv_l2 = [0.0f64; 16];
        for (v, l) in inv_l2.iter_mut().zip(&self.log_lengthscales) {
            *v = (-2.0 * l).exp();
        }
        inv_l2
    }

    pub(crate) fn dim(&self) -> usize {
        self.raw.len() + 2 * self.angles.len()
    }

    /// The layout is consistent for `basis` basis functions: state indices below
    /// `nx`, 1 to 16 policy inputs, one lengthscale per input, `basis × D` centres,
    /// `nu × basis` weights, valid bounds, every number finite.
    fn check(&self, basis: usize) -> Result<()> {
        let (dim, nu) = (self.dim(), self.bounds.len());
        if let Some(&i) = self.raw.iter().chain(&self.angles).find(|&&i| i >= self.nx) {
            return Err(Error::invalid(
                "RbfPolicy `learned`",
                format!("state index {i} is out of range for nx = {}", self.nx),
            ));
        }
        if basis == 0 || dim == 0 || dim > 16 || nu == 0 {
            return Err(Error::invalid(
                "RbfPolicy `learned`",
                format!(
                    "needs basis ≥ 1, 1 to 16 policy inputs and at least one input bound, got basis {basis}, {dim} inputs, {nu} bounds"
                ),
            ));
        }
        for (k, b) in self.bounds.iter().enumerate() {
            b.check(&format!("RbfPolicy `learned.bounds[{k}]`"))?;
        }
        for (key, values, expected) in [
            ("log_lengthscales", &self.log_lengthscales, dim),
            ("centres", &self.centres, basis * dim),
            ("weights", &self.weights, nu * basis),
        ] {
            ebpilco_api::error::check_vector(&format!("RbfPolicy `learned.{key}`"), values, expected)?;
        }
        Ok(())
    }

    pub(crate) fn features(&self, x: &[f64], z: &mut [f64]) {
        let (nr, na) = (self.raw.len(), self.angles.len());
        for (d, &i) in self.raw.iter().enumerate() {
            z[d] = x[i];
        }
        for (a, &i) in self.angles.iter().enumerate() {
            let (s, c) = x[i].sin_cos();
            z[nr + a] = c;
            z[nr + na + a] = s;
        }
    }
}

impl RbfPolicy {
    /// Policy inputs `z` (`N × D`) and unsquashed targets (one column per input) of
    /// `data`, checked against the layout.
    fn pretraining_problem(p: &RbfParameters, data: &Demonstrations) -> Result<(Vec<f64>, Vec<Vec<f64>>)> {
        let (nx, nu, n, d) = (p.nx, p.bounds.len(), data.len(), p.dim());
        if data.nx != nx || data.nu != nu {
            return Err(Error::invalid(
                "RbfPolicy::pretrain",
                format!(
                    "demonstrations have {} states and {} inputs, the policy {nx} and {nu}",
                    data.nx, data.nu
                ),
            ));
        }
        if n == 0 || data.states.len() != n * nx || data.inputs.len() != n * nu {
            return Err(Error::invalid(
                "RbfPolicy::pretrain",
                "needs at least one demonstration, with states and inputs of matching lengths",
            ));
        }
        if !data.states.iter().chain(&data.inputs).all(|v| v.is_finite()) {
            return Err(Error::Numerical {
                what: "RbfPolicy::pretrain".into(),
                reason: "the demonstrations contain non-finite values".into(),
            });
        }
        let mut z = vec![0.0; n * d];
        for r in 0..n {
            p.features(&data.states[r * nx..(r + 1) * nx], &mut z[r * d..(r + 1) * d]);
        }
        let targets = (0..nu)
            .map(|k| {
                (0..n)
                    .map(|r| unsquash_target(data.inputs[r * nu + k], &p.bounds[k]))
                    .collect()
            })
            .collect();
        Ok((z, targets))
    }

    fn params(&self) -> Result<&RbfParameters> {
        self.learned
            .as_ref()
            .ok_or_else(|| Error::invalid("RbfPolicy", "not initialised (call initialize first)"))
    }

    /// One particle: features into `z`, activations into `phi`, pre-squash sums into `a`.
    fn forward_one(
        p: &RbfParameters,
        x: &[f64],
        z: &mut [f64],
        phi: &mut [f64],
        mask: Option<&[f64]>,
        a: &mut [f64],
    ) {
        let dim = p.dim();
        let basis = phi.len();
        p.features(x, z);
        let inv_l2 = p.inv_sq_lengthscales();
        for i in 0..basis {
            let c = &p.centres[i * dim..(i + 1) * dim];
            let mut d2 = 0.0;
            for d in 0..dim {
                let diff = z[d] - c[d];
                d2 += diff * diff * inv_l2[d];
            }
            phi[i] = exp_nonpositive(-d2);
        }
        for (k, ak) in a.iter_mut().enumerate() {
            let w = &p.weights[k * basis..(k + 1) * basis];
            *ak = match mask {
                Some(mk) => (0..basis).map(|i| w[i] * mk[i] * phi[i]).sum(),
                None => (0..basis).map(|i| w[i] * phi[i]).sum(),
            };
        }
    }
}

#[ebpilco_api::plugin(
    summary = "MC-PILCO's squashed RBF network (200 Gaussian basis functions, angles as cos/sin, dropout)",
    example = "type = \"RbfPolicy\"\nbasis = 200\n"
)]
impl Policy for RbfPolicy {
    fn act(&self, x: &[f64], _t: usize, u: &mut [f64]) -> Result<()> {
        let p = self.params()?;
        ebpilco_api::error::check_vector("RbfPolicy state", x, p.nx)?;
        if u.len() != p.bounds.len() {
            return Err(Error::Dimension {
                what: "RbfPolicy input".into(),
                expected: p.bounds.len(),
                got: u.len(),
            });
        }
        let mut z = vec![0.0; p.dim()];
        let mut phi = vec![0.0; self.basis];
        Self::forward_one(p, x, &mut z, &mut phi, None, u);
        for (uk, b) in u.iter_mut().zip(&p.bounds) {
            *uk = Squashing::from_bounds(b).value(*uk);
        }
        Ok(())
    }

    fn initialize(&mut self, spec: &SystemSpec, rng: &mut ChaCha8Rng) -> Result<()> {
        if self.basis == 0 {
            return Err(Error::invalid("basis", "must be at least 1"));
        }
        let nx = spec.state_dim();
        let raw: Vec<usize> = (0..nx).filter(|&i| !spec.is_angle(i)).collect();
        let angles = spec.angles.clone();
        let dim = raw.len() + 2 * angles.len();
        if dim > 16 {
            return Err(Error::invalid(
                "RbfPolicy",
                format!("supports up to 16 policy inputs, the spec gives {dim}"),
            ));
        }
        let (b, pi) = (self.basis, std::f64::consts::PI);
        // The reference's draw order: angle centres, then the other centres, then weights.
        let angle_c: Vec<f64> = (0..b * angles.len())
            .map(|_| 2.0 * pi * (rng.random::<f64>() - 0.5))
            .collect();
        let raw_c: Vec<f64> = (0..b * raw.len())
            .map(|_| 2.0 * pi * (rng.random::<f64>() - 0.5))
            .collect();
        let mut centres = vec![0.0; b * dim];
        for i in 0..b {
            for d in 0..raw.len() {
                centres[i * dim + d] = raw_c[i * raw.len() + d];
            }
            for a in 0..angles.len() {
                let th = angle_c[i * angles.len() + a];
                centres[i * dim + raw.len() + a] = th.cos();
                centres[i * dim + raw.len() + angles.len() + a] = th.sin();
            }
        }
        let weights = spec
            .input_bounds
            .iter()
            .flat_map(|bd| {
                let u_max = 0.5 * (bd.upper - bd.lower);
                (0..b)
                    .map(|_| u_max * (rng.random::<f64>() - 0.5))
                    .collect::<Vec<_>>()
            })
            .collect();
        self.learned = Some(RbfParameters {
            raw,
            angles,
            nx,
            bounds: spec.input_bounds.clone(),
            log_lengthscales: vec![0.0; dim],
            centres,
            weights,
        });
        Ok(())
    }

    /// The reference's re-initialisation: lengthscales 1, centres uniform in
    /// `[−π, π]` (raw) and `[−1, 1]` (cos, sin — not on the unit circle), weights
    /// `U(−u_max, u_max)`... as `2 u_max (U − ½)`.
    fn reinitialize(&mut self, spec: &SystemSpec, rng: &mut ChaCha8Rng) -> Result<()> {
        self.initialize(spec, rng)?;
        let p = self.learned.as_mut().expect("just initialised");
        let (dim, nr, pi) = (p.dim(), p.raw.len(), std::f64::consts::PI);
        for (k, c) in p.centres.iter_mut().enumerate() {
            let scale = if k % dim < nr { pi } else { 1.0 };
            *c = scale * 2.0 * (rng.random::<f64>() - 0.5);
        }
        let basis = self.basis;
        for (k, w) in p.weights.iter_mut().enumerate() {
            let bd = &p.bounds[k / basis];
            *w = (bd.upper - bd.lower) * (rng.random::<f64>() - 0.5);
        }
        Ok(())
    }

    fn parameters(&self) -> Vec<f64> {
        self.learned.as_ref().map_or_else(Vec::new, |p| {
            [&p.log_lengthscales[..], &p.centres, &p.weights].concat()
        })
    }

    fn set_parameters(&mut self, theta: &[f64]) -> Result<()> {
        let p = self
            .learned
            .as_mut()
            .ok_or_else(|| Error::invalid("RbfPolicy", "not initialised"))?;
        let (nl, nc, nw) = (p.log_lengthscales.len(), p.centres.len(), p.weights.len());
        if theta.len() != nl + nc + nw {
            return Err(Error::Dimension {
                what: "RbfPolicy parameters".into(),
                expected: nl + nc + nw,
                got: theta.len(),
            });
        }
        p.log_lengthscales.copy_from_slice(&theta[..nl]);
        p.centres.copy_from_slice(&theta[nl..nl + nc]);
        p.weights.copy_from_slice(&theta[nl + nc..]);
        Ok(())
    }

    /// Centres scale with their dimension's lengthscale (a centre step is then a
    /// fraction of the basis function's width); log-lengthscales and weights keep 1.
    fn parameter_scales(&self, scales: &mut [f64]) {
        if let Some(p) = &self.learned {
            let (nl, d) = (p.log_lengthscales.len(), p.dim());
            for (k, s) in scales[nl..nl + p.centres.len()].iter_mut().enumerate() {
                *s = p.log_lengthscales[k % d].exp();
            }
        }
    }

    fn new_tape(&self, particles: usize) -> Result<Tape> {
        let p = self.params()?;
        let (b, d, nu) = (self.basis, p.dim(), p.bounds.len());
        Ok(Box::new(RbfTape::new(particles, p.nx, d, b, nu)))
    }

    fn act_batch(
        &self,
        x: &[f64],
        _t: usize,
        dropout: Option<Dropout<'_>>,
        tape: &mut Tape,
        u: &mut [f64],
    ) -> Result<()> {
        let p = self.params()?;
        let t = tape
            .downcast_mut::<RbfTape>()
            .ok_or_else(|| Error::invalid("RbfPolicy", "foreign tape"))?;
        let (nx, nu, b) = (p.nx, p.bounds.len(), self.basis);
        let m = x.len() / nx;
        if x.len() != m * nx || u.len() != m * nu || m > t.particles {
            return Err(Error::invalid(
                "RbfPolicy::act_batch",
                format!(
                    "{} states and {} inputs for a tape of {}",
                    x.len(),
                    u.len(),
                    t.particles
                ),
            ));
        }
        t.m = m;
        t.x[..m * nx].copy_from_slice(x);
        let cap = t.cap;
        let draws = match dropout {
            // Two Bernoulli draws per 64 random bits: keep when a 32-bit half is at or
            // above p·2³² (exact for the schedule's 0.25 and 0.125).
            Some(Dropout { p: prob, rng }) if prob > 0.0 => Some(DropoutDraws {
                rng,
                keep: 1.0 / (1.0 - prob),
                threshold: (prob * 4_294_967_296.0) as u64,
            }),
            _ => None,
        };
        run_forward(p, b, t, draws);
        for q in 0..m {
            for k in 0..nu {
                let (s, ds, _) = Squashing::from_bounds(&p.bounds[k]).derivatives(t.a[k * cap + q]);
                u[q * nu + k] = s;
                t.slope[k * cap + q] = ds;
            }
        }
        Ok(())
    }

    fn backward(&self, tape: &mut Tape, d_u: &[f64], d_x: &mut [f64], d_theta: &mut [f64]) -> Result<()> {
        let p = self.params()?;
        let t = tape
            .downcast_mut::<RbfTape>()
            .ok_or_else(|| Error::invalid("RbfPolicy", "foreign tape"))?;
        let (nx, nu, b, d, m) = (p.nx, p.bounds.len(), self.basis, p.dim(), t.m);
        if d_u.len() != m * nu || d_x.len() != m * nx || d_theta.len() != d + b * d + nu * b {
            return Err(Error::invalid(
                "RbfPolicy::backward",
                "slice lengths do not match the last act_batch",
            ));
        }
        let cap = t.cap;
        for q in 0..m {
            for k in 0..nu {
                t.da[k * cap + q] = d_u[q * nu + k] * t.slope[k * cap + q];
            }
        }
        run_backward(p, b, t, d_theta);
        let (nr, na) = (p.raw.len(), p.angles.len());
        for q in 0..m {
            for (dd, &i) in p.raw.iter().enumerate() {
                d_x[q * nx + i] += t.dz[dd * cap + q];
            }
            for (a, &i) in p.angles.iter().enumerate() {
                // The forward pass's (cos, sin) of the angle, from the tape.
                let (c, s) = (t.z[(nr + a) * cap + q], t.z[(nr + na + a) * cap + q]);
                d_x[q * nx + i] += -s * t.dz[(nr + a) * cap + q] + c * t.dz[(nr + na + a) * cap + q];
            }
        }
        Ok(())
    }

    /// MSE: the exact least-squares weights for the current basis. Bayesian: the
    /// paper's objective from `s = σ_y` (the targets' spread), `σ = σ_y/10` and the
    /// basis on the data (see [`ebpilco_api::BayesianPretrain::basis_from_data`]),
    /// `μ_w` minimised exactly (see [`BayesianObjective`]); then `w = μ_w`. Targets are the unsquashed inputs
    /// (pulled inside 99.5 % of the half-range first, where tanh still inverts).
    fn pretrain(
        &mut self,
        data: &Demonstrations,
        method: &PretrainMethod,
        observer: &mut dyn Observer,
    ) -> Result<PretrainReport> {
        let start = Instant::now();
        let basis = self.basis;
        let p = self
            .learned
            .as_mut()
            .ok_or_else(|| Error::invalid("RbfPolicy", "not initialised (call initialize first)"))?;
        let (z, targets) = Self::pretraining_problem(p, data)?;
        let (n, d) = (data.len(), p.dim());
        let (objective, iterations) = match method {
            PretrainMethod::Mse => {
                let phi = design_matrix(&z, &p.centres, &p.log_lengthscales);
                let mut sse = 0.0;
                for (k, y) in targets.iter().enumerate() {
                    let w = least_squares_weights(&phi, y);
                    let fit = &phi * nalgebra::DVector::from_column_slice(&w);
                    sse += fit.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
                    p.weights[k * basis..(k + 1) * basis].copy_from_slice(&w);
                }
                (sse, 0)
            }
            PretrainMethod::Bayesian(cfg) => {
                cfg.check()?;
                let spreads: Vec<f64> = targets
                    .iter()
                    .zip(&p.bounds)
                    .map(|(y, b)| {
                        let mean = y.iter().sum::<f64>() / n as f64;
                        let sd = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
                        if sd > 1e-9 { sd } else { 0.5 * (b.upper - b.lower) }
                    })
                    .collect();
                let mut obj = BayesianObjective {
                    z,
                    targets,
                    basis,
                    logdet_weight: cfg.logdet_weight,
                    min_log_noise: spreads
                        .iter()
                        .map(|s| (cfg.min_noise_fraction * s).ln())
                        .collect(),
                    mean_precision: spreads
                        .iter()
                        .map(|s| 1.0 / (cfg.mean_prior_std * s).powi(2))
                        .collect(),
                    dropout_ridge: cfg.dropout / (1.0 - cfg.dropout),
                };
                if cfg.basis_from_data {
                    for i in 0..basis {
                        let r = i * n / basis;
                        p.centres[i * d..(i + 1) * d].copy_from_slice(&obj.z[r * d..(r + 1) * d]);
                    }
                    for k in 0..d {
                        let col = || (0..n).map(|r| obj.z[r * d + k]);
                        let mean = col().sum::<f64>() / n as f64;
                        let sd = (col().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
                        p.log_lengthscales[k] = sd.max(0.1).ln();
                    }
                }
                let mut theta0 = [&p.log_lengthscales[..], &p.centres].concat();
                for sd in &spreads {
                    theta0.extend(std::iter::repeat_n(sd.ln(), basis));
                    theta0.push((0.1 * sd).ln());
                }
                let min = cfg
                    .optimizer
                    .minimize(&mut obj, &theta0, "pretrain policy", observer);
                let weights = obj
                    .weights(&min.x)
                    .filter(|_| min.value.is_finite())
                    .ok_or_else(|| Error::Numerical {
                        what: "RbfPolicy::pretrain".into(),
                        reason: "the marginal-likelihood objective could not be evaluated".into(),
                    })?;
                let x = &min.x;
                p.log_lengthscales.copy_from_slice(&x[..d]);
                p.centres.copy_from_slice(&x[d..d + basis * d]);
                for (k, w) in weights.iter().enumerate() {
                    p.weights[k * basis..(k + 1) * basis].copy_from_slice(w);
                }
                (min.value, min.iterations)
            }
        };
        let nu = data.nu;
        let mut u = vec![0.0; nu];
        let mut sq = 0.0;
        for r in 0..n {
            self.act(&data.states[r * data.nx..(r + 1) * data.nx], 0, &mut u)?;
            sq += u
                .iter()
                .zip(&data.inputs[r * nu..(r + 1) * nu])
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>();
        }
        Ok(PretrainReport {
            points: n,
            objective,
            iterations,
            input_rmse: (sq / (n * nu) as f64).sqrt(),
            seconds: start.elapsed().as_secs_f64(),
        })
    }

    fn clone_policy(&self) -> Box<dyn Policy> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ebpilco_api::{Dropout, PositionVelocity};
    use rand::{Rng, SeedableRng};

    /// A cart-pole-like layout with two inputs, so the per-input sums are exercised.
    fn spec() -> SystemSpec {
        SystemSpec {
            state_names: ["p", "p_dot", "theta", "theta_dot"].map(String::from).to_vec(),
            input_names: vec!["u".into(), "v".into()],
            dt: 0.05,
            input_bounds: vec![Bounds::symmetric(10.0), Bounds::symmetric(2.0)],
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
            chain: None,
        }
    }

    #[test]
    fn dropout_masks_are_one_draw_per_pair_of_particles() {
        // The masks' definition: for each basis function in turn, one 64-bit draw per
        // pair of particles; the low half decides the first, the high half the second.
        for m in [36, 37] {
            let mut policy = RbfPolicy {
                basis: 5,
                learned: None,
            };
            policy
                .initialize(&spec(), &mut ChaCha8Rng::seed_from_u64(3))
                .unwrap();
            let x: Vec<f64> = (0..m * 4).map(|k| 0.01 * k as f64).collect();
            let mut u = vec![0.0; m * 2];
            let mut tape = policy.new_tape(m).unwrap();
            policy.act_batch(&x, 0, None, &mut tape, &mut u).unwrap();
            let phi = tape.downcast_mut::<RbfTape>().unwrap().dm.clone();
            let at = |i: usize, q: usize| RbfTape::activation(5, i, q);
            let mut masks = ChaCha8Rng::seed_from_u64(4);
            let dropout = Some(Dropout {
                p: 0.25,
                rng: &mut masks,
            });
            policy.act_batch(&x, 0, dropout, &mut tape, &mut u).unwrap();
            let t = tape.downcast_mut::<RbfTape>().unwrap();
            let mut reference = ChaCha8Rng::seed_from_u64(4);
            let (mut kept, keep) = (0, 1.0 / 0.75);
            for i in 0..5 {
                let mut expected = vec![0.0; m];
                for pair in expected.chunks_mut(2) {
                    let r = reference.next_u64();
                    for (v, half) in pair.iter_mut().zip([r & 0xffff_ffff, r >> 32]) {
                        *v = if half < (1u64 << 30) { 0.0 } else { keep };
                    }
                }
                kept += expected.iter().filter(|&&v| v > 0.0).count();
                for (q, v) in expected.iter_mut().enumerate() {
                    *v *= phi[at(i, q)];
                }
                let masked: Vec<f64> = (0..m).map(|q| t.dm[at(i, q)]).collect();
                assert_eq!(masked, expected, "basis {i}, {m} particles");
            }
            assert!((0.6..0.9).contains(&(kept as f64 / (5 * m) as f64)));
            assert_eq!(masks.next_u64(), reference.next_u64(), "the same number of draws");
        }
    }
}
