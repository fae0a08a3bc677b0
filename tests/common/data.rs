//! Where the external test data lives: the workspace root and `../shared` beside it, found from any
//! crate of the workspace (each test binary and the benches include this one file).

use std::path::{Path, PathBuf};

/// The workspace root (the directory whose Cargo.toml has `[workspace]`).
pub fn workspace_root() -> PathBuf {
    let mut dir = Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf();
    loop {
        let toml = std::fs::read_to_string(dir.join("Cargo.toml")).unwrap_or_default();
        if toml.contains("[workspace]") || !dir.pop() {
            return dir;
        }
    }
}

/// `../shared` beside the workspace, or None after printing "skipped: ../shared not found".
/// With CELLNAV_REQUIRE_SHARED set (CI), a missing `../shared` fails the test instead.
pub fn shared() -> Option<PathBuf> {
    let s = workspace_root().join("..").join("shared");
    if s.join("vectors").is_dir() && s.join("maps").is_dir() {
        return Some(s);
    }
    assert!(
        std::env::var_os("CELLNAV_REQUIRE_SHARED").is_none(),
        "../shared not found beside the workspace, and CELLNAV_REQUIRE_SHARED is set"
    );
    println!("skipped: ../shared not found");
    None
}
