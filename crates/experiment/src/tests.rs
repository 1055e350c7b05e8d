//! Tests of the experiment commands: grids, shards, Slurm, locks, runs, imports and results.

use std::path::{Path, PathBuf};

// What the test modules use of the experiment command, named once here: they reach it through
// `super::`.
use super::grid::{self, Grid, Shard};
use super::lock::RunLock;
use super::report::{self, Report};
use super::runner::{run_job, run_pool, Outcome, RunContext};
use super::summary::{self, EvalSummary, Summary};
use super::{plots, run_folder, select, stats, ResultsArgs, RunArgs};

mod grids;
mod results;
mod runs;

/// A scratch folder removed when the test ends.
struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn temp_dir(name: &str) -> TempDir {
    let dir = std::env::temp_dir().join(format!(
        "softmanip-experiment-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    TempDir(dir)
}
