//! Failures come back as `Err`, never as panics: model errors anywhere in the loop,
//! non-finite Jacobians, unfitted models, bad shapes and bad configs.

mod common;

use std::sync::atomic::{AtomicUsize, Ordering};

use common::{LinearModel, QuadraticCost, spec};
use ebpilco_api::model::{FitReport, Linearization};
use ebpilco_api::observer::Silent;
use ebpilco_api::{
    Bounds, DynamicsModel, Error, Observer, Result, SystemSpec, Tape, TrajectoryOptimizer, Transitions,
};
use ebpilco_ilqr::Ilqr;
use serde::{Deserialize, Serialize};

/// How [`Faulty`] fails.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum Fault {
    /// `predict` errors from its `n`-th call on (0: the initial rollout).
    PredictFrom(usize),
    /// `linearize` returns NaN Jacobians.
    NanJacobian,
    /// `linearize` errors.
    LinearizeError,
    /// No spec: the model was never fitted.
    Unfitted,
}

/// The double integrator with a fault.
#[derive(Debug, Serialize, Deserialize)]
struct Faulty {
    inner: LinearModel,
    fault: Fault,
    #[serde(skip)]
    predictions: AtomicUsize,
}

impl Faulty {
    fn new(fault: Fault) -> Self {
        Faulty {
            inner: LinearModel {
                a: vec![1.0, 0.1, 0.0, 1.0],
                b: vec![0.005, 0.1],
                spec: spec(2, &[Bounds::symmetric(1.0)]),
            },
            fault,
            predictions: AtomicUsize::new(0),
        }
    }
}

fn simulation_error() -> Error {
    Error::Simulation("injected model failure".into())
}

#[typetag::serde]
impl DynamicsModel for Faulty {
    fn fit(
        &mut self,
        spec: &SystemSpec,
        data: &Transitions,
        observer: &mut dyn Observer,
    ) -> Result<FitReport> {
        self.inner.fit(spec, data, observer)
    }

    fn spec(&self) -> Option<&SystemSpec> {
        if self.fault == Fault::Unfitted {
            None
        } else {
            self.inner.spec()
        }
    }

    fn new_tape(&self, particles: usize) -> Result<Tape> {
        self.inner.new_tape(particles)
    }

    fn predict(
        &self,
        x: &[f64],
        u: &[f64],
        tape: &mut Tape,
        mean: &mut [f64],
        var: &mut [f64],
    ) -> Result<()> {
        let n = self.predictions.fetch_add(1, Ordering::SeqCst);
        if let Fault::PredictFrom(first) = self.fault
            && n >= first
        {
            return Err(simulation_error());
        }
        self.inner.predict(x, u, tape, mean, var)
    }

    fn backward(
        &self,
        tape: &mut Tape,
        d_mean: &[f64],
        d_var: &[f64],
        d_x: &mut [f64],
        d_u: &mut [f64],
    ) -> Result<()> {
        self.inner.backward(tape, d_mean, d_var, d_x, d_u)
    }

    fn linearize(&self, x: &[f64], u: &[f64]) -> Result<Linearization> {
        match self.fault {
            Fault::LinearizeError => Err(simulation_error()),
            Fault::NanJacobian => {
                let mut lin = self.inner.linearize(x, u)?;
                lin.f_x[1] = f64::NAN;
                Ok(lin)
            }
            _ => self.inner.linearize(x, u),
        }
    }

    fn clone_model(&self) -> Box<dyn DynamicsModel> {
        Box::new(Faulty {
            inner: self.inner.clone(),
            fault: self.fault,
            predictions: AtomicUsize::new(0),
        })
    }
}

fn cost() -> QuadraticCost {
    QuadraticCost {
        q: vec![1.0, 0.0, 0.0, 0.1],
        r: vec![0.01],
        q_final: vec![10.0, 0.0, 0.0, 1.0],
    }
}

fn run(model: &dyn DynamicsModel, ilqr: &Ilqr) -> Result<ebpilco_api::Plan> {
    ilqr.optimize(model, &cost(), &[2.0, 0.0], 30, None, &mut Silent)
}

#[test]
fn the_test_model_works_without_faults() {
    // A fault that never fires: the plan is found.
    let plan = run(&Faulty::new(Fault::PredictFrom(usize::MAX)), &Ilqr::default()).unwrap();
    assert!(plan.cost() < 0.5 * plan.cost_history[0]);
}

#[test]
fn model_errors_propagate_from_every_phase() {
    // 0: the initial rollout; 30: the first line-search rollout; 75: a later one.
    for first in [0, 30, 75] {
        let err = run(&Faulty::new(Fault::PredictFrom(first)), &Ilqr::default()).unwrap_err();
        assert!(
            matches!(err, Error::Simulation(_)),
            "predict from call {first}: {err}"
        );
    }
    let err = run(&Faulty::new(Fault::LinearizeError), &Ilqr::default()).unwrap_err();
    assert!(matches!(err, Error::Simulation(_)), "{err}");
}

#[test]
fn non_finite_jacobians_are_errors() {
    let err = run(&Faulty::new(Fault::NanJacobian), &Ilqr::default()).unwrap_err();
    assert!(matches!(err, Error::NotFinite { .. }), "{err}");
    assert!(err.to_string().contains("f_x"), "{err}");
}

#[test]
fn an_unfitted_model_is_an_error() {
    let err = run(&Faulty::new(Fault::Unfitted), &Ilqr::default()).unwrap_err();
    assert!(err.to_string().contains("not been fitted"), "{err}");
}

#[test]
fn bad_problems_are_errors() {
    let model = Faulty::new(Fault::PredictFrom(usize::MAX));
    let ilqr = Ilqr::default();
    let bad_x0 = ilqr.optimize(&model, &cost(), &[1.0], 10, None, &mut Silent);
    assert!(matches!(bad_x0, Err(Error::Dimension { .. })));
    let nan_x0 = ilqr.optimize(&model, &cost(), &[f64::NAN, 0.0], 10, None, &mut Silent);
    assert!(matches!(nan_x0, Err(Error::NotFinite { .. })));
    assert!(
        ilqr.optimize(&model, &cost(), &[1.0, 0.0], 0, None, &mut Silent)
            .is_err()
    );
    let short = vec![vec![0.0]; 9];
    assert!(
        ilqr.optimize(&model, &cost(), &[1.0, 0.0], 10, Some(&short), &mut Silent)
            .is_err()
    );
    let wide = vec![vec![0.0, 1.0]; 10];
    assert!(
        ilqr.optimize(&model, &cost(), &[1.0, 0.0], 10, Some(&wide), &mut Silent)
            .is_err()
    );
    // A cost that does not fit the model's spec.
    let mut big = cost();
    big.q_final = vec![1.0; 9];
    assert!(
        ilqr.optimize(&model, &big, &[1.0, 0.0], 10, None, &mut Silent)
            .is_err()
    );
}

#[test]
fn bad_configs_name_their_key() {
    let model = Faulty::new(Fault::PredictFrom(usize::MAX));
    let base = Ilqr::default();
    let cases = [
        (
            Ilqr {
                tolerance: -1.0,
                ..base.clone()
            },
            "tolerance",
        ),
        (
            Ilqr {
                r_unsquashed: vec![],
                ..base.clone()
            },
            "r_unsquashed",
        ),
        (
            Ilqr {
                r_unsquashed: vec![1.0, 2.0],
                ..base.clone()
            },
            "r_unsquashed",
        ),
        (
            Ilqr {
                r_unsquashed: vec![-1.0],
                ..base.clone()
            },
            "r_unsquashed",
        ),
        (
            Ilqr {
                alpha_factor: 1.0,
                ..base.clone()
            },
            "alpha_factor",
        ),
        (
            Ilqr {
                alpha_min: 0.0,
                ..base.clone()
            },
            "alpha_min",
        ),
        (
            Ilqr {
                gamma_factor: 1.0,
                ..base.clone()
            },
            "gamma_factor",
        ),
        (
            Ilqr {
                gamma_min: 0.0,
                ..base.clone()
            },
            "gamma_min",
        ),
        (
            Ilqr {
                gamma_max: 1e-9,
                ..base.clone()
            },
            "gamma_max",
        ),
        (
            Ilqr {
                gamma_init: 1e12,
                ..base.clone()
            },
            "gamma_init",
        ),
        (
            Ilqr {
                gamma_init: f64::NAN,
                ..base.clone()
            },
            "gamma_init",
        ),
    ];
    for (ilqr, key) in cases {
        match run(&model, &ilqr) {
            Err(Error::Invalid { what, .. }) => assert_eq!(what, key, "{ilqr:?}"),
            other => panic!("{ilqr:?}: expected an Invalid error for {key}, got {other:?}"),
        }
    }
}
