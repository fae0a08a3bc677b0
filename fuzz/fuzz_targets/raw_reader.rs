//! The raw UHD-file reader (`--format --rate`): arbitrary bytes, the format picked by the first byte.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else {
        return;
    };
    let formats = ["sc16", "fc32", "fc64", "sc8", "cu8"];
    let Ok(format) = receiver::iq::Datatype::parse_raw(formats[sel as usize % formats.len()])
    else {
        return;
    };
    let d = common::scratch();
    let path = d.join("r.dat");
    let opts = receiver::iq::RawOptions {
        format,
        sample_rate: 1.92e6,
        center_frequency: None,
    };
    if std::fs::write(&path, rest).is_ok() {
        common::read_through(&path, Some(&opts));
    }
});
