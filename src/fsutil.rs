//! Output files, written the way careful tools write them: a regular file is replaced
//! atomically (a temporary file beside it, flushed, renamed over it), so an
//! interrupted command never leaves a truncated result; a symlink is written through
//! to its target; a FIFO or device (`/dev/stdout`, `/dev/null`) is streamed to, never
//! replaced; and an output that is one of the command's own inputs is refused.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use ebpilco_api::Error;

/// Maps an I/O error on `path` to the toolkit's error, naming the path.
pub fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Where a write to `path` lands: the end of its chain of symlinks (a dangling link's
/// target included), else `path` itself.
pub fn resolve_output(path: &Path) -> Result<PathBuf, Error> {
    let mut target = path.to_path_buf();
    // A bounded walk: a cycle of links is an error, not a hang.
    for _ in 0..40 {
        match std::fs::symlink_metadata(&target) {
            Ok(meta) if meta.file_type().is_symlink() => {
                let link = std::fs::read_link(&target).map_err(io(&target))?;
                target = match target.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            _ => return Ok(target),
        }
    }
    Err(Error::invalid(
        path.display().to_string(),
        "is a symlink in a cycle of links (or a chain of more than 40); write to a file",
    ))
}

/// A temporary path beside `target`, unique across processes and threads, ending in
/// `ext` (an image backend picks its format from the extension).
fn temp_beside(target: &Path, ext: &str) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    dir.join(format!(".{name}.{}-{n}.tmp{ext}", std::process::id()))
}

/// Writes the file at `path` by letting `produce` write a temporary file beside the
/// destination, then moving it into place (see the module docs: atomic for a
/// regular file, through a symlink, streamed into a FIFO or device). The temporary
/// file is removed when anything fails. `ext` is the temporary file's extension.
pub fn write_with<E: From<Error>>(
    path: &Path,
    ext: &str,
    produce: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    check_output_folder(path)?;
    let target = resolve_output(path)?;
    let special = match std::fs::metadata(&target) {
        Ok(meta) if meta.is_dir() => {
            return Err(Error::invalid(
                path.display().to_string(),
                "is a folder; the output must be a file path",
            )
            .into());
        }
        Ok(meta) => !meta.is_file(),
        Err(_) => false,
    };
    let tmp = temp_beside(&target, ext);
    let result = produce(&tmp).and_then(|()| {
        if special {
            // Stream into the FIFO or device; replacing it would destroy it.
            let bytes = std::fs::read(&tmp).map_err(io(&tmp))?;
            let mut sink = std::fs::OpenOptions::new()
                .write(true)
                .open(&target)
                .map_err(io(&target))?;
            sink.write_all(&bytes).map_err(io(&target))?;
            sink.flush().map_err(io(&target))?;
            std::fs::remove_file(&tmp).map_err(io(&tmp))?;
        } else {
            std::fs::rename(&tmp, &target).map_err(io(&target))?;
        }
        Ok(())
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Refuses an output path whose folder does not exist (or is not a folder), naming
/// both: a command can check this before its work, not only when it writes.
pub fn check_output_folder(path: &Path) -> Result<(), Error> {
    let target = resolve_output(path)?;
    let folder = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => return Ok(()),
    };
    if folder.is_dir() {
        return Ok(());
    }
    let what = if folder.exists() {
        "is not a folder"
    } else {
        "does not exist"
    };
    Err(Error::invalid(
        path.display().to_string(),
        format!(
            "cannot be written: its folder {} {what}; create it first",
            folder.display()
        ),
    ))
}

/// Writes `bytes` to `path` (see [`write_with`]): readers of a regular file see the
/// old file or the new one, never a partial one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    write_with(path, "", |tmp| {
        let mut file = std::fs::File::create(tmp).map_err(io(tmp))?;
        file.write_all(bytes).map_err(io(tmp))?;
        file.sync_all().map_err(io(tmp))
    })
}

/// The same file (device and inode on Unix; the resolved path elsewhere).
fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        #[cfg(unix)]
        (Ok(x), Ok(y)) => {
            use std::os::unix::fs::MetadataExt;
            x.dev() == y.dev() && x.ino() == y.ino()
        }
        #[cfg(not(unix))]
        (Ok(_), Ok(_)) => std::fs::canonicalize(a).ok() == std::fs::canonicalize(b).ok(),
        _ => false,
    }
}

/// Refuses an output path that is one of the command's inputs (by file identity, so
/// a link or another spelling of the same file counts): writing it would destroy the
/// input. `inputs` pairs each input with the option that named it.
pub fn refuse_input(out: &Path, inputs: &[(&str, &Path)]) -> Result<(), Error> {
    for (option, input) in inputs {
        if same_file(out, input) {
            return Err(Error::invalid(
                out.display().to_string(),
                format!(
                    "is also the command's input ({option} {}); writing it would destroy that input, so choose another output path",
                    input.display()
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_symlink_is_written_through_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("real.csv");
        std::fs::write(&target, "old").unwrap();
        let link = dir.path().join("link.csv");
        std::os::unix::fs::symlink("real.csv", &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        // A dangling link creates its target.
        let dangling = dir.path().join("dangling.csv");
        std::os::unix::fs::symlink("made.csv", &dangling).unwrap();
        write_atomic(&dangling, b"made").unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.path().join("made.csv")).unwrap(),
            "made"
        );
        // A cycle is an error, not a hang.
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        std::os::unix::fs::symlink("b", &a).unwrap();
        std::os::unix::fs::symlink("a", &b).unwrap();
        assert!(write_atomic(&a, b"x").unwrap_err().to_string().contains("cycle"));
    }

    #[test]
    fn a_device_is_streamed_to_and_a_folder_refused() {
        write_atomic(Path::new("/dev/null"), b"gone").unwrap();
        let meta = std::fs::metadata("/dev/null").unwrap();
        assert!(!meta.is_file(), "/dev/null must stay a device");
        let dir = tempfile::tempdir().unwrap();
        let err = write_atomic(dir.path(), b"x").unwrap_err().to_string();
        assert!(err.contains("is a folder"), "{err}");
    }

    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.png");
        let result: Result<(), Error> = write_with(&out, ".png", |tmp| {
            std::fs::write(tmp, "partial").unwrap();
            Err(Error::invalid("plot", "failed"))
        });
        assert!(result.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn an_output_in_a_missing_folder_names_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("missing/plan.csv");
        let err = write_atomic(&out, b"x").unwrap_err().to_string();
        assert!(
            err.contains("cannot be written: its folder") && err.contains("missing does not exist"),
            "{err}"
        );
        assert!(
            !err.contains(".plan.csv."),
            "the temporary file is not the user's business: {err}"
        );
        std::fs::write(dir.path().join("file"), "x").unwrap();
        let err = check_output_folder(&dir.path().join("file/plan.csv"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("file is not a folder"), "{err}");
        check_output_folder(Path::new("plan.csv")).unwrap();
    }

    #[test]
    fn an_output_that_is_an_input_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data.csv");
        std::fs::write(&data, "x").unwrap();
        let other = dir.path().join("sub/../data.csv");
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let err = refuse_input(&other, &[("--data", &data)])
            .unwrap_err()
            .to_string();
        assert!(err.contains("is also the command's input (--data"), "{err}");
        refuse_input(&dir.path().join("new.json"), &[("--data", &data)]).unwrap();
    }
}
