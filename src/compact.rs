//! The compact form of a finished run folder, what `repeat --keep final` leaves:
//! everything the results need and nothing a resume needs.
//!
//! A run is a function of its config and seed, so what a resume reads (each
//! trial's `state.json`, `rollout.json` and `metrics.json`, whose entries
//! `summary.json` holds too) and the files of the trials before the last are
//! dropped; running the seed again regenerates them. Kept: `config.toml`,
//! `summary.json`, `log.txt`, the plant's file copies, and the final trial's
//! `trajectory.csv`, `policy.json` and `model.json` (what `apply` and the trajectory
//! figures of `compare` read; the two JSON files rewritten without indentation if a
//! run wrote them indented). The model is the bulk of a compact folder (its GP
//! training sets); a folder compacted without it still replays and aggregates, and
//! `compare` names its trajectory figure as skipped.
//!
//! A compacted folder stays a finished run: its `summary.json` lists every trial,
//! which is the completion marker `repeat` (skips the seed) and `run --resume`
//! (reports the run finished, writes nothing) honour.

use std::path::Path;

use anyhow::{Context, Result, bail};

use crate::fsutil::write_atomic;
use crate::run_folder::RunLock;
use crate::stats::discover;

/// The final trial's files that are kept.
const FINAL_FILES: [&str; 3] = ["trajectory.csv", "policy.json", "model.json"];
/// Of those, the JSON files stored without indentation.
const FINAL_JSON: [&str; 2] = ["policy.json", "model.json"];

/// What compacting a folder removed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Compacted {
    /// Files deleted.
    pub files: usize,
    /// Their size in bytes.
    pub bytes: u64,
}

/// Compacts the finished run in `dir` (see the module documentation), holding its
/// lock; the final trial's `model.json` goes too unless `keep_model`. A folder
/// compacted before loses nothing more. Refuses a run that has not finished every
/// trial (its resume state is still needed).
pub fn compact(dir: &Path, keep_model: bool) -> Result<Compacted> {
    let run = discover::read_run(dir)?;
    if !run.is_complete() {
        bail!(
            "{}: the run has finished {} of {} trials; only a finished run can be compacted \
             (finish it with `ebpilco run --resume` first)",
            dir.display(),
            run.trials.len(),
            run.expected_trials
        );
    }
    let _lock = RunLock::acquire(dir)?;
    let mut done = Compacted::default();
    for t in 0..run.expected_trials {
        let trial = dir.join(format!("trial_{t:03}"));
        let last = t + 1 == run.expected_trials;
        if !trial.exists() {
            // A clone of a compacted folder: git keeps no empty trial folders.
            continue;
        }
        let entries =
            std::fs::read_dir(&trial).with_context(|| format!("{}: cannot list", trial.display()))?;
        for entry in entries {
            let file = entry
                .with_context(|| format!("{}: cannot list", trial.display()))?
                .path();
            let name = file.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            let kept = last && FINAL_FILES.contains(&name) && (keep_model || name != "model.json");
            if !file.is_file() || kept {
                continue;
            }
            let size = std::fs::metadata(&file).map_or(0, |m| m.len());
            std::fs::remove_file(&file).with_context(|| format!("{}: cannot delete", file.display()))?;
            done.files += 1;
            done.bytes += size;
        }
        if last {
            for name in FINAL_JSON {
                done.bytes += unindent(&trial.join(name))?;
            }
        }
    }
    Ok(done)
}

/// Rewrites the JSON file `file` (if there is one) without the whitespace between
/// its tokens, so every key and number stays as written; returns the bytes saved.
fn unindent(file: &Path) -> Result<u64> {
    let Ok(text) = std::fs::read_to_string(file) else {
        return Ok(0);
    };
    let compact = strip_whitespace(&text);
    serde_json::from_str::<serde::de::IgnoredAny>(&compact)
        .with_context(|| format!("{}: not JSON", file.display()))?;
    if compact.len() >= text.len() {
        return Ok(0);
    }
    write_atomic(file, compact.as_bytes())?;
    Ok((text.len() - compact.len()) as u64)
}

/// `text` without the whitespace outside its strings.
fn strip_whitespace(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let (mut in_string, mut escaped) = (false, false);
    for c in text.chars() {
        if in_string {
            in_string = escaped || c != '"';
            escaped = !escaped && c == '\\';
        } else if c == '"' {
            in_string = true;
        } else if c.is_ascii_whitespace() {
            continue;
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whitespace inside strings, escaped quotes and key order survive.
    #[test]
    fn stripping_keeps_strings_and_order() {
        let text = "{\n  \"type\": \"A b\",\n  \"q\": \"say \\\" x \",\n  \"v\": [1.5e-7, 2]\n}";
        assert_eq!(
            strip_whitespace(text),
            "{\"type\":\"A b\",\"q\":\"say \\\" x \",\"v\":[1.5e-7,2]}"
        );
    }
}
