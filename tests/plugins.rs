//! Every registered plugin is linked into the test binary and the `ebpilco` binary,
//! its example config builds, and typetag knows no type the registry does not list.

use ebpilco::api::registry::registered;
use ebpilco::plugins::{KINDS, build_example, typetag_names};

#[test]
fn every_registered_example_builds() {
    let all = registered();
    assert!(all.len() >= 2, "expected at least the two plants, got {all:?}");
    for info in all {
        build_example(info).unwrap_or_else(|e| panic!("example of {} does not build: {e}", info.name));
    }
}

#[test]
fn registry_and_typetag_agree() {
    for kind in KINDS {
        let mut from_typetag = typetag_names(kind);
        from_typetag.sort();
        let mut from_registry: Vec<String> = registered()
            .iter()
            .filter(|p| p.kind == *kind)
            .map(|p| p.name.to_string())
            .collect();
        from_registry.sort();
        assert_eq!(from_typetag, from_registry, "plugins of kind {kind}");
    }
}

#[test]
fn both_cart_poles_are_registered_plants() {
    let plants = typetag_names("plant");
    for name in ["CartPoleOde", "UrdfPlant"] {
        assert!(plants.iter().any(|p| p == name), "{name} missing from {plants:?}");
    }
}

#[test]
fn the_binary_lists_both_plants() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ebpilco"))
        .arg("plugins")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("[plant]\n"), "{text}");
    assert!(
        text.contains("  CartPoleOde  ") && text.contains("  UrdfPlant  "),
        "{text}"
    );
}
