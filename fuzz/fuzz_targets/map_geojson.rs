//! The GeoJSON map reader: arbitrary JSON text; objects are routed to the GeoJSON parser by forcing
//! `"type": "FeatureCollection"` when they have `features` (else parsed as they are).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = std::path::Path::new("fuzz.geojson");
    let text = match serde_json::from_str::<serde_json::Value>(text) {
        Ok(serde_json::Value::Object(mut o)) if o.contains_key("features") => {
            o.insert("type".into(), "FeatureCollection".into());
            serde_json::Value::Object(o).to_string()
        }
        _ => text.to_string(),
    };
    let _ = planner::map::Map::parse(path, &text, None);
});
