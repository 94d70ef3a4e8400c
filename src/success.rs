//! When a trial counts as solving the task: a list of conditions that must all hold
//! at every step of a final window, on the plant's true (noise-free) states.

use std::f64::consts::PI;

use ebpilco_api::kinematics::PlanarChain;
use ebpilco_api::{Error, Result, SystemSpec};
use serde::{Deserialize, Serialize};

/// Success when every condition holds at every step of the final `window` seconds.
///
/// ```toml
/// [success]
/// window = 1.0                 # s
///
/// [[success.conditions]]       # a named state entry
/// state = "p"
/// target = 0.0
/// tolerance = 0.1              # |p − 0| < 0.1 m
///
/// [[success.conditions]]       # an angle state, in degrees, wrapped
/// state = "theta"
/// target_deg = 180.0
/// tolerance_deg = 10.0         # 170° < θ mod 360° < 190°
///
/// [[success.conditions]]       # a link's absolute angle, from the plant's chain
/// link_angle = "lower"
/// target_deg = 180.0
/// tolerance_deg = 10.0
///
/// [[success.conditions]]       # a link point's distance from where it is at a state
/// point = "tip"
/// target_state = [3.141592653589793, 0.0, 0.0, 0.0]
/// tolerance = 0.05             # m
/// ```
///
/// The paper's cart-pole criterion is the first two conditions over the last second.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessCriterion {
    /// Length of the final window, s. Every state from `window` before the end up to
    /// the final one is checked.
    pub window: f64,
    /// What must hold; at least one.
    pub conditions: Vec<SuccessCondition>,
    /// The conditions resolved against the plant (indices, chain, goal points).
    #[serde(skip)]
    bound: Option<Vec<Bound>>,
}

/// One condition: on a named state entry (`state`), a link's absolute angle
/// (`link_angle`), or a link point's distance (`point`). Exactly one of the three.
///
/// `state` and `link_angle` compare `|value − target| < tolerance`, angles wrapped
/// into (−180°, 180°]; angles may be given in degrees with `target_deg` and
/// `tolerance_deg` instead. `point` compares the distance in m of the link's origin
/// from where it is at `target_state` with `tolerance`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessCondition {
    /// A state entry, by its name in the plant's spec.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<String>,
    /// A link, by name, whose absolute angle in the x–z plane is compared (rad, or
    /// degrees with the `_deg` keys).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link_angle: Option<String>,
    /// A link, by name, whose frame origin must be within `tolerance` m of where it is
    /// at `target_state`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<String>,
    /// Target value in the state's unit (m, rad, ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<f64>,
    /// Target angle, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_deg: Option<f64>,
    /// Largest admissible deviation (exclusive), in the state's unit; m for `point`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// Largest admissible angle deviation (exclusive), degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance_deg: Option<f64>,
    /// For `point`: the state at which the point is at its goal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_state: Option<Vec<f64>>,
}

#[derive(Debug, Clone, PartialEq)]
enum Bound {
    State {
        index: usize,
        angle: bool,
        target: f64,
        tolerance: f64,
    },
    LinkAngle {
        chain: PlanarChain,
        link: usize,
        target: f64,
        tolerance: f64,
    },
    Point {
        chain: PlanarChain,
        link: usize,
        goal: [f64; 2],
        tolerance: f64,
    },
}

/// `a` wrapped into (−π, π].
fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI { PI } else { w }
}

impl SuccessCondition {
    /// `(target, tolerance)` in SI units from whichever keys are given.
    fn target_tolerance(&self, what: &str, angle: bool) -> Result<(f64, f64)> {
        let pick = |si: Option<f64>, deg: Option<f64>, key: &str| -> Result<f64> {
            match (si, deg) {
                (Some(v), None) => Ok(v),
                (None, Some(d)) if angle => Ok(d.to_radians()),
                (None, Some(_)) => Err(Error::invalid(
                    format!("{what} `{key}_deg`"),
                    format!("degrees are for angles; this entry is not an angle, use `{key}`"),
                )),
                (Some(_), Some(_)) => Err(Error::invalid(
                    what,
                    format!("gives both `{key}` and `{key}_deg`; give one"),
                )),
                (None, None) => Err(Error::invalid(
                    what,
                    format!(
                        "needs `{key}`{}",
                        if angle {
                            format!(" or `{key}_deg`")
                        } else {
                            String::new()
                        }
                    ),
                )),
            }
        };
        let target = pick(self.target, self.target_deg, "target")?;
        let tolerance = pick(self.tolerance, self.tolerance_deg, "tolerance")?;
        if !target.is_finite() {
            return Err(Error::invalid(what, format!("target {target} is not finite")));
        }
        if !(tolerance.is_finite() && tolerance > 0.0) {
            return Err(Error::invalid(
                what,
                format!("tolerance must be a positive number, got {tolerance}"),
            ));
        }
        Ok((target, tolerance))
    }

    fn bind(&self, what: &str, spec: &SystemSpec) -> Result<Bound> {
        let given = [&self.state, &self.link_angle, &self.point]
            .iter()
            .filter(|k| k.is_some())
            .count();
        if given != 1 {
            return Err(Error::invalid(
                what,
                "needs exactly one of `state`, `link_angle` or `point`",
            ));
        }
        if self.target_state.is_some() && self.point.is_none() {
            return Err(Error::invalid(
                what,
                "`target_state` belongs to a `point` condition",
            ));
        }
        if let Some(name) = &self.state {
            let index = spec.state_index(name).ok_or_else(|| {
                Error::invalid(
                    format!("{what} `state`"),
                    format!(
                        "no state is called {name:?} (states: {})",
                        spec.state_names.join(", ")
                    ),
                )
            })?;
            let angle = spec.is_angle(index);
            let (target, tolerance) = self.target_tolerance(what, angle)?;
            return Ok(Bound::State {
                index,
                angle,
                target,
                tolerance,
            });
        }
        let chain = spec.require_chain(what)?;
        if let Some(name) = &self.link_angle {
            let link = chain
                .link_index(name)
                .map_err(|e| Error::invalid(format!("{what} `link_angle`"), e.to_string()))?;
            let (target, tolerance) = self.target_tolerance(what, true)?;
            return Ok(Bound::LinkAngle {
                chain: chain.clone(),
                link,
                target,
                tolerance,
            });
        }
        let name = self.point.as_deref().unwrap_or_default();
        let link = chain
            .link_index(name)
            .map_err(|e| Error::invalid(format!("{what} `point`"), e.to_string()))?;
        if self.target.is_some() || self.target_deg.is_some() || self.tolerance_deg.is_some() {
            return Err(Error::invalid(
                what,
                "a `point` condition takes `target_state` and `tolerance` (m)",
            ));
        }
        let target_state = self
            .target_state
            .as_ref()
            .ok_or_else(|| Error::invalid(what, "a `point` condition needs `target_state`"))?;
        spec.check_state(&format!("{what} `target_state`"), target_state)?;
        let (_, tolerance) = SuccessCondition {
            target: Some(0.0),
            tolerance: self.tolerance,
            ..Default::default()
        }
        .target_tolerance(what, false)?;
        Ok(Bound::Point {
            goal: chain.link_position(link, target_state),
            chain: chain.clone(),
            link,
            tolerance,
        })
    }
}

impl Bound {
    /// The deviation from the target and the tolerance, in the condition's unit (rad
    /// for angles, m for points): the condition holds when the first is below the
    /// second.
    fn deviation(&self, x: &[f64]) -> (f64, f64) {
        match self {
            Bound::State {
                index,
                angle,
                target,
                tolerance,
            } => {
                let d = x[*index] - target;
                ((if *angle { wrap(d) } else { d }).abs(), *tolerance)
            }
            Bound::LinkAngle {
                chain,
                link,
                target,
                tolerance,
            } => (wrap(chain.link_angle(*link, x) - target).abs(), *tolerance),
            Bound::Point {
                chain,
                link,
                goal,
                tolerance,
            } => {
                let p = chain.link_position(*link, x);
                ((p[0] - goal[0]).hypot(p[1] - goal[1]), *tolerance)
            }
        }
    }

    fn holds(&self, x: &[f64]) -> bool {
        let (deviation, tolerance) = self.deviation(x);
        deviation < tolerance
    }
}

impl SuccessCriterion {
    /// A criterion over the final `window` seconds (bind it before evaluating).
    pub fn new(window: f64, conditions: Vec<SuccessCondition>) -> Self {
        SuccessCriterion {
            window,
            conditions,
            bound: None,
        }
    }

    /// Checks the window and every condition against `spec` and resolves names,
    /// links and goal points. Errors name the condition (`[[success.conditions]] #k`).
    pub fn bind(&mut self, spec: &SystemSpec) -> Result<()> {
        self.bind_table("success", spec)
    }

    /// [`Self::bind`] for a criterion read from the config table `table` (without
    /// brackets, e.g. `hand_over`), which its errors name.
    pub fn bind_table(&mut self, table: &str, spec: &SystemSpec) -> Result<()> {
        if !(self.window.is_finite() && self.window > 0.0) {
            return Err(Error::invalid(
                format!("[{table}] `window`"),
                format!("must be a positive number of seconds, got {}", self.window),
            ));
        }
        if self.conditions.is_empty() {
            return Err(Error::invalid(
                format!("[{table}]"),
                format!("has no conditions; add at least one [[{table}.conditions]]"),
            ));
        }
        let bound = self
            .conditions
            .iter()
            .enumerate()
            .map(|(i, c)| c.bind(&format!("[[{table}.conditions]] #{}", i + 1), spec))
            .collect::<Result<Vec<_>>>()?;
        self.bound = Some(bound);
        Ok(())
    }

    /// Whether the states (one per `dt`, the last at the end of the trial) succeed.
    /// An unbound criterion never succeeds.
    pub fn evaluate(&self, states: &[Vec<f64>], dt: f64) -> bool {
        let Some(bound) = &self.bound else {
            return false;
        };
        states[self.window_start(states.len(), dt)..]
            .iter()
            .all(|x| bound.iter().all(|b| b.holds(x)))
    }

    /// Per condition, the largest deviation over the window as a fraction of its
    /// tolerance (the condition held throughout when below 1): what `apply` shows so
    /// that a failed episode says which condition failed and by how much. Empty for an
    /// unbound criterion.
    pub fn worst_in_window(&self, states: &[Vec<f64>], dt: f64) -> Vec<f64> {
        let Some(bound) = &self.bound else {
            return Vec::new();
        };
        let window = &states[self.window_start(states.len(), dt)..];
        bound
            .iter()
            .map(|b| {
                window
                    .iter()
                    .map(|x| {
                        let (d, tol) = b.deviation(x);
                        d / tol
                    })
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    /// Short names of the conditions, in order (`upper link angle`, `p`, …).
    pub fn labels(&self) -> Vec<String> {
        self.conditions
            .iter()
            .map(|c| match (&c.state, &c.link_angle, &c.point) {
                (Some(s), _, _) => s.clone(),
                (_, Some(l), _) => format!("{l} angle"),
                (_, _, Some(p)) => format!("{p} point"),
                _ => "?".into(),
            })
            .collect()
    }

    fn window_start(&self, len: usize, dt: f64) -> usize {
        len - ((self.window / dt).round() as usize + 1).min(len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ebpilco_api::Plant;

    fn cartpole_criterion() -> SuccessCriterion {
        let mut c = SuccessCriterion::new(
            1.0,
            vec![
                SuccessCondition {
                    state: Some("p".into()),
                    target: Some(0.0),
                    tolerance: Some(0.1),
                    ..Default::default()
                },
                SuccessCondition {
                    state: Some("theta".into()),
                    target_deg: Some(180.0),
                    tolerance_deg: Some(10.0),
                    ..Default::default()
                },
            ],
        );
        c.bind(&ebpilco_plants::CartPoleOde::default().spec()).unwrap();
        c
    }

    #[test]
    fn the_worst_deviation_per_condition_says_which_failed_and_by_how_much() {
        let c = cartpole_criterion();
        assert_eq!(c.labels(), ["p", "theta"]);
        let mut states: Vec<Vec<f64>> = (0..61).map(|_| vec![0.05, 0.0, PI, 0.0]).collect();
        states[10] = vec![5.0, 0.0, 0.0, 0.0]; // before the window: ignored
        states[50][2] = PI + 11.5f64.to_radians();
        let w = c.worst_in_window(&states, 0.05);
        assert!((w[0] - 0.5).abs() < 1e-12 && (w[1] - 1.15).abs() < 1e-12, "{w:?}");
        assert!(!c.evaluate(&states, 0.05), "1.15 tolerances: fails");
        states[50][2] = PI - 9.0f64.to_radians();
        assert!((c.worst_in_window(&states, 0.05)[1] - 0.9).abs() < 1e-12);
        assert!(c.evaluate(&states, 0.05));
    }

    #[test]
    fn the_final_second_must_be_upright_either_way_round() {
        let c = cartpole_criterion();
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
        // The window: a state just before the final second does not count.
        states[50][0] = 0.0;
        states[39] = up(0.0);
        assert!(c.evaluate(&states, 0.05));
    }

    #[test]
    fn link_angle_and_point_conditions_use_the_chain() {
        let spec = ebpilco_plants::CartPoleOde::default().spec();
        let mut c = SuccessCriterion::new(
            0.1,
            vec![
                SuccessCondition {
                    link_angle: Some("tip".into()),
                    target_deg: Some(-180.0),
                    tolerance_deg: Some(5.0),
                    ..Default::default()
                },
                SuccessCondition {
                    point: Some("tip".into()),
                    target_state: Some(vec![0.0, 0.0, PI, 0.0]),
                    tolerance: Some(0.05),
                    ..Default::default()
                },
            ],
        );
        c.bind(&spec).unwrap();
        let at = |p: f64, th: f64| vec![vec![p, 0.0, th, 0.0]; 3];
        assert!(c.evaluate(&at(0.0, PI + 0.05), 0.05));
        // 0.04 m of cart offset keeps the tip within 0.05 m, 0.06 does not.
        assert!(c.evaluate(&at(0.04, PI), 0.05));
        assert!(!c.evaluate(&at(0.06, PI), 0.05));
        assert!(!c.evaluate(&at(0.0, PI + 0.1), 0.05)); // 5.7° off
    }

    #[test]
    fn bad_conditions_name_what_is_wrong() {
        let spec = ebpilco_plants::CartPoleOde::default().spec();
        let err = |cond: SuccessCondition| {
            SuccessCriterion::new(1.0, vec![cond])
                .bind(&spec)
                .unwrap_err()
                .to_string()
        };
        let e = err(SuccessCondition {
            state: Some("q".into()),
            target: Some(0.0),
            tolerance: Some(0.1),
            ..Default::default()
        });
        assert!(
            e.contains("#1") && e.contains("\"q\"") && e.contains("theta"),
            "{e}"
        );
        let e = err(SuccessCondition {
            state: Some("p".into()),
            target_deg: Some(0.0),
            tolerance: Some(0.1),
            ..Default::default()
        });
        assert!(e.contains("not an angle"), "{e}");
        let e = err(SuccessCondition {
            point: Some("elbow".into()),
            target_state: Some(vec![0.0; 4]),
            tolerance: Some(0.1),
            ..Default::default()
        });
        assert!(e.contains("elbow") && e.contains("tip"), "{e}");
        let e = err(SuccessCondition::default());
        assert!(e.contains("exactly one"), "{e}");
        let e = SuccessCriterion::new(1.0, vec![])
            .bind(&spec)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no conditions"), "{e}");
    }
}
