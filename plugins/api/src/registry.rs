//! A registry of plugin types with a summary and an example table each.
//!
//! `typetag` keeps its own registry private, so a plugin is registered with the
//! [`plugin`](crate::plugin) attribute on its trait impl, which does both: typetag's
//! registration (a config's `type = "Name"`) and a [`PluginInfo`] with its summary and
//! example. `ebpilco plugins` lists them, and the root crate's tests deserialise every
//! example, which proves that each registered type is linked into the binaries and
//! that its example stays valid.
//!
//! ```ignore
//! #[ebpilco_api::plugin(
//!     summary = "the MC-PILCO cart-pole as an ODE",
//!     example = "type = \"CartPoleOde\"\n",
//! )]
//! impl Plant for CartPoleOde { /* … */ }
//! ```

/// Description of one registered plugin type.
#[derive(Debug, Clone, Copy)]
pub struct PluginInfo {
    /// The trait it implements, as the config table calls it (`"plant"`, ...).
    pub kind: &'static str,
    /// The `type = "..."` name.
    pub name: &'static str,
    /// One line on what it is.
    pub summary: &'static str,
    /// The body of a TOML table (without header, `type` line included) that builds it.
    /// Relative paths in it are relative to the workspace root.
    pub example: &'static str,
}

inventory::collect!(PluginInfo);

/// All registered plugins, sorted by kind, then name.
pub fn registered() -> Vec<&'static PluginInfo> {
    let mut all: Vec<_> = inventory::iter::<PluginInfo>.into_iter().collect();
    all.sort_by_key(|p| (p.kind, p.name));
    all
}

/// The keys of a plugin's table that hold file paths (a plant's URDF, say).
///
/// A relative path in a config is relative to the file that wrote it. When configs
/// are composed (`extends`, `--plant`, `--set`, see [`crate::config::compose`]) the
/// value may come from a file in another folder, or from the command line (relative
/// to the working directory); the composer makes the relative values of these keys
/// absolute against their own origin before the plugin sees them. The
/// [`plugin`](crate::plugin) attribute registers them: `path_keys = ["urdf"]`.
#[derive(Debug, Clone, Copy)]
pub struct PathKeys {
    /// The `type = "..."` name of the plugin.
    pub name: &'static str,
    /// Its top-level keys whose values are paths.
    pub keys: &'static [&'static str],
}

inventory::collect!(PathKeys);

/// The path-valued keys registered for plugin type `name` (none for most plugins).
pub fn path_keys(name: &str) -> Vec<&'static str> {
    inventory::iter::<PathKeys>
        .into_iter()
        .filter(|p| p.name == name)
        .flat_map(|p| p.keys.iter().copied())
        .collect()
}

/// The `type = "..."` name of a plugin object, read from its serialised form
/// (`typetag` writes it as the `type` key).
pub fn type_name_of<T: serde::Serialize + ?Sized>(plugin: &T) -> String {
    serde_json::to_value(plugin)
        .ok()
        .and_then(|v| v.get("type").and_then(|t| t.as_str()).map(str::to_string))
        .unwrap_or_else(|| "?".to_string())
}
