//! `cellnav navigate` end to end on simulated files: outputs, truth comparison, and bad input giving a
//! one-line error with the file and line, exit code 2.
#![allow(clippy::unwrap_used)] // Tests may unwrap (project rules).

use navigator::export::{gnss_csv, track_csv};
use navigator::sim::{simulate, SimConfig};
use navigator::track::TrackRow;
use std::path::{Path, PathBuf};
use std::process::Command;

struct Files {
    dir: tempfile::TempDir,
    base: String,
}

impl Files {
    fn p(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
}

/// Writes a simulated flight as the CLI's input files. Tower 0 is left out of towers.csv when
/// `drop_tower` (it must then be skipped with a warning).
fn write_flight(drop_tower: bool) -> Files {
    let cfg = SimConfig::paper_default(21);
    let epochs = simulate(&cfg).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let gnss: Vec<_> = epochs.iter().filter_map(|e| e.gnss).collect();
    let uav: Vec<TrackRow> = epochs.iter().flat_map(|e| e.uav.clone()).collect();
    let base: Vec<TrackRow> = epochs.iter().flat_map(|e| e.base.clone()).collect();
    std::fs::write(dir.path().join("gnss.csv"), gnss_csv(&gnss)).unwrap();
    std::fs::write(dir.path().join("uav.csv"), track_csv(&uav)).unwrap();
    std::fs::write(dir.path().join("base.csv"), track_csv(&base)).unwrap();
    let mut towers = String::from("pci,x_m,y_m,z_m\n");
    for t in cfg.towers.iter().skip(usize::from(drop_tower)) {
        towers += &format!("{},{},{},{}\n", t.pci, t.pos_m[0], t.pos_m[1], t.pos_m[2]);
    }
    std::fs::write(dir.path().join("towers.csv"), towers).unwrap();
    let mut truth = String::from("t_s,x_m,y_m,z_m\n");
    for e in &epochs {
        truth += &format!(
            "{:.6},{},{},{}\n",
            e.t_s, e.truth[0], e.truth[1], e.truth[2]
        );
    }
    std::fs::write(dir.path().join("truth.csv"), truth).unwrap();
    let b = cfg.base_m;
    Files {
        dir,
        base: format!("{},{},{}", b[0], b[1], b[2]),
    }
}

fn navigate(f: &Files, extra: &[&str]) -> std::process::Output {
    let p = |n: &str| f.p(n).to_string_lossy().into_owned();
    let mut args = vec![
        "navigate".to_string(),
        "--gnss".into(),
        p("gnss.csv"),
        "--uav".into(),
        p("uav.csv"),
        "--base".into(),
        p("base.csv"),
        "--base-position".into(),
        f.base.clone(),
        "--towers".into(),
        p("towers.csv"),
        "--out".into(),
        p("nav.csv"),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(&args)
        .output()
        .unwrap()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("nav.summary.json")).unwrap()).unwrap()
}

#[test]
fn navigate_writes_csv_summary_tracks_and_truth_comparison() {
    let f = write_flight(false);
    let truth = f.p("truth.csv").to_string_lossy().into_owned();
    let track = f.p("nav.geojson").to_string_lossy().into_owned();
    let gpx = f.p("nav.gpx").to_string_lossy().into_owned();
    let nmea = f.p("nav.nmea").to_string_lossy().into_owned();
    let out = navigate(
        &f,
        &[
            "--truth",
            &truth,
            "--origin",
            "33.9737,-117.3281,300",
            "--track",
            &track,
            "--nmea",
            &nmea,
            "--smooth",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(f.p("nav.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,clock_m,clock_drift_mps,sx_m,sy_m,sz_m,used,excluded,rejected"
    );
    assert_eq!(lines.count(), 601);
    let s = summary(f.dir.path());
    let acc = &s["accuracy"];
    let rmse = acc["rmse_2d_m"].as_f64().unwrap();
    eprintln!("CLI: {acc}");
    // Six towers and GNSS at Table I noise: a few metres, and honest bounds.
    assert!(rmse > 0.0 && rmse < 6.0, "{rmse}");
    assert!(acc["within_3sigma_fraction"].as_f64().unwrap() >= 0.97);
    assert!(s["accuracy_smoothed"]["rmse_2d_m"].as_f64().unwrap() < rmse);
    assert_eq!(
        s["counters"]["pairing"]["paired"].as_u64().unwrap(),
        6 * 601
    );
    let svg = std::fs::read_to_string(f.p("nav.errors.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.matches("<polyline").count() == 6);
    let gj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&track).unwrap()).unwrap();
    let c0 = &gj["features"][0]["geometry"]["coordinates"][0];
    assert!(
        (c0[0].as_f64().unwrap() + 117.3281).abs() < 0.01
            && (c0[1].as_f64().unwrap() - 33.9737).abs() < 0.01
    );
    let nm = std::fs::read_to_string(&nmea).unwrap();
    assert!(nm.starts_with("$GPGGA,") && nm.contains("$GPRMC,"));
    assert!(f.p("nav.smoothed.csv").exists());
    // GPX too.
    let out = navigate(&f, &["--origin", "33.9737,-117.3281,300", "--track", &gpx]);
    assert!(out.status.success());
    assert!(std::fs::read_to_string(&gpx)
        .unwrap()
        .contains("<trkpt lat=\"33.97"));
}

#[test]
fn navigate_warns_once_per_unknown_tower() {
    let f = write_flight(true);
    let out = navigate(&f, &[]);
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        err.matches("PCI 10 is in the pseudoranges but not in")
            .count(),
        1,
        "{err}"
    );
    let s = summary(f.dir.path());
    assert_eq!(s["counters"]["unknown_towers"], serde_json::json!([10]));
}

fn expect_error(f: &Files, file: &str, edit: impl Fn(&str) -> String, want: &[&str]) {
    let path = f.p(file);
    let orig = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, edit(&orig)).unwrap();
    let out = navigate(f, &[]);
    std::fs::write(&path, orig).unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    let last = err.lines().last().unwrap_or("");
    assert!(last.starts_with("error: "), "{err}");
    for w in want {
        assert!(last.contains(w), "want {w:?} in {last:?}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

fn replace_line(text: &str, n: usize, f: impl Fn(&str) -> String) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| if i + 1 == n { f(l) } else { l.to_string() })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn navigate_bad_input_names_file_and_line() {
    let f = write_flight(false);
    // Unparsable number in the GNSS file, line 5.
    expect_error(
        &f,
        "gnss.csv",
        |t| replace_line(t, 5, |l| l.replacen(',', ",x1.2", 1)),
        &["gnss.csv:5:", "cannot parse"],
    );
    // NaN in a pseudorange, line 7.
    expect_error(
        &f,
        "uav.csv",
        |t| {
            replace_line(t, 7, |l| {
                let mut p: Vec<&str> = l.split(',').collect();
                p[4] = "NaN";
                p.join(",")
            })
        },
        &["uav.csv:7:", "NaN"],
    );
    // Missing column.
    expect_error(
        &f,
        "base.csv",
        |t| t.replacen("pseudorange_m", "pr_m", 1),
        &["base.csv", "missing column `pseudorange_m`"],
    );
    // Time going backwards in the GNSS file at line 4.
    expect_error(
        &f,
        "gnss.csv",
        |t| replace_line(t, 4, |l| format!("1000{}", &l[l.find(',').unwrap()..])),
        &["gnss.csv:4:", "increase"],
    );
    // Truncated row.
    expect_error(
        &f,
        "uav.csv",
        |t| replace_line(t, 3, |l| l[..l.len() / 2].to_string()),
        &["uav.csv:3:", "fields"],
    );
    // Impossible flag.
    let out = navigate(&f, &["--table-radius", "-3"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("table_radius_m"));
}

/// The UAV file rewritten as another receiver writes it: no `sfn`, `locked` or `cn0_dbhz`; empty
/// `frame_start_sample` and `doppler_hz`; an extra column; the cells of each epoch in reverse order.
fn other_receiver_form(text: &str) -> String {
    let mut lines = text.lines();
    let _header = lines.next();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let mut out =
        String::from("pci,t_s,pseudorange_m,frame_start_sample,doppler_hz,sigma_m,snr_db\n");
    for epoch in rows.chunks(6) {
        // Each cell a microsecond after the one before, written last first: in time order again after
        // the reader's sort, so the filter sees the epoch as from our own receiver.
        for (i, r) in epoch.iter().enumerate().rev() {
            let t: f64 = r[0].parse::<f64>().unwrap() + 1e-6 * i as f64;
            out += &format!("{},{t:.9},{},,,{},30\n", r[1], r[4], r[8]);
        }
    }
    out
}

#[test]
fn pseudoranges_from_another_receiver_navigate_as_our_own() {
    let f = write_flight(false);
    let own = navigate(&f, &[]);
    assert!(own.status.success());
    let own_nav = std::fs::read_to_string(f.p("nav.csv")).unwrap();
    let own_summary = summary(f.dir.path());
    let uav = std::fs::read_to_string(f.p("uav.csv")).unwrap();
    std::fs::write(f.p("uav.csv"), other_receiver_form(&uav)).unwrap();
    let out = navigate(&f, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert_eq!(err.matches("snr_db").count(), 1, "one warning: {err}");
    // The same frames paired (SFN from time and pseudorange), the same solution to within 5 cm (the
    // order of the scalar updates within an epoch differs, and each re-linearises).
    let other_nav = std::fs::read_to_string(f.p("nav.csv")).unwrap();
    assert_eq!(other_nav.lines().count(), own_nav.lines().count());
    for (a, b) in own_nav.lines().zip(other_nav.lines()).skip(1) {
        let num = |l: &str| -> Vec<f64> { l.split(',').map(|v| v.parse().unwrap()).collect() };
        let (a, b) = (num(a), num(b));
        assert!((1..4).all(|i| (a[i] - b[i]).abs() < 0.05), "{a:?} vs {b:?}");
    }
    let (so, sn) = (summary(f.dir.path()), own_summary);
    assert_eq!(so["counters"]["pairing"], sn["counters"]["pairing"]);
    let other = other_receiver_form(&uav);
    // A row repeated: its line named.
    let mut dup: Vec<&str> = other.lines().collect();
    dup.insert(5, dup[4]);
    expect_error(
        &f,
        "uav.csv",
        |_| dup.join("\n"),
        &["uav.csv:6:", "duplicate"],
    );
    // A cell's time going back (two epochs of one cell swapped): line, column `t_s`.
    let mut back: Vec<&str> = other.lines().collect();
    back.swap(1, 7);
    expect_error(
        &f,
        "uav.csv",
        |_| back.join("\n"),
        &["uav.csv:", "`t_s`", "increase"],
    );
    // A required value empty: line and column named.
    let empty = |_: &str| {
        let mut l: Vec<String> = other.lines().map(String::from).collect();
        let mut p: Vec<&str> = l[1].split(',').collect();
        p[2] = "";
        l[1] = p.join(",");
        l.join("\n")
    };
    expect_error(&f, "uav.csv", empty, &["uav.csv:2:", "`pseudorange_m`"]);
}

#[test]
fn an_infeasible_plan_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("city.json");
    std::fs::write(&map, r#"{"boxes": [{"min": [20, -30, 0], "max": [30, 30, 40]}], "origin": {"lat_deg": 33.97, "lon_deg": -117.33}}"#).unwrap();
    let towers = dir.path().join("towers.csv");
    std::fs::write(&towers, "pci,x_m,y_m,z_m\n3,-40,0,30\n4,100,-35,25\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_cellnav"))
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
        ])
        .args(["--lambda-max", "1e-6"])
        .args(["--out", dir.path().join("out").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("infeasible"), "{err}");
}
