//! `cellnav calibrate --scenario` and `replay::calibrate::traced`: the window fitted under the scenario's own
//! traced channel must see what the richer channel adds, be deterministic for a seed, and refuse bad input
//! with one line and exit 2.

#![allow(clippy::unwrap_used)]

use crate::common::workspace_root;
use cellnav::replay::calibrate::traced::{calibrate_traced, TracedCalibration, TracedConfig};
use cellnav::replay::scenario::{ChannelSpec, Scenario};
use std::process::Command;

/// The built-in default campus: its channel is the rich one (second order, diffraction, ground).
fn rich() -> Scenario {
    Scenario::load(&workspace_root().join("scenarios/default.toml")).unwrap()
}

fn cal(s: &Scenario, pairs: usize, seed: u64) -> TracedCalibration {
    let c = calibrate_traced(
        s,
        &TracedConfig {
            pairs,
            seed,
            ..TracedConfig::default()
        },
    )
    .unwrap();
    println!(
        "order {} diffraction {} ground {}: [{}, {}) m, {} pairs ({} candidates), {} harmful ({} with no \
         modelled reflection), precision {:.3} recall {:.3}, harmful P {:.3} R {:.3}, {:.2} s",
        c.channel.max_order,
        c.channel.diffraction,
        c.channel.ground,
        c.tau_min_m,
        c.tau_max_m,
        c.pairs,
        c.candidates,
        c.harmful,
        c.harmful_unmodelled,
        c.precision,
        c.recall,
        c.harmful_precision,
        c.harmful_recall,
        c.elapsed_s
    );
    c
}

/// The campus with the richer channel (second order, diffraction, ground) against the same campus with the
/// single-reflection channel, on the same drawn pairs: under the single-reflection channel every traced
/// echo is one the planner models and every harmful pair has a modelled reflection; under the rich one the
/// unmodelled echoes change labels (pairs the single-reflection model calls harmless become harmful), so
/// a calibration that ignored `[channel]` would fail here. (The windows need not differ: the F1 optimum
/// is flat: rich [16.5, 60) against single-reflection [16.5, 45.5) m at these 1000 pairs, [16.5, 60)
/// against [16.5, 64) m at 3000.)
#[test]
fn traced_calibration_sees_the_rich_channel() {
    let s_rich = rich();
    let mut s_one = rich();
    s_one.file.channel = ChannelSpec::default().into_first_order();
    assert_eq!(s_one.file.channel.max_order, 1);
    assert_eq!(s_rich.file.channel, ChannelSpec::default());
    let a = cal(&s_rich, 1000, 1);
    let b = cal(&s_one, 1000, 1);
    // The line of sight does not depend on the channel's options: the same pairs are drawn.
    let pos = |c: &TracedCalibration| c.points.iter().map(|p| (p.pos, p.pci)).collect::<Vec<_>>();
    assert_eq!(pos(&a), pos(&b));
    assert!(b.points.iter().all(|p| p.unmodelled_taps == 0));
    assert_eq!(b.harmful_unmodelled, 0);
    assert!(
        a.points.iter().filter(|p| p.unmodelled_taps > 0).count() > a.pairs / 2,
        "the rich channel's ground and second-order echoes are missing"
    );
    let made_harmful = a
        .points
        .iter()
        .zip(&b.points)
        .filter(|(p, q)| p.harmful && !q.harmful)
        .count();
    let differ = a
        .points
        .iter()
        .zip(&b.points)
        .filter(|(p, q)| p.harmful != q.harmful)
        .count();
    println!("labels differ at {differ} pairs, {made_harmful} made harmful by the rich channel");
    // Measured 23 of 1000 (2.3 %): the rich channel's echoes move the bias across b_max there.
    assert!(
        differ * 100 >= a.pairs,
        "labels differ at only {differ} pairs"
    );
    assert!(made_harmful > 0);
}

#[test]
fn traced_calibration_is_deterministic_for_a_seed() {
    let s = rich();
    let a = cal(&s, 300, 4);
    let b = cal(&s, 300, 4);
    assert_eq!(a.points, b.points);
    assert_eq!((a.tau_min_m, a.tau_max_m), (b.tau_min_m, b.tau_max_m));
    let c = cal(&s, 300, 5);
    assert_ne!(a.points, c.points, "another seed must draw other points");
    // Every pair is where the UAV can fly and sees its tower.
    let f = &s.file.flight;
    for p in &a.points {
        assert!(
            !s.map.buildings.iter().any(|b| b.contains(p.pos)),
            "{:?}",
            p.pos
        );
        assert!((f.start[2].min(f.target[2])..=f.start[2].max(f.target[2])).contains(&p.pos[2]));
        assert!(p.modelled_tau_m.windows(2).all(|w| w[0] <= w[1]));
    }
}

/// With nothing harmful there is no window to fit: said, not a zero-width window handed to the planner
/// (the replay then keeps the synthetic window; world 13 of the default's map-error sweep, where the
/// planner's map lost the hall, the library and the lab, was refused before).
#[test]
fn traced_calibration_without_harmful_pairs_finds_no_window() {
    let mut s = rich();
    s.file.planner.b_max_m = 1.0e6;
    let c = cal(&s, 300, 1);
    assert_eq!(c.harmful, 0);
    assert!(!c.window_found);
    assert!(cal(&rich(), 300, 1).window_found);
}

/// A tower walled in (inside the hall: the loader refuses that, the library function must too, in words).
#[test]
fn traced_calibration_without_line_of_sight_is_an_error() {
    let mut s = rich();
    s.file.towers[0].position = [0.0, -27.0, 10.0];
    let e = calibrate_traced(
        &s,
        &TracedConfig {
            pairs: 100,
            ..TracedConfig::default()
        },
    )
    .expect_err("no pair can be in line of sight")
    .to_string();
    assert!(e.contains("line of sight"), "{e}");
    let e = calibrate_traced(
        &rich(),
        &TracedConfig {
            pairs: 5,
            ..TracedConfig::default()
        },
    )
    .expect_err("too few pairs")
    .to_string();
    assert!(e.contains("pairs 5"), "{e}");
}

fn cellnav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .arg("calibrate")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn calibrate_scenario_cli_writes_both_windows() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("cal.json");
    let sc = workspace_root().join("scenarios/default.toml");
    let o = cellnav(&[
        "--scenario",
        sc.to_str().unwrap(),
        "--pairs",
        "300",
        "--out",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let t = &v["traced"];
    assert_eq!(t["pairs"].as_u64(), Some(300), "{t}");
    assert_eq!(t["channel"]["max_order"].as_u64(), Some(2));
    assert!(t["tau_max_m"].as_f64().unwrap() > t["tau_min_m"].as_f64().unwrap());
    // The synthetic window the scenario's "calibrated" would use, scored on the same traced pairs.
    let syn = &v["synthetic"];
    assert_eq!(syn["n_rb"].as_u64(), Some(15));
    let r = syn["on_the_traced_pairs"]["harmful_recall"]
        .as_f64()
        .unwrap();
    assert!((0.0..=1.0).contains(&r), "{syn}");
}

#[test]
fn calibrate_scenario_bad_input_is_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(workspace_root().join("scenarios/default.toml")).unwrap();
    // The same scenario without its [[towers]] table.
    let start = text.find("[[towers]]").unwrap();
    let end = start + text[start..].find("[base]").unwrap();
    let no_towers = dir.path().join("no_towers.toml");
    std::fs::write(&no_towers, format!("{}{}", &text[..start], &text[end..])).unwrap();
    let sc = workspace_root().join("scenarios/default.toml");
    let sc = sc.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (&["--scenario", no_towers.to_str().unwrap()], "towers"),
        (
            &["--scenario", "/nonexistent/s.toml"],
            "/nonexistent/s.toml",
        ),
        (&["--scenario", sc, "--pairs", "5"], "pairs"),
        (&["--scenario", sc, "--n-rb", "15"], "--n-rb"),
        (&["--pairs", "300"], "--scenario"),
    ];
    for (args, word) in cases {
        let o = cellnav(args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(word), "{args:?}: {e}");
    }
}

/// `[planner] thresholds = "calibrated_traced"`: the replay plans with the traced window, and says so.
#[test]
fn replay_plans_with_the_traced_window() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(workspace_root().join("scenarios/default.toml")).unwrap();
    let sc = dir.path().join("traced.toml");
    std::fs::write(
        &sc,
        text.replacen(
            "thresholds = \"calibrated\"",
            "thresholds = \"calibrated_traced\"",
            1,
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args([
            "replay",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--runs", "2", "--signal-runs", "0"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let th = &v["thresholds"];
    assert_eq!(th["source"], "calibrated_traced", "{th}");
    let s = Scenario::load(&workspace_root().join("scenarios/default.toml")).unwrap();
    let c = cal(&s, TracedConfig::default().pairs, s.file.runs.seed);
    assert_eq!(th["tau_max_m"].as_f64(), Some(c.tau_max_m), "{th}");
    assert_eq!(th["calibration"]["pairs"].as_u64(), Some(c.pairs as u64));
}
