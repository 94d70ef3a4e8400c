//! A registry of plugin types with a summary and an example table each.
//!
//! `typetag` keeps its own registry private, so every plugin also submits a
//! [`PluginInfo`] with [`register_plugin!`]. `ebpilco plugins` lists them, and the root
//! crate's tests deserialise every example, which proves that each registered type is
//! linked into the binaries and that its example stays valid.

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

/// Registers a plugin type for `ebpilco plugins` and the example test.
///
/// ```ignore
/// ebpilco_api::register_plugin!(PluginInfo {
///     kind: "plant",
///     name: "CartPoleOde",
///     summary: "the MC-PILCO cart-pole as an ODE",
///     example: "type = \"CartPoleOde\"",
/// });
/// ```
#[macro_export]
macro_rules! register_plugin {
    ($info:expr) => {
        $crate::inventory::submit! { $info }
    };
}

/// The `type = "..."` name of a plugin object, read from its serialised form
/// (`typetag` writes it as the `type` key).
pub fn type_name_of<T: serde::Serialize + ?Sized>(plugin: &T) -> String {
    serde_json::to_value(plugin)
        .ok()
        .and_then(|v| v.get("type").and_then(|t| t.as_str()).map(str::to_string))
        .unwrap_or_else(|| "?".to_string())
}
