//! The CityJSON map reader: arbitrary JSON text; objects are routed to the CityJSON parser by forcing
//! `"type": "CityJSON"`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = std::path::Path::new("fuzz.city.json");
    let text = match serde_json::from_str::<serde_json::Value>(text) {
        Ok(serde_json::Value::Object(mut o)) => {
            o.insert("type".into(), "CityJSON".into());
            serde_json::Value::Object(o).to_string()
        }
        _ => text.to_string(),
    };
    let _ = planner::map::Map::parse(path, &text, None);
});
