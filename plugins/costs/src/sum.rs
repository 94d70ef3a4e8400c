//! [`SumCost`]: a weighted sum of costs (crocoddyl's `CostModelSum`).

use ebpilco_api::{Cost, CostExpansion, Error, Result, SystemSpec};
use serde::{Deserialize, Serialize};

/// One weighted term of a [`SumCost`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Term {
    /// Weight `w_k ≥ 0` of the term.
    pub weight: f64,
    /// The term's cost, any cost plugin (`cost = { type = "TipCost", ... }`).
    pub cost: Box<dyn Cost>,
}

/// `c(x, u) = Σ_k w_k c_k(x, u)`, and the same sum of terminal costs: for a task
/// that one cost alone describes loosely. A pendubot's tip, say, stays near its goal
/// along a whole valley of elbow angles (to first order a tilted upper link and an
/// opposite lower link leave the tip in place), so a tip cost plus a cost on the
/// elbow point asks for both links upright.
///
/// ```toml
/// type = "SumCost"
/// [[terms]]
/// weight = 1.0
/// cost = { type = "TipCost", point = "tip", target = [3.141592653589793, 0.0, 0.0, 0.0], width = 0.5 }
/// [[terms]]
/// weight = 1.0
/// cost = { type = "TipCost", point = "lower", target = [3.141592653589793, 0.0, 0.0, 0.0], width = 0.25 }
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SumCost {
    /// The weighted terms (at least one).
    pub terms: Vec<Term>,
}

impl SumCost {
    /// The sum of `terms` as `(weight, cost)` pairs.
    pub fn new(terms: Vec<(f64, Box<dyn Cost>)>) -> Self {
        SumCost {
            terms: terms
                .into_iter()
                .map(|(weight, cost)| Term { weight, cost })
                .collect(),
        }
    }
}

/// `total += w · part`, entry by entry.
fn add_scaled(total: &mut [f64], w: f64, part: &[f64]) {
    for (t, p) in total.iter_mut().zip(part) {
        *t += w * p;
    }
}

/// `Σ_k w_k e_k` over expansions produced by `expand`.
fn sum_expansions(terms: &[Term], expand: impl Fn(&dyn Cost) -> CostExpansion) -> CostExpansion {
    let mut total: Option<CostExpansion> = None;
    for term in terms {
        let e = expand(term.cost.as_ref());
        match &mut total {
            None => {
                let w = term.weight;
                let scale = |v: &[f64]| v.iter().map(|a| w * a).collect::<Vec<f64>>();
                total = Some(CostExpansion {
                    value: w * e.value,
                    c_x: scale(&e.c_x),
                    c_u: scale(&e.c_u),
                    c_xx: scale(&e.c_xx),
                    c_uu: scale(&e.c_uu),
                    c_ux: scale(&e.c_ux),
                });
            }
            Some(t) => {
                t.value += term.weight * e.value;
                add_scaled(&mut t.c_x, term.weight, &e.c_x);
                add_scaled(&mut t.c_u, term.weight, &e.c_u);
                add_scaled(&mut t.c_xx, term.weight, &e.c_xx);
                add_scaled(&mut t.c_uu, term.weight, &e.c_uu);
                add_scaled(&mut t.c_ux, term.weight, &e.c_ux);
            }
        }
    }
    total.expect("bind refuses a sum without terms")
}

#[ebpilco_api::plugin(
    summary = "a weighted sum Σ w_k c_k of costs (e.g. a tip cost plus an elbow cost)",
    example = "type = \"SumCost\"\nterms = [{ weight = 1.0, cost = { type = \"TipCost\", point = \"tip\", target = [0.0, 0.0, 3.141592653589793, 0.0], width = 0.25 } }]\n"
)]
impl Cost for SumCost {
    fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        if self.terms.is_empty() {
            return Err(Error::invalid("terms", "needs at least one term"));
        }
        for (k, term) in self.terms.iter_mut().enumerate() {
            let name = format!("terms[{}]", k + 1);
            if !(term.weight.is_finite() && term.weight >= 0.0) {
                return Err(Error::invalid(
                    format!("{name}.weight"),
                    format!("must be a finite number ≥ 0, got {}", term.weight),
                ));
            }
            term.cost
                .bind(spec)
                .map_err(|e| Error::invalid(format!("{name}.cost"), e.to_string()))?;
        }
        Ok(())
    }

    fn value(&self, x: &[f64], u: &[f64]) -> f64 {
        self.terms.iter().map(|t| t.weight * t.cost.value(x, u)).sum()
    }

    fn batch_value(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        let mut part = vec![0.0; out.len()];
        for term in &self.terms {
            term.cost.batch_value(x, u, &mut part);
            add_scaled(out, term.weight, &part);
        }
    }

    fn batch_backward(&self, x: &[f64], u: &[f64], d_c: &[f64], d_x: &mut [f64], d_u: &mut [f64]) {
        let mut scaled = vec![0.0; d_c.len()];
        for term in &self.terms {
            for (s, d) in scaled.iter_mut().zip(d_c) {
                *s = term.weight * d;
            }
            term.cost.batch_backward(x, u, &scaled, d_x, d_u);
        }
    }

    fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
        sum_expansions(&self.terms, |c| c.expand(x, u))
    }

    fn terminal(&self, x: &[f64], nu: usize) -> f64 {
        self.terms.iter().map(|t| t.weight * t.cost.terminal(x, nu)).sum()
    }

    fn expand_terminal(&self, x: &[f64], nu: usize) -> CostExpansion {
        sum_expansions(&self.terms, |c| c.expand_terminal(x, nu))
    }

    fn clone_cost(&self) -> Box<dyn Cost> {
        Box::new(self.clone())
    }
}
