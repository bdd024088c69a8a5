//! Build script: the commit the binary is built from, for `robossis --version`
//! (`ROBOSSIS_COMMIT`: `git rev-parse --short=12 HEAD`, or a note that there was none).
//!
//! Written out rather than taken from a crate (vergen, built): one `git` call is all it needs.

use std::path::Path;
use std::process::Command;

fn main() {
    let commit = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "not built from a git checkout".to_string());
    println!("cargo:rustc-env=ROBOSSIS_COMMIT={commit}");
    // Build again when HEAD moves: HEAD itself, and the branch it names.
    let git = Path::new(".git");
    if git.join("HEAD").exists() {
        println!("cargo:rerun-if-changed=.git/HEAD");
        if let Ok(head) = std::fs::read_to_string(git.join("HEAD"))
            && let Some(reference) = head.strip_prefix("ref: ")
            && git.join(reference.trim()).exists()
        {
            println!("cargo:rerun-if-changed=.git/{}", reference.trim());
        }
        // A branch whose ref is packed moves in packed-refs.
        if git.join("packed-refs").exists() {
            println!("cargo:rerun-if-changed=.git/packed-refs");
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
