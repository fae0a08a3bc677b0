//! The replay over a real map with several towers (issue 8 item 6): `scenarios/brussels.toml`, OpenStreetMap
//! buildings of Place Saint-Jean (../shared/maps), five towers, a street-level crossing, the GNSS sky from
//! the map. The planned route must beat the shortest one, and the sky model must see the streets: fewer
//! satellites and wall-reflected (NLOS) ones in them.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

mod common;

use std::process::Command;

#[test]
fn brussels_planned_route_beats_the_street_level_shortest_route() {
    let Some(_) = common::shared() else { return };
    let scenario = common::workspace_root().join("scenarios/brussels.toml");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bru");
    let o = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args([
            "replay",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--runs", "4", "--signal-runs", "0"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let p = &v["paths"];
    let f = |r: &str, k: &str| p[r][k].as_f64().unwrap();
    println!(
        "brussels, 4 runs: RMSE {:.2} -> {:.2} m, max {:.2} -> {:.2} m, reduction {} / {} %",
        f("shortest", "rmse_2d_m"),
        f("planned", "rmse_2d_m"),
        f("shortest", "max_error_2d_m"),
        f("planned", "max_error_2d_m"),
        v["reduction_pct"]["rmse_2d"],
        v["reduction_pct"]["max_error_2d"]
    );
    assert!(v["reduction_pct"]["rmse_2d"].as_f64().unwrap() > 0.0);
    assert!(v["reduction_pct"]["max_error_2d"].as_f64().unwrap() > 0.0);
    // The planned route keeps the paper's length bound.
    assert!(v["planned_over_shortest_length"].as_f64().unwrap() <= 1.5);
    // The street-level route loses GNSS fixes where the buildings leave fewer than four satellites;
    // the planned one, higher up, sees more of the sky.
    let g = |r: &str| {
        v["channel"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["route"] == r)
            .unwrap()["gnss"]
            .clone()
    };
    let (gs, gp) = (g("shortest"), g("planned"));
    println!("gnss shortest {gs}\ngnss planned {gp}");
    assert_eq!(gs["sky"], "map");
    assert!(gs["outages"].as_u64().unwrap() > gp["outages"].as_u64().unwrap());
    // In the street the walls send blocked satellites by reflection (NLOS): tracked, they bias the fix by
    // metres (tens at worst); above the roofs the planned route sees none.
    let num = |x: &serde_json::Value, k: &str| x[k].as_f64().unwrap();
    assert!(num(&gs, "mean_nlos_satellites") > 0.1, "{gs}");
    assert!(num(&gs, "reflection_error_h_max_m") > 10.0, "{gs}");
    assert!(num(&gp, "reflection_error_h_max_m") < 1.0, "{gp}");
}
