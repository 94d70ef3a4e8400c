//! The costs as config tables: registered examples build, every key of a cost is
//! required (no cost has defaults standing for one robot), unknown keys are rejected.

use ebpilco_api::Cost;
use ebpilco_api::PluginInfo;

/// The registered plugins, after a use of the costs crate that makes the linker keep
/// its registrations in this test binary.
fn registered() -> Vec<&'static PluginInfo> {
    std::hint::black_box(ebpilco_costs::TipCost::new("tip", Vec::new(), 1.0));
    ebpilco_api::registry::registered()
}

#[derive(serde::Deserialize)]
struct Table {
    cost: Box<dyn Cost>,
}

fn build(body: &str) -> Result<Box<dyn Cost>, toml::de::Error> {
    toml::from_str::<Table>(&format!("[cost]\n{body}")).map(|t| t.cost)
}

const NAMES: [&str; 4] = ["SaturatingCost", "IlqrCost", "TipCost", "SumCost"];

#[test]
fn the_costs_are_registered_and_their_examples_build_and_round_trip() {
    for name in NAMES {
        let info = registered()
            .into_iter()
            .find(|p| p.kind == "cost" && p.name == name)
            .unwrap_or_else(|| panic!("{name} is not registered"));
        let built = build(info.example).unwrap_or_else(|e| panic!("example of {name}: {e}"));
        assert_eq!(ebpilco_api::registry::type_name_of(built.as_ref()), name);
        let json = serde_json::to_string(built.as_ref()).unwrap();
        let back: Box<dyn Cost> = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(back.as_ref()).unwrap(), json, "{name}");
    }
}

#[test]
fn a_bare_type_line_is_refused_naming_a_missing_key() {
    for (name, key) in [
        ("SaturatingCost", "entries"),
        ("IlqrCost", "target"),
        ("TipCost", "point"),
        ("SumCost", "terms"),
    ] {
        let err = build(&format!("type = \"{name}\"\n"))
            .err()
            .unwrap_or_else(|| panic!("{name} accepted a table without its keys"));
        assert!(
            err.to_string().contains(&format!("missing field `{key}`")),
            "{name}: {err}"
        );
    }
}

#[test]
fn unknown_keys_are_rejected() {
    for name in NAMES {
        let info = registered().into_iter().find(|p| p.name == name).unwrap();
        let err = build(&format!("{}lenghtscales = [1.0]\n", info.example))
            .err()
            .unwrap_or_else(|| panic!("{name} accepted a misspelt key"));
        assert!(err.to_string().contains("lenghtscales"), "{err}");
    }
}
