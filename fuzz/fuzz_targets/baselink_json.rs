//! The base link's JSON lines: arbitrary text, line by line, as a UAV receives it from `cellnav base`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    for line in text.lines() {
        if let Ok(l) = cellnav::pipeline::base_link::BaseLine::parse(line) {
            let _ = l.row();
            let _ = l.to_line();
        }
    }
});
