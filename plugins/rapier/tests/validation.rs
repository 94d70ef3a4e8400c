//! Every malformed or unsupported URDF, and every config that does not fit it, is an
//! error that names the file, the joint or link, and what is wrong.

mod common;

use common::*;
use ebpilco_api::Error;
use ebpilco_rapier::{UrdfPlant, UrdfPlantConfig};

/// Builds `urdf` with the default config and returns the error message, checking
/// that it is an `Error::Invalid` naming the file and each of `needles`.
fn rejected(urdf: &str, needles: &[&str]) -> String {
    rejected_with(urdf, UrdfPlantConfig::new("test.urdf"), needles)
}

fn rejected_with(urdf: &str, config: UrdfPlantConfig, needles: &[&str]) -> String {
    let err = UrdfPlant::from_urdf_str(urdf, "test.urdf", config).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, Error::Invalid { .. }), "{err:?}");
    assert!(text.contains("test.urdf"), "the file is not named: {text}");
    for needle in needles {
        assert!(text.contains(needle), "{needle:?} is not in: {text}");
    }
    text
}

#[test]
fn the_reference_urdf_is_accepted() {
    plant_from_str(CARTPOLE_URDF).unwrap();
}

#[test]
fn non_planar_revolute_axis() {
    rejected(
        &edited(r#"<axis xyz="0 -1 0"/>"#, r#"<axis xyz="1 0 0"/>"#),
        &["joint 'pole'", "revolute axis", "±y"],
    );
    rejected(
        &edited(r#"<axis xyz="0 -1 0"/>"#, r#"<axis xyz="0 -1 0.1"/>"#),
        &["joint 'pole'", "revolute axis"],
    );
}

#[test]
fn zero_axis() {
    rejected(
        &edited(r#"<axis xyz="0 -1 0"/>"#, r#"<axis xyz="0 0 0"/>"#),
        &["joint 'pole'", "no direction"],
    );
}

#[test]
fn revolute_without_axis_defaults_to_x_and_is_rejected() {
    rejected(
        &edited(r#"<axis xyz="0 -1 0"/>"#, ""),
        &["joint 'pole'", "[1.0, 0.0, 0.0]"],
    );
}

#[test]
fn prismatic_axis_out_of_the_plane() {
    rejected(
        &edited(r#"<axis xyz="1 0 0"/>"#, r#"<axis xyz="0 1 0"/>"#),
        &["joint 'cart'", "prismatic axis", "plane"],
    );
}

#[test]
fn joint_origin_that_tilts_the_plane() {
    rejected(
        &edited(
            r#"<origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>"#,
            r#"<origin xyz="0 0 0" rpy="0.2 0 0"/>
    <axis xyz="0 -1 0"/>"#,
        ),
        &["joint 'pole'", "rpy", "pitch"],
    );
}

#[test]
fn unsupported_joint_types() {
    for kind in ["floating", "planar", "spherical"] {
        rejected(
            &edited(r#"type="continuous""#, &format!(r#"type="{kind}""#)),
            &["joint 'pole'", "planar chain cannot simulate"],
        );
    }
}

#[test]
fn mimic_joints() {
    rejected(
        &edited(
            r#"<axis xyz="0 -1 0"/>"#,
            r#"<axis xyz="0 -1 0"/><mimic joint="cart" multiplier="1" offset="0"/>"#,
        ),
        &["joint 'pole'", "mimic"],
    );
}

#[test]
fn missing_or_zero_mass_on_a_moving_link() {
    rejected(
        &edited(
            r#"<mass value="0.5"/>
      <inertia ixx="0.010416666666666666""#,
            r#"<mass value="0"/>
      <inertia ixx="0.010416666666666666""#,
        ),
        &["link 'pole'", "joint 'pole'", "no mass"],
    );
    // A link without <inertial> has no mass either.
    let bare = edited(
        r#"<link name="cart">
    <inertial>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>"#,
        r#"<link name="cart"/>"#,
    );
    rejected(&bare, &["link 'cart'", "no mass"]);
}

#[test]
fn negative_mass_or_inertia() {
    rejected(
        &edited(
            r#"<mass value="0.5"/>
      <inertia ixx="0.001""#,
            r#"<mass value="-0.5"/>
      <inertia ixx="0.001""#,
        ),
        &["link 'cart'", "mass -0.5"],
    );
    rejected(
        &edited(r#"iyy="0.010416666666666666""#, r#"iyy="-1""#),
        &["link 'pole'", "inertia"],
    );
}

#[test]
fn point_mass_on_its_own_hinge_axis() {
    // All the pole's mass on the hinge and no inertia: the joint moves nothing.
    let urdf = edited(
        r#"<origin xyz="0 0 -0.25" rpy="0 0 0"/>"#,
        r#"<origin xyz="0 0 0" rpy="0 0 0"/>"#,
    )
    .replace(
        r#"ixx="0.010416666666666666" ixy="0" ixz="0" iyy="0.010416666666666666""#,
        r#"ixx="0" ixy="0" ixz="0" iyy="0""#,
    );
    rejected(&urdf, &["joint 'pole'", "singular"]);
}

#[test]
fn parent_or_child_link_that_does_not_exist() {
    rejected(
        &edited(r#"<parent link="cart"/>"#, r#"<parent link="trolley"/>"#),
        &["joint 'pole'", "parent link 'trolley' does not exist"],
    );
    rejected(
        &edited(r#"<child link="pole"/>"#, r#"<child link="rod"/>"#),
        &["joint 'pole'", "child link 'rod' does not exist"],
    );
}

#[test]
fn link_that_is_the_child_of_two_joints() {
    let urdf = CARTPOLE_URDF.replace(
        "</robot>",
        r#"  <joint name="brace" type="fixed">
    <parent link="world"/>
    <child link="pole"/>
  </joint>
</robot>"#,
    );
    rejected(&urdf, &["link 'pole'", "'pole' and 'brace'", "kinematic loop"]);
}

#[test]
fn cycle_of_joints() {
    // world → cart → pole, plus a loop a → b → a beside it.
    let urdf = CARTPOLE_URDF.replace(
        "</robot>",
        r#"  <link name="a"/><link name="b"/>
  <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
  <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>
</robot>"#,
    );
    rejected(&urdf, &["kinematic loop"]);
    // Only a loop: no root at all.
    let ring = r#"<robot name="ring">
  <link name="a"/><link name="b"/>
  <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
  <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>
</robot>"#;
    rejected(ring, &["no root link", "kinematic loop"]);
    rejected(
        &edited(r#"<child link="pole"/>"#, r#"<child link="cart"/>"#),
        &["joint 'pole'", "to itself"],
    );
}

#[test]
fn several_roots() {
    let urdf = CARTPOLE_URDF.replace(
        "</robot>",
        r#"  <link name="stray"/>
</robot>"#,
    );
    rejected(&urdf, &["2 separate trees", "'world'", "'stray'"]);
}

#[test]
fn duplicate_names() {
    let urdf = CARTPOLE_URDF.replace(
        "</robot>",
        r#"  <link name="pole"/>
</robot>"#,
    );
    rejected(&urdf, &["link 'pole'", "twice"]);
}

#[test]
fn no_movable_joint() {
    let urdf = r#"<robot name="statue">
  <link name="base"/>
  <link name="head"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="neck" type="fixed"><parent link="base"/><child link="head"/></joint>
</robot>"#;
    rejected(urdf, &["no prismatic, revolute or continuous joint"]);
}

#[test]
fn parse_errors_are_wrapped_with_the_file_name() {
    rejected("<robot name=\"x\"><link name=", &["not a valid URDF"]);
    rejected(
        &edited(r#"type="continuous""#, r#"type="hinge""#),
        &["not a valid URDF", "hinge"],
    );
    // URDF 1.0 requires `velocity` in <limit>.
    rejected(
        &edited(r#" velocity="100""#, ""),
        &["not a valid URDF", "velocity"],
    );
}

#[test]
fn actuated_joint_that_does_not_exist() {
    let mut config = UrdfPlantConfig::new("test.urdf");
    config.actuated = Some(vec!["slider".into()]);
    rejected_with(
        CARTPOLE_URDF,
        config,
        &["`actuated`", "no joint 'slider'", "movable joints: cart, pole"],
    );
}

#[test]
fn actuated_joint_without_an_effort_bound() {
    // The continuous pole has no <limit>, so no effort.
    let mut config = UrdfPlantConfig::new("test.urdf");
    config.actuated = Some(vec!["pole".into()]);
    rejected_with(
        CARTPOLE_URDF,
        config.clone(),
        &["joint 'pole'", "effort_limits.pole"],
    );
    config.effort_limits.insert("pole".into(), 1.0);
    UrdfPlant::from_urdf_str(CARTPOLE_URDF, "test.urdf", config).unwrap();
    // An override for a joint that takes no input is a mistake too.
    let mut config = UrdfPlantConfig::new("test.urdf");
    config.effort_limits.insert("pole".into(), 1.0);
    rejected_with(CARTPOLE_URDF, config, &["`effort_limits`", "not actuated"]);
}

#[test]
fn joints_list_that_does_not_match() {
    let with = |joints: &[&str]| {
        let mut config = UrdfPlantConfig::new("test.urdf");
        config.joints = Some(joints.iter().map(|s| s.to_string()).collect());
        config
    };
    rejected_with(
        CARTPOLE_URDF,
        with(&["cart"]),
        &["`joints`", "does not list", "pole"],
    );
    rejected_with(
        CARTPOLE_URDF,
        with(&["cart", "pole", "cart"]),
        &["`joints`", "twice"],
    );
    rejected_with(
        CARTPOLE_URDF,
        with(&["cart", "rod"]),
        &["`joints`", "no joint 'rod'"],
    );
    let fixed = CARTPOLE_URDF.replace(
        "</robot>",
        r#"  <link name="tip"/>
  <joint name="tip_mount" type="fixed"><parent link="pole"/><child link="tip"/></joint>
</robot>"#,
    );
    rejected_with(
        &fixed,
        with(&["cart", "tip_mount"]),
        &["`joints`", "is a fixed joint"],
    );
}

#[test]
fn state_or_input_names_that_do_not_match() {
    let mut config = UrdfPlantConfig::new("test.urdf");
    config.state_names = Some(vec!["p".into(), "theta".into()]);
    rejected_with(
        CARTPOLE_URDF,
        config,
        &["`state_names`", "has 2 names, expected 4"],
    );
    let mut config = UrdfPlantConfig::new("test.urdf");
    config.input_names = Some(vec!["u".into(), "v".into()]);
    rejected_with(
        CARTPOLE_URDF,
        config,
        &["`input_names`", "has 2 names, expected 1"],
    );
    // Duplicates are caught by the spec check.
    let mut config = UrdfPlantConfig::new("test.urdf");
    config.state_names = Some(["p", "p", "t", "t_dot"].map(String::from).to_vec());
    let err = UrdfPlant::from_urdf_str(CARTPOLE_URDF, "test.urdf", config).unwrap_err();
    assert!(err.to_string().contains("twice"), "{err}");
}

#[test]
fn damping_override_for_an_unknown_joint() {
    let mut config = UrdfPlantConfig::new("test.urdf");
    config.damping.insert("axle".into(), 0.1);
    rejected_with(CARTPOLE_URDF, config, &["`damping`", "no joint 'axle'"]);
}

#[test]
fn bad_numbers_in_the_config() {
    type Edit = fn(&mut UrdfPlantConfig);
    let cases: [(&str, Edit); 4] = [
        ("`dt`", |c| c.dt = 0.0),
        ("`substeps`", |c| c.substeps = 0),
        ("`gravity`", |c| c.gravity = f64::NAN),
        ("`damping.cart`", |c| {
            c.damping.insert("cart".into(), -1.0);
        }),
    ];
    for (needle, edit) in cases {
        let mut config = UrdfPlantConfig::new("test.urdf");
        edit(&mut config);
        let err = UrdfPlant::from_urdf_str(CARTPOLE_URDF, "test.urdf", config).unwrap_err();
        assert!(err.to_string().contains(needle), "{needle}: {err}");
    }
}

#[test]
fn negative_urdf_damping() {
    rejected(
        &edited(r#"<dynamics damping="0.1"/>"#, r#"<dynamics damping="-0.1"/>"#),
        &["joint 'cart'", "damping"],
    );
}

#[test]
fn joints_that_move_no_mass_together() {
    // The pole is a point mass on its hinge (no inertia); a second rod hinged at the
    // same point can turn back against it, so turning both moves nothing: each
    // diagonal entry of the mass matrix is positive, but the matrix is singular.
    let urdf = edited(
        r#"<origin xyz="0 0 -0.25" rpy="0 0 0"/>"#,
        r#"<origin xyz="0 0 0" rpy="0 0 0"/>"#,
    )
    .replace(
        r#"ixx="0.010416666666666666" ixy="0" ixz="0" iyy="0.010416666666666666""#,
        r#"ixx="0" ixy="0" ixz="0" iyy="0""#,
    )
    .replace(
        "</robot>",
        r#"  <link name="rod">
    <inertial>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="elbow" type="continuous">
    <parent link="pole"/>
    <child link="rod"/>
    <axis xyz="0 -1 0"/>
  </joint>
</robot>"#,
    );
    rejected(&urdf, &["joint 'elbow'", "without moving any mass"]);
}

#[test]
fn inverted_position_limits() {
    rejected(
        &edited(
            r#"<limit lower="-100" upper="100""#,
            r#"<limit lower="100" upper="-100""#,
        ),
        &["joint 'cart'", "lower is above upper", "swap them"],
    );
}

#[test]
fn masses_beyond_double_precision_are_refused_naming_the_units() {
    let huge = edited(r#"<mass value="0.5"/>"#, r#"<mass value="1e300"/>"#);
    rejected(&huge, &["link 'cart'", "mass 1e300 kg is above 1e12 kg", "units"]);
    let huge = edited(r#"ixx="0.001""#, r#"ixx="1e200""#);
    rejected(&huge, &["link 'cart'", "<inertia>", "above 1e12", "units"]);
    // A pole 2·10¹² times the cart's mass: the pole joint's pivot in the mass matrix
    // is lost in rounding, and the message says the scale may be why.
    let lopsided = CARTPOLE_URDF.replacen(r#"<mass value="0.5"/>"#, "", 1).replacen(
        r#"<mass value="0.5"/>"#,
        r#"<mass value="1e12"/>"#,
        1,
    );
    let lopsided = lopsided.replacen("<inertial>", r#"<inertial><mass value="0.5"/>"#, 1);
    rejected(
        &lopsided,
        &[
            "joint 'pole'",
            "too little next to joint 'cart'",
            "units of <mass> and <inertia>",
        ],
    );
}
