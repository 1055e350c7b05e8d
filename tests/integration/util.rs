//! Helpers shared by the integration tests.

use std::path::PathBuf;
use std::process::{Command, Output};

/// The workspace root (where `Cargo.toml` of the `softmanip` package lives).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A file under `tests/data/`.
pub fn data(rel: &str) -> PathBuf {
    root().join("tests/data").join(rel)
}

/// Runs the `softmanip` binary built for these tests.
pub fn softmanip(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run softmanip")
}

/// A fresh scratch directory under the target directory, removed first if it exists.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}
