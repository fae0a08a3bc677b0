//! Map readers on the shared real maps and on bad input: what must load, what must be skipped or refused.

#![allow(clippy::unwrap_used)]

use crate::common;

use planner::map::Map;
use std::path::PathBuf;

#[test]
fn delft_cityjson_loads_all_160_buildings_in_its_projected_frame() {
    let Some(s) = common::shared() else { return };
    let m = Map::load(&s.join("maps/delft.city.json"), None).unwrap();
    assert_eq!(m.buildings.len(), 160, "skipped {:?}", m.skipped);
    let e = m.extent();
    // The buildings cover ~231 x 167 m of the 524 x 328 m file, centred on the local origin; LoD1 heights
    // of a few metres.
    assert!((e[3] - e[0]) > 200.0 && (e[3] - e[0]) < 530.0, "{e:?}");
    assert!(
        (e[0] + e[3]).abs() < 1.0 && (e[1] + e[4]).abs() < 1.0,
        "{e:?}"
    );
    assert!(e[5] > 5.0 && e[5] < 20.0, "{e:?}");
    assert!(
        matches!(m.frame, planner::map::Frame::Projected { ref crs, .. } if crs == "EPSG:7415")
    );
    // Every footprint encloses area and every prism has height (the smallest are sheds).
    assert!(m
        .buildings
        .iter()
        .all(|b| b.footprint.outer_area().abs() > 0.5 && b.z_max - b.z_min > 0.5));
    assert!(m.skipped.not_building > 300);
    // GIS outputs go to lon/lat: the centre of the map lies in Delft (about 52.00 N, 4.37 E).
    let w = m.frame.to_world([0.0, 0.0, 0.0]);
    assert!(
        (4.33..4.40).contains(&w[0]) && (51.98..52.03).contains(&w[1]),
        "{w:?}"
    );
    assert_eq!(m.frame.world_crs(), planner::map::LON_LAT_CRS);
}

#[test]
fn brussels_geojson_skips_points_and_keeps_58_buildings() {
    let Some(s) = common::shared() else { return };
    let m = Map::load(&s.join("maps/brussels_place_saint_jean.geojson"), None).unwrap();
    assert_eq!(
        m.buildings.len()
            + m.skipped.too_few_points
            + m.skipped.self_intersecting
            + m.skipped.bad_height,
        58
    );
    assert!(m.buildings.len() >= 55, "{:?}", m.skipped);
    assert_eq!(m.skipped.not_building, 11);
    let e = m.extent();
    assert!(
        e[0] > -1000.0 && e[3] < 1000.0 && e[3] - e[0] > 50.0,
        "{e:?}"
    );
}

#[test]
fn ny_geojson_reads_string_heights() {
    let Some(s) = common::shared() else { return };
    let m = Map::load(&s.join("maps/ny.geojson"), None).unwrap();
    assert_eq!(m.buildings.len(), 15);
    assert_eq!(m.skipped.height_defaulted, 0);
    assert!(m.buildings.iter().any(|b| (b.z_max - 11.3).abs() < 1e-9));
}

fn write_tmp(name: &str, text: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("cellnav_plan_{}_{name}", std::process::id()));
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_maps_give_errors_or_counted_skips_never_panics() {
    let p = write_tmp(
        "trunc.geojson",
        "{\"type\": \"FeatureCollection\", \"features\": [",
    );
    let e = Map::load(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("not valid JSON") && e.contains("trunc.geojson"),
        "{e}"
    );
    let poly = |coords: &str, h: &str| {
        format!("{{\"type\":\"Feature\",\"properties\":{{\"height\":{h}}},\"geometry\":{{\"type\":\"Polygon\",\"coordinates\":[{coords}]}}}}")
    };
    let good = "[[4.35,50.84],[4.3502,50.84],[4.3502,50.8402],[4.35,50.8402],[4.35,50.84]]";
    let bow = "[[4.35,50.84],[4.3502,50.8402],[4.3502,50.84],[4.35,50.8402],[4.35,50.84]]";
    let two = "[[4.35,50.84],[4.3502,50.84],[4.35,50.84]]";
    let fc = format!(
        "{{\"type\":\"FeatureCollection\",\"features\":[{},{},{},{},{}]}}",
        poly(good, "12"),
        poly(bow, "12"),
        poly(two, "12"),
        poly(good, "\"tall\""),
        poly(good, "null")
    );
    let m = Map::load(&write_tmp("mixed.geojson", &fc), None).unwrap();
    assert_eq!(m.buildings.len(), 2);
    assert_eq!(m.skipped.self_intersecting, 1);
    assert_eq!(m.skipped.too_few_points, 1);
    assert_eq!(m.skipped.bad_height, 1);
    assert_eq!(m.skipped.height_defaulted, 1);
    let cj = "{\"type\":\"CityJSON\",\"version\":\"2.0\",\"transform\":{\"scale\":[1,1,1],\"translate\":[0,0,0]},\"vertices\":[[0,0,\"x\"]],\"CityObjects\":{}}";
    let e = Map::load(&write_tmp("bad.city.json", cj), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("vertex 0"), "{e}");
    let e = Map::load(&write_tmp("other.json", "[1,2]"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a CityJSON"), "{e}");
    let e = Map::load(
        &write_tmp(
            "box.json",
            "{\"boxes\":[{\"min\":[0,0,0],\"max\":[1,1,-1]}]}",
        ),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("box 0"), "{e}");
}
