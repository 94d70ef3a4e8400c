//! Config composition: TOML files whose tables become plugins.
//!
//! Every plugin table carries `type = "Name"` and deserialises through `typetag` into a
//! boxed trait object. Errors always name the file, the line, the table and the key:
//! toml reports errors inside a plugin table at the table's header (typetag buffers
//! the table before the plugin sees it), so [`from_toml_str`] finds the offending key
//! itself by removing one key at a time and watching the error change.
//!
//! Relative paths inside a config (a plant's URDF file, say) are relative to the
//! directory of the config file; plugins resolve them with [`resolve_path`] while
//! they are being deserialised. A config may build on another one (`extends`) and be
//! overridden from the command line; see [`compose`] for how such documents are
//! merged and where their relative paths point.

mod compose;

pub use compose::{Composed, Overrides, compose};

use std::cell::RefCell;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

thread_local! {
    static BASE_DIR: RefCell<Option<PathBuf>> = const { RefCell::new(None) };
}

/// Runs `f` with `dir` as the directory that [`resolve_path`] resolves against.
pub fn with_base_dir<R>(dir: &Path, f: impl FnOnce() -> R) -> R {
    let previous = BASE_DIR.with(|b| b.replace(Some(dir.to_path_buf())));
    let out = f();
    BASE_DIR.with(|b| *b.borrow_mut() = previous);
    out
}

/// `path` made absolute against the base directory of the config being loaded (see
/// [`with_base_dir`]), or against the working directory outside of a config load.
pub fn resolve_path(path: &Path) -> PathBuf {
    if path.is_absolute() {
        return path.to_path_buf();
    }
    BASE_DIR
        .with(|b| b.borrow().clone())
        .map(|dir| dir.join(path))
        .unwrap_or_else(|| path.to_path_buf())
}

/// A config that could not be read or turned into plugins.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The config file the value came from (`<string>` for in-memory sources,
    /// `--set KEY` for a value given on the command line).
    pub file: PathBuf,
    /// 1-based line of the problem, where known.
    pub line: Option<usize>,
    /// The table, as written in the file: `[plant]`, `[[stages]] #2`; empty for the
    /// top level.
    pub table: String,
    /// The key inside the table, where known.
    pub key: Option<String>,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        write!(f, ":")?;
        if !self.table.is_empty() {
            write!(f, " table {}", self.table)?;
        }
        if let Some(key) = &self.key {
            write!(f, " key `{key}`")?;
        }
        if !self.table.is_empty() || self.key.is_some() {
            write!(f, ":")?;
        }
        write!(f, " {}", self.message)
    }
}

impl std::error::Error for ConfigError {}

/// Reads `path` (following its `extends` chain, see [`compose`]) and deserialises it
/// as a `C`, resolving relative paths inside it against the directory of the file
/// that wrote them.
pub fn load<C: DeserializeOwned>(path: &Path) -> Result<C, ConfigError> {
    load_with(path, &Overrides::default())
}

/// [`load`] with command-line overrides (`--plant`, `--set`) applied on top.
pub fn load_with<C: DeserializeOwned>(path: &Path, overrides: &Overrides) -> Result<C, ConfigError> {
    compose(path, overrides)?.deserialize()
}

/// Deserialises TOML source `src` (read from `file`, used in messages) as a `C`.
pub fn from_toml_str<C: DeserializeOwned>(src: &str, file: &Path) -> Result<C, ConfigError> {
    let err = match toml::from_str::<C>(src) {
        Ok(c) => return Ok(c),
        Err(e) => e,
    };
    Err(locate::<C>(src, file, &err))
}

/// One step of a path to a table: a key, or an index (0-based) into an array.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Seg {
    Key(String),
    Index(usize),
}

/// A table header found in the source.
#[derive(Debug, Clone)]
struct Header {
    line: usize,
    path: Vec<Seg>,
    shown: String,
}

fn clean_message(msg: &str) -> String {
    msg.trim().replace('\n', " ")
}

/// Parses the table headers of `src` (`[a.b]` and `[[a]]`), numbering arrays of tables.
fn headers(src: &str) -> Vec<Header> {
    let mut out = Vec::new();
    let mut array_counts: Vec<(String, usize)> = Vec::new();
    for (i, raw) in src.lines().enumerate() {
        let line = raw.trim();
        let (is_array, inner) = if let Some(rest) = line.strip_prefix("[[") {
            match rest.find("]]") {
                Some(end) => (true, &rest[..end]),
                None => continue,
            }
        } else if let Some(rest) = line.strip_prefix('[') {
            match rest.find(']') {
                Some(end) => (false, &rest[..end]),
                None => continue,
            }
        } else {
            continue;
        };
        let keys: Vec<String> = inner
            .split('.')
            .map(|k| k.trim().trim_matches('"').to_string())
            .collect();
        // `[stages.optimizer]` after `[[stages]]` belongs to the latest stage.
        let mut path: Vec<Seg> = Vec::new();
        for (n, key) in keys.iter().enumerate() {
            path.push(Seg::Key(key.clone()));
            let prefix = keys[..=n].join(".");
            let is_parent = n + 1 < keys.len();
            if is_parent && let Some((_, count)) = array_counts.iter().find(|(k, _)| *k == prefix) {
                path.push(Seg::Index(count - 1));
            }
        }
        let shown = if is_array {
            let full = keys.join(".");
            let n = match array_counts.iter_mut().find(|(k, _)| *k == full) {
                Some((_, c)) => {
                    *c += 1;
                    *c - 1
                }
                None => {
                    array_counts.push((full.clone(), 1));
                    0
                }
            };
            path.push(Seg::Index(n));
            format!("[[{full}]] #{}", n + 1)
        } else {
            format!("[{}]", keys.join("."))
        };
        out.push(Header {
            line: i + 1,
            path,
            shown,
        });
    }
    out
}

/// The path of the table whose body holds line `line` (1-based) of `src`; empty at
/// the top level.
fn table_path_at(src: &str, line: usize) -> Vec<Seg> {
    headers(src)
        .into_iter()
        .rev()
        .find(|h| h.line <= line)
        .map(|h| h.path)
        .unwrap_or_default()
}

/// The key written at the start of line `line` (1-based) of `src` (`key = ...`).
fn key_on_line(src: &str, line: usize) -> Option<String> {
    let text = src.lines().nth(line.checked_sub(1)?)?.trim_start();
    if text.starts_with('[') {
        return None;
    }
    let (k, _) = text.split_once('=')?;
    Some(k.trim().trim_matches('"').to_string())
}

fn line_of_offset(src: &str, offset: usize) -> usize {
    src[..offset.min(src.len())].matches('\n').count() + 1
}

/// The key named by serde's standard messages ("unknown field `k`", "missing field `k`").
fn key_in_message(msg: &str) -> Option<String> {
    for pat in ["unknown field `", "missing field `", "duplicate field `"] {
        if let Some(start) = msg.find(pat) {
            let rest = &msg[start + pat.len()..];
            return rest.find('`').map(|end| rest[..end].to_string());
        }
    }
    if msg.contains("unknown variant `") {
        return Some("type".to_string());
    }
    None
}

/// The line of `key = ...` inside the table that starts at `header_line` (1-based).
fn line_of_key(src: &str, header_line: usize, key: &str) -> Option<usize> {
    for (i, raw) in src.lines().enumerate().skip(header_line) {
        let line = raw.trim_start();
        if line.starts_with('[') {
            return None;
        }
        let name = line.split('=').next().unwrap_or("").trim().trim_matches('"');
        if line.contains('=') && name == key {
            return Some(i + 1);
        }
    }
    None
}

fn table_at<'a>(root: &'a mut toml::Table, path: &[Seg]) -> Option<&'a mut toml::Table> {
    let mut value: &mut toml::Value = root.get_mut(match path.first()? {
        Seg::Key(k) => k.as_str(),
        Seg::Index(_) => return None,
    })?;
    for seg in &path[1..] {
        value = match seg {
            Seg::Key(k) => value.as_table_mut()?.get_mut(k.as_str())?,
            Seg::Index(i) => value.as_array_mut()?.get_mut(*i)?,
        };
    }
    value.as_table_mut()
}

/// Finds the key in the table at `path` whose removal changes the error: that key
/// holds the value the plugin rejected.
fn culprit_key<C: DeserializeOwned>(src: &str, path: &[Seg], message: &str) -> Option<String> {
    let mut doc: toml::Table = toml::from_str(src).ok()?;
    let keys: Vec<String> = table_at(&mut doc, path)?.keys().cloned().collect();
    for key in keys.into_iter().filter(|k| k != "type") {
        let mut trial = doc.clone();
        table_at(&mut trial, path)?.remove(&key);
        let text = toml::to_string(&trial).ok()?;
        match toml::from_str::<C>(&text) {
            Ok(_) => return Some(key),
            Err(e) if clean_message(e.message()) != message => return Some(key),
            Err(_) => {}
        }
    }
    None
}

fn locate<C: DeserializeOwned>(src: &str, file: &Path, err: &toml::de::Error) -> ConfigError {
    let message = clean_message(err.message());
    let mut out = ConfigError {
        file: file.to_path_buf(),
        // An empty span at the very start is toml's mark for a missing key of the
        // document itself (a missing table), which has no line.
        line: err
            .span()
            .filter(|s| !(s.start == 0 && s.end == 0))
            .map(|s| line_of_offset(src, s.start)),
        table: String::new(),
        key: key_in_message(&message),
        message: message.clone(),
    };
    out = locate_in_tables::<C>(src, out);
    // Plugins' own checks often start their message with the key; say it once.
    if let Some(key) = &out.key
        && let Some(rest) = out.message.strip_prefix(&format!("{key}: "))
    {
        out.message = rest.to_string();
    }
    out
}

fn locate_in_tables<C: DeserializeOwned>(src: &str, mut out: ConfigError) -> ConfigError {
    let message = out.message.clone();
    let Some(line) = out.line else {
        return out;
    };
    let hs = headers(src);
    let Some(header) = hs.iter().rev().find(|h| h.line <= line).cloned() else {
        // A top-level key: toml's own span is exact.
        if out.key.is_none() {
            out.key = key_on_line(src, line);
        }
        return out;
    };
    out.table = header.shown.clone();
    if header.line == line {
        // The error points at the header: it came from inside a buffered plugin table.
        if out.key.is_none() {
            out.key = culprit_key::<C>(src, &header.path, &message);
        }
        if let Some(key) = &out.key
            && let Some(l) = line_of_key(src, header.line, key)
        {
            out.line = Some(l);
        }
    } else if out.key.is_none() {
        // Error on a key line of a plain table: the key is at the start of that line.
        out.key = key_on_line(src, line);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        mass: f64,
        #[serde(default)]
        length: f64,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Top {
        seed: u64,
        body: Inner,
        #[serde(default)]
        stages: Vec<Inner>,
    }

    fn err(src: &str) -> ConfigError {
        from_toml_str::<Top>(src, Path::new("x.toml")).unwrap_err()
    }

    #[test]
    fn wrong_type_in_plain_table_names_line_and_key() {
        let e = err("seed = 1\n[body]\nmass = \"heavy\"\n");
        assert_eq!(e.line, Some(3), "{e}");
        assert_eq!(e.table, "[body]");
        assert_eq!(e.key.as_deref(), Some("mass"));
        assert!(
            e.to_string().starts_with("x.toml:3: table [body] key `mass`:"),
            "{e}"
        );
    }

    #[test]
    fn unknown_field_and_array_tables_are_numbered() {
        let e = err("seed = 1\n[body]\nmass = 1.0\n[[stages]]\nmass = 1.0\n[[stages]]\nmas = 2.0\n");
        assert_eq!(e.table, "[[stages]] #2", "{e}");
        assert_eq!(e.key.as_deref(), Some("mas"));
        assert_eq!(e.line, Some(7));
    }

    #[test]
    fn top_level_error_has_no_table() {
        let e = err("seed = -1\n[body]\nmass = 1.0\n");
        assert_eq!(e.table, "");
        assert_eq!(e.line, Some(1));
    }

    #[test]
    fn culprit_key_is_found_by_removal() {
        #[derive(Debug, Deserialize)]
        #[allow(dead_code)]
        struct Buffered {
            #[serde(deserialize_with = "reject_big")]
            mass: f64,
        }
        fn reject_big<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
            let v = f64::deserialize(d)?;
            if v > 10.0 {
                return Err(serde::de::Error::custom("too big"));
            }
            Ok(v)
        }
        let src = "[body]\nother = 1\nmass = 11.0\n";
        let path = vec![Seg::Key("body".into())];
        #[derive(Debug, Deserialize)]
        #[allow(dead_code)]
        struct Doc {
            body: Buffered,
        }
        let msg = clean_message(toml::from_str::<Doc>(src).unwrap_err().message());
        assert_eq!(culprit_key::<Doc>(src, &path, &msg).as_deref(), Some("mass"));
    }

    #[test]
    fn relative_paths_resolve_against_base_dir() {
        let p = with_base_dir(Path::new("/cfg/dir"), || resolve_path(Path::new("a.urdf")));
        assert_eq!(p, PathBuf::from("/cfg/dir/a.urdf"));
        assert_eq!(resolve_path(Path::new("a.urdf")), PathBuf::from("a.urdf"));
    }
}
