//! The physics: agreement with the cart-pole ODE, energy conservation, joint limits,
//! dry friction, sign conventions and the frame handling of the URDF mapping.

mod common;

use common::*;
use ebpilco_api::{Plant, rollout};
use ebpilco_rapier::{UrdfPlant, UrdfPlantConfig};
use rand::{RngExt, SeedableRng};

/// 3 s of 0.05 s steps.
const STEPS: usize = 60;

fn rows(inputs: &[f64]) -> Vec<Vec<f64>> {
    inputs.iter().map(|&u| vec![u]).collect()
}

fn compare_with_ode(plant: &mut UrdfPlant, inputs: &[f64], label: &str) -> [f64; 4] {
    let got = rollout(plant, &[0.0; 4], &rows(inputs)).unwrap();
    let want = ode_rollout([0.0; 4], inputs, 0.05);
    let err = max_errors(&got, &want);
    println!(
        "{label}: max |rapier − ODE| over 3 s: p {:.2e}, p_dot {:.2e}, theta {:.2e}, \
         theta_dot {:.2e} (final ODE state {:.3?})",
        err[0], err[1], err[2], err[3], want[STEPS]
    );
    err
}

fn sine() -> Vec<f64> {
    (0..STEPS).map(|k| 10.0 * (2.0 * 0.05 * k as f64).sin()).collect()
}

fn random(seed: u64) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..STEPS).map(|_| rng.random_range(-10.0..10.0)).collect()
}

#[test]
fn cartpole_matches_the_ode_under_a_sine_input() {
    // Measured with the defaults (25 substeps, Richardson): p 2.8e-5, p_dot 9.5e-5,
    // theta 9.3e-5, theta_dot 6.7e-4 (plain rapier at 100 substeps: p 2.2e-3).
    let err = compare_with_ode(&mut cartpole(), &sine(), "u = 10 sin 2t");
    assert!(err.iter().all(|&e| e < 1e-2), "{err:?}");
}

#[test]
fn cartpole_matches_the_ode_under_random_inputs() {
    // Measured with the defaults: p 1.7e-5, p_dot 1.1e-4, theta 8.1e-5, theta_dot
    // 5.1e-4 (plain rapier at 100 substeps: theta_dot 1.3e-2).
    let err = compare_with_ode(&mut cartpole(), &random(42), "u uniform in [-10, 10], seed 42");
    assert!(err.iter().all(|&e| e < 1e-2), "{err:?}");
}

#[test]
fn plain_rapier_converges_at_first_order() {
    // Without extrapolation the error halves with the substep (semi-implicit Euler).
    let mut errs = Vec::new();
    for substeps in [50, 100] {
        let mut config = cartpole_config();
        config.richardson = false;
        config.substeps = substeps;
        let mut plant = UrdfPlant::new(config).unwrap();
        errs.push(compare_with_ode(
            &mut plant,
            &sine(),
            &format!("plain, {substeps} substeps"),
        ));
    }
    for (i, (coarse, fine)) in errs[0].iter().zip(&errs[1]).enumerate() {
        let ratio = coarse / fine;
        assert!((1.8..2.2).contains(&ratio), "component {i}: error ratio {ratio}");
    }
    assert!(errs[1].iter().all(|&e| e < 1e-2), "{:?}", errs[1]);
}

/// Max relative drift of the mechanical energy of the undamped, unforced double
/// cart-pole over 3 s from poles at 0.8 and −0.4 rad.
fn energy_drift(richardson: bool, substeps: usize) -> f64 {
    let mut config = UrdfPlantConfig::new(model("double_cartpole/double_cartpole.urdf"));
    config.damping.insert("cart".into(), 0.0);
    config.richardson = richardson;
    config.substeps = substeps;
    let mut plant = UrdfPlant::new(config).unwrap();
    plant.reset(&[0.0, 0.0, 0.8, 0.0, -0.4, 0.0]).unwrap();
    let e0 = plant.mechanical_energy();
    // Both poles raised: E(0) = Σ m g Δz > 0 (the zero configuration hangs at rest).
    assert!(e0 > 0.5, "E(0) = {e0}");
    let mut drift = 0.0f64;
    for _ in 0..STEPS {
        plant.step(&[0.0]).unwrap();
        drift = drift.max((plant.mechanical_energy() - e0).abs() / e0);
    }
    println!(
        "double cart-pole ({substeps} substeps, richardson {richardson}): E(0) = {e0:.6} J, \
         max relative energy drift over 3 s {drift:.2e}"
    );
    drift
}

#[test]
fn double_cartpole_without_damping_conserves_energy() {
    // Measured: 3.6e-4 with the defaults (25 substeps, Richardson); plain rapier at
    // 100 substeps: 5.0e-3.
    let drift = energy_drift(true, ebpilco_rapier::DEFAULT_SUBSTEPS);
    assert!(drift < 1e-2, "relative energy drift {drift}");
    let plain = energy_drift(false, 100);
    assert!(
        plain < 1e-2,
        "relative energy drift {plain} without extrapolation"
    );
}

#[test]
fn energy_is_zero_at_rest_and_potential_when_raised() {
    let mut plant = cartpole();
    assert_eq!(plant.mechanical_energy(), 0.0);
    // Pole horizontal and at rest: m g l/2 = 0.5 · 9.81 · 0.25.
    plant
        .reset(&[0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0])
        .unwrap();
    assert!((plant.mechanical_energy() - 0.5 * 9.81 * 0.25).abs() < 1e-12);
    // Cart moving alone: ½ (m1 + m2) v².
    plant.reset(&[0.0, 2.0, 0.0, 0.0]).unwrap();
    assert!((plant.mechanical_energy() - 0.5 * 1.0 * 4.0).abs() < 1e-12);
    // Pole turning alone about the hinge: ½ (m2 l²/4 + m2 l²/12) ω² = ½ m2 l²/3 ω².
    plant.reset(&[0.0, 0.0, 0.0, 2.0]).unwrap();
    let want = 0.5 * 0.5 * 0.25 / 3.0 * 4.0;
    assert!(
        (plant.mechanical_energy() - want).abs() < 1e-12,
        "{}",
        plant.mechanical_energy()
    );
}

#[test]
fn prismatic_limit_engages() {
    let urdf = edited(r#"lower="-100" upper="100""#, r#"lower="-0.5" upper="0.5""#);
    let mut plant = plant_from_str(&urdf).unwrap();
    let states = rollout(&mut plant, &[0.0; 4], &vec![vec![10.0]; 40]).unwrap();
    let max_p = states.iter().map(|x| x[0]).fold(f64::MIN, f64::max);
    let last = &states[40];
    println!("cart pushed at +10 N into a limit at 0.5 m: max p {max_p:.5}, final {last:.4?}");
    assert!(max_p < 0.51, "the cart overshot the limit: {max_p}");
    assert!(last[0] > 0.49, "the cart is not held at the limit: {last:?}");
    assert!(
        last[1].abs() < 0.05,
        "the cart still moves at the limit: {last:?}"
    );
}

#[test]
fn revolute_limits_hold_in_urdf_convention_for_both_axis_signs() {
    for axis in ["0 -1 0", "0 1 0"] {
        let urdf = edited(r#"type="continuous""#, r#"type="revolute""#).replace(
            r#"<axis xyz="0 -1 0"/>"#,
            &format!(r#"<axis xyz="{axis}"/><limit lower="-0.2" upper="0.5" effort="1" velocity="10"/>"#),
        );
        let mut plant = plant_from_str(&urdf).unwrap();
        // Swing hard toward +q, then toward −q.
        for (start, bound) in [(4.0, 0.5), (-4.0, -0.2)] {
            let states = rollout(&mut plant, &[0.0, 0.0, 0.0, start], &vec![vec![0.0]; 20]).unwrap();
            let extreme = if bound > 0.0 {
                states.iter().map(|x| x[2]).fold(f64::MIN, f64::max)
            } else {
                states.iter().map(|x| x[2]).fold(f64::MAX, f64::min)
            };
            println!("axis {axis}: swing from q̇ = {start} stops at {extreme:.4} (limit {bound})");
            assert!(
                (extreme - bound).abs() < 0.02,
                "axis {axis}: extreme {extreme}, limit {bound}"
            );
        }
    }
}

#[test]
fn hinge_axis_sign_mirrors_the_coordinate() {
    let flipped = edited(r#"<axis xyz="0 -1 0"/>"#, r#"<axis xyz="0 1 0"/>"#);
    let mut a = plant_from_str(CARTPOLE_URDF).unwrap();
    let mut b = plant_from_str(&flipped).unwrap();
    let inputs = rows(&random(3));
    let xa = rollout(&mut a, &[0.1, 0.2, 0.3, -0.4], &inputs).unwrap();
    let xb = rollout(&mut b, &[0.1, 0.2, -0.3, 0.4], &inputs).unwrap();
    for (p, q) in xa.iter().zip(&xb) {
        let mirrored = [q[0], q[1], -q[2], -q[3]];
        for i in 0..4 {
            assert!(
                (p[i] - mirrored[i]).abs() < 1e-9,
                "{p:?} vs mirrored {mirrored:?}"
            );
        }
    }
}

#[test]
fn positive_angle_swings_the_pole_toward_plus_x() {
    // Released at +0.3 rad, the pole swings back through 0 toward −x, pushing the
    // cart toward +x on the way (momentum: the pole's COM moves toward −x).
    let mut plant = cartpole();
    plant.reset(&[0.0, 0.0, 0.3, 0.0]).unwrap();
    let x = plant.step(&[0.0]).unwrap();
    assert!(x[3] < 0.0, "the pole should fall back toward 0: {x:?}");
    assert!(x[1] > 0.0, "the cart should recoil toward +x: {x:?}");
}

#[test]
fn pitched_joint_frame_is_the_same_cart_pole() {
    // The hinge frame pitched by +90° about y turns its x axis straight down, so a
    // rod along its x axis hangs down at q = 0 exactly like the plain cart-pole.
    let urdf = edited(
        r#"<origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>"#,
        r#"<origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 -1 0"/>"#,
    )
    .replace(
        r#"<origin xyz="0 0 -0.25" rpy="0 0 0"/>"#,
        r#"<origin xyz="0.25 0 0" rpy="0 0 0"/>"#,
    );
    let mut a = plant_from_str(CARTPOLE_URDF).unwrap();
    let mut b = plant_from_str(&urdf).unwrap();
    let inputs = rows(&random(4));
    let xa = rollout(&mut a, &[0.0, 0.0, 0.5, 0.0], &inputs).unwrap();
    let xb = rollout(&mut b, &[0.0, 0.0, 0.5, 0.0], &inputs).unwrap();
    for (p, q) in xa.iter().zip(&xb) {
        for i in 0..4 {
            assert!((p[i] - q[i]).abs() < 1e-9, "{p:?} vs {q:?}");
        }
    }
}

#[test]
fn fixed_joints_fold_mass_into_the_parent() {
    // The pole as two 0.25 m halves welded together: the same rigid body.
    let half = 0.25f64 * 0.25 * 0.25 / 12.0; // (m/2)(l/2)²/12
    let split = edited(
        r#"<origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.010416666666666666" ixy="0" ixz="0" iyy="0.010416666666666666" iyz="0" izz="0"/>"#,
        &format!(
            r#"<origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="{half}" ixy="0" ixz="0" iyy="{half}" iyz="0" izz="0"/>"#
        ),
    )
    .replace(
        "</robot>",
        &format!(
            r#"  <link name="lower_half">
    <inertial>
      <origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="{half}" ixy="0" ixz="0" iyy="{half}" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="weld" type="fixed">
    <parent link="pole"/>
    <child link="lower_half"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
  </joint>
  <link name="rail"><inertial><mass value="7"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="rail_mount" type="fixed">
    <parent link="world"/>
    <child link="rail"/>
  </joint>
</robot>"#
        ),
    );
    let mut a = plant_from_str(CARTPOLE_URDF).unwrap();
    let mut b = plant_from_str(&split).unwrap();
    assert_eq!(b.spec().state_dim(), 4, "fixed joints add no state");
    let inputs = rows(&random(5));
    let xa = rollout(&mut a, &[0.0, 0.0, 0.5, 0.0], &inputs).unwrap();
    let xb = rollout(&mut b, &[0.0, 0.0, 0.5, 0.0], &inputs).unwrap();
    for (p, q) in xa.iter().zip(&xb) {
        for i in 0..4 {
            assert!((p[i] - q[i]).abs() < 1e-9, "{p:?} vs {q:?}");
        }
    }
}

/// A single 1 kg slider along `axis`, undamped, with `friction` N of dry friction.
fn slider(axis: &str, friction: f64) -> UrdfPlant {
    let urdf = format!(
        r#"<robot name="slider">
  <link name="base"/>
  <link name="block">
    <inertial>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="base"/>
    <child link="block"/>
    <axis xyz="{axis}"/>
    <limit lower="-1000" upper="1000" effort="20" velocity="100"/>
    <dynamics damping="0" friction="{friction}"/>
  </joint>
</robot>"#
    );
    UrdfPlant::from_urdf_str(&urdf, "slider.urdf", UrdfPlantConfig::new("slider.urdf")).unwrap()
}

#[test]
fn gravity_acts_along_minus_z_on_a_tilted_slider() {
    // Along (1, 0, 1)/√2 gravity pulls with −g/√2; a free fall is exact in the
    // extrapolated scheme (constant acceleration).
    let a = -9.81 / 2f64.sqrt();
    let mut plant = slider("1 0 1", 0.0);
    let states = rollout(&mut plant, &[0.0, 0.0], &vec![vec![0.0]; 20]).unwrap();
    let t = 1.0;
    assert!((states[20][0] - 0.5 * a * t * t).abs() < 1e-6, "{:?}", states[20]);
    assert!((states[20][1] - a * t).abs() < 1e-6, "{:?}", states[20]);
    // A horizontal slider feels no gravity, and the input is a force along the axis.
    let mut plant = slider("-1 0 0", 0.0);
    let x = rollout(&mut plant, &[0.0, 0.0], &vec![vec![2.0]; 20]).unwrap();
    assert!((x[20][0] - 0.5 * 2.0 * t * t).abs() < 1e-6, "{:?}", x[20]);
}

#[test]
fn dry_friction_holds_below_and_slips_above_its_force() {
    let mut plant = slider("1 0 0", 3.0);
    let held = rollout(&mut plant, &[0.0, 0.0], &vec![vec![2.0]; 20]).unwrap();
    assert!(
        held[20][0].abs() < 1e-3,
        "2 N should not beat 3 N of friction: {:?}",
        held[20]
    );
    let slipping = rollout(&mut plant, &[0.0, 0.0], &vec![vec![10.0]; 20]).unwrap();
    // (10 − 3) N on 1 kg for 1 s.
    let v = slipping[20][1];
    println!("dry friction: speed after 1 s at 10 N against 3 N: {v:.4} m/s (exact 7)");
    assert!((v - 7.0).abs() < 0.1, "{:?}", slipping[20]);
}

#[test]
fn inputs_are_saturated_to_the_effort_bound() {
    let mut config = cartpole_config();
    config.effort_limits.insert("cart".into(), 4.0);
    let mut plant = UrdfPlant::new(config).unwrap();
    assert_eq!(plant.spec().input_bounds[0].upper, 4.0);
    let a = rollout(&mut plant, &[0.0; 4], &[vec![100.0]]).unwrap();
    let b = rollout(&mut plant, &[0.0; 4], &[vec![4.0]]).unwrap();
    assert_eq!(a, b);
}
