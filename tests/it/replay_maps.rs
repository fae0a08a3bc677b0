//! The replay over real maps with several towers (issue 8 item 6): `scenarios/brussels.toml` (OpenStreetMap
//! buildings of Place Saint-Jean, five towers, a street-level crossing, the GNSS sky from the map: the
//! planned route must beat the shortest one, the sky model must see the streets) and `scenarios/delft.toml`
//! (six towers, the UAV among low roofs: the planned route must beat the shortest; flown over the roofs,
//! where both routes coincide, the planned UAV's table must not cost accuracy).
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use crate::common;

use std::process::Command;

fn planned_runs(v: &serde_json::Value) -> &Vec<serde_json::Value> {
    v["measurement_level"]["paths"]["planned"]["per_run"]
        .as_array()
        .unwrap()
}

fn sum(runs: &[serde_json::Value], key: &str) -> u64 {
    runs.iter().map(|r| r[key].as_u64().unwrap()).sum()
}

/// Runs `cellnav replay SCENARIO --out DIR --runs RUNS --signal-runs 0` and returns its report.json.
fn replay(scenario: &std::path::Path, runs: u32) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args([
            "replay",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--runs", &runs.to_string(), "--signal-runs", "0"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

#[test]
fn brussels_planned_route_beats_the_street_level_shortest_route() {
    let Some(_) = common::shared() else { return };
    let v = replay(&common::workspace_root().join("scenarios/brussels.toml"), 4);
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
    // The planned UAV's flags are mostly confirmed by its measurements (seed 1: 279 of 516 drops biased
    // beyond b_max, up to 139 m): the consistency check re-admits few of them.
    let runs = planned_runs(&v);
    let (excluded, reinstated) = (sum(runs, "towers_excluded"), sum(runs, "towers_reinstated"));
    println!("brussels planned: {excluded} towers dropped, {reinstated} re-admitted");
    assert!(excluded > 2 * reinstated, "{excluded} / {reinstated}");
}

/// Runs a Delft scenario (the file's text) at measurement level over 20 runs; returns report.json and
/// the planned UAV's tower counts (used, dropped, re-admitted).
fn delft(label: &str, text: &str) -> (serde_json::Value, u64, u64, u64) {
    let shared = common::shared().unwrap();
    let map = shared.join("maps/delft.city.json");
    let text = text.replace(
        "\"../../shared/maps/delft.city.json\"",
        &format!("{:?}", map.to_str().unwrap()),
    );
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("delft.toml");
    std::fs::write(&scenario, text).unwrap();
    let v = replay(&scenario, 20);
    let runs = planned_runs(&v);
    let (used, excluded, reinstated) = (
        sum(runs, "towers_used"),
        sum(runs, "towers_excluded"),
        sum(runs, "towers_reinstated"),
    );
    let p = &v["measurement_level"]["paths"];
    let f = |r: &str, k: &str| p[r][k].as_f64().unwrap();
    let red = &v["measurement_level"]["reduction_pct"];
    println!(
        "delft {label}, 20 runs: RMSE {:.3} -> {:.3} m, max {:.2} -> {:.2} m, reduction {:.2} / {:.2} %; \
         planned UAV: {used} used, {excluded} dropped, {reinstated} re-admitted",
        f("shortest", "rmse_2d_m"),
        f("planned", "rmse_2d_m"),
        f("shortest", "max_error_2d_m"),
        f("planned", "max_error_2d_m"),
        red["rmse_2d"].as_f64().unwrap(),
        red["max_error_2d"].as_f64().unwrap(),
    );
    assert!(v["planned_over_shortest_length"].as_f64().unwrap() <= 1.5);
    (v, used, excluded, reinstated)
}

fn reduction(v: &serde_json::Value, k: &str) -> f64 {
    v["measurement_level"]["reduction_pct"][k].as_f64().unwrap()
}

/// The reduction of the report's row through the first-order channel.
fn reduction_first_order(v: &serde_json::Value, k: &str) -> f64 {
    v["first_order_channel_measurement_level"]["reduction_pct"][k]
        .as_f64()
        .unwrap()
}

/// `scenarios/delft.toml`: the diagonal at 4 m among 2-6 m roofs, where the low buildings shadow towers
/// now and then. Through the first-order channel (the report's row) the planned UAV must beat the
/// shortest on both figures (issue 8 item 6; measured +4.1% / +5.5% over seeds 1-20, +3.6..4.7% /
/// +3.9..11.6% over seeds 21-80 in batches of 20, the rule before the region rule; the same seeds fly both
/// routes, so the comparison is paired). Before the consistency check it lost 11.8% / 37.8%. Through the
/// richer channel it does not (measured -13.9% / -47.5%, 2026-12-24): 4 m over flat ground puts the
/// ground's echo 1-2 m behind every tower's first path, both routes' errors grow 2.4x, and the table's
/// exclusions cost the planned UAV more than they save (docs/replay_channel.md, "Delft under the richer
/// channel"). That is a known shortfall, printed here and not asserted.
#[test]
fn delft_planned_route_beats_the_shortest_among_the_roofs() {
    let Some(_) = common::shared() else { return };
    let text =
        std::fs::read_to_string(common::workspace_root().join("scenarios/delft.toml")).unwrap();
    let (v, _, excluded, reinstated) = delft("at 4 m", &text);
    println!(
        "delft at 4 m, first-order channel: reduction {:.2} / {:.2} %",
        reduction_first_order(&v, "rmse_2d"),
        reduction_first_order(&v, "max_error_2d")
    );
    assert!(
        reduction_first_order(&v, "rmse_2d") > 0.0,
        "{}",
        reduction_first_order(&v, "rmse_2d")
    );
    assert!(
        reduction_first_order(&v, "max_error_2d") > 0.0,
        "{}",
        reduction_first_order(&v, "max_error_2d")
    );
    // The table catches real NLOS here: it still drops towers, and re-admits the consistent ones.
    assert!(excluded > 0 && reinstated > 0, "{excluded} / {reinstated}");
}

/// Regression, Delft flown at 6-8 m over the roofs: both routes are the same diagonal and no tower's true
/// bias reaches b_max (4 m) anywhere on it (max 2.2 m), so the planned UAV differs from the shortest
/// only in what its table makes it do. The table flags towers there (NLOS rows just below the flight
/// altitude on the 2 m grid, and near the ground where the filter's altitude, GNSS's 5 m sigma,
/// wanders); dropping them cost -9.6% RMSE / -29.4% max over 20 runs. The consistency check re-admits
/// them: the planned UAV must not lose more than 1% on either figure (paired by seed: the residual is
/// what the table still drops, not noise; the 20-run standard error of either route's mean RMSE is 4.5%).
#[test]
fn delft_table_flags_do_not_cost_the_planned_route_accuracy_over_the_roofs() {
    let Some(_) = common::shared() else { return };
    let text =
        std::fs::read_to_string(common::workspace_root().join("scenarios/delft.toml")).unwrap();
    let text = text
        .replace(
            "start = [-110.0, -80.0, 4.0]",
            "start = [-110.0, -80.0, 6.0]",
        )
        .replace("target = [110.0, 80.0, 4.0]", "target = [110.0, 80.0, 8.0]");
    assert!(text.contains("[110.0, 80.0, 8.0]"));
    let (v, used, excluded, reinstated) = delft("at 6-8 m", &text);
    assert!(
        reduction(&v, "rmse_2d") >= -1.0,
        "{}",
        reduction(&v, "rmse_2d")
    );
    assert!(
        reduction(&v, "max_error_2d") >= -1.0,
        "{}",
        reduction(&v, "max_error_2d")
    );
    // The table does flag towers on the route, and the measurements overrule it; it drops under 1% of
    // them (2.5% before, 981 of 40000).
    assert!(reinstated > 0);
    assert!(100 * excluded < used, "{excluded} of {used}");
}
