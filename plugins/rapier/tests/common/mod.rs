//! Helpers shared by the integration tests: model paths, plants and an accurate
//! solution of the cart-pole ODE to compare against.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::PathBuf;

use ebpilco_rapier::{UrdfPlant, UrdfPlantConfig};

/// The workspace root (two levels above this crate).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Absolute path of a file under `models/`.
pub fn model(rel: &str) -> PathBuf {
    workspace_root().join("models").join(rel)
}

/// The cart-pole config as in `simulate-rapier.toml`, with an absolute path.
pub fn cartpole_config() -> UrdfPlantConfig {
    let mut c = UrdfPlantConfig::new(model("cartpole/cartpole.urdf"));
    c.joints = Some(vec!["cart".into(), "pole".into()]);
    c.state_names = Some(["p", "p_dot", "theta", "theta_dot"].map(String::from).to_vec());
    c.actuated = Some(vec!["cart".into()]);
    c.input_names = Some(vec!["u".into()]);
    c
}

/// The cart-pole plant with the default settings.
pub fn cartpole() -> UrdfPlant {
    UrdfPlant::new(cartpole_config()).expect("cartpole.urdf builds")
}

/// The double cart-pole plant with the default settings.
pub fn double_cartpole() -> UrdfPlant {
    UrdfPlant::new(UrdfPlantConfig::new(model(
        "double_cartpole/double_cartpole.urdf",
    )))
    .expect("double_cartpole.urdf builds")
}

/// Cart-pole parameters of the ODE (the same as `cartpole.urdf`).
const M1: f64 = 0.5;
const M2: f64 = 0.5;
const L: f64 = 0.5;
const B: f64 = 0.1;
const G: f64 = 9.81;

/// Time derivative of the cart-pole state `[p, ṗ, θ, θ̇]` under force `u`.
pub fn cartpole_ode(x: [f64; 4], u: f64) -> [f64; 4] {
    let [_, pd, th, thd] = x;
    let (s, c) = th.sin_cos();
    let den = 4.0 * (M1 + M2) - 3.0 * M2 * c * c;
    let pdd = (2.0 * M2 * L * thd * thd * s + 3.0 * M2 * G * s * c + 4.0 * u - 4.0 * B * pd) / den;
    let thdd =
        (-3.0 * M2 * L * thd * thd * s * c - 6.0 * (M1 + M2) * G * s - 6.0 * (u - B * pd) * c) / (L * den);
    [pd, pdd, thd, thdd]
}

/// One zero-order-hold step of length `dt` of the ODE with `n` RK4 substeps.
pub fn rk4_step(x: [f64; 4], u: f64, dt: f64, n: usize) -> [f64; 4] {
    let h = dt / n as f64;
    let add = |a: [f64; 4], b: [f64; 4], k: f64| std::array::from_fn(|i| a[i] + k * b[i]);
    let mut x = x;
    for _ in 0..n {
        let k1 = cartpole_ode(x, u);
        let k2 = cartpole_ode(add(x, k1, h / 2.0), u);
        let k3 = cartpole_ode(add(x, k2, h / 2.0), u);
        let k4 = cartpole_ode(add(x, k3, h), u);
        x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    x
}

/// The ODE's states over `inputs` from `x0` (including `x0`), RK4 with 200
/// substeps per step (RK4 with 10 already agrees to 5e-7, so this is exact here).
pub fn ode_rollout(x0: [f64; 4], inputs: &[f64], dt: f64) -> Vec<[f64; 4]> {
    let mut out = vec![x0];
    for &u in inputs {
        let last = out[out.len() - 1];
        out.push(rk4_step(last, u, dt, 200));
    }
    out
}

/// A minimal valid cart-pole URDF (like `cartpole.urdf`, without visuals) for tests
/// that `replace` one piece of it.
pub const CARTPOLE_URDF: &str = r#"<?xml version="1.0"?>
<robot name="cartpole">
  <link name="world"/>
  <link name="cart">
    <inertial>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.010416666666666666" ixy="0" ixz="0" iyy="0.010416666666666666" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="cart" type="prismatic">
    <parent link="world"/>
    <child link="cart"/>
    <axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="10" velocity="100"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="pole" type="continuous">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
</robot>
"#;

/// `CARTPOLE_URDF` with `from` replaced by `to` (which must occur).
pub fn edited(from: &str, to: &str) -> String {
    assert!(CARTPOLE_URDF.contains(from), "{from:?} is not in the URDF");
    CARTPOLE_URDF.replacen(from, to, 1)
}

/// A plant from URDF text with the default config (`test.urdf` in errors).
pub fn plant_from_str(urdf: &str) -> ebpilco_api::Result<UrdfPlant> {
    UrdfPlant::from_urdf_str(urdf, "test.urdf", UrdfPlantConfig::new("test.urdf"))
}

/// Largest |a − b| per component over two trajectories.
pub fn max_errors(a: &[Vec<f64>], b: &[[f64; 4]]) -> [f64; 4] {
    let mut out = [0.0f64; 4];
    for (x, y) in a.iter().zip(b) {
        for i in 0..4 {
            out[i] = out[i].max((x[i] - y[i]).abs());
        }
    }
    out
}
