//! The paper's success criterion: the cart near the centre and the pole upright for
//! the whole final second of a trial.

use serde::{Deserialize, Serialize};

use ebpilco_api::{Error, Result, SystemSpec};

/// Success when, at every step of the final `window` seconds, `|x[position]| <
/// position_max` and the wrapped angle `|x[angle]|` lies strictly within
/// `(angle_min_deg, angle_max_deg)` — the paper: |p| < 0.1 m, 170° < |θ| < 190°, 1 s.
/// Evaluated on the plant's true (noise-free) states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SuccessCriterion {
    /// Index of the position entry.
    pub position: usize,
    /// Bound on `|position|`.
    pub position_max: f64,
    /// Index of the angle entry.
    pub angle: usize,
    /// Lower bound on the wrapped `|angle|`, degrees.
    pub angle_min_deg: f64,
    /// Upper bound on the wrapped `|angle|`, degrees.
    pub angle_max_deg: f64,
    /// Length of the final window, seconds.
    pub window: f64,
}

impl Default for SuccessCriterion {
    fn default() -> Self {
        SuccessCriterion {
            position: 0,
            position_max: 0.1,
            angle: 2,
            angle_min_deg: 170.0,
            angle_max_deg: 190.0,
            window: 1.0,
        }
    }
}

impl SuccessCriterion {
    /// Checks the indices and bounds against `spec`.
    pub fn check(&self, spec: &SystemSpec) -> Result<()> {
        for (key, i) in [("success.position", self.position), ("success.angle", self.angle)] {
            if i >= spec.state_dim() {
                return Err(Error::invalid(
                    key,
                    format!("index {i} is out of range for {} states", spec.state_dim()),
                ));
            }
        }
        if !(self.window > 0.0 && self.position_max > 0.0 && self.angle_min_deg < self.angle_max_deg) {
            return Err(Error::invalid(
                "success",
                "needs window > 0, position_max > 0 and angle_min_deg < angle_max_deg",
            ));
        }
        Ok(())
    }

    /// Whether the states (one per `dt`, the last at the end of the trial) succeed.
    pub fn evaluate(&self, states: &[Vec<f64>], dt: f64) -> bool {
        let n = ((self.window / dt).round() as usize + 1).min(states.len());
        states[states.len() - n..].iter().all(|x| {
            // Wrap into [0°, 360°): 170° < θ < 190° is the upright band, either way round.
            let deg = x[self.angle].to_degrees().rem_euclid(360.0);
            let upright = if self.angle_max_deg <= 180.0 {
                deg.min(360.0 - deg)
            } else {
                deg
            };
            x[self.position].abs() < self.position_max
                && upright > self.angle_min_deg
                && upright < self.angle_max_deg
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn the_final_second_must_be_upright_either_way_round() {
        let c = SuccessCriterion::default();
        let up = |th: f64| vec![0.0, 0.0, th, 0.0];
        let mut states: Vec<Vec<f64>> = (0..61).map(|_| up(0.0)).collect();
        assert!(!c.evaluate(&states, 0.05));
        for s in &mut states[40..] {
            *s = up(PI + 0.1);
        }
        assert!(c.evaluate(&states, 0.05));
        for s in &mut states[40..] {
            *s = up(-PI - 0.1 + 4.0 * PI); // -π and wrapped twice
        }
        assert!(c.evaluate(&states, 0.05));
        states[40] = up(PI + 0.2); // 191.5°
        assert!(!c.evaluate(&states, 0.05));
        states[40] = up(PI);
        states[50][0] = 0.15;
        assert!(!c.evaluate(&states, 0.05));
    }
}
