//! `cellnav plan` end to end: the SPEC 6 files on a synthetic city, and bad flags as one-line errors.
#![allow(clippy::unwrap_used)]

use std::process::Command;

#[test]
fn plan_writes_the_spec_files_and_rejects_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("city.json");
    std::fs::write(&map, r#"{"boxes": [{"min": [20, -30, 0], "max": [30, 30, 40]}], "origin": {"lat_deg": 33.97, "lon_deg": -117.33}}"#).unwrap();
    let towers = dir.path().join("towers.csv");
    std::fs::write(&towers, "pci,x_m,y_m,z_m\n3,-40,0,30\n4,100,-35,25\n").unwrap();
    let out = dir.path().join("out");
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_cellnav"))
            .args([
                "plan",
                "--map",
                map.to_str().unwrap(),
                "--towers",
                towers.to_str().unwrap(),
            ])
            .args([
                "--start=0,-35,10",
                "--target=90,35,10",
                "--bounds=-20,-40,0,100,40,30",
                "--out",
                out.to_str().unwrap(),
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&["--dump-grid", dir.path().join("grid.csv").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let wp = std::fs::read_to_string(out.join("waypoints.csv")).unwrap();
    assert!(wp.starts_with("i,x_m,y_m,z_m\n") && wp.lines().count() > 10);
    let tb = std::fs::read_to_string(out.join("table.csv")).unwrap();
    assert!(tb.starts_with("i,x_m,y_m,z_m,nlos_3,nlos_4,multipath_3,multipath_4\n"));
    assert_eq!(tb.lines().count(), wp.lines().count());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for k in [
        "length_m",
        "waypoints",
        "grid_points",
        "feasible_points",
        "shortest_length_m",
        "algorithm",
        "timings_s",
    ] {
        assert!(s.get(k).is_some(), "{k}");
    }
    assert!(s["length_m"].as_f64().unwrap() >= s["shortest_length_m"].as_f64().unwrap() - 1e-9);
    let gj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.geojson")).unwrap()).unwrap();
    let c = &gj["features"][0]["geometry"]["coordinates"][0];
    assert!(
        (c[0].as_f64().unwrap() + 117.33).abs() < 0.01
            && (c[1].as_f64().unwrap() - 33.97).abs() < 0.01,
        "{c}"
    );
    assert!(std::fs::read(out.join("plan.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
    let grid = std::fs::read_to_string(dir.path().join("grid.csv")).unwrap();
    assert_eq!(
        grid.lines().count() - 1,
        s["grid_points"].as_u64().unwrap() as usize
    );
    for (flags, want) in [
        (&["--resolution=-1"][..], "--resolution"),
        (&["--resolution", "0.001"][..], "MiB"),
        (&["--tau-max", "nan"][..], "--tau-max"),
    ] {
        let o = run(flags);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(
            e.lines().last().unwrap().starts_with("error: ") && e.contains(want),
            "{e}"
        );
    }
}
