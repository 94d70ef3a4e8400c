//! Every built-in stage passes the conformance kit's `check_stage` on the cart-pole
//! of `models/cartpole/eb-mc-pilco.toml` (shortened: 1.5 s trials; MC-PILCO with few
//! particles and steps): deterministic, resumable from its saved state, rollouts of
//! the right shape inside the input bounds.

use std::path::Path;

use ebpilco::ExperimentConfig;
use ebpilco::api::config::Overrides;
use ebpilco::api::observer::Silent;
use ebpilco::api::testing::{StageSetup, check_stage};
use ebpilco::api::{Shared, Stage, Transitions, TrialOutput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The cart-pole EB config with short trials and a light MC-PILCO stage.
fn config() -> ExperimentConfig {
    config_with(&[])
}

/// [`config`] with more `--set` overrides.
fn config_with(extra: &[&str]) -> ExperimentConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/cartpole/eb-mc-pilco.toml");
    let base = [
        "rollout.horizon=1.5",
        "stages.2.trials=2",
        "stages.3.trajectories=3",
        "stages.4.optimizer.particles=8",
        "stages.4.optimizer.first_steps=4",
        "stages.4.optimizer.steps=3",
        "stages.4.optimizer.min_step=1",
        "stages.4.optimizer.window=2",
    ];
    let overrides = Overrides {
        plant: None,
        set: base.iter().chain(extra).map(|s| s.to_string()).collect(),
    };
    ExperimentConfig::load_with(&path, &overrides).unwrap()
}

/// The stage of `config` named `name`.
fn stage<'a>(cfg: &'a ExperimentConfig, name: &str) -> &'a dyn Stage {
    cfg.stages
        .iter()
        .find(|s| ebpilco::api::registry::type_name_of(s.as_ref()) == name)
        .unwrap_or_else(|| panic!("no {name} stage"))
        .as_ref()
}

/// The setup of `cfg` with `data` from earlier trials and `shared` handed over.
fn setup<'a>(cfg: &'a ExperimentConfig, data: Transitions, shared: Shared) -> StageSetup<'a> {
    StageSetup {
        plant: cfg.plant.as_ref(),
        model: cfg.model.as_deref(),
        optimizer: cfg.optimizer.as_deref(),
        cost: cfg.cost.as_deref(),
        shared,
        data,
        rollout: cfg.rollout.clone(),
        steps: 30,
    }
}

/// Transitions of one random-exploration trial.
fn random_data(cfg: &ExperimentConfig) -> Transitions {
    let outs = check_stage(
        stage(cfg, "RandomExploration"),
        &setup(cfg, Transitions::default(), Shared::default()),
        1,
    );
    let mut data = Transitions::default();
    data.push_trajectory(&outs[0].rollout.measured, &outs[0].rollout.inputs);
    data
}

/// The experiment's policy, initialised as a run does before its first stage.
fn initial_policy(cfg: &ExperimentConfig) -> Shared {
    let mut policy = cfg.policy.clone().unwrap();
    policy
        .initialize(&cfg.plant.spec(), &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    Shared {
        policy: Some(policy),
        last_plan: None,
    }
}

/// Two `IlqrExploration` trials of `cfg` after the random trial's `data`.
fn two_ilqr_trials(cfg: &ExperimentConfig, data: &Transitions) -> Vec<TrialOutput> {
    check_stage(
        stage(cfg, "IlqrExploration"),
        &setup(cfg, data.clone(), Shared::default()),
        2,
    )
}

#[test]
fn random_exploration_conforms() {
    let cfg = config();
    let outs = check_stage(
        stage(&cfg, "RandomExploration"),
        &setup(&cfg, Transitions::default(), Shared::default()),
        1,
    );
    assert_eq!(outs.len(), 1);
}

#[test]
fn ilqr_exploration_conforms() {
    let cfg = config();
    let data = random_data(&cfg);
    let outs = check_stage(
        stage(&cfg, "IlqrExploration"),
        &setup(&cfg, data, Shared::default()),
        2,
    );
    assert_eq!(outs.len(), 2);
    // Its second trial plans on a model refitted to both earlier trials.
    let iterations = |k: usize| outs[k].details.get("plan_iterations").unwrap();
    assert!(iterations(0) >= 1.0 && iterations(1) >= 1.0);
}

#[test]
fn ilqr_exploration_warm_started_from_the_last_plan_conforms() {
    let (cold_cfg, warm_cfg) = (config(), config_with(&["stages.2.warm_start=true"]));
    let data = random_data(&cold_cfg);
    let (cold, warm) = (
        two_ilqr_trials(&cold_cfg, &data),
        two_ilqr_trials(&warm_cfg, &data),
    );
    // The first plan starts from random controls either way; the second from the
    // first plan instead of zero controls, so it ends elsewhere.
    assert_eq!(warm[0].rollout.inputs, cold[0].rollout.inputs);
    assert_ne!(warm[1].rollout.inputs, cold[1].rollout.inputs);
}

#[test]
fn ilqr_exploration_with_random_restarts_conforms_and_follows_the_cheapest_plan() {
    let (one_cfg, restart_cfg) = (config(), config_with(&["stages.2.restarts=3"]));
    let data = random_data(&one_cfg);
    let (one, restarted) = (
        two_ilqr_trials(&one_cfg, &data),
        two_ilqr_trials(&restart_cfg, &data),
    );
    let detail = |outs: &[TrialOutput], k: usize, key: &str| outs[k].details.get(key);
    // The first trial's usual start (random controls drawn first) and model are the
    // same in both runs: the plan followed is that plan (start 0, the same cost to
    // the bit) or a restart's strictly cheaper one.
    let (usual, best) = (
        detail(&one, 0, "plan_cost").unwrap(),
        detail(&restarted, 0, "plan_cost").unwrap(),
    );
    let start = detail(&restarted, 0, "plan_start").unwrap();
    assert!((0.0..=3.0).contains(&start), "{start}");
    if start == 0.0 {
        assert_eq!(best, usual);
    } else {
        assert!(best < usual, "{best} vs {usual}");
    }
    assert!(detail(&restarted, 1, "plan_start").is_some());
    assert!(detail(&one, 0, "plan_start").is_none());
}

#[test]
fn policy_pretraining_conforms() {
    pretraining_conforms(config());
}

#[test]
fn policy_pretraining_with_a_longer_warm_started_replan_and_relabelling_conforms() {
    pretraining_conforms(config_with(&[
        "stages.3.replan_margin=1.0",
        "stages.3.replan_from_last=true",
        "stages.3.relabel={copies=1,var=[0.01,0.01,0.01,0.01]}",
    ]));
}

#[test]
fn policy_pretraining_with_a_refined_replan_conforms() {
    pretraining_conforms(config_with(&[
        "stages.3.replan=true",
        "stages.3.refine={type=\"Ilqr\",max_iterations=20,squash=true,r_unsquashed=[1e-3],tail_steps=20}",
    ]));
}

fn pretraining_conforms(cfg: ExperimentConfig) {
    let data = random_data(&cfg);
    let spec = cfg.plant.spec();
    let mut model = cfg.model.as_ref().unwrap().clone_model();
    model.fit(&spec, &data, &mut Silent).unwrap();
    let x0 = cfg.rollout.mean(&cfg.plant.rest_state());
    let plan = cfg
        .optimizer
        .as_ref()
        .unwrap()
        .optimize(
            model.as_ref(),
            cfg.cost.as_deref().unwrap(),
            &x0,
            30,
            None,
            &mut Silent,
        )
        .unwrap();
    let shared = Shared {
        last_plan: Some(plan),
        ..initial_policy(&cfg)
    };
    let outs = check_stage(stage(&cfg, "PretrainPolicy"), &setup(&cfg, data, shared), 1);
    assert!(outs.is_empty());
}

#[test]
fn mcpilco_trials_conform() {
    let cfg = config();
    let data = random_data(&cfg);
    let outs = check_stage(
        stage(&cfg, "McPilcoTrials"),
        &setup(&cfg, data, initial_policy(&cfg)),
        2,
    );
    assert_eq!(outs.len(), 2);
    // The first trial runs `first_steps`, the second `steps` (the restored count says which).
    let steps = |k: usize| outs[k].details.get("optimization_steps").unwrap();
    assert_eq!((steps(0), steps(1)), (4.0, 3.0));
    assert_eq!(outs[0].details.get("accept_start_cost"), None);
}

#[test]
fn mcpilco_trials_with_the_acceptance_test_conform_and_report_it() {
    let mut cfg = config();
    let k = cfg.stages.len() - 1;
    let mut table = serde_json::to_value(&cfg.stages[k]).unwrap();
    table["optimizer"]["accept_particles"] = 16.into();
    cfg.stages[k] = serde_json::from_value(table).unwrap();
    let data = random_data(&cfg);
    let outs = check_stage(
        stage(&cfg, "McPilcoTrials"),
        &setup(&cfg, data, initial_policy(&cfg)),
        2,
    );
    let m: ebpilco::mcpilco::McPilcoTrialMetrics = outs[0].details.read().unwrap();
    let a = m
        .acceptance
        .unwrap_or_else(|| panic!("the acceptance test must be reported: {:?}", outs[0].details));
    assert!(a.start_cost.is_finite() && a.end_cost.is_finite(), "{a:?}");
}

/// A stage that counts its trials but does not save the count: its second trial
/// pushes harder than its first, and a resumed run forgets that.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Forgetful {
    #[serde(skip)]
    done: usize,
}

#[typetag::serde]
impl Stage for Forgetful {
    fn trials(&self) -> usize {
        2
    }
    fn check(&self, _tables: ebpilco::api::Tables) -> ebpilco::api::Result<()> {
        Ok(())
    }
    fn run_trial(
        &mut self,
        ctx: ebpilco::api::TrialContext<'_>,
    ) -> ebpilco::api::Result<ebpilco::api::TrialOutput> {
        let push = vec![self.done as f64];
        self.done += 1;
        let x0 = ctx.rollout.mean(&ctx.plant.rest_state());
        let rollout =
            ebpilco::api::rollout::closed_loop(ctx.plant, &x0, ctx.steps, 0.0, ctx.rng, |_, _, _| {
                Ok(push.clone())
            })?;
        Ok(ebpilco::api::TrialOutput {
            rollout,
            ..Default::default()
        })
    }
    fn clone_stage(&self) -> Box<dyn Stage> {
        Box::new(self.clone())
    }
}

#[test]
#[should_panic(expected = "restored from the state after trial 0")]
fn a_stage_that_does_not_save_its_state_fails_the_kit() {
    let cfg = config();
    check_stage(
        &Forgetful { done: 0 },
        &setup(&cfg, Transitions::default(), Shared::default()),
        2,
    );
}
