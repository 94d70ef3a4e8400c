//! The files a run folder keeps besides its results: copies of the plant's asset
//! files (a URDF, say; [`Plant::asset_files`]), named relatively in its
//! `config.toml`, so that the folder alone rebuilds the run's plant (`apply`,
//! `compare`, `--resume`) wherever it is moved, and holds no absolute path of the
//! machine it ran on.

use std::path::{Path, PathBuf};

use ebpilco_api::{Error, Plant, Result};

use crate::fsutil::write_atomic;

/// One asset: the file it was read from and its name inside the run folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Asset {
    /// The file the plant read.
    pub source: PathBuf,
    /// Its copy's name, relative to the run folder.
    pub name: PathBuf,
}

/// Files of the run folder an asset must not replace.
fn reserved(name: &str) -> bool {
    matches!(
        name,
        "config.toml" | "summary.json" | "summary.md" | "log.txt" | crate::run_folder::LOCK_FILE
    ) || name.starts_with("trial_")
}

/// Names the plant's asset files for a run folder (their own file names, made
/// unique) and makes the plant serialise those names instead of the paths it read.
pub fn relocate(plant: &mut dyn Plant) -> Result<Vec<Asset>> {
    let sources = plant.asset_files();
    let names = names(&sources);
    plant.relocate_assets(&names)?;
    Ok(sources
        .into_iter()
        .zip(names)
        .map(|(source, name)| Asset { source, name })
        .collect())
}

/// Each file's own name, prefixed where it would repeat an earlier one or replace a
/// file of the run.
fn names(sources: &[PathBuf]) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = Vec::new();
    for source in sources {
        let base = source
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "asset".into());
        let mut name = base.clone();
        let mut n = 1;
        while reserved(&name) || out.iter().any(|a| a == Path::new(&name)) {
            n += 1;
            name = format!("asset{n}-{base}");
        }
        out.push(PathBuf::from(name));
    }
    out
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Copies every asset into `out` (read first, then written atomically, so a run
/// started from its own folder's config copies each file onto itself safely).
pub fn write(out: &Path, assets: &[Asset]) -> Result<()> {
    for a in assets {
        write_atomic(&out.join(&a.name), &read(&a.source)?)?;
    }
    Ok(())
}

/// Fails unless `out` holds a copy of every asset as it is now: a resumed run must
/// simulate the plant its finished trials did.
pub fn check_unchanged(out: &Path, assets: &[Asset]) -> Result<()> {
    for a in assets {
        let copy = out.join(&a.name);
        let same = std::fs::read(&copy).is_ok_and(|bytes| bytes == read(&a.source).unwrap_or_default());
        if !same {
            return Err(Error::invalid(
                out.display().to_string(),
                format!(
                    "holds a run of another config: its {} is not the plant's file {} (resume needs the same one)",
                    a.name.display(),
                    a.source.display()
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
    fn names_are_file_names_made_unique() {
        let got = names(&[
            PathBuf::from("/a/robot.urdf"),
            PathBuf::from("/b/robot.urdf"),
            PathBuf::from("/c/config.toml"),
        ]);
        let want: Vec<PathBuf> = ["robot.urdf", "asset2-robot.urdf", "asset2-config.toml"]
            .iter()
            .map(PathBuf::from)
            .collect();
        assert_eq!(got, want);
    }

    #[test]
    fn a_changed_asset_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.urdf");
        std::fs::write(&a, "x").unwrap();
        let assets = vec![Asset {
            source: a.clone(),
            name: "a.urdf".into(),
        }];
        let out = dir.path().join("run");
        std::fs::create_dir_all(&out).unwrap();
        assert!(check_unchanged(&out, &assets).is_err(), "no copy yet");
        write(&out, &assets).unwrap();
        assert_eq!(std::fs::read_to_string(out.join("a.urdf")).unwrap(), "x");
        check_unchanged(&out, &assets).unwrap();
        std::fs::write(&a, "y").unwrap();
        let err = check_unchanged(&out, &assets).unwrap_err().to_string();
        assert!(err.contains("its a.urdf is not the plant's file"), "{err}");
    }
}
