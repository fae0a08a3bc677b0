//! `cellnav calibrate` and `cellnav::replay::calibrate`: determinism, the paper's 20 MHz anchor, the
//! 3 MHz brick setting, the bandwidth ordering, the JSON and plot files, and one-line errors for bad input.

#![allow(clippy::unwrap_used)]

use cellnav::replay::calibrate::{calibrate, CalibrateConfig, Calibration, Criterion};
use planner::building::Material;
use std::process::Command;

fn cal(n_rb: u16, material: Material, b_max_m: f64, samples: usize, seed: u64) -> Calibration {
    let c = calibrate(&CalibrateConfig {
        n_rb,
        material,
        b_max_m,
        samples,
        seed,
        criterion: Criterion::F1,
    })
    .unwrap();
    println!(
        "{n_rb} PRB {material:?} b_max {b_max_m} m, {samples} samples seed {seed}: tau [{}, {}] m, \
         precision {:.2}% recall {:.2}% (harmful: precision {:.2}% recall {:.2}%), {} harmful, \
         last harmful tau {:.1} m, {:.2} s",
        c.tau_min_m,
        c.tau_max_m,
        100.0 * c.precision,
        100.0 * c.recall,
        100.0 * c.harmful_precision,
        100.0 * c.harmful_recall,
        c.harmful,
        c.max_harmful_tau_m,
        c.elapsed_s
    );
    c
}

#[test]
fn calibration_is_deterministic_for_a_seed() {
    let a = cal(6, Material::Brick, 4.0, 300, 7);
    let b = cal(6, Material::Brick, 4.0, 300, 7);
    assert_eq!(a.points, b.points);
    assert_eq!((a.tau_min_m, a.tau_max_m), (b.tau_min_m, b.tau_max_m));
    let c = cal(6, Material::Brick, 4.0, 300, 8);
    assert_ne!(
        a.points, c.points,
        "another seed must draw other reflections"
    );
}

/// Paper section III.B: 20 MHz, b_max = 1 m -> tau in [6, 24] m, precision 94.31%, recall 89.70% (its
/// precision/recall are of the harmless class against "tau outside the interval").
#[test]
fn calibration_at_20_mhz_and_1_m_lands_near_the_papers_interval() {
    let c = cal(100, Material::Concrete, 1.0, 800, 1);
    assert!(
        c.harmful > 20,
        "too few harmful samples to decide: {}",
        c.harmful
    );
    assert!(c.tau_min_m <= 10.0, "tau_min {} m (paper 6 m)", c.tau_min_m);
    // The interval's upper end sits where P(harmful | tau) crosses the criterion's cut, which 800 draws
    // locate only to several metres (seed 2 gives 10 m): the band is wide on purpose.
    assert!(
        (8.0..=35.0).contains(&c.tau_max_m),
        "tau_max {} m (paper 24 m)",
        c.tau_max_m
    );
    assert!(
        c.precision >= 0.90,
        "precision {} (paper 0.9431)",
        c.precision
    );
    assert!(c.recall >= 0.85, "recall {} (paper 0.8970)", c.recall);
    // The receiver's own envelope: the last harmful delay is about two samples at 30.72 Msps (19.5 m),
    // close to the paper's 24 m, and nothing is harmful far beyond it.
    assert!(
        (15.0..=30.0).contains(&c.max_harmful_tau_m),
        "last harmful tau {} m",
        c.max_harmful_tau_m
    );
}

/// Paper Table I: 3 MHz, brick, b_max = 4 m -> tau_max = 25 m.
#[test]
fn calibration_at_3_mhz_brick_and_4_m_gives_tens_of_metres() {
    let c = cal(15, Material::Brick, 4.0, 1000, 1);
    assert!(
        (10.0..=100.0).contains(&c.tau_max_m),
        "tau_max {} m",
        c.tau_max_m
    );
    assert!(c.tau_max_m > c.tau_min_m);
}

#[test]
fn narrower_bandwidth_gives_larger_tau_max() {
    let narrow = cal(15, Material::Concrete, 1.0, 500, 3);
    let wide = cal(50, Material::Concrete, 1.0, 500, 3);
    assert!(
        narrow.tau_max_m > wide.tau_max_m,
        "15 PRB tau_max {} m vs 50 PRB {} m",
        narrow.tau_max_m,
        wide.tau_max_m
    );
    assert!(narrow.max_harmful_tau_m > wide.max_harmful_tau_m);
}

fn cellnav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .arg("calibrate")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn calibrate_cli_writes_json_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("cal.json");
    let svg = dir.path().join("cal.svg");
    let png = dir.path().join("cal.png");
    let o = cellnav(&[
        "--bandwidth-mhz",
        "1.4",
        "--material",
        "glass",
        "--b-max",
        "2",
        "--samples",
        "200",
        "--seed",
        "5",
        "--out",
        json.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["n_rb"], 6);
    assert_eq!(v["material"], "glass");
    assert_eq!(v["samples"], 200);
    for k in ["tau_min_m", "tau_max_m", "precision", "recall", "accuracy"] {
        assert!(v[k].as_f64().is_some(), "{k} missing in {v}");
    }
    let lib = cal(6, Material::Glass, 2.0, 200, 5);
    assert_eq!(v["tau_max_m"].as_f64().unwrap(), lib.tau_max_m);
    let s = std::fs::read_to_string(&svg).unwrap();
    assert!(
        s.starts_with("<svg") && s.matches("<circle").count() == 200,
        "svg"
    );
    // PNG and stdout.
    let o = cellnav(&[
        "--n-rb",
        "6",
        "--samples",
        "100",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["material"], "brick");
    assert_eq!(&std::fs::read(&png).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn calibrate_cli_rejects_bad_input_with_one_line() {
    let cases: [(&[&str], &str); 8] = [
        (&["--n-rb", "20"], "n_rb"),
        (&["--b-max", "0"], "b_max"),
        (&["--b-max", "-1"], "b_max"),
        (&["--b-max", "NaN"], "b_max"),
        (&["--material", "unobtanium"], "--material"),
        (&["--bandwidth-mhz", "7"], "--bandwidth-mhz"),
        (&["--samples", "3"], "samples"),
        (&["--plot", "x.bmp", "--samples", "100"], "--plot"),
    ];
    for (args, word) in cases {
        let o = cellnav(args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
        assert!(e.starts_with("error:") && e.contains(word), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    }
}
