//! Records the commit the trainer (and the `radar` binary, which takes it from here) was built
//! from (RADAR_COMMIT), so every policy and report they write can name it. "unknown" outside a
//! git checkout; a "-dirty" suffix when the work tree had uncommitted changes.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    // A commit moves HEAD or a branch ref; a dirty tree shows as a changed tracked file. Not
    // `.git/index`: read-only git commands (`git status`) rewrite it, and a rebuild mid-test
    // would relink the binary under the tests running it.
    for path in [".git/HEAD", ".git/refs/heads", ".git/packed-refs"]
        .into_iter()
        .chain(["Cargo.toml", "Cargo.lock", "src", "nodes", "msgs", "params"])
    {
        // Only paths that exist: cargo reruns a build script on every build while one of its
        // paths is missing (`.git/packed-refs` often is), and that relink would do the same.
        let rel = format!("../../{path}");
        if std::path::Path::new(&rel).exists() {
            println!("cargo:rerun-if-changed={rel}");
        }
    }
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let suffix = if dirty { "-dirty" } else { "" };
    println!("cargo:rustc-env=RADAR_COMMIT={commit}{suffix}");
}
