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
    let run_in = |out: &std::path::Path, extra: &[&str]| {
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
    let run = |extra: &[&str]| run_in(&out, extra);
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
    // --lazy: the same route and waypoint rows, labelling part of the grid; no PNG, no whole-table counts.
    let lazy_out = dir.path().join("lazy");
    let o = run_in(&lazy_out, &["--lazy"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["waypoints.csv", "table.csv"] {
        assert_eq!(
            std::fs::read_to_string(lazy_out.join(f)).unwrap(),
            std::fs::read_to_string(out.join(f)).unwrap(),
            "{f}"
        );
    }
    let ls: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(lazy_out.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(ls["length_m"], s["length_m"]);
    assert!(ls["grid_points"].is_null() && s["labelled_columns"].is_null());
    assert!(ls["labelled_columns"].as_u64().unwrap() > 0);
    assert!(!lazy_out.join("plan.png").exists());
    for (flags, want) in [
        (&["--lazy", "--dump-grid", "x.csv"][..], "--dump-grid"),
        (&["--lazy", "--smooth"][..], "--smooth"),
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

/// `cellnav gen-city` writes a city the map reader reads back as generated (same buildings, sloped roofs as
/// meshes, towers in the reader's local frame), the same bytes for the same seed, and `plan` routes across it.
#[test]
fn gen_city_writes_a_readable_deterministic_city_that_plans() {
    let dir = tempfile::tempdir().unwrap();
    let gen = |name: &str, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_cellnav"))
            .args([
                "gen-city",
                "--size-km",
                "0.2",
                "--buildings",
                "100",
                "--towers",
                "3",
                "--seed",
                "4",
                "--out",
            ])
            .arg(dir.path().join(name))
            .args(extra)
            .output()
            .unwrap()
    };
    for name in ["a.city.json", "b.city.json"] {
        let o = gen(name, &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
    assert_eq!(read("a.city.json"), read("b.city.json"));
    assert_eq!(read("a.towers.csv"), read("b.towers.csv"));
    let map = planner::map::Map::load(&dir.path().join("a.city.json"), None).unwrap();
    let city = planner::city_gen::generate(&planner::city_gen::CityParams {
        size_m: 200.0,
        buildings: 100,
        towers: 3,
        seed: 4,
    })
    .unwrap();
    assert_eq!(map.buildings.len(), 100);
    let meshes = map.buildings.iter().filter(|b| b.mesh().is_some()).count();
    let sloped = city
        .roofs
        .iter()
        .filter(|r| **r != planner::city_gen::Roof::Flat)
        .count();
    assert_eq!(meshes, sloped);
    let planner::map::Frame::Projected { offset, .. } = &map.frame else {
        panic!("{:?}", map.frame)
    };
    // Each lot, shifted into the reader's frame: its middle is inside the building read, above its top is not.
    for (lot, g) in city.lots.iter().zip(&city.buildings) {
        let b = map.buildings.iter().find(|b| b.id == g.id).unwrap();
        let (x, y) = (lot.centre[0] - offset[0], lot.centre[1] - offset[1]);
        // The lot's centre lies on the ridge and on the floor's diagonal: a column through shared edges.
        assert!(b.contains([x, y, lot.eaves_m / 2.0]), "{} {lot:?}", b.id);
        assert!(!b.contains([x, y, lot.top_m + 0.5]), "{}", b.id);
    }
    let csv = std::fs::read_to_string(dir.path().join("a.towers.csv")).unwrap();
    let row: Vec<f64> = csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let t = city.towers[0].pos;
    assert!(
        (row[1] - (t[0] - offset[0])).abs() < 1e-3 && (row[3] - t[2]).abs() < 1e-3,
        "{row:?}"
    );
    let out = dir.path().join("plan");
    let o = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(["plan", "--map"])
        .arg(dir.path().join("a.city.json"))
        .arg("--towers")
        .arg(dir.path().join("a.towers.csv"))
        .args([
            "--bounds=-100,-100,0,100,100,80",
            "--start=-95,-95,75",
            "--target=95,95,75",
            "--lazy",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        std::fs::read_to_string(out.join("waypoints.csv"))
            .unwrap()
            .lines()
            .count()
            > 50
    );
    let o = gen("c.city.json", &["--towers", "0"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("--towers"), "{e}");
}
