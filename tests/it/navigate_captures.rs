//! `cellnav navigate` on I/Q captures instead of pseudorange files: a UAV and a base capture of two
//! towers, made by `cellnav synth` with the delays of a known geometry, go through the receiver
//! (acquire -> track) and the EKF, which must use both towers and land near the truth.

use std::path::Path;
use std::process::Command;

const C: f64 = 299_792_458.0;
const FS: f64 = 7.68e6;
const TOWERS: [(u16, [f64; 3]); 2] = [(17, [500.0, 0.0, 30.0]), (250, [0.0, 800.0, 30.0])];

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn synth(dir: &Path, name: &str, pos: [f64; 3]) {
    let mut args: Vec<String> = vec![
        "synth".into(),
        "--out".into(),
        dir.join(name).display().to_string(),
    ];
    for (pci, t) in TOWERS {
        let delay = dist(pos, t) / C * FS;
        args.push("--cell".into());
        args.push(format!("pci={pci},n_rb=25,delay={delay}"));
    }
    args.extend(
        [
            "--rate",
            "7.68e6",
            "--snr-db",
            "20",
            "--duration-ms",
            "40",
            "--seed",
            "5",
            "--freq",
            "1955e6",
            "--datetime",
            "2026-12-01T12:00:00Z",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    let out = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args(&args)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "synth: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn uav_and_base_captures_go_through_the_receiver_into_the_filter() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let base = [0.0, 0.0, 10.0];
    let uav = [100.0, 50.0, 40.0];
    synth(d, "uav", uav);
    synth(d, "base", base);
    let t0 = 1_796_126_400.0; // 2026-12-01T12:00:00Z
                              // One GNSS fix 2.2 m off, before the first frame.
    std::fs::write(
        d.join("gnss.csv"),
        format!("t_s,x_m,y_m,z_m,sigma_h_m,sigma_v_m\n{t0},102,48,41,3,5\n"),
    )
    .expect("write");
    let mut towers = String::from("pci,x_m,y_m,z_m\n");
    for (pci, t) in TOWERS {
        towers += &format!("{pci},{},{},{}\n", t[0], t[1], t[2]);
    }
    std::fs::write(d.join("towers.csv"), towers).expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_cellnav"))
        .args([
            "navigate",
            "--gnss",
            &d.join("gnss.csv").display().to_string(),
            "--uav",
            &d.join("uav.sigmf-meta").display().to_string(),
            "--base",
            &d.join("base.sigmf-meta").display().to_string(),
            "--base-position",
            "0,0,10",
            "--towers",
            &d.join("towers.csv").display().to_string(),
            "--out",
            &d.join("nav.csv").display().to_string(),
        ])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "navigate: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let nav = std::fs::read_to_string(d.join("nav.csv")).expect("nav.csv");
    let mut lines = nav.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect("column");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let used_max = rows.iter().map(|r| r[col("used")]).fold(0.0, f64::max);
    assert!(used_max >= 2.0, "towers used at most {used_max}:\n{nav}");
    let last = rows.last().expect("epochs");
    let e2 = ((last[col("x_m")] - uav[0]).powi(2) + (last[col("y_m")] - uav[1]).powi(2)).sqrt();
    println!("epochs {}, towers used at most {used_max}, final 2-D error {e2:.2} m (GNSS fix 2.24 m off)", rows.len());
    assert!(e2 < 3.0, "final 2-D error {e2} m:\n{nav}");
    assert!(rows.iter().all(|r| r[col("rejected")] == 0.0), "{nav}");
}
