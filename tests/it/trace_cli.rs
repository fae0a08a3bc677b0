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

/// Sionna RT 2.2.0's own diffracted paths on one brick box ([-100, 0] x [-100, 0] x [0, 50] m, ITU brick as a
/// 10 m slab), transmitter (-50, 10, 10), 2.1 GHz, isotropic vertical antennas, receivers at x = 10, z = 10
/// just north and south of the north wall's reflection boundary (y = 2) and of the corner's shadow
/// boundary (y = -2): (receiver row, length m, gain dB, phase rad with the delay). Printed by
/// `bench/sionna_wedge.py` (float32 in Sionna: a few thousandths of a dB and of a radian).
const SIONNA_WEDGE: [(usize, f64, f64, f64); 8] = [
    (0, 61.1884, -81.732, -0.827),
    (0, 101.0278, -147.359, 1.196),
    (0, 161.0084, -163.154, -2.919),
    (1, 61.1880, -83.562, 2.535),
    (1, 101.0277, -147.369, 1.199),
    (1, 161.0084, -163.163, -2.918),
    (2, 61.1880, -81.064, -0.662),
    (3, 61.1884, -80.248, 2.371),
];

fn wedge_paths(dir: &std::path::Path, coefficients: &str) -> Vec<(usize, String, f64, f64, f64)> {
    let map = dir.join("box.json");
    std::fs::write(
        &map,
        r#"{"boxes": [{"min": [-100, -100, 0], "max": [0, 0, 50], "material": "brick", "id": "b"}]}"#,
    )
    .unwrap();
    let rx = dir.join("rx.csv");
    std::fs::write(
        &rx,
        "x_m,y_m,z_m\n10,2.001,10\n10,1.999,10\n10,-1.999,10\n10,-2.001,10\n",
    )
    .unwrap();
    let out = dir.join(format!("paths_{coefficients}.csv"));
    let o = cellnav(&[
        "trace",
        "--map",
        map.to_str().unwrap(),
        "--tx=-50,10,10",
        "--rx",
        rx.to_str().unwrap(),
        "--max-order",
        "1",
        "--diffraction",
        "--diffraction-coefficients",
        coefficients,
        "--carrier-hz",
        "2.1e9",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[1].to_string(),
                f[3].parse().unwrap(),
                f[4].parse().unwrap(),
                f[5].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn sionna_rt_coefficients_reproduce_sionna_rts_diffracted_paths_in_gain_and_phase() {
    let dir = tempfile::tempdir().unwrap();
    let ours = wedge_paths(dir.path(), "sionna-rt");
    for (rx, len, gain, phase) in SIONNA_WEDGE {
        let p = ours
            .iter()
            .find(|p| p.0 == rx && p.1 == "diffraction" && (p.2 - len).abs() < 1e-3)
            .unwrap_or_else(|| panic!("rx {rx}: no diffraction of {len} m in {ours:?}"));
        let dphase = (p.4 - phase + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(
            (p.3 - gain).abs() < 0.01 && dphase.abs() < 0.01,
            "rx {rx} {len} m: ours {} dB {} rad, Sionna {gain} dB {phase} rad",
            p.3,
            p.4
        );
    }
    // Luebbers' coefficient (the default) differs from Sionna's where the two heuristics part: at the
    // reflection boundary of the lit face, by about 1.7 dB either side here.
    let luebbers = wedge_paths(dir.path(), "luebbers");
    let near = |ps: &[(usize, String, f64, f64, f64)], rx: usize| {
        ps.iter()
            .find(|p| p.0 == rx && p.1 == "diffraction" && (p.2 - 61.188).abs() < 1e-2)
            .map(|p| p.3)
            .unwrap()
    };
    assert!((near(&luebbers, 0) - near(&ours, 0)).abs() > 1.0);
    assert!((near(&luebbers, 1) - near(&ours, 1)).abs() > 1.0);
}
