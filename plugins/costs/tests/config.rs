//! The costs as config tables: registered examples build and equal the defaults,
//! missing keys take the paper's values, unknown keys are rejected.

use ebpilco_api::Cost;
use ebpilco_api::registry::registered;
use ebpilco_costs::{IlqrCost, PilcoTipCost, SaturatingCost};

#[derive(serde::Deserialize)]
struct Table {
    cost: Box<dyn Cost>,
}

fn build(body: &str) -> Result<Box<dyn Cost>, toml::de::Error> {
    toml::from_str::<Table>(&format!("[cost]\n{body}")).map(|t| t.cost)
}

fn json(cost: &dyn Cost) -> String {
    serde_json::to_string(cost).unwrap()
}

#[test]
fn the_three_costs_are_registered_and_their_examples_are_the_defaults() {
    let defaults: [(&str, Box<dyn Cost>); 3] = [
        ("SaturatingCost", Box::new(SaturatingCost::default())),
        ("IlqrCost", Box::new(IlqrCost::default())),
        ("PilcoTipCost", Box::new(PilcoTipCost::default())),
    ];
    for (name, default) in defaults {
        let info = registered()
            .into_iter()
            .find(|p| p.kind == "cost" && p.name == name)
            .unwrap_or_else(|| panic!("{name} is not registered"));
        let built = build(info.example).unwrap_or_else(|e| panic!("example of {name}: {e}"));
        assert_eq!(ebpilco_api::registry::type_name_of(built.as_ref()), name);
        // IlqrCost's example spells out q_final = q, which the default leaves implicit.
        if name == "IlqrCost" {
            let mut x = [0.3, -1.0, 2.0, 0.5];
            for _ in 0..3 {
                assert_eq!(built.terminal(&x, 1), default.terminal(&x, 1));
                assert_eq!(built.value(&x, &[1.0]), default.value(&x, &[1.0]));
                x[2] += 0.7;
            }
        } else {
            assert_eq!(json(built.as_ref()), json(default.as_ref()), "{name}");
        }
        // Only the type line: every key takes its default.
        let bare = build(&format!("type = \"{name}\"\n")).unwrap();
        assert_eq!(json(bare.as_ref()), json(default.as_ref()), "{name}");
    }
}

#[test]
fn unknown_keys_are_rejected() {
    for name in ["SaturatingCost", "IlqrCost", "PilcoTipCost"] {
        let err = build(&format!("type = \"{name}\"\nlenghtscales = [1.0]\n"))
            .err()
            .unwrap_or_else(|| panic!("{name} accepted a misspelt key"));
        assert!(err.to_string().contains("lenghtscales"), "{err}");
    }
}

#[test]
fn a_partial_table_overrides_only_its_keys() {
    let cost = build("type = \"PilcoTipCost\"\nwidth = 0.5\n").unwrap();
    let want = PilcoTipCost {
        width: 0.5,
        ..PilcoTipCost::default()
    };
    assert_eq!(json(cost.as_ref()), json(&want));
    let cost = build("type = \"IlqrCost\"\nq_final = [1.0, 1.0, 1.0, 1.0]\n").unwrap();
    assert_eq!(
        cost.terminal(&[1.0, 0.0, std::f64::consts::PI, 0.0], 1),
        1.0 - (-1.0f64).exp()
    );
}
