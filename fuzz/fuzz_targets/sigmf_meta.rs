//! The SigMF metadata parser: arbitrary bytes as `x.sigmf-meta` beside a small valid data file.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let d = common::scratch();
    let meta = d.join("m.sigmf-meta");
    let _ = std::fs::write(d.join("m.sigmf-data"), [0u8; 64]);
    if std::fs::write(&meta, data).is_ok() {
        common::read_through(&meta, None);
    }
});
