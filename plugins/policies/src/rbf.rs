//! The squashed RBF-network policy of MC-PILCO.

use ebpilco_api::squash::squash_with_derivatives;
use ebpilco_api::{Bounds, Dropout, Error, PluginInfo, Policy, Result, SystemSpec, Tape, register_plugin};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use ebpilco_api::fastexp::exp_nonpositive;

/// `u = s(Σ_i w_i D_i φ_i(z))` with `φ_i(z) = exp(−Σ_d (z_d − c_id)²/ℓ_d²)` (no ½, as
/// the reference), `s` the tanh squashing into the input bounds (`u_max tanh(·/u_max)`
/// for symmetric bounds), `D_i` dropout during optimisation, and the policy input
/// `z` = non-angle states raw, then `cos` of every angle, then `sin` (the reference's
/// order). Trainable: log-lengthscales, centres, weights (1205 for the cart-pole).
///
/// Initialisation as the reference: angle centres `2π(U − ½)` mapped to (cos, sin),
/// other centres `U(−π, π)`, lengthscales 1, weights `u_max (U − ½)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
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

/// Buffers of one batched evaluation.
#[derive(Debug)]
struct RbfTape {
    cap: usize,
    m: usize,
    x: Vec<f64>,
    z: Vec<f64>,
    phi: Vec<f64>,
    mask: Vec<f64>,
    slope: Vec<f64>,
}

impl RbfParameters {
    fn dim(&self) -> usize {
        self.raw.len() + 2 * self.angles.len()
    }

    fn features(&self, x: &[f64], z: &mut [f64]) {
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
        let inv_l2: [f64; 16] = std::array::from_fn(|d| {
            if d < dim {
                (-2.0 * p.log_lengthscales[d]).exp()
            } else {
                0.0
            }
        });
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

#[typetag::serde]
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
            *uk = squash_with_derivatives(*uk, b).0;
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

    fn new_tape(&self, particles: usize) -> Result<Tape> {
        let p = self.params()?;
        let (b, d, nu) = (self.basis, p.dim(), p.bounds.len());
        Ok(Box::new(RbfTape {
            cap: particles,
            m: 0,
            x: vec![0.0; particles * p.nx],
            z: vec![0.0; particles * d],
            phi: vec![0.0; particles * b],
            mask: vec![1.0; particles * b],
            slope: vec![0.0; particles * nu],
        }))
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
        let (nx, nu, b, d) = (p.nx, p.bounds.len(), self.basis, p.dim());
        let m = x.len() / nx;
        if x.len() != m * nx || u.len() != m * nu || m > t.cap {
            return Err(Error::invalid(
                "RbfPolicy::act_batch",
                format!(
                    "{} states and {} inputs for a tape of {}",
                    x.len(),
                    u.len(),
                    t.cap
                ),
            ));
        }
        t.m = m;
        t.x[..m * nx].copy_from_slice(x);
        let use_mask = match dropout {
            Some(Dropout { p: prob, rng }) if prob > 0.0 => {
                let keep = 1.0 / (1.0 - prob);
                for v in &mut t.mask[..m * b] {
                    *v = if rng.random::<f64>() < prob { 0.0 } else { keep };
                }
                true
            }
            _ => false,
        };
        for q in 0..m {
            let (z, phi) = (&mut t.z[q * d..(q + 1) * d], &mut t.phi[q * b..(q + 1) * b]);
            let mask = use_mask.then(|| &t.mask[q * b..(q + 1) * b]);
            Self::forward_one(
                p,
                &x[q * nx..(q + 1) * nx],
                z,
                phi,
                mask,
                &mut u[q * nu..(q + 1) * nu],
            );
            if !use_mask {
                t.mask[q * b..(q + 1) * b].fill(1.0);
            }
            for k in 0..nu {
                let (s, ds, _) = squash_with_derivatives(u[q * nu + k], &p.bounds[k]);
                u[q * nu + k] = s;
                t.slope[q * nu + k] = ds;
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
        let (nl, nc) = (d, b * d);
        if d_u.len() != m * nu || d_x.len() != m * nx || d_theta.len() != nl + nc + nu * b {
            return Err(Error::invalid(
                "RbfPolicy::backward",
                "slice lengths do not match the last act_batch",
            ));
        }
        let inv_l2: Vec<f64> = p.log_lengthscales.iter().map(|l| (-2.0 * l).exp()).collect();
        let (d_logl, rest) = d_theta.split_at_mut(nl);
        let (d_c, d_w) = rest.split_at_mut(nc);
        let mut d_z = [0.0f64; 16];
        for q in 0..m {
            let (z, phi, mask) = (
                &t.z[q * d..(q + 1) * d],
                &t.phi[q * b..(q + 1) * b],
                &t.mask[q * b..(q + 1) * b],
            );
            let da: Vec<f64> = (0..nu).map(|k| d_u[q * nu + k] * t.slope[q * nu + k]).collect();
            d_z[..d].fill(0.0);
            for i in 0..b {
                let dm = mask[i] * phi[i];
                let mut g = 0.0; // ∂L/∂φ_i · φ_i (before the mask)
                for k in 0..nu {
                    d_w[k * b + i] += da[k] * dm;
                    g += da[k] * p.weights[k * b + i];
                }
                // ∂L/∂(d²_i) = −g·mask·φ; d² = Σ (z − c)²/ℓ².
                let h = -g * dm;
                if h == 0.0 {
                    continue;
                }
                let c = &p.centres[i * d..(i + 1) * d];
                for dd in 0..d {
                    let diff = z[dd] - c[dd];
                    let e = 2.0 * h * diff * inv_l2[dd];
                    d_z[dd] += e;
                    d_c[i * d + dd] -= e;
                    d_logl[dd] -= e * diff;
                }
            }
            let (nr, na) = (p.raw.len(), p.angles.len());
            let xq = &t.x[q * nx..(q + 1) * nx];
            for (dd, &i) in p.raw.iter().enumerate() {
                d_x[q * nx + i] += d_z[dd];
            }
            for (a, &i) in p.angles.iter().enumerate() {
                let (s, c) = xq[i].sin_cos();
                d_x[q * nx + i] += -s * d_z[nr + a] + c * d_z[nr + na + a];
            }
        }
        Ok(())
    }

    fn clone_policy(&self) -> Box<dyn Policy> {
        Box::new(self.clone())
    }
}

register_plugin!(PluginInfo {
    kind: "policy",
    name: "RbfPolicy",
    summary: "MC-PILCO's squashed RBF network (200 Gaussian basis functions, angles as cos/sin, dropout)",
    example: "type = \"RbfPolicy\"\nbasis = 200\n",
});
