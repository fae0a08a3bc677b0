//! Helpers shared by the integration tests and benchmarks: where the external test data lives, and
//! fixtures several of them use.
#![allow(dead_code)]

pub mod pyenv;
pub mod sim_flight;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::Child;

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

/// The address a listener child (`serve`, `base`, a fake server) prints first on its stdout as
/// `listening on ADDR`; its stdout is taken.
pub fn listening_addr(child: &mut Child) -> String {
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("reads");
    line.trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("no listening line: {line:?}"))
        .to_string()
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

/// Six towers around the Delft buildings (local frame), used by the Delft tests and the benchmark.
pub fn delft_towers() -> Vec<planner::table::Transmitter> {
    [
        [-150.0, -110.0, 30.0],
        [150.0, -110.0, 28.0],
        [150.0, 110.0, 32.0],
        [-150.0, 110.0, 26.0],
        [0.0, -130.0, 35.0],
        [0.0, 130.0, 30.0],
    ]
    .iter()
    .enumerate()
    .map(|(i, p)| planner::table::Transmitter {
        pci: 10 + i as u16,
        pos: *p,
    })
    .collect()
}
