//! `#[plugin]` registers a type with typetag (a config builds it) and in the registry
//! (kind from the trait, name from the type, summary, example, path keys).

use ebpilco_api::registry::{path_keys, registered};
use ebpilco_api::{Cost, CostExpansion, Result, SystemSpec};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Flat {
    level: f64,
    file: String,
}

#[ebpilco_api::plugin(
    path_keys = ["file"],
    summary = "a constant cost",
    example = "type = \"Flat\"\nlevel = 2.0\nfile = \"x.csv\"\n"
)]
impl Cost for Flat {
    fn bind(&mut self, _spec: &SystemSpec) -> Result<()> {
        Ok(())
    }
    fn value(&self, _x: &[f64], _u: &[f64]) -> f64 {
        self.level
    }
    fn batch_backward(&self, _x: &[f64], _u: &[f64], _d_c: &[f64], d_x: &mut [f64], d_u: &mut [f64]) {
        d_x.fill(0.0);
        d_u.fill(0.0);
    }
    fn expand(&self, x: &[f64], u: &[f64]) -> CostExpansion {
        let n = x.len();
        CostExpansion::state_only(self.level, vec![0.0; n], vec![0.0; n * n], u.len())
    }
    fn clone_cost(&self) -> Box<dyn Cost> {
        Box::new(self.clone())
    }
}

#[test]
fn the_attribute_registers_with_typetag_and_the_registry() {
    let info = registered()
        .into_iter()
        .find(|p| p.name == "Flat")
        .expect("Flat is registered");
    assert_eq!((info.kind, info.summary), ("cost", "a constant cost"));
    let cost: Box<dyn Cost> = toml::from_str(info.example).unwrap();
    assert_eq!(cost.value(&[0.0], &[0.0]), 2.0);
    assert_eq!(path_keys("Flat"), ["file"]);
}
