//! `cellnav trace`: the paths file of a small box map (LOS, reflections, ground, diffraction with the
//! right kinds and gains), the bad inputs (exit 2, one line), receivers inside buildings as notes.

#![allow(clippy::unwrap_used)]

use std::process::{Command, Output};

fn cellnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(args)
        .output()
        .unwrap()
}

fn setup(dir: &std::path::Path) -> (String, String) {
    let map = dir.join("map.json");
    std::fs::write(
        &map,
        r#"{"boxes": [{"min": [10, -50, 0], "max": [12, 50, 30], "material": "concrete", "id": "wall"},
                      {"min": [-40, -5, 0], "max": [-30, 5, 20], "material": "brick", "id": "block"}]}"#,
    )
    .unwrap();
    let rx = dir.join("rx.csv");
    // Row 1 is inside the wall's slab; row 2 is behind the block (no LOS from the tx).
    std::fs::write(&rx, "x_m,y_m,z_m\n0,20,5\n11,0,10\n-50,0,10\n").unwrap();
    (map.display().to_string(), rx.display().to_string())
}

#[test]
fn trace_writes_every_kind_of_path_and_notes_receivers_inside() {
    let dir = tempfile::tempdir().unwrap();
    let (map, rx) = setup(dir.path());
    let out = dir.path().join("paths.csv");
    let o = cellnav(&[
        "trace",
        "--map",
        &map,
        "--tx",
        "0,-20,10",
        "--rx",
        &rx,
        "--diffraction",
        "--ground",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("row 1") && err.contains("inside a building"),
        "{err}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("rx,kind,order,length_m,gain_db,phase_rad")
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert!(rows.iter().all(|r| r.len() == 6 && r[0] != "1"), "{rows:?}");
    let kinds = |rx: &str| -> Vec<String> {
        rows.iter()
            .filter(|r| r[0] == rx)
            .map(|r| r[1].clone())
            .collect()
    };
    let k0 = kinds("0");
    for k in ["los", "reflection", "ground", "reflection+ground"] {
        assert!(k0.iter().any(|x| x == k), "rx 0 lacks {k}: {k0:?}");
    }
    // The LOS row: free space at 1955 MHz over sqrt(0 + 40^2 + 5^2) m, phase of exp(-jkL).
    let los = rows.iter().find(|r| r[0] == "0" && r[1] == "los").unwrap();
    let l: f64 = los[3].parse().unwrap();
    assert!((l - (40f64.powi(2) + 25.0).sqrt()).abs() < 1e-5);
    let lambda = 299_792_458.0 / 1.955e9;
    let want_db = 20.0 * (lambda / (4.0 * std::f64::consts::PI * l)).log10();
    assert!(
        (los[4].parse::<f64>().unwrap() - want_db).abs() < 1e-3,
        "{los:?} {want_db}"
    );
    // Behind the block: no LOS, reached by diffraction around it.
    let k2 = kinds("2");
    assert!(
        !k2.iter().any(|x| x == "los") && k2.iter().any(|x| x == "diffraction"),
        "{k2:?}"
    );
    // Order 0: only LOS rows.
    let o = cellnav(&[
        "trace",
        "--map",
        &map,
        "--tx",
        "0,-20,10",
        "--rx",
        &rx,
        "--max-order",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.lines()
            .skip(1)
            .all(|l| l.split(',').nth(1) == Some("los")),
        "{text}"
    );
}

#[test]
fn trace_bad_inputs_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let (map, rx) = setup(dir.path());
    let out = dir.path().join("paths.csv");
    let out = out.to_str().unwrap();
    let bad_rx = dir.path().join("bad.csv");
    std::fs::write(&bad_rx, "x_m,y_m,z_m\n1,2\n").unwrap();
    let bad_rx = bad_rx.display().to_string();
    for (args, want) in [
        (vec!["--tx", "11,0,10", "--rx", &rx], "inside a building"),
        (
            vec!["--tx", "0,-20,10", "--rx", &rx, "--max-order", "4"],
            "--max-order 4",
        ),
        (
            vec!["--tx", "0,-20,10", "--rx", &rx, "--material", "cardboard"],
            "cardboard",
        ),
        (
            vec![
                "--tx",
                "0,-20,10",
                "--rx",
                &rx,
                "--ground",
                "--ground-material",
                "mud",
            ],
            "mud",
        ),
        (vec!["--tx", "0,-20,10", "--rx", &bad_rx], "line 2"),
        (vec!["--tx", "0,nan,10", "--rx", &rx], "--tx"),
    ] {
        let mut a = vec!["trace", "--map", map.as_str(), "--out", out];
        a.extend(args.iter().copied());
        let o = cellnav(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {err}");
        let last = err.lines().last().unwrap_or("");
        assert!(
            last.starts_with("error:") && last.contains(want),
            "{a:?}: {err}"
        );
    }
}
