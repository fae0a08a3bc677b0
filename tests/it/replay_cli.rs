//! `cellnav replay` / `cellnav demo` from the command line: the report files, and every bad scenario
//! (unknown key, tower inside a building, start outside the map, unreachable target) as a one-line error
//! naming the key or the constraint, exit 2.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use std::process::Command;

const DEFAULT: &str = include_str!("../../scenarios/default.toml");

fn cellnav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(args)
        .output()
        .unwrap()
}

fn bad(toml: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.toml");
    std::fs::write(&p, toml).unwrap();
    let out = dir.path().join("out");
    let o = cellnav(&[
        "replay",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--signal-runs",
        "0",
    ]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    lines[0].to_string()
}

#[test]
fn unknown_key_is_named() {
    let e = bad(&DEFAULT.replace("speed_mps = 12.0", "speed_mps = 12.0\nsped = 3"));
    assert!(e.contains("sped"), "{e}");
}

#[test]
fn wrong_type_is_named() {
    let e = bad(&DEFAULT.replace("speed_mps = 12.0", "speed_mps = \"fast\""));
    assert!(e.contains("speed_mps") || e.contains("line"), "{e}");
}

#[test]
fn tower_inside_a_building_is_named() {
    let e = bad(&DEFAULT.replace(
        "position = [0.0, -180.0, 45.0]",
        "position = [0.0, 30.0, 10.0]",
    ));
    assert!(
        e.contains("towers[0].position") && e.contains("inside building library"),
        "{e}"
    );
}

#[test]
fn start_outside_the_map_is_named() {
    let e = bad(&DEFAULT.replace(
        "start = [-120.0, 12.0, 20.0]",
        "start = [-900.0, 12.0, 20.0]",
    ));
    assert!(e.contains("flight.start") && e.contains("outside"), "{e}");
}

#[test]
fn unreachable_target_is_a_planner_error() {
    // A wall taller than the altitude band across the whole grid between start and target, and a second
    // tower west of it so that both ends are feasible: the planner finds no route. (The base, south of
    // the grid, sees both towers past the wall's end.)
    let wall = "\n[[map.buildings]]\nid = \"wall\"\nmin = [-80.0, -101.0, 0.0]\nmax = [-76.0, 61.0, 45.0]\n";
    let tower = "\n[[towers]]\npci = 102\nposition = [-200.0, -180.0, 15.0]\n";
    let t = DEFAULT
        .replace(
            "\n# One table per tower.",
            &format!("{wall}\n# One table per tower."),
        )
        .replace("\n[base]", &format!("{tower}\n[base]"))
        .replace(
            "margin_m = 40.0",
            "bounds_xy = [-140.0, -100.0, 140.0, 60.0]",
        )
        // Thin multipath volumes: only the wall's blocking is in the way.
        .replace("thresholds = \"calibrated\"", "thresholds = \"fixed\"")
        .replace("tau_max_m = 25.0", "tau_max_m = 0.5");
    let e = bad(&t);
    assert!(e.contains("planner") && e.contains("not connected"), "{e}");
}

#[test]
fn demo_quick_writes_the_report_of_spec_section_6() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = cellnav(&[
        "demo",
        "--quick",
        "--runs",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(v["scenario"], "default");
    assert_eq!(v["runs"], 3);
    for p in ["shortest", "planned"] {
        for k in [
            "length_m",
            "rmse_2d_m",
            "max_error_2d_m",
            "rmse_3d_m",
            "within_3sigma_fraction",
        ] {
            assert!(
                v["paths"][p][k].is_number(),
                "paths.{p}.{k}: {}",
                v["paths"][p]
            );
        }
    }
    assert!(v["reduction_pct"]["rmse_2d"].is_number());
    assert!(v["reduction_pct"]["max_error_2d"].is_number());
    for p in ["shortest", "planned"] {
        assert!(v["paths"][p]["rmse_2d_std_m"].is_number(), "{p}: std");
        assert!(v["paths"][p]["max_error_2d_std_m"].is_number(), "{p}: std");
    }
    for f in [
        "report.md",
        "plan.png",
        "top_view.png",
        "profiles.png",
        "errors_shortest.png",
        "errors_planned.png",
        "errors_shortest.svg",
        "errors_planned.svg",
        "scenario.effective.toml",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    for f in ["top_view.png", "profiles.png", "errors_planned.png"] {
        let bytes = std::fs::read(out.join(f)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{f} is not a PNG");
    }
    // The sensitivity row under Table II: the same flight under Table I's printed clock, 3 runs.
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("| same flight, Table I's printed clock |"),
        "{md}"
    );
    assert_eq!(v["table_i_clock_measurement_level"]["runs"], 3);
    // The effective scenario is itself a valid scenario.
    let eff = std::fs::read_to_string(out.join("scenario.effective.toml")).unwrap();
    cellnav::replay::scenario::parse(&eff, "effective").unwrap();
}

#[test]
fn negative_acceleration_is_named() {
    let e = bad(&DEFAULT.replace("accel_mps2 = 2.0", "accel_mps2 = -1.0"));
    assert!(e.contains("flight.accel_mps2"), "{e}");
}

/// Runs cellnav with `args`, expects exit 2 and one `error:` line, and returns it.
fn fails(args: &[&str]) -> String {
    let o = cellnav(args);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    lines[0].to_string()
}

#[test]
fn zero_runs_and_more_than_1000_runs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let out = out.to_str().unwrap();
    let e = fails(&["demo", "--quick", "--runs", "0", "--out", out]);
    assert!(e.contains("--runs 0"), "{e}");
    let e = fails(&[
        "replay",
        "--runs",
        "1001",
        "--signal-runs",
        "0",
        "--out",
        out,
    ]);
    assert!(e.contains("--runs 1001") && e.contains("1000"), "{e}");
    let e = fails(&[
        "replay",
        "--runs",
        "1",
        "--signal-runs",
        "101",
        "--out",
        out,
    ]);
    assert!(e.contains("--signal-runs 101"), "{e}");
    // Refused before any work: nothing written.
    assert!(!dir.path().join("o").join("report.json").exists());
}

#[test]
fn identical_routes_are_refused() {
    // Start and target north of the lab at 38 m, in the tower's clear view: the planner has nothing to
    // avoid and its table flags nothing within the EKF's lookup radius, so both UAVs would fly the same.
    let t = DEFAULT
        .replace(
            "start = [-120.0, 12.0, 20.0]",
            "start = [-120.0, 110.0, 38.0]",
        )
        .replace(
            "target = [120.0, 12.0, 20.0]",
            "target = [120.0, 110.0, 38.0]",
        );
    assert_ne!(t, DEFAULT);
    let e = bad(&t);
    assert!(
        e.contains("planned route is the shortest route") && e.contains("nothing to compare"),
        "{e}"
    );
}
