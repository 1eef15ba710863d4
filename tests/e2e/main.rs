//! End-to-end tests: the built binaries driven as a user would.
//!
//! These tests run the `fruitdem-sim` binary from the same target directory as this test
//! (`target/<profile>/fruitdem-sim`). `cargo test --workspace` builds it; when testing this
//! crate alone, build it first with `cargo build --profile test -p fruitdem-sim`.
//!
//! Modules:
//! - `interrupt`: SIGINT/SIGTERM during a long run leaves a valid log whose RunSummary says
//!   interrupted; exit code 130.
//! - `layout`: each Foxglove layout names only topics, frames and fields its log format holds.
//! - `rerun`: the scenario recorded in a log has the overrides and re-runs byte-identically.
mod interrupt;
mod layout;
mod rerun;

use std::path::{Path, PathBuf};
use std::process::Command;

/// Path of a workspace binary next to this test executable.
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    // target/<profile>/deps/e2e-<hash> → target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("test executable lives in target/<profile>/deps");
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} not found: build it first (`cargo test --workspace` does, or \
         `cargo build --profile test -p fruitdem-sim`)",
        path.display()
    );
    path
}

/// Run `fruitdem-sim` with `args` in `dir` and require exit code 0 (its stderr in the message).
pub fn run_sim(dir: &Path, args: &[&str]) {
    let o = Command::new(workspace_bin("fruitdem-sim"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("fruitdem-sim starts");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}
