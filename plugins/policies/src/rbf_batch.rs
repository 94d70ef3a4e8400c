//! The RBF network's batched passes: features, activations and pre-squash sums of a
//! batch of particles, and their reverse mode, over a tape the two share.
//!
//! Both passes run over tiles of [`LANES`] particles held in registers: what is per
//! particle (a squared distance, an activation, `∂L/∂z`) is computed one lane per
//! particle, and the backward pass's parameter gradients — sums over particles — one
//! lane per basis function, after an in-register transpose of each [`LANES`] ×
//! [`LANES`] tile of particles and basis functions, so each sum is a chain of
//! additions in particle order that runs beside seven others. Every value is the same
//! expression, added in the same order, as one basis function and one particle at a
//! time would compute it: the results are the same to the last bit (tested against
//! such loops), at every SIMD level.

use ebpilco_api::fastexp::exp_nonpositive;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::rbf::RbfParameters;

/// Particles (and basis functions) per tile side: eight `f64`, one AVX-512 register,
/// two AVX2 ones.
pub(crate) const LANES: usize = 8;

/// One value per lane.
type Lanes = [f64; LANES];

/// Buffers of one batched evaluation. Particle-minor layouts (`row × cap`, `cap` the
/// particle capacity rounded up to whole tiles) so a tile's lanes are contiguous.
#[derive(Debug)]
pub(crate) struct RbfTape {
    /// The most particles a batch may have.
    pub(crate) particles: usize,
    /// Row length: `particles` rounded up to a multiple of [`LANES`].
    pub(crate) cap: usize,
    /// Particles of the last batch.
    pub(crate) m: usize,
    /// States, `particles × nx` row-major.
    pub(crate) x: Vec<f64>,
    /// Policy inputs, `D × cap`.
    pub(crate) z: Vec<f64>,
    /// Activations times their dropout factors (0 or 1/(1−p); 1 without dropout):
    /// all the backward pass needs of them. Tile-major, `cap/LANES × basis × LANES`
    /// (see [`RbfTape::activation`]), so both passes stream through it in order.
    pub(crate) dm: Vec<f64>,
    /// Sums before squashing, `nu × cap`.
    pub(crate) a: Vec<f64>,
    /// `∂u/∂a`, `nu × cap`.
    pub(crate) slope: Vec<f64>,
    /// `∂L/∂a`, `nu × cap`.
    pub(crate) da: Vec<f64>,
    /// `∂L/∂z`, `D × cap`.
    pub(crate) dz: Vec<f64>,
    /// Per-particle scratch.
    work: Vec<f64>,
    /// One basis function's activations, particle by particle.
    gathered: Vec<f64>,
    /// The dropout words of a batch, `basis × cap/2` (the first `⌈m/2⌉` of each row
    /// drawn).
    draws: Vec<u64>,
    /// Centres of each whole tile of basis functions, lane per basis function:
    /// `tiles × D`.
    centres_by_lane: Vec<Lanes>,
    /// Running parameter-gradient sums of each tile of basis functions, lane per basis
    /// function: `tiles × (nu + 2D)` (weights, centres, lengthscales).
    sums: Vec<Lanes>,
}

impl RbfTape {
    /// Buffers for up to `particles` particles of a network with `nx` states, `d`
    /// policy inputs, `basis` basis functions and `nu` outputs.
    pub(crate) fn new(particles: usize, nx: usize, d: usize, basis: usize, nu: usize) -> RbfTape {
        let cap = particles.next_multiple_of(LANES);
        let tiles = basis / LANES;
        RbfTape {
            particles,
            cap,
            m: 0,
            x: vec![0.0; particles * nx],
            z: vec![0.0; cap * d],
            dm: vec![0.0; cap * basis],
            a: vec![0.0; cap * nu],
            slope: vec![0.0; cap * nu],
            da: vec![0.0; cap * nu],
            dz: vec![0.0; cap * d],
            work: vec![0.0; cap],
            gathered: vec![0.0; cap],
            draws: vec![0; basis * cap / 2],
            centres_by_lane: vec![[0.0; LANES]; tiles * d],
            sums: vec![[0.0; LANES]; tiles * (nu + 2 * d)],
        }
    }

    /// Where the activation of basis function `i` (of `basis`) at particle `q` is in
    /// [`RbfTape::dm`].
    #[inline(always)]
    pub(crate) fn activation(basis: usize, i: usize, q: usize) -> usize {
        ((q / LANES) * basis + i) * LANES + q % LANES
    }
}

/// Where a batch's dropout factors come from: per basis function, one 64-bit word of
/// `rng` per pair of particles; a particle keeps the basis function (factor `keep`)
/// when its 32-bit half of the word is at or above `threshold`, else drops it (0).
pub(crate) struct DropoutDraws<'a> {
    /// The source of the words.
    pub(crate) rng: &'a mut ChaCha8Rng,
    /// The factor of a kept basis function, `1/(1 − p)`.
    pub(crate) keep: f64,
    /// `p · 2³²`.
    pub(crate) threshold: u64,
}

/// Calls `$f::<D>($args)` for the run-time input count `$d` (1 to 16, as
/// [`RbfParameters`] checks), so the loops over inputs are unrolled and their
/// accumulators stay in registers.
macro_rules! with_inputs {
    ($d:expr, $f:ident($($arg:expr),*)) => {
        match $d {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*),
            5 => $f::<5>($($arg),*),
            6 => $f::<6>($($arg),*),
            7 => $f::<7>($($arg),*),
            8 => $f::<8>($($arg),*),
            9 => $f::<9>($($arg),*),
            10 => $f::<10>($($arg),*),
            11 => $f::<11>($($arg),*),
            12 => $f::<12>($($arg),*),
            13 => $f::<13>($($arg),*),
            14 => $f::<14>($($arg),*),
            15 => $f::<15>($($arg),*),
            16 => $f::<16>($($arg),*),
            d => unreachable!("{d} policy inputs passed RbfParameters::check"),
        }
    };
}

ebpilco_api::simd_kernel! {
    /// Runs [`forward_batch`] compiled for the CPU's widest vectors (`ebpilco_api::simd`).
    pub(crate) fn run_forward(p: &RbfParameters, basis: usize, t: &mut RbfTape, dropout: Option<DropoutDraws<'_>>) {
        with_inputs!(p.dim(), forward_batch(p, basis, t, dropout))
    }
}

ebpilco_api::simd_kernel! {
    /// Runs [`backward_batch`] compiled for the CPU's widest vectors.
    pub(crate) fn run_backward(p: &RbfParameters, basis: usize, t: &mut RbfTape, d_theta: &mut [f64]) {
        with_inputs!(p.dim(), backward_batch(p, basis, t, d_theta))
    }
}

/// The dropout factors of one tile's particles from its [`LANES`]/2 random words (see
/// [`DropoutDraws`]): lane `2j` by the low half of word `j`, `2j + 1` by the high half.
/// Branch-free: a quarter of the particles drop, which no branch predicts.
#[inline(always)]
fn mask_lanes(words: &[u64], keep: f64, threshold: u64) -> Lanes {
    std::array::from_fn(|l| {
        let half = (words[l / 2] >> (32 * (l % 2))) & 0xffff_ffff;
        if half >= threshold { keep } else { 0.0 }
    })
}

/// The [`LANES`] values of `row` from `start`.
#[inline(always)]
fn lanes(row: &[f64], start: usize) -> Lanes {
    row[start..start + LANES].try_into().expect("a whole tile")
}

/// `tile[j][l] = rows[l][j]`.
#[inline(always)]
fn transpose(rows: &[Lanes; LANES]) -> [Lanes; LANES] {
    std::array::from_fn(|j| std::array::from_fn(|l| rows[l][j]))
}

/// `1/ℓ_d²` of the `D` inputs.
#[inline(always)]
fn inv_sq_lengthscales<const D: usize>(p: &RbfParameters) -> [f64; D] {
    let all = p.inv_sq_lengthscales();
    std::array::from_fn(|dd| all[dd])
}

/// Features, masked activations and pre-squash sums of the `t.m` particles in `t.x`.
///
/// The dropout words are drawn first, basis function by basis function as
/// [`DropoutDraws`] defines them, into `t.draws`; each tile turns its own into factors.
#[inline(always)]
fn forward_batch<const D: usize>(
    p: &RbfParameters,
    basis: usize,
    t: &mut RbfTape,
    dropout: Option<DropoutDraws<'_>>,
) {
    let (m, cap, nx) = (t.m, t.cap, p.nx);
    let (nr, na) = (p.raw.len(), p.angles.len());
    for q in 0..m {
        let xq = &t.x[q * nx..(q + 1) * nx];
        for (dd, &i) in p.raw.iter().enumerate() {
            t.z[dd * cap + q] = xq[i];
        }
        for (a, &i) in p.angles.iter().enumerate() {
            let (s, c) = xq[i].sin_cos();
            t.z[(nr + a) * cap + q] = c;
            t.z[(nr + na + a) * cap + q] = s;
        }
    }
    let words = cap / 2;
    let masked = dropout.as_ref().map(|d| (d.keep, d.threshold));
    if let Some(DropoutDraws { rng, .. }) = dropout {
        for row in t.draws.chunks_exact_mut(words).take(basis) {
            rng.fill(&mut row[..m.div_ceil(2)]);
        }
    }
    let s = inv_sq_lengthscales::<D>(p);
    let RbfTape { z, dm, a, draws, .. } = t;
    let tiles = ForwardTiles {
        p,
        basis,
        cap,
        words,
        masked,
        s,
    };
    // Two tiles at a time: their independent chains (squared distance, exponential)
    // interleave and keep the vector units busy.
    let mut q0 = 0;
    while q0 + LANES < m {
        tiles.run::<2>(q0, z, dm, a, draws);
        q0 += 2 * LANES;
    }
    if q0 < m {
        tiles.run::<1>(q0, z, dm, a, draws);
    }
}

/// What [`forward_batch`]'s tiles share.
struct ForwardTiles<'a, const D: usize> {
    p: &'a RbfParameters,
    basis: usize,
    cap: usize,
    /// Dropout words per basis function in `t.draws`.
    words: usize,
    /// `(keep, threshold)` of [`DropoutDraws`], if dropout is on.
    masked: Option<(f64, u64)>,
    s: [f64; D],
}

impl<const D: usize> ForwardTiles<'_, D> {
    /// The `T` tiles of particles from `q0`.
    #[inline(always)]
    fn run<const T: usize>(&self, q0: usize, z: &[f64], dm: &mut [f64], a: &mut [f64], draws: &[u64]) {
        let (p, basis, cap, s) = (self.p, self.basis, self.cap, &self.s);
        let nu = p.bounds.len();
        let zq: [[Lanes; D]; T] =
            std::array::from_fn(|t| std::array::from_fn(|dd| lanes(z, dd * cap + q0 + t * LANES)));
        for k in 0..nu {
            a[k * cap + q0..k * cap + q0 + T * LANES].fill(0.0);
        }
        for i in 0..basis {
            let c = &p.centres[i * D..(i + 1) * D];
            let mut d2 = [[0.0; LANES]; T];
            for dd in 0..D {
                for (d2, zq) in d2.iter_mut().zip(&zq) {
                    for (acc, &zl) in d2.iter_mut().zip(&zq[dd]) {
                        let diff = zl - c[dd];
                        *acc += diff * diff * s[dd];
                    }
                }
            }
            let phi: [Lanes; T] =
                std::array::from_fn(|t| std::array::from_fn(|l| exp_nonpositive(-d2[t][l])));
            // Local copies throughout: the compiler vectorises a tile's lanes only when
            // it can see that no store overlaps a load.
            let mk: [Lanes; T] = std::array::from_fn(|t| match self.masked {
                Some((keep, threshold)) => {
                    let start = i * self.words + (q0 + t * LANES) / 2;
                    mask_lanes(&draws[start..start + LANES / 2], keep, threshold)
                }
                None => [1.0; LANES],
            });
            for k in 0..nu {
                let w = p.weights[k * basis + i];
                for t in 0..T {
                    let at = k * cap + q0 + t * LANES;
                    let mut ak = lanes(a, at);
                    if self.masked.is_some() {
                        for ((a, &mk), &f) in ak.iter_mut().zip(&mk[t]).zip(&phi[t]) {
                            *a += w * mk * f;
                        }
                    } else {
                        // `w · 1 · φ` without dropout, which is `w · φ` to the bit.
                        for (a, &f) in ak.iter_mut().zip(&phi[t]) {
                            *a += w * f;
                        }
                    }
                    a[at..at + LANES].copy_from_slice(&ak);
                }
            }
            for t in 0..T {
                let v: Lanes = if self.masked.is_some() {
                    std::array::from_fn(|l| mk[t][l] * phi[t][l])
                } else {
                    phi[t]
                };
                let at = RbfTape::activation(basis, i, q0 + t * LANES);
                dm[at..at + LANES].copy_from_slice(&v);
            }
        }
    }
}

/// Reverse mode of [`forward_batch`] from `t.da`: adds into `d_theta` and writes `t.dz`.
///
/// Whole tiles of basis functions run as the module describes; the remaining
/// (`basis mod LANES`) basis functions go one at a time after them, so every sum still
/// adds its terms in basis-function and particle order.
#[inline(always)]
fn backward_batch<const D: usize>(p: &RbfParameters, basis: usize, t: &mut RbfTape, d_theta: &mut [f64]) {
    let (m, cap, nu) = (t.m, t.cap, p.bounds.len());
    let s = inv_sq_lengthscales::<D>(p);
    let tiles = basis / LANES;
    let per_tile = nu + 2 * D;
    for b in 0..tiles {
        for dd in 0..D {
            t.centres_by_lane[b * D + dd] = std::array::from_fn(|l| p.centres[(b * LANES + l) * D + dd]);
        }
    }
    t.sums.fill([0.0; LANES]);
    let RbfTape {
        z,
        dm,
        da,
        dz,
        centres_by_lane,
        sums,
        ..
    } = t;
    for q0 in (0..m).step_by(LANES) {
        let valid = (m - q0).min(LANES);
        let zq: [Lanes; D] = std::array::from_fn(|dd| lanes(z, dd * cap + q0));
        let mut dzq = [[0.0; LANES]; D];
        for b in 0..tiles {
            // Lane per particle: h = ∂L/∂(d²_i) = −(Σ_k ∂L/∂a_k w_ki) · mask · φ, and
            // ∂L/∂z summed over the basis functions in order.
            let mut h_rows = [[0.0; LANES]; LANES];
            let mut dm_rows = [[0.0; LANES]; LANES];
            for l in 0..LANES {
                let i = b * LANES + l;
                let dmi = lanes(dm, RbfTape::activation(basis, i, q0));
                let h = &mut h_rows[l];
                for k in 0..nu {
                    let (w, dak) = (p.weights[k * basis + i], lanes(da, k * cap + q0));
                    for ((h, &da), &dm) in h.iter_mut().zip(&dak).zip(&dmi) {
                        *h -= da * w * dm;
                    }
                }
                for dd in 0..D {
                    let c = p.centres[i * D + dd];
                    for ((dz, &z), &h) in dzq[dd].iter_mut().zip(&zq[dd]).zip(h.iter()) {
                        let diff = z - c;
                        *dz += 2.0 * h * diff * s[dd];
                    }
                }
                dm_rows[l] = dmi;
            }
            // Lane per basis function: the sums over this tile's particles, in order.
            let (h_by_particle, dm_by_particle) = (transpose(&h_rows), transpose(&dm_rows));
            let tile_sums = &mut sums[b * per_tile..(b + 1) * per_tile];
            for k in 0..nu {
                let mut dw = tile_sums[k];
                for (j, dmj) in dm_by_particle.iter().enumerate().take(valid) {
                    let dakq = da[k * cap + q0 + j];
                    for (dw, &dm) in dw.iter_mut().zip(dmj) {
                        *dw += dakq * dm;
                    }
                }
                tile_sums[k] = dw;
            }
            let centres: &[Lanes] = &centres_by_lane[b * D..(b + 1) * D];
            let mut sum_e: [Lanes; D] = std::array::from_fn(|dd| tile_sums[nu + dd]);
            let mut sum_e_diff: [Lanes; D] = std::array::from_fn(|dd| tile_sums[nu + D + dd]);
            for (j, hj) in h_by_particle.iter().enumerate().take(valid) {
                for dd in 0..D {
                    let zj = z[dd * cap + q0 + j];
                    for l in 0..LANES {
                        let diff = zj - centres[dd][l];
                        let e = 2.0 * hj[l] * diff * s[dd];
                        sum_e[dd][l] += e;
                        sum_e_diff[dd][l] += e * diff;
                    }
                }
            }
            tile_sums[nu..nu + D].copy_from_slice(&sum_e);
            tile_sums[nu + D..].copy_from_slice(&sum_e_diff);
        }
        for (dd, v) in dzq.iter().enumerate() {
            dz[dd * cap + q0..dd * cap + q0 + LANES].copy_from_slice(v);
        }
    }
    let (d_logl, rest) = d_theta.split_at_mut(D);
    let (d_c, d_w) = rest.split_at_mut(basis * D);
    for b in 0..tiles {
        let tile_sums = &sums[b * per_tile..(b + 1) * per_tile];
        for l in 0..LANES {
            let i = b * LANES + l;
            for k in 0..nu {
                d_w[k * basis + i] += tile_sums[k][l];
            }
            for dd in 0..D {
                d_c[i * D + dd] -= tile_sums[nu + dd][l];
                d_logl[dd] -= tile_sums[nu + D + dd][l];
            }
        }
    }
    for i in tiles * LANES..basis {
        backward_one::<D>(p, basis, i, &s, t, d_theta);
    }
}

/// The gradient terms of basis function `i` alone, added after those of the basis
/// functions before it.
#[inline(always)]
fn backward_one<const D: usize>(
    p: &RbfParameters,
    basis: usize,
    i: usize,
    s: &[f64; D],
    t: &mut RbfTape,
    d_theta: &mut [f64],
) {
    let (m, cap, nu) = (t.m, t.cap, p.bounds.len());
    let (d_logl, rest) = d_theta.split_at_mut(D);
    let (d_c, d_w) = rest.split_at_mut(basis * D);
    let dm = &mut t.gathered[..m];
    for (q, v) in dm.iter_mut().enumerate() {
        *v = t.dm[RbfTape::activation(basis, i, q)];
    }
    let h = &mut t.work[..m];
    h.fill(0.0);
    for k in 0..nu {
        let w = p.weights[k * basis + i];
        let da = &t.da[k * cap..k * cap + m];
        let mut dw = 0.0;
        for q in 0..m {
            dw += da[q] * dm[q];
            h[q] -= da[q] * w * dm[q];
        }
        d_w[k * basis + i] += dw;
    }
    for dd in 0..D {
        let c = p.centres[i * D + dd];
        let (z, dz) = (&t.z[dd * cap..dd * cap + m], &mut t.dz[dd * cap..dd * cap + m]);
        let (mut sum_e, mut sum_e_diff) = (0.0, 0.0);
        for q in 0..m {
            let diff = z[q] - c;
            let e = 2.0 * h[q] * diff * s[dd];
            dz[q] += e;
            sum_e += e;
            sum_e_diff += e * diff;
        }
        d_c[i * D + dd] -= sum_e;
        d_logl[dd] -= sum_e_diff;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ebpilco_api::Bounds;
    use ebpilco_api::simd::{self, SimdLevel};
    use rand::{Rng, SeedableRng};

    /// Random parameters of a network on `nx` states with the given raw and angle
    /// inputs, `nu` outputs and `basis` basis functions.
    fn parameters(raw: Vec<usize>, angles: Vec<usize>, nx: usize, nu: usize, basis: usize) -> RbfParameters {
        let mut rng = ChaCha8Rng::seed_from_u64((raw.len() * 100 + angles.len() * 10 + nu) as u64);
        let d = raw.len() + 2 * angles.len();
        let mut draw =
            |n: usize, lo: f64, hi: f64| (0..n).map(|_| rng.random_range(lo..hi)).collect::<Vec<_>>();
        RbfParameters {
            raw,
            angles,
            nx,
            bounds: vec![Bounds::symmetric(3.0); nu],
            log_lengthscales: draw(d, -0.5, 0.5),
            centres: draw(basis * d, -2.0, 2.0),
            weights: draw(nu * basis, -2.0, 2.0),
        }
    }

    /// The definition the tiles must reproduce to the bit: one particle and one basis
    /// function at a time. Returns the masked activations (`basis × m`) and sums
    /// (`nu × m`), dropout factors drawn as [`DropoutDraws`] defines them.
    fn reference_forward(
        p: &RbfParameters,
        basis: usize,
        x: &[f64],
        dropout: Option<(u64, f64)>,
    ) -> (Vec<f64>, Vec<f64>) {
        let (m, d, nu) = (x.len() / p.nx, p.dim(), p.bounds.len());
        let mut masks = vec![1.0; basis * m];
        if let Some((seed, prob)) = dropout {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let threshold = (prob * 4_294_967_296.0) as u64;
            for row in masks.chunks_mut(m) {
                for pair in row.chunks_mut(2) {
                    let r = rng.next_u64();
                    for (v, half) in pair.iter_mut().zip([r & 0xffff_ffff, r >> 32]) {
                        *v = if half >= threshold {
                            1.0 / (1.0 - prob)
                        } else {
                            0.0
                        };
                    }
                }
            }
        }
        let inv_l2 = p.inv_sq_lengthscales();
        let (mut dm, mut a) = (vec![0.0; basis * m], vec![0.0; nu * m]);
        for q in 0..m {
            let mut z = vec![0.0; d];
            p.features(&x[q * p.nx..(q + 1) * p.nx], &mut z);
            for i in 0..basis {
                let mut d2 = 0.0;
                for dd in 0..d {
                    let diff = z[dd] - p.centres[i * d + dd];
                    d2 += diff * diff * inv_l2[dd];
                }
                let (phi, mk) = (exp_nonpositive(-d2), masks[i * m + q]);
                for k in 0..nu {
                    a[k * m + q] += p.weights[k * basis + i] * mk * phi;
                }
                dm[i * m + q] = mk * phi;
            }
        }
        (dm, a)
    }

    /// The reverse mode by the same definition: adds into `d_theta`, returns `∂L/∂z`
    /// (`D × m`).
    fn reference_backward(
        p: &RbfParameters,
        basis: usize,
        x: &[f64],
        dm: &[f64],
        da: &[f64],
        d_theta: &mut [f64],
    ) -> Vec<f64> {
        let (m, d, nu) = (x.len() / p.nx, p.dim(), p.bounds.len());
        let inv_l2 = p.inv_sq_lengthscales();
        let mut z = vec![0.0; d * m];
        for q in 0..m {
            let mut zq = vec![0.0; d];
            p.features(&x[q * p.nx..(q + 1) * p.nx], &mut zq);
            for dd in 0..d {
                z[dd * m + q] = zq[dd];
            }
        }
        let mut dz = vec![0.0; d * m];
        let (d_logl, rest) = d_theta.split_at_mut(d);
        let (d_c, d_w) = rest.split_at_mut(basis * d);
        for i in 0..basis {
            let mut h = vec![0.0; m];
            for k in 0..nu {
                let mut dw = 0.0;
                for q in 0..m {
                    dw += da[k * m + q] * dm[i * m + q];
                    h[q] -= da[k * m + q] * p.weights[k * basis + i] * dm[i * m + q];
                }
                d_w[k * basis + i] += dw;
            }
            for dd in 0..d {
                let (mut sum_e, mut sum_e_diff) = (0.0, 0.0);
                for q in 0..m {
                    let diff = z[dd * m + q] - p.centres[i * d + dd];
                    let e = 2.0 * h[q] * diff * inv_l2[dd];
                    dz[dd * m + q] += e;
                    sum_e += e;
                    sum_e_diff += e * diff;
                }
                d_c[i * d + dd] -= sum_e;
                d_logl[dd] -= sum_e_diff;
            }
        }
        dz
    }

    fn bits(v: impl IntoIterator<Item = f64>) -> Vec<u64> {
        v.into_iter().map(f64::to_bits).collect()
    }

    /// The first `m` entries of each `cap`-long row of `rows`.
    fn unpad(rows: &[f64], cap: usize, m: usize) -> Vec<f64> {
        rows.chunks(cap).flat_map(|r| r[..m].iter().copied()).collect()
    }

    #[test]
    fn tiles_equal_one_particle_and_basis_function_at_a_time_to_the_bit() {
        let layouts = [
            (vec![0], vec![], 1),
            (vec![0, 1, 3], vec![2], 4),
            (vec![1, 3, 4, 5], vec![0, 2], 6),
            ((0..14).collect(), vec![14], 15),
        ];
        let levels: Vec<SimdLevel> = SimdLevel::ALL
            .into_iter()
            .filter(|&l| l <= simd::detected())
            .collect();
        let mut cases = 0;
        for (raw, angles, nx) in layouts {
            for nu in [1, 2] {
                // Basis counts below one tile, of whole tiles, and with a remainder;
                // particle counts below one tile, of whole tiles, with a remainder.
                for basis in [5, 16, 21] {
                    let p = parameters(raw.clone(), angles.clone(), nx, nu, basis);
                    let d = p.dim();
                    for m in [1, 8, 37] {
                        let mut rng = ChaCha8Rng::seed_from_u64((basis * m) as u64);
                        let x: Vec<f64> = (0..m * nx).map(|_| rng.random_range(-2.0..2.0)).collect();
                        let da: Vec<f64> = (0..m * nu).map(|_| rng.random_range(-1.0..1.0)).collect();
                        let n = d + basis * d + nu * basis;
                        let start: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
                        for dropout in [None, Some((11, 0.25))] {
                            let (dm, a) = reference_forward(&p, basis, &x, dropout);
                            let mut expected = start.clone();
                            let dz = reference_backward(&p, basis, &x, &dm, &da, &mut expected);
                            for &level in &levels {
                                simd::set_max_level(level);
                                let mut t = RbfTape::new(m + 3, nx, d, basis, nu);
                                let cap = t.cap;
                                t.m = m;
                                t.x[..m * nx].copy_from_slice(&x);
                                let mut masks = dropout.map(|(seed, _)| ChaCha8Rng::seed_from_u64(seed));
                                let draws = masks.as_mut().map(|rng| DropoutDraws {
                                    rng,
                                    keep: 1.0 / 0.75,
                                    threshold: 1 << 30,
                                });
                                run_forward(&p, basis, &mut t, draws);
                                let what =
                                    format!("d {d}, nu {nu}, basis {basis}, m {m}, {dropout:?}, {level}");
                                let activations = (0..basis)
                                    .flat_map(|i| (0..m).map(move |q| (i, q)))
                                    .map(|(i, q)| t.dm[RbfTape::activation(basis, i, q)]);
                                assert_eq!(bits(activations), bits(dm.clone()), "activations: {what}");
                                assert_eq!(bits(unpad(&t.a, cap, m)), bits(a.clone()), "sums: {what}");
                                for k in 0..nu {
                                    t.da[k * cap..k * cap + m].copy_from_slice(&da[k * m..(k + 1) * m]);
                                }
                                let mut d_theta = start.clone();
                                run_backward(&p, basis, &mut t, &mut d_theta);
                                assert_eq!(
                                    bits(d_theta.clone()),
                                    bits(expected.clone()),
                                    "parameter gradient: {what}"
                                );
                                assert_eq!(
                                    bits(unpad(&t.dz, cap, m)),
                                    bits(dz.clone()),
                                    "input gradient: {what}"
                                );
                                cases += 1;
                            }
                            // Not a vacuous comparison: most gradient entries are nonzero.
                            let mut gradient = vec![0.0; n];
                            reference_backward(&p, basis, &x, &dm, &da, &mut gradient);
                            let nonzero = gradient.iter().filter(|&&g| g != 0.0).count();
                            assert!(nonzero > n / 2, "{nonzero} of {n} nonzero");
                        }
                    }
                }
            }
        }
        simd::set_max_level(SimdLevel::Avx512);
        assert!(cases >= 144, "{cases} cases");
    }
}
