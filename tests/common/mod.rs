//! Helpers shared by the integration tests: run the `ebpilco` binary and read its
//! output.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `ebpilco ARGS` in the workspace root.
pub fn ebpilco(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ebpilco"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

/// Standard output of a run that must succeed.
pub fn stdout(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

/// Standard error of a run that must fail.
pub fn stderr(out: &Output) -> String {
    assert!(
        !out.status.success(),
        "unexpectedly succeeded: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8(out.stderr.clone()).unwrap()
}

/// Writes `text` to `dir/name`.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// What a cart-pole experiment needs besides its plant and model: the report cost,
/// the success criterion and one stage (append it to a config under test).
pub const CARTPOLE_TASK: &str = "
[report_cost]
type = \"TipCost\"
point = \"tip\"
target = [0.0, 0.0, 3.141592653589793, 0.0]
width = 0.25

[success]
window = 1.0
[[success.conditions]]
state = \"p\"
target = 0.0
tolerance = 0.1
[[success.conditions]]
state = \"theta\"
target_deg = 180.0
tolerance_deg = 10.0

[[stages]]
type = \"RandomExploration\"
trials = 1
";
