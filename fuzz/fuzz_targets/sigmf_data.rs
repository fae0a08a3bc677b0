//! The SigMF sample decoders: arbitrary bytes as the data file of a valid meta, the datatype picked
//! by the first byte (odd lengths, NaN and Inf patterns included).
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

const TYPES: [&str; 8] = [
    "cf32_le", "cf32_be", "cf64_le", "cf64_be", "ci16_le", "ci16_be", "ci8", "cu8",
];

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else {
        return;
    };
    let d = common::scratch();
    let meta = d.join("d.sigmf-meta");
    let dt = TYPES[sel as usize % TYPES.len()];
    let m = format!(
        r#"{{"global": {{"core:datatype": "{dt}", "core:sample_rate": 1920000, "core:version": "1.0.0"}},
            "captures": [{{"core:sample_start": 0, "core:frequency": 1.955e9}}], "annotations": []}}"#
    );
    if std::fs::write(&meta, m).is_ok() && std::fs::write(d.join("d.sigmf-data"), rest).is_ok() {
        common::read_through(&meta, None);
    }
});
