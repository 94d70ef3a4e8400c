//! Logged data in and predictions out: the tables behind `ebpilco model fit` and
//! `ebpilco model predict`.

use std::path::Path;

use ebpilco_api::{DynamicsModel, Error, SystemSpec, Transitions};

use crate::table::{CsvError, Table};

/// The header of a transitions CSV: the state names, the input names, then
/// `next_<state name>` for each state.
pub fn transitions_header(spec: &SystemSpec) -> Vec<String> {
    let mut h: Vec<String> = spec
        .state_names
        .iter()
        .chain(&spec.input_names)
        .cloned()
        .collect();
    h.extend(spec.state_names.iter().map(|s| format!("next_{s}")));
    h
}

/// Reads a transitions CSV (see [`transitions_header`]) for a plant with `spec`.
pub fn read_transitions(path: &Path, spec: &SystemSpec) -> Result<Transitions, CsvError> {
    let table = Table::read_with_header(path, &transitions_header(spec))?;
    if table.rows.is_empty() {
        return Err(CsvError {
            file: path.into(),
            line: None,
            message: "no transitions after the header".into(),
        });
    }
    let (nx, nu) = (spec.state_dim(), spec.input_dim());
    let mut t = Transitions::default();
    for row in table.rows {
        t.states.push(row[..nx].to_vec());
        t.inputs.push(row[nx..nx + nu].to_vec());
        t.next_states.push(row[nx + nu..].to_vec());
    }
    Ok(t)
}

/// Writes transitions as a CSV table (the inverse of [`read_transitions`]).
pub fn transitions_table(spec: &SystemSpec, t: &Transitions) -> Table {
    let rows = (0..t.len())
        .map(|i| {
            t.states[i]
                .iter()
                .chain(&t.inputs[i])
                .chain(&t.next_states[i])
                .copied()
                .collect()
        })
        .collect();
    Table {
        header: transitions_header(spec),
        rows,
    }
}

/// Predicts every row of `inputs` (columns: state names then input names) and returns
/// `mean_<name>, var_<name>` for every state name.
pub fn predict_table(model: &dyn DynamicsModel, inputs: &Table, file: &Path) -> Result<Table, Error> {
    let spec = model
        .spec()
        .ok_or_else(|| ebpilco_api::model::not_fitted("model predict"))?
        .clone();
    let expected: Vec<String> = spec
        .state_names
        .iter()
        .chain(&spec.input_names)
        .cloned()
        .collect();
    if inputs.header != expected {
        return Err(CsvError {
            file: file.into(),
            line: Some(1),
            message: format!(
                "header is `{}`, expected `{}`",
                inputs.header.join(","),
                expected.join(",")
            ),
        }
        .into_api());
    }
    let (nx, nu, m) = (spec.state_dim(), spec.input_dim(), inputs.rows.len());
    let x: Vec<f64> = inputs.rows.iter().flat_map(|r| r[..nx].iter().copied()).collect();
    let u: Vec<f64> = inputs
        .rows
        .iter()
        .flat_map(|r| r[nx..nx + nu].iter().copied())
        .collect();
    let (mut mean, mut var) = (vec![0.0; m * nx], vec![0.0; m * nx]);
    if m > 0 {
        let mut tape = model.new_tape(m)?;
        model.predict(&x, &u, &mut tape, &mut mean, &mut var)?;
    }
    let header = spec
        .state_names
        .iter()
        .flat_map(|s| [format!("mean_{s}"), format!("var_{s}")])
        .collect();
    let rows = (0..m)
        .map(|p| {
            (0..nx)
                .flat_map(|i| [mean[p * nx + i], var[p * nx + i]])
                .collect()
        })
        .collect();
    Ok(Table { header, rows })
}

impl CsvError {
    /// As the library error type (for functions that also fail in models).
    pub fn into_api(self) -> Error {
        Error::invalid(
            format!(
                "{}{}",
                self.file.display(),
                self.line.map(|l| format!(":{l}")).unwrap_or_default()
            ),
            self.message,
        )
    }
}
