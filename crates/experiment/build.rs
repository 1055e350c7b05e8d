// The experiment crate's build script: libtorch's rpath (shared with every tch crate) and the
// commit the build comes from, which every run summary records.
use std::path::Path;
use std::process::Command;

#[path = "../../scripts/libtorch-rpath.rs"]
mod libtorch_rpath;

fn main() {
    libtorch_rpath::main();
    build_commit();
}

/// The commit a binary is built from, for run summaries: a copy of the binary that trains a
/// grid for hours while the tree moves on still names the code that trained. `-dirty` when
/// tracked files differed from it at build time; `unknown` outside git.
fn build_commit() {
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .and_then(|o| String::from_utf8(o.stdout).ok())
            .map(|s| s.trim().to_owned())
    };
    let commit = match git(&["rev-parse", "HEAD"]) {
        Some(head) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{head}-dirty")
            } else {
                head
            }
        }
        None => "unknown".to_owned(),
    };
    println!("cargo:rustc-env=SOFTMANIP_BUILD_COMMIT={commit}");
    // Rerun when HEAD moves (a commit or a checkout) or the workspace's sources change (dirty or
    // not); only existing paths, since a missing one would rerun this script on every build.
    for path in ["src", "nodes", "crates", "msgs", "Cargo.toml", "Cargo.lock"] {
        let path = Path::new("../..").join(path);
        if path.exists() {
            println!("cargo:rerun-if-changed={}", path.display());
        }
    }
    if let Some(git_dir) = git(&["rev-parse", "--git-common-dir"]) {
        for path in ["HEAD", "refs/heads", "packed-refs"] {
            let p = std::path::Path::new(&git_dir).join(path);
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        let head = std::path::Path::new(&dir).join("HEAD");
        if head.exists() {
            println!("cargo:rerun-if-changed={}", head.display());
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
