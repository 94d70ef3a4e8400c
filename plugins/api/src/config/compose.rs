//! Config composition: `extends`, `--plant` and `--set`, merged as TOML documents
//! before anything is deserialised.
//!
//! The layers, lowest first: the base files of the `extends` chain, the file itself,
//! the `[plant]` table of a `--plant` file, then every `--set KEY=VALUE` in order.
//!
//! - `extends = "base.toml"` (top level, relative to the file that says it) builds on
//!   another config; chains are allowed, a cycle is an error naming its files.
//! - Tables merge key by key, recursively; any other value (arrays included)
//!   replaces the one below.
//! - An array (of tables, `[[stages]]`) is overridden **by index** from a table keyed
//!   by element number, **1-based** as in the error messages (`[[stages]] #4` is the
//!   fourth stage): `[stages.4.optimizer]` or `stages.4.trials = 3` merges into the
//!   base's fourth stage; a number past the end is an error. A variant that writes a
//!   whole `[[stages]]` array replaces the base's.
//! - `--set` keys are dotted paths with the same 1-based numbers
//!   (`stages.4.optimizer.lr`); the value is parsed as a TOML value (`3`, `0.01`,
//!   `true`, `[1, 2]`, `"x"`), else taken as a bare string.
//! - `--set ~KEY` (Hydra's syntax) deletes a key or table the layers below wrote, so a
//!   default takes its place again (`--set ~model.sod`: the exact GP); deleting a key
//!   that is not there is an error, and an array element cannot be deleted (set the
//!   whole array instead).
//!
//! Every value remembers where it came from (file and line, or `--set KEY`), so an
//! error found while deserialising the merged document names the file and line that
//! wrote the offending value.
//!
//! # Relative paths
//!
//! A relative path means: relative to the folder of the file that wrote it (relative
//! to the working directory when it came from `--set`). Once documents from several
//! folders are merged, the one base directory of [`super::with_base_dir`] cannot
//! serve every value, so the composer rewrites the relative values of the keys that
//! plugins declare as paths ([`crate::registry::PathKeys`]) into absolute paths
//! against their own origin before deserialisation. The merged document thus holds
//! absolute paths; a run folder does not keep them but copies the files it needs
//! (see [`crate::Plant::asset_files`]) and refers to the copies relatively. A config
//! used as is (no `extends`, no override) is deserialised from its own text, exactly
//! as without composition.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use toml::{Table, Value};

use super::{ConfigError, Seg, from_toml_str, key_on_line, line_of_offset, table_path_at, with_base_dir};
use crate::registry;

/// Command-line overrides applied on top of a config file and its `extends` chain.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// A config file whose `[plant]` table replaces the config's.
    pub plant: Option<PathBuf>,
    /// `KEY=VALUE` assignments, applied in order after everything else.
    pub set: Vec<String>,
}

impl Overrides {
    /// Whether there is nothing to override.
    pub fn is_empty(&self) -> bool {
        self.plant.is_none() && self.set.is_empty()
    }
}

/// Where a value came from.
#[derive(Debug, Clone, PartialEq)]
enum Source {
    File(PathBuf),
    Set(String),
}

#[derive(Debug, Clone, PartialEq)]
struct Origin {
    source: Source,
    line: Option<usize>,
}

/// The origin of every table and value, by its path in the document.
type Origins = BTreeMap<Vec<Seg>, Origin>;

/// A document with the origins of its values.
#[derive(Debug, Clone)]
struct Layer {
    doc: Table,
    origins: Origins,
}

/// A config after `extends` and the overrides: one TOML document, ready to be
/// deserialised.
#[derive(Debug, Clone)]
pub struct Composed {
    file: PathBuf,
    layer: Layer,
    /// The file's own text when it was used as is (no `extends`, no override).
    plain: Option<String>,
}

/// Reads the config at `path`, follows its `extends` chain and applies `overrides`.
pub fn compose(path: &Path, overrides: &Overrides) -> Result<Composed, ConfigError> {
    let src = read(path)?;
    let own = parse(&src, path)?;
    if !own.doc.contains_key("extends") && overrides.is_empty() {
        return Ok(Composed {
            file: path.to_path_buf(),
            layer: own,
            plain: Some(src),
        });
    }
    let mut layer = resolve_extends(path, own, &mut Vec::new())?;
    if let Some(plant_file) = &overrides.plant {
        let other = compose(plant_file, &Overrides::default())?.layer;
        let Some(table) = other.doc.get("plant").cloned() else {
            return Err(error(
                Source::File(plant_file.clone()),
                None,
                None,
                "--plant: this config has no [plant] table".into(),
            ));
        };
        let at = vec![Seg::Key("plant".into())];
        replace_origins(&mut layer.origins, &at, &other.origins, &at);
        layer.doc.insert("plant".into(), table);
    }
    for assignment in &overrides.set {
        apply_set(&mut layer, assignment)?;
    }
    absolutise_paths(&mut layer.doc, &layer.origins, &mut Vec::new());
    Ok(Composed {
        file: path.to_path_buf(),
        layer,
        plain: None,
    })
}

impl Composed {
    /// The merged document.
    pub fn document(&self) -> &Table {
        &self.layer.doc
    }

    /// The merged document as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.layer.doc).expect("a TOML table always serialises")
    }

    /// Deserialises the document as a `C`; errors name the file (and line) or the
    /// `--set KEY` that wrote the offending value.
    pub fn deserialize<C: DeserializeOwned>(&self) -> Result<C, ConfigError> {
        let dir = self.file.parent().unwrap_or(Path::new("."));
        if let Some(src) = &self.plain {
            return with_base_dir(dir, || from_toml_str(src, &self.file));
        }
        let text = self.to_toml();
        let err = match with_base_dir(dir, || from_toml_str::<C>(&text, &self.file)) {
            Ok(c) => return Ok(c),
            Err(e) => e,
        };
        let mut path = err.line.map(|l| table_path_at(&text, l)).unwrap_or_default();
        let key = err
            .key
            .clone()
            .or_else(|| err.line.and_then(|l| key_on_line(&text, l)));
        if let Some(k) = &key {
            path.push(Seg::Key(k.clone()));
        }
        let origin = self
            .layer
            .origins
            .get(&path)
            .or_else(|| nested_key(&self.layer.origins, &path))
            .or_else(|| origin_of(&self.layer.origins, &path));
        let (file, line) = match origin.map(|o| &o.source) {
            Some(Source::File(f)) => (f.clone(), origin.and_then(|o| o.line)),
            Some(Source::Set(k)) => (PathBuf::from(format!("--set {k}")), None),
            None => (self.file.clone(), None),
        };
        Err(ConfigError {
            file,
            line,
            key,
            ..err
        })
    }
}

fn error(source: Source, line: Option<usize>, key: Option<String>, message: String) -> ConfigError {
    let file = match source {
        Source::File(f) => f,
        Source::Set(k) => PathBuf::from(format!("--set {k}")),
    };
    ConfigError {
        file,
        line,
        table: String::new(),
        key,
        message,
    }
}

fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|e| {
        error(
            Source::File(path.to_path_buf()),
            None,
            None,
            format!("cannot read the config file: {e}"),
        )
    })
}

/// Parses one file into a layer, every value's origin its own line.
fn parse(src: &str, file: &Path) -> Result<Layer, ConfigError> {
    let spanned = toml::de::DeTable::parse(src).map_err(|e| {
        error(
            Source::File(file.to_path_buf()),
            e.span().map(|s| line_of_offset(src, s.start)),
            None,
            super::clean_message(e.message()),
        )
    })?;
    let doc: Table = toml::from_str(src).map_err(|e| {
        error(
            Source::File(file.to_path_buf()),
            e.span().map(|s| line_of_offset(src, s.start)),
            None,
            super::clean_message(e.message()),
        )
    })?;
    let mut origins = Origins::new();
    spans(spanned.get_ref(), src, file, &mut Vec::new(), &mut origins);
    Ok(Layer { doc, origins })
}

fn spans(table: &toml::de::DeTable<'_>, src: &str, file: &Path, path: &mut Vec<Seg>, out: &mut Origins) {
    for (key, value) in table {
        path.push(Seg::Key(key.get_ref().to_string()));
        let origin = |offset| Origin {
            source: Source::File(file.to_path_buf()),
            line: Some(line_of_offset(src, offset)),
        };
        out.insert(path.clone(), origin(key.span().start));
        match value.get_ref() {
            toml::de::DeValue::Table(t) => spans(t, src, file, path, out),
            toml::de::DeValue::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    if let toml::de::DeValue::Table(t) = item.get_ref() {
                        path.push(Seg::Index(i));
                        out.insert(path.clone(), origin(item.span().start));
                        spans(t, src, file, path, out);
                        path.pop();
                    }
                }
            }
            _ => {}
        }
        path.pop();
    }
}

/// `own` (the layer of `file`) on top of its `extends` chain. `chain` holds the
/// files that extend this one (outermost first), for the cycle check.
fn resolve_extends(file: &Path, own: Layer, chain: &mut Vec<PathBuf>) -> Result<Layer, ConfigError> {
    chain.push(file.to_path_buf());
    let out = extend(file, own, chain);
    chain.pop();
    out
}

fn canonical(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

fn extend(file: &Path, mut own: Layer, chain: &mut Vec<PathBuf>) -> Result<Layer, ConfigError> {
    let Some(extends) = own.doc.remove("extends") else {
        return Ok(own);
    };
    let at = vec![Seg::Key("extends".into())];
    let line = own.origins.remove(&at).and_then(|o| o.line);
    let fail = |message: String| {
        error(
            Source::File(file.to_path_buf()),
            line,
            Some("extends".into()),
            message,
        )
    };
    let Value::String(name) = extends else {
        return Err(fail(format!(
            "must be the path of the base config (a string), got {}",
            extends.type_str()
        )));
    };
    let base = file.parent().unwrap_or(Path::new(".")).join(&name);
    let target = canonical(&base);
    if let Some(start) = chain.iter().position(|f| canonical(f) == target) {
        let mut cycle: Vec<String> = chain[start..].iter().map(|f| f.display().to_string()).collect();
        cycle.push(base.display().to_string());
        return Err(fail(format!("extends cycle: {}", cycle.join(" -> "))));
    }
    let base_src = read(&base).map_err(|e| ConfigError {
        message: format!("{} (the base that {} extends)", e.message, file.display()),
        ..e
    })?;
    let base_layer = parse(&base_src, &base)?;
    let mut merged = resolve_extends(&base, base_layer, chain)?;
    Merge {
        bp: Vec::new(),
        op: Vec::new(),
        bo: &mut merged.origins,
        oo: &own.origins,
        file,
    }
    .table(&mut merged.doc, own.doc)?;
    Ok(merged)
}

/// One layer merged into another: the paths being walked in the base (`bp`) and in
/// the overriding layer (`op`), their origins, and the overriding layer's file.
struct Merge<'a> {
    bp: Vec<Seg>,
    op: Vec<Seg>,
    bo: &'a mut Origins,
    oo: &'a Origins,
    file: &'a Path,
}

impl Merge<'_> {
    /// Merges table `over` (at `op` in its layer) into `base` (at `bp`).
    fn table(&mut self, base: &mut Table, over: Table) -> Result<(), ConfigError> {
        for (key, value) in over {
            self.bp.push(Seg::Key(key.clone()));
            self.op.push(Seg::Key(key.clone()));
            match (base.get_mut(&key), value) {
                (Some(Value::Table(b)), Value::Table(o)) => {
                    if let Some(origin) = self.oo.get(&self.op) {
                        self.bo.insert(self.bp.clone(), origin.clone());
                    }
                    self.table(b, o)?;
                }
                (Some(Value::Array(b)), Value::Table(o)) => self.indexed(&key, b, o)?,
                (_, value) => {
                    replace_origins(self.bo, &self.bp, self.oo, &self.op);
                    base.insert(key, value);
                }
            }
            self.bp.pop();
            self.op.pop();
        }
        Ok(())
    }

    /// Merges a table keyed by 1-based element numbers into array `base`.
    fn indexed(&mut self, name: &str, base: &mut [Value], over: Table) -> Result<(), ConfigError> {
        for (number, value) in over {
            self.op.push(Seg::Key(number.clone()));
            let line = self.oo.get(&self.op).and_then(|o| o.line);
            let index = element_index(name, &number, base.len()).map_err(|m| {
                error(
                    Source::File(self.file.to_path_buf()),
                    line,
                    Some(format!("{name}.{number}")),
                    m,
                )
            })?;
            self.bp.push(Seg::Index(index));
            match (&mut base[index], value) {
                (Value::Table(b), Value::Table(o)) => self.table(b, o)?,
                (slot, value) => {
                    replace_origins(self.bo, &self.bp, self.oo, &self.op);
                    *slot = value;
                }
            }
            self.bp.pop();
            self.op.pop();
        }
        Ok(())
    }
}

/// The 0-based index of 1-based element `number` of array `name` of length `len`.
fn element_index(name: &str, number: &str, len: usize) -> Result<usize, String> {
    let n: usize = number.parse().map_err(|_| {
        format!("`{name}` is an array: override its elements by number, 1-based ({name}.1 is [[{name}]] #1), not `{number}`")
    })?;
    if n == 0 || n > len {
        return Err(format!(
            "there is no [[{name}]] #{n}: the base has {len} (numbered from 1, #1 to #{len})"
        ));
    }
    Ok(n - 1)
}

/// Replaces the origins at and under `bp` by those of `oo` at and under `op`.
fn replace_origins(bo: &mut Origins, bp: &[Seg], oo: &Origins, op: &[Seg]) {
    bo.retain(|k, _| !k.starts_with(bp));
    for (k, v) in oo.range(op.to_vec()..).take_while(|(k, _)| k.starts_with(op)) {
        let mut path = bp.to_vec();
        path.extend_from_slice(&k[op.len()..]);
        bo.insert(path, v.clone());
    }
}

/// The origin of the value at `path`, or of the nearest table above it.
fn origin_of<'a>(origins: &'a Origins, path: &[Seg]) -> Option<&'a Origin> {
    (0..=path.len()).rev().find_map(|n| origins.get(&path[..n]))
}

/// For `table.key` not itself in `origins` (a plugin table reports an error in one
/// of its sub-tables at the table, or toml at the array holding it), the origin of
/// the one `key` nested below `table`, else below the nearest table above it.
fn nested_key<'a>(origins: &'a Origins, path: &[Seg]) -> Option<&'a Origin> {
    let (key, table) = path.split_last()?;
    for n in (0..=table.len()).rev() {
        let within = &table[..n];
        let mut found = origins
            .range(within.to_vec()..)
            .take_while(|(k, _)| k.starts_with(within))
            .filter(|(k, _)| k.len() >= n + 2 && k.last() == Some(key));
        if let Some(first) = found.next() {
            return found.next().is_none().then_some(first.1);
        }
    }
    None
}

/// A `--set` value: a TOML value if it parses as one, else the text itself.
fn parse_value(text: &str) -> Value {
    if !text.contains(['\n', '\r'])
        && let Ok(mut t) = toml::from_str::<Table>(&format!("value = {text}"))
        && t.len() == 1
        && let Some(v) = t.remove("value")
    {
        return v;
    }
    Value::String(text.to_string())
}

/// Applies one `--set KEY=VALUE`.
fn apply_set(layer: &mut Layer, assignment: &str) -> Result<(), ConfigError> {
    if let Some(key) = assignment.trim().strip_prefix('~') {
        return apply_delete(layer, key.trim());
    }
    let Some((key, text)) = assignment.split_once('=') else {
        return Err(error(
            Source::Set(assignment.to_string()),
            None,
            None,
            "expected KEY=VALUE".into(),
        ));
    };
    let key = key.trim();
    let fail = |message: String| error(Source::Set(key.to_string()), None, None, message);
    let segs: Vec<&str> = key.split('.').map(str::trim).collect();
    if segs.iter().any(|s| s.is_empty()) {
        return Err(fail(
            "a key is dotted names (and 1-based numbers), none of them empty".into(),
        ));
    }
    let mut path = Vec::new();
    set_in_table(&mut layer.doc, &segs, parse_value(text.trim()), &mut path).map_err(fail)?;
    layer.origins.retain(|k, _| !k.starts_with(&path));
    layer.origins.insert(
        path,
        Origin {
            source: Source::Set(key.to_string()),
            line: None,
        },
    );
    Ok(())
}

/// `--set ~KEY`: removes the key (and what is under it) from the document.
fn apply_delete(layer: &mut Layer, key: &str) -> Result<(), ConfigError> {
    let fail = |message: String| error(Source::Set(format!("~{key}")), None, None, message);
    let segs: Vec<&str> = key.split('.').map(str::trim).collect();
    if key.contains('=') || segs.iter().any(|s| s.is_empty()) {
        return Err(fail(
            "expected ~KEY (no value): dotted names (and 1-based numbers), none of them empty".into(),
        ));
    }
    let mut path = Vec::new();
    delete_in_table(&mut layer.doc, "the config", &segs, &mut path).map_err(fail)?;
    layer.origins.retain(|k, _| !k.starts_with(&path));
    Ok(())
}

fn delete_in_table(table: &mut Table, name: &str, segs: &[&str], path: &mut Vec<Seg>) -> Result<(), String> {
    let (first, rest) = segs.split_first().expect("a key has a first segment");
    path.push(Seg::Key(first.to_string()));
    if rest.is_empty() {
        return match table.remove(*first) {
            Some(_) => Ok(()),
            None => Err(format!("{name} has no `{first}`: there is nothing to delete")),
        };
    }
    match table.get_mut(*first) {
        Some(slot) => delete_in_value(slot, first, rest, path),
        None => Err(format!("{name} has no `{first}`: there is nothing to delete")),
    }
}

fn delete_in_value(slot: &mut Value, name: &str, segs: &[&str], path: &mut Vec<Seg>) -> Result<(), String> {
    match slot {
        Value::Table(t) => delete_in_table(t, &format!("`{name}`"), segs, path),
        Value::Array(items) => {
            let index = element_index(name, segs[0], items.len())?;
            if segs.len() == 1 {
                return Err(format!(
                    "an element of `{name}` cannot be deleted: set the whole array instead"
                ));
            }
            path.push(Seg::Index(index));
            delete_in_value(&mut items[index], segs[0], &segs[1..], path)
        }
        other => Err(format!(
            "`{name}` holds {} {other}, not a table: there is nothing under it to delete",
            article(other.type_str())
        )),
    }
}

fn set_in_table(table: &mut Table, segs: &[&str], value: Value, path: &mut Vec<Seg>) -> Result<(), String> {
    let (first, rest) = segs.split_first().expect("a key has a first segment");
    path.push(Seg::Key(first.to_string()));
    if rest.is_empty() {
        table.insert(first.to_string(), value);
        return Ok(());
    }
    let slot = table
        .entry(first.to_string())
        .or_insert_with(|| Value::Table(Table::new()));
    set_in_value(slot, first, rest, value, path)
}

fn set_in_value(
    slot: &mut Value,
    name: &str,
    segs: &[&str],
    value: Value,
    path: &mut Vec<Seg>,
) -> Result<(), String> {
    match slot {
        Value::Table(t) => set_in_table(t, segs, value, path),
        Value::Array(items) => {
            let index = element_index(name, segs[0], items.len())?;
            path.push(Seg::Index(index));
            if segs.len() == 1 {
                items[index] = value;
                Ok(())
            } else {
                set_in_value(&mut items[index], segs[0], &segs[1..], value, path)
            }
        }
        other => Err(format!(
            "`{name}` holds {} {other}, not a table: there is nothing under it to set",
            article(other.type_str())
        )),
    }
}

fn article(kind: &str) -> String {
    match kind.chars().next() {
        Some('a' | 'e' | 'i' | 'o' | 'u') => format!("an {kind}"),
        _ => format!("a {kind}"),
    }
}

/// Makes the relative values of registered path keys absolute against the folder of
/// the file that wrote them (the working directory for `--set`).
fn absolutise_paths(table: &mut Table, origins: &Origins, path: &mut Vec<Seg>) {
    let kind = table.get("type").and_then(Value::as_str).map(str::to_string);
    if let Some(kind) = kind {
        for key in registry::path_keys(&kind) {
            path.push(Seg::Key(key.to_string()));
            let dir = match origin_of(origins, path).map(|o| &o.source) {
                Some(Source::File(f)) => f.parent().map(Path::to_path_buf).unwrap_or_default(),
                _ => PathBuf::new(),
            };
            path.pop();
            if let Some(Value::String(p)) = table.get_mut(key)
                && Path::new(p.as_str()).is_relative()
                && let Ok(abs) = std::path::absolute(dir.join(p.as_str()))
                && let Some(text) = abs.to_str()
            {
                *p = text.to_string();
            }
        }
    }
    for (key, value) in table.iter_mut() {
        path.push(Seg::Key(key.clone()));
        match value {
            Value::Table(t) => absolutise_paths(t, origins, path),
            Value::Array(items) => {
                for (i, item) in items.iter_mut().enumerate() {
                    if let Value::Table(t) = item {
                        path.push(Seg::Index(i));
                        absolutise_paths(t, origins, path);
                        path.pop();
                    }
                }
            }
            _ => {}
        }
        path.pop();
    }
}

#[cfg(test)]
mod tests;
