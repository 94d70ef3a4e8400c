//! Open-loop simulation of a plant from a table of inputs (`ebpilco simulate`).

use ebpilco_api::{Error, Plant, rollout};

use crate::table::Table;

/// Applies each row of `inputs` (columns = the plant's input names) for one sample
/// time from `x0` and returns the table `t,<state names>` with one row per time step,
/// `t = 0` included (so `inputs.rows.len() + 1` rows).
pub fn simulate(plant: &mut dyn Plant, x0: &[f64], inputs: &Table) -> Result<Table, Error> {
    let spec = plant.spec();
    if inputs.header != spec.input_names {
        return Err(Error::invalid(
            "inputs",
            format!(
                "columns are {:?}, the plant's inputs are {:?}",
                inputs.header, spec.input_names
            ),
        ));
    }
    let states = rollout(plant, x0, &inputs.rows)?;
    let mut header = vec!["t".to_string()];
    header.extend(spec.state_names.iter().cloned());
    let rows = states
        .into_iter()
        .enumerate()
        .map(|(k, x)| {
            // Round k·dt to 1e-9 s so the column reads 0.15, not 0.15000000000000002.
            let t = (k as f64 * spec.dt * 1e9).round() / 1e9;
            std::iter::once(t).chain(x).collect()
        })
        .collect();
    Ok(Table { header, rows })
}
