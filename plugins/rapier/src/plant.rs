//! [`UrdfPlant`]: a planar URDF chain simulated by rapier, as an ebpilco [`Plant`].

use ebpilco_api::config::resolve_path;
use ebpilco_api::{Error, Plant, Result, SystemSpec};
use serde::{Deserialize, Serialize, Serializer};

use crate::config::UrdfPlantConfig;
use crate::layout::Layout;
use crate::model::Model;
use crate::world::{Settings, World};

/// A planar chain of prismatic and revolute/continuous joints, read from a URDF file
/// and simulated as a rapier2d reduced-coordinate multibody.
///
/// The URDF's x–z plane is the plane of motion, gravity points along −z. Each joint
/// contributes its coordinate and velocity to the state, interleaved
/// (`[q_1, q̇_1, q_2, q̇_2, ...]`, joints in the order of
/// [`UrdfPlantConfig::joints`]), in URDF convention: metres along the prismatic axis,
/// radians about the revolute axis by the right-hand rule. Each input is a generalised
/// force on one actuated joint, held for one sample time and saturated at
/// ±effort. `<dynamics damping>` is viscous joint damping, `<dynamics friction>` dry
/// joint friction, and `<limit lower upper>` a position limit on revolute and
/// prismatic joints. Each step is simulated with rapier's first-order integrator and,
/// by default, Richardson-extrapolated to second order (see
/// [`UrdfPlantConfig::richardson`]).
///
/// A deserialised `UrdfPlant` is always fully built (the URDF is read and checked
/// while the config is loaded); it serialises back to its config, except that
/// `urdf` becomes the absolute path of the file that was read, so the config loads
/// from any folder. A run folder instead keeps a copy of the URDF and names it
/// relatively ([`Plant::asset_files`], [`Plant::relocate_assets`]).
#[derive(Debug, Deserialize)]
#[serde(try_from = "UrdfPlantConfig")]
pub struct UrdfPlant {
    config: UrdfPlantConfig,
    /// The URDF file actually read (absolute when it was read from a file); what
    /// `urdf` serialises as, unless [`Plant::relocate_assets`] renamed it.
    resolved: std::path::PathBuf,
    /// The file the URDF was read from (`None`: built from text).
    read_from: Option<std::path::PathBuf>,
    model: Model,
    layout: Layout,
    /// The simulation that holds the current state (with Richardson extrapolation:
    /// the fine one, put back to the extrapolated state after each step).
    world: World,
    /// The coarse solution of Richardson extrapolation, when it is on.
    coarse: Option<World>,
    /// Current joint coordinates, URDF convention, per model joint.
    q: Vec<f64>,
    /// Current joint velocities, per model joint.
    qd: Vec<f64>,
}

impl UrdfPlant {
    /// Reads the URDF named by `config.urdf` (resolved with
    /// [`resolve_path`], i.e. against the directory of the config file being loaded,
    /// or the working directory) and builds the plant.
    pub fn new(config: UrdfPlantConfig) -> Result<UrdfPlant> {
        let path = resolve_path(&config.urdf);
        let source = std::fs::read_to_string(&path).map_err(|e| Error::Io {
            path: path.clone(),
            source: e,
        })?;
        let name = path.display().to_string();
        let mut plant = UrdfPlant::from_urdf_str(&source, &name, config)?;
        // Absolute, so that the serialised config does not depend on the working
        // directory or on where it is written (a run folder's config.toml).
        plant.resolved = std::fs::canonicalize(&path).unwrap_or(path);
        plant.read_from = Some(plant.resolved.clone());
        Ok(plant)
    }

    /// Builds the plant from URDF text `urdf`; `source_name` names it in errors.
    /// `config.urdf` is not read, only kept for serialisation.
    pub fn from_urdf_str(urdf: &str, source_name: &str, config: UrdfPlantConfig) -> Result<UrdfPlant> {
        config.check_numbers()?;
        let robot = urdf_rs::read_from_string(urdf)
            .map_err(|e| Error::invalid(source_name, format!("not a valid URDF: {e}")))?;
        let model = Model::from_robot(&robot, source_name)?;
        let layout = Layout::new(&model, &config)?;
        let (world, coarse) = worlds(&model, &layout, &config)?;
        check_mass_matrix(&model, &world.mass_matrix(&model))?;
        let n = model.joints.len();
        Ok(UrdfPlant {
            resolved: config.urdf.clone(),
            read_from: None,
            config,
            model,
            layout,
            world,
            coarse,
            q: vec![0.0; n],
            qd: vec![0.0; n],
        })
    }

    /// The config the plant was built from, as written.
    pub fn config(&self) -> &UrdfPlantConfig {
        &self.config
    }

    /// The movable joints in state order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.layout
            .order
            .iter()
            .map(|&j| self.model.joints[j].name.as_str())
            .collect()
    }

    /// Total mechanical energy of the moving links in J: `½ m |v_com|² + ½ I ω² +
    /// m g z_com` summed over the bodies, with the potential measured from the URDF's
    /// zero configuration (so for a hanging cart-pole it is 0 at rest). Joint damping,
    /// friction and inputs change it; nothing else should.
    pub fn mechanical_energy(&self) -> f64 {
        self.world.mechanical_energy(&self.model)
    }

    /// Rebuilds the worlds and puts them into the state `x` (already checked).
    fn rebuild_at(&mut self, x: &[f64]) -> Result<()> {
        for (k, &j) in self.layout.order.iter().enumerate() {
            self.q[j] = x[2 * k];
            self.qd[j] = x[2 * k + 1];
        }
        (self.world, self.coarse) = self.worlds_at_state()?;
        Ok(())
    }

    /// Fresh worlds in the current state `q`, `qd`.
    fn worlds_at_state(&self) -> Result<(World, Option<World>)> {
        let (mut world, mut coarse) = worlds(&self.model, &self.layout, &self.config)?;
        world.set_state(&self.model, &self.q, &self.qd);
        if let Some(c) = &mut coarse {
            c.set_state(&self.model, &self.q, &self.qd);
        }
        Ok((world, coarse))
    }

    /// One step of the simulation(s) under `efforts`, leaving `q`, `qd` and `world`
    /// at the new state.
    fn advance(&mut self, efforts: &[(usize, f64)]) {
        let model = &self.model;
        self.world.step(model, efforts);
        let n = model.joints.len();
        let fine_q: Vec<f64> = (0..n).map(|j| self.world.position(model, j)).collect();
        let fine_qd: Vec<f64> = (0..n).map(|j| self.world.velocity(model, j)).collect();
        match &mut self.coarse {
            None => {
                self.q = fine_q;
                self.qd = fine_qd;
            }
            Some(coarse) => {
                // Both solutions start from the same state (the coarse one is put
                // there; the fine one already is), then the first-order error terms
                // cancel in 2·fine − coarse.
                coarse.set_state(model, &self.q, &self.qd);
                coarse.step(model, efforts);
                for j in 0..n {
                    self.q[j] = 2.0 * fine_q[j] - coarse.position(model, j);
                    self.qd[j] = 2.0 * fine_qd[j] - coarse.velocity(model, j);
                }
                self.world.set_state(model, &self.q, &self.qd);
            }
        }
    }
}

/// Rejects a model whose joint-space mass matrix is singular in the zero
/// configuration: rapier would divide by zero (NaN states, or silently frozen joints).
fn check_mass_matrix(model: &Model, m: &[Vec<f64>]) -> Result<()> {
    let scale = m.iter().enumerate().map(|(i, r)| r[i]).fold(0.0, f64::max);
    let tiny = 1e-12 * scale;
    let err = |j: usize, reason: &str| {
        Error::invalid(
            format!("{}: joint '{}'", model.source, model.joints[j].name),
            format!("{reason}: the mass matrix is singular in the zero configuration"),
        )
    };
    // A joint whose inertia is positive but 12 orders of magnitude below another's
    // is as singular in floating point as a massless one; the cause is then the
    // scale of the URDF's numbers (units), which is what the message says.
    let heaviest = (0..m.len())
        .max_by(|&a, &b| m[a][a].total_cmp(&m[b][b]))
        .unwrap_or(0);
    let lopsided = |j: usize| {
        format!(
            "moves {:.3e} (kg·m² or kg) against {:.3e} at joint '{}': inertias more than 12 orders of magnitude apart make the mass matrix numerically singular (check the units of <mass> and <inertia>)",
            m[j][j], m[heaviest][heaviest], model.joints[heaviest].name
        )
    };
    if let Some(j) = (0..m.len()).find(|&j| m[j][j].is_nan() || m[j][j] <= tiny) {
        if m[j][j] > 0.0 {
            return Err(err(j, &lopsided(j)));
        }
        return Err(err(
            j,
            "moves no mass or inertia (a massless link, or a point mass on the joint axis)",
        ));
    }
    // Cholesky: a pivot that vanishes marks a joint that, with the joints before it
    // (in tree order), can move without moving any mass.
    let n = m.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = m[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if s.is_nan() || s <= tiny {
                    return Err(err(
                        i,
                        &format!(
                            "can move, together with the joints above it, without moving any mass, or moving too little next to joint '{}' ({:.3e}) to tell apart in floating point (if the links are massive, check the units of <mass> and <inertia>)",
                            model.joints[heaviest].name, scale
                        ),
                    ));
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Ok(())
}

/// The world(s) a config asks for: the one that holds the state, with
/// `2 · substeps` under Richardson extrapolation, and the coarse one if any.
fn worlds(model: &Model, layout: &Layout, config: &UrdfPlantConfig) -> Result<(World, Option<World>)> {
    let coarse = settings(config);
    if config.richardson {
        let fine = Settings {
            substeps: 2 * coarse.substeps,
            ..coarse
        };
        Ok((
            World::build(model, &layout.damping, fine)?,
            Some(World::build(model, &layout.damping, coarse)?),
        ))
    } else {
        Ok((World::build(model, &layout.damping, coarse)?, None))
    }
}

fn settings(config: &UrdfPlantConfig) -> Settings {
    Settings {
        dt: config.dt,
        substeps: config.substeps,
        gravity: config.gravity,
    }
}

impl TryFrom<UrdfPlantConfig> for UrdfPlant {
    type Error = Error;

    fn try_from(config: UrdfPlantConfig) -> Result<UrdfPlant> {
        UrdfPlant::new(config)
    }
}

impl Serialize for UrdfPlant {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        let mut config = self.config.clone();
        config.urdf = self.resolved.clone();
        config.serialize(serializer)
    }
}

// `urdf` is a path: relative to the file (or `--set`) that wrote it.
#[ebpilco_api::plugin(
    path_keys = ["urdf"],
    summary = "a planar URDF chain (prismatic and revolute joints) simulated as a rapier2d multibody",
    example = "type = \"UrdfPlant\"\n\
              urdf = \"models/cartpole/cartpole.urdf\"\n\
              joints = [\"cart\", \"pole\"]\n\
              state_names = [\"p\", \"p_dot\", \"theta\", \"theta_dot\"]\n\
              actuated = [\"cart\"]\n\
              input_names = [\"u\"]\n"
)]
impl Plant for UrdfPlant {
    fn spec(&self) -> SystemSpec {
        self.layout.spec.clone()
    }

    fn reset(&mut self, x0: &[f64]) -> Result<()> {
        self.layout.spec.check_state("state of UrdfPlant::reset", x0)?;
        // A fresh world each time: no solver cache or warm start survives, so the
        // same state and inputs always give bit-identical rollouts.
        self.rebuild_at(x0)
    }

    fn state(&self) -> Vec<f64> {
        let mut x = Vec::with_capacity(2 * self.layout.order.len());
        for &j in &self.layout.order {
            x.push(self.q[j]);
            x.push(self.qd[j]);
        }
        x
    }

    fn step(&mut self, u: &[f64]) -> Result<Vec<f64>> {
        let mut held = vec![0.0; self.layout.actuated.len()];
        self.layout
            .spec
            .saturate_input("input of UrdfPlant::step", u, &mut held)?;
        let efforts: Vec<(usize, f64)> = self.layout.actuated.iter().copied().zip(held).collect();
        self.advance(&efforts);
        let x = self.state();
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(Error::Simulation(format!(
                "{}: state {:?} became {} (try more substeps)",
                self.model.source, self.layout.spec.state_names[i], x[i]
            )));
        }
        Ok(x)
    }

    fn asset_files(&self) -> Vec<std::path::PathBuf> {
        self.read_from.iter().cloned().collect()
    }

    fn relocate_assets(&mut self, names: &[std::path::PathBuf]) -> Result<()> {
        match (&self.read_from, names) {
            (Some(_), [name]) => {
                self.resolved = name.clone();
                Ok(())
            }
            (None, []) => Ok(()),
            _ => Err(Error::invalid(
                "UrdfPlant::relocate_assets",
                format!(
                    "expected {} name(s), one per asset file, got {}",
                    self.read_from.iter().count(),
                    names.len()
                ),
            )),
        }
    }

    fn clone_plant(&self) -> Box<dyn Plant> {
        let (world, coarse) = self
            .worlds_at_state()
            .expect("the model built its worlds once, so it builds them again");
        Box::new(UrdfPlant {
            config: self.config.clone(),
            resolved: self.resolved.clone(),
            read_from: self.read_from.clone(),
            model: self.model.clone(),
            layout: self.layout.clone(),
            world,
            coarse,
            q: self.q.clone(),
            qd: self.qd.clone(),
        })
    }
}
