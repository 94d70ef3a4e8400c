//! Who may write a run folder, and when: one writer at a time (an OS file lock that
//! the kernel releases when the holder dies, even by SIGKILL), and a fresh run only
//! into an empty folder unless the user asks to continue (`--resume`) or to replace
//! (`--overwrite`) the run there.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use ebpilco_api::{Error, Result};

use crate::fsutil::io;

/// The lock file's name inside a run folder.
pub const LOCK_FILE: &str = ".lock";

/// How a run treats what is already in its folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// A new run: the folder must be empty or absent.
    Fresh,
    /// Continue the run in the folder after its last complete trial (same config and
    /// seed); a folder without a complete trial starts fresh.
    Resume,
    /// Replace the run in the folder (which must look like a run folder).
    Overwrite,
}

/// The exclusive right to write one run folder, held until dropped.
#[derive(Debug)]
pub struct RunLock {
    // The lock lives as long as this open file description.
    _file: File,
}

impl RunLock {
    /// Creates `dir` if needed and locks it, writing this process's id into the lock
    /// file; a folder another process holds is refused with that process's id.
    pub fn acquire(dir: &Path) -> Result<RunLock> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io(&path))?;
        match file.try_lock() {
            Ok(()) => {
                file.set_len(0).map_err(io(&path))?;
                file.seek(SeekFrom::Start(0)).map_err(io(&path))?;
                writeln!(file, "{}", std::process::id()).map_err(io(&path))?;
                Ok(RunLock { _file: file })
            }
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                // The holder wrote its id right after locking; an unreadable id is still
                // a held lock.
                let _ = file.read_to_string(&mut holder);
                let holder = match holder.trim() {
                    "" => "another process".to_string(),
                    pid => format!("process {pid}"),
                };
                Err(Error::invalid(
                    dir.display().to_string(),
                    format!(
                        "is being written by {holder} (it holds {}); wait for it to finish or choose another --out",
                        path.display()
                    ),
                ))
            }
            Err(TryLockError::Error(e)) => Err(io(&path)(e)),
        }
    }
}

/// What the folder holds besides the lock file, sorted by name.
fn entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let path = entry.map_err(io(dir))?.path();
        if path.file_name().is_some_and(|n| n != LOCK_FILE) {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

fn is_trial_dir(path: &Path) -> bool {
    path.is_dir()
        && path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("trial_"))
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

fn listing(entries: &[PathBuf]) -> String {
    let names: Vec<String> = entries
        .iter()
        .take(4)
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().to_string()))
        .collect();
    let more = if entries.len() > 4 {
        format!(" and {} more", entries.len() - 4)
    } else {
        String::new()
    };
    format!("{}{more}", names.join(", "))
}

/// Prepares the locked folder `dir` for a run started as `start`: a fresh run needs
/// it empty; an overwrite empties a run folder (its `config.toml`, `summary.json`,
/// `trial_NNN` folders and asset copies) and refuses anything else, so a mistyped
/// `--out` never deletes a folder of other files.
pub fn prepare(dir: &Path, start: Start, _lock: &RunLock) -> Result<()> {
    let held = entries(dir)?;
    if held.is_empty() || start == Start::Resume {
        return Ok(());
    }
    if start == Start::Fresh {
        return Err(Error::invalid(
            dir.display().to_string(),
            format!(
                "is not empty (it holds {}); --resume continues the run there (same config and seed), --overwrite replaces it, or choose another --out",
                listing(&held)
            ),
        ));
    }
    let has = |name: &str| held.iter().any(|p| p.file_name().is_some_and(|n| n == name));
    let other_dirs: Vec<PathBuf> = held
        .iter()
        .filter(|p| p.is_dir() && !is_trial_dir(p))
        .cloned()
        .collect();
    if !has("config.toml") || !(has("summary.json") || held.iter().any(|p| is_trial_dir(p))) {
        return Err(Error::invalid(
            dir.display().to_string(),
            format!(
                "does not hold a run (no config.toml with summary.json or trial_NNN folders; it holds {}); --overwrite only replaces a run folder",
                listing(&held)
            ),
        ));
    }
    if !other_dirs.is_empty() {
        return Err(Error::invalid(
            dir.display().to_string(),
            format!(
                "holds folders a run does not write ({}); --overwrite only replaces a run folder",
                listing(&other_dirs)
            ),
        ));
    }
    for path in held {
        if path.is_dir() {
            std::fs::remove_dir_all(&path).map_err(io(&path))?;
        } else {
            std::fs::remove_file(&path).map_err(io(&path))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_refused_until_the_first_lets_go() {
        let dir = tempfile::tempdir().unwrap();
        let first = RunLock::acquire(dir.path()).unwrap();
        let err = RunLock::acquire(dir.path()).unwrap_err().to_string();
        assert!(
            err.contains(&format!("is being written by process {}", std::process::id())),
            "{err}"
        );
        drop(first);
        RunLock::acquire(dir.path()).unwrap();
    }

    #[test]
    fn fresh_needs_an_empty_folder_and_overwrite_a_run_folder() {
        let dir = tempfile::tempdir().unwrap();
        let lock = RunLock::acquire(dir.path()).unwrap();
        prepare(dir.path(), Start::Fresh, &lock).unwrap();
        std::fs::write(dir.path().join("notes.txt"), "mine").unwrap();
        let err = prepare(dir.path(), Start::Fresh, &lock).unwrap_err().to_string();
        assert!(err.contains("is not empty (it holds notes.txt)"), "{err}");
        let err = prepare(dir.path(), Start::Overwrite, &lock)
            .unwrap_err()
            .to_string();
        assert!(err.contains("does not hold a run"), "{err}");
        assert!(dir.path().join("notes.txt").exists());

        std::fs::write(dir.path().join("config.toml"), "seed = 1").unwrap();
        std::fs::create_dir(dir.path().join("trial_000")).unwrap();
        std::fs::create_dir(dir.path().join("data")).unwrap();
        let err = prepare(dir.path(), Start::Overwrite, &lock)
            .unwrap_err()
            .to_string();
        assert!(err.contains("holds folders a run does not write (data)"), "{err}");
        std::fs::remove_dir(dir.path().join("data")).unwrap();
        prepare(dir.path(), Start::Resume, &lock).unwrap();
        assert!(dir.path().join("trial_000").exists(), "resume keeps the run");
        prepare(dir.path(), Start::Overwrite, &lock).unwrap();
        let left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from(LOCK_FILE)]);
    }
}
