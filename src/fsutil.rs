//! File helpers: atomic writes, so that an interrupted run never leaves a truncated
//! result behind.

use std::io::Write;
use std::path::Path;

use ebpilco_api::Error;

/// Writes `bytes` to `path` atomically: to a temporary file beside it, flushed to
/// disk, then renamed over `path`. Readers see the old file or the new one, never a
/// partial one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let mut file = std::fs::File::create(&tmp).map_err(io)?;
    file.write_all(bytes).map_err(io)?;
    file.sync_all().map_err(io)?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(io)
}
