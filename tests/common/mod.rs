//! Helpers shared by the integration tests and benchmarks: where the external test data lives, and
//! fixtures several of them use.
#![allow(dead_code)]

mod data;
mod delft;
pub mod pyenv;

// Each test binary and bench that includes this module uses some of these.
#[allow(unused_imports)]
pub use data::{shared, workspace_root};
#[allow(unused_imports)]
pub use delft::delft_towers;

use std::io::{BufRead, BufReader};
use std::process::Child;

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
