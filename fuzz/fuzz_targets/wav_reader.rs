//! The WAV reader (our own RIFF walker, `auxi` chunk included): arbitrary bytes as `x.wav`.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let d = common::scratch();
    let path = d.join("w.wav");
    if std::fs::write(&path, data).is_ok() {
        common::read_through(&path, None);
    }
});
