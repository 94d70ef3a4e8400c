//! Fixed-step integration, generic over the scalar type.

use num_dual::DualNum;

/// One classical fourth-order Runge–Kutta step of `x' = f(x)` with step `h`.
///
/// Generic over the scalar so that dual numbers flow through it: differentiating
/// the integrator gives the exact Jacobian of the discrete map, not an approximation
/// of the continuous one.
pub fn rk4_step<D, const N: usize>(f: impl Fn(&[D; N]) -> [D; N], x: &[D; N], h: f64) -> [D; N]
where
    D: DualNum<Primitive = f64> + Copy,
{
    let shifted = |k: &[D; N], a: f64| -> [D; N] { std::array::from_fn(|i| x[i] + k[i] * a) };
    let k1 = f(x);
    let k2 = f(&shifted(&k1, 0.5 * h));
    let k3 = f(&shifted(&k2, 0.5 * h));
    let k4 = f(&shifted(&k3, h));
    std::array::from_fn(|i| x[i] + (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * (h / 6.0))
}
