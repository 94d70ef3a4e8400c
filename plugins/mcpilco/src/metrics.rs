//! What an MC-PILCO trial reports.

use ebpilco_api::{Details, TrialMetrics};

use crate::optimizer::Acceptance;

/// One [`crate::McPilcoTrials`] trial's optimisation, as stored in its `metrics.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct McPilcoTrialMetrics {
    /// Adam steps taken.
    pub optimization_steps: usize,
    /// The particle cost of the policy the trial started from.
    pub initial_particle_cost: f64,
    /// The particle cost at the last step.
    pub final_particle_cost: f64,
    /// The standard deviation of the particles' cost at the last step.
    pub final_particle_cost_std: f64,
    /// Restarts from fresh parameters after a NaN.
    pub reinitializations: usize,
    /// When the trial ended with an earlier step's parameters (`revert_ratio`): that
    /// step and its particle cost.
    pub reverted_to: Option<(usize, f64)>,
    /// The particles' steps when they ran past the trial's horizon (`particle_margin`).
    pub particle_steps: Option<usize>,
    /// Returns to the best parameters by the cliff guard (`backtrack_ratio`).
    pub backtracks: usize,
    /// The acceptance test's particle costs (`accept_particles`) of the start's and
    /// the end's parameters on common draws, if it ran; the trial kept the start
    /// unless the end's is lower.
    pub acceptance: Option<Acceptance>,
}

impl TrialMetrics for McPilcoTrialMetrics {
    fn entries(&self) -> Vec<(&'static str, Option<f64>)> {
        vec![
            ("optimization_steps", Some(self.optimization_steps as f64)),
            ("initial_particle_cost", Some(self.initial_particle_cost)),
            ("final_particle_cost", Some(self.final_particle_cost)),
            ("final_particle_cost_std", Some(self.final_particle_cost_std)),
            ("reinitializations", Some(self.reinitializations as f64)),
            ("reverted_to_step_cost", self.reverted_to.map(|(_, c)| c)),
            ("reverted_to_step", self.reverted_to.map(|(k, _)| k as f64)),
            ("particle_steps", self.particle_steps.map(|s| s as f64)),
            (
                "backtracks",
                (self.backtracks > 0).then_some(self.backtracks as f64),
            ),
            ("accept_start_cost", self.acceptance.map(|a| a.start_cost)),
            ("accept_end_cost", self.acceptance.map(|a| a.end_cost)),
        ]
    }

    fn from_details(d: &Details) -> Option<Self> {
        Some(McPilcoTrialMetrics {
            optimization_steps: d.get("optimization_steps")? as usize,
            initial_particle_cost: d.get("initial_particle_cost")?,
            final_particle_cost: d.get("final_particle_cost")?,
            final_particle_cost_std: d.get("final_particle_cost_std")?,
            reinitializations: d.get("reinitializations")? as usize,
            reverted_to: d
                .pair("reverted_to_step", "reverted_to_step_cost")
                .map(|(k, c)| (k as usize, c)),
            particle_steps: d.get("particle_steps").map(|s| s as usize),
            backtracks: d.get("backtracks").map_or(0, |b| b as usize),
            acceptance: d
                .pair("accept_start_cost", "accept_end_cost")
                .map(|(start_cost, end_cost)| Acceptance { start_cost, end_cost }),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_round_trip_in_the_stored_order() {
        let full = McPilcoTrialMetrics {
            optimization_steps: 202,
            initial_particle_cost: 51.5,
            final_particle_cost: 50.25,
            final_particle_cost_std: 3.0,
            reinitializations: 0,
            reverted_to: Some((161, 49.75)),
            particle_steps: Some(110),
            backtracks: 4,
            acceptance: Some(Acceptance {
                start_cost: 50.5,
                end_cost: 50.0,
            }),
        };
        let d = Details::of(&full);
        let names: Vec<&str> = d.iter().map(|(k, _)| k).collect();
        assert_eq!(
            names,
            [
                "optimization_steps",
                "initial_particle_cost",
                "final_particle_cost",
                "final_particle_cost_std",
                "reinitializations",
                "reverted_to_step_cost",
                "reverted_to_step",
                "particle_steps",
                "backtracks",
                "accept_start_cost",
                "accept_end_cost"
            ]
        );
        assert_eq!(d.read::<McPilcoTrialMetrics>(), Some(full.clone()));
        let plain = McPilcoTrialMetrics {
            reverted_to: None,
            particle_steps: None,
            backtracks: 0,
            acceptance: None,
            ..full
        };
        let d = Details::of(&plain);
        assert_eq!(d.iter().count(), 5);
        assert_eq!(d.read::<McPilcoTrialMetrics>(), Some(plain));
        assert_eq!(Details::new().read::<McPilcoTrialMetrics>(), None);
    }
}
