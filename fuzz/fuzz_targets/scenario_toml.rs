//! The replay's scenario reader: arbitrary text as scenario TOML, parsed and validated (inline maps built;
//! map files resolve against a directory that does not exist, so they fail cleanly).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(file) = cellnav::replay::scenario::parse(text, "fuzz.toml") {
        let _ = cellnav::replay::scenario::Scenario::from_file(
            file,
            std::path::Path::new("/nonexistent-cellnav-fuzz"),
        );
    }
});
