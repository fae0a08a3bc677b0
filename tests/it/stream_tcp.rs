//! `cellnav stream` against offline `cellnav navigate` on the same two synthetic captures (a UAV and a
//! base, two towers of known geometry): from the capture file, and live over TCP with `serve
//! --realtime` as the radio and `base` publishing the base's pseudoranges. The navigation must agree
//! within 1 cm at every epoch, and the stream must end on its own (end of stream) with exit 0.

use crate::common;
use crate::peers::pr_json;
use std::path::Path;
use std::process::{Child, Command, Stdio};

const C: f64 = 299_792_458.0;
const FS: f64 = 7.68e6;
pub(crate) const TOWERS: [(u16, [f64; 3]); 2] =
    [(17, [500.0, 0.0, 30.0]), (250, [0.0, 800.0, 30.0])];
pub(crate) const BASE: [f64; 3] = [0.0, 0.0, 10.0];
pub(crate) const UAV: [f64; 3] = [100.0, 50.0, 40.0];
const DATETIME: &str = "2026-12-01T12:00:00Z";

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_cellnav")
}

pub(crate) fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// `cellnav synth` of a 7.68 Msps capture `name` at `pos` with both towers at 20 dB per RE.
pub(crate) fn synth(dir: &Path, name: &str, pos: [f64; 3], seed: u32, ms: u32) {
    let mut args: Vec<String> = vec![
        "synth".into(),
        "--out".into(),
        dir.join(name).display().to_string(),
    ];
    for (pci, t) in TOWERS {
        args.push("--cell".into());
        args.push(format!("pci={pci},n_rb=25,delay={}", dist(pos, t) / C * FS));
    }
    for s in [
        "--rate",
        "7.68e6",
        "--snr-db",
        "20",
        "--freq",
        "1955e6",
        "--datetime",
        DATETIME,
    ] {
        args.push(s.into());
    }
    args.extend([
        "--duration-ms".into(),
        ms.to_string(),
        "--seed".into(),
        seed.to_string(),
    ]);
    let out = Command::new(exe()).args(&args).output().expect("runs");
    assert!(
        out.status.success(),
        "synth: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Writes the GNSS fix and the towers; returns the common navigate/stream options.
fn fixtures(d: &Path) -> Vec<String> {
    let t0 = 1_796_126_400.0; // DATETIME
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
    vec![
        "--gnss".into(),
        d.join("gnss.csv").display().to_string(),
        "--towers".into(),
        d.join("towers.csv").display().to_string(),
    ]
}

/// The rows of a navigation CSV as numbers (NaN where empty).
pub(crate) fn read_nav(p: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    text.lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// `cellnav navigate` of the UAV and base captures in `d` with the options `common`: its rows.
pub(crate) fn offline(d: &Path, common: &[String]) -> Vec<Vec<f64>> {
    let out = Command::new(exe())
        .arg("navigate")
        .args(common)
        .args(["--uav", &d.join("uav.sigmf-meta").display().to_string()])
        .args(["--base", &d.join("base.sigmf-meta").display().to_string()])
        .args([
            "--base-position",
            "0,0,10",
            "--out",
            &d.join("nav_off.csv").display().to_string(),
        ])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "navigate: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    read_nav(&d.join("nav_off.csv"))
}

/// Asserts the two navigation outputs have the same epochs and positions within 1 cm.
pub(crate) fn assert_same(off: &[Vec<f64>], live: &[Vec<f64>], what: &str) {
    assert!(
        off.len() > 20,
        "offline navigate gave only {} epochs",
        off.len()
    );
    assert_eq!(off.len(), live.len(), "{what}: epochs differ in number");
    let mut worst = 0.0f64;
    for (a, b) in off.iter().zip(live) {
        assert!(
            (a[0] - b[0]).abs() < 1e-5,
            "{what}: epoch times {} vs {}",
            a[0],
            b[0]
        );
        let e = dist([a[1], a[2], a[3]], [b[1], b[2], b[3]]);
        worst = worst.max(e);
        assert_eq!(a[12], b[12], "{what}: towers used differ at t {}", a[0]);
    }
    println!(
        "{what}: {} epochs, largest position difference {:.2e} m",
        off.len(),
        worst
    );
    assert!(worst < 0.01, "{what}: positions differ by {worst} m");
    let last = off.last().expect("epochs");
    assert!(
        last[12] >= 2.0,
        "{what}: the last epoch used {} towers",
        last[12]
    );
}

/// Starts a process that prints `listening on ADDR` first; returns it and ADDR.
fn spawn_listener(args: &[String]) -> (Child, String) {
    let mut child = Command::new(exe())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawns");
    let addr = common::listening_addr(&mut child);
    (child, addr)
}

#[test]
fn stream_from_a_capture_file_equals_offline_navigate() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    synth(d, "uav", UAV, 5, 300);
    synth(d, "base", BASE, 6, 300);
    let common = fixtures(d);
    let off = offline(d, &common);
    let out = Command::new(exe())
        .arg("stream")
        .args(["--source", &d.join("uav.sigmf-meta").display().to_string()])
        .args(&common)
        .args(["--base", &d.join("base.sigmf-meta").display().to_string()])
        .args([
            "--base-position",
            "0,0,10",
            "--out",
            &d.join("nav.csv").display().to_string(),
        ])
        .args(["--out-pr", &d.join("pr.csv").display().to_string()])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "stream: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_same(&off, &read_nav(&d.join("nav.csv")), "stream from file");
    let pr = std::fs::read_to_string(d.join("pr.csv")).expect("pr.csv");
    assert!(pr.lines().count() > 50, "{pr}");
    let summary = std::fs::read_to_string(d.join("nav.summary.json")).expect("summary");
    assert!(summary.contains("\"dropped_samples\": 0"), "{summary}");
}

#[test]
fn stream_over_tcp_with_a_base_link_equals_offline_navigate() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    synth(d, "uav", UAV, 5, 300);
    synth(d, "base", BASE, 6, 300);
    let common = fixtures(d);
    let off = offline(d, &common);
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    let raw = s(&[
        "--format",
        "sc16",
        "--rate",
        "7680000",
        "--freq",
        "1955e6",
        "--start-time",
        DATETIME,
    ]);
    let (mut serve_uav, uav_addr) = spawn_listener(
        &[s(&[
            "serve",
            &d.join("uav.sigmf-meta").display().to_string(),
            "--listen",
            "127.0.0.1:0",
            "--realtime",
            "--format",
            "sc16",
        ])]
        .concat(),
    );
    let (mut serve_base, base_addr) = spawn_listener(
        &[s(&[
            "serve",
            &d.join("base.sigmf-meta").display().to_string(),
            "--listen",
            "127.0.0.1:0",
            "--realtime",
            "--format",
            "sc16",
        ])]
        .concat(),
    );
    let (mut base, link_addr) = spawn_listener(
        &[
            s(&[
                "base",
                "--source",
                &format!("tcp://{base_addr}"),
                "--position",
                "0,0,10",
                "--listen",
                "127.0.0.1:0",
                "--linger",
                "30",
                "--quiet",
            ]),
            raw.clone(),
        ]
        .concat(),
    );
    let out = Command::new(exe())
        .args(["stream", "--source", &format!("tcp://{uav_addr}")])
        .args(&raw)
        .args(&common)
        .args(["--base", &format!("tcp://{link_addr}")])
        .args(["--out", &d.join("nav.csv").display().to_string()])
        .output()
        .expect("runs");
    let _ = base.kill();
    let _ = base.wait();
    let su = serve_uav.wait().expect("serve exits");
    let sb = serve_base.wait().expect("serve exits");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stream: {err}");
    assert!(su.success() && sb.success(), "serve failed");
    assert!(err.contains("end of stream"), "{err}");
    let summary = std::fs::read_to_string(d.join("nav.summary.json")).expect("summary");
    println!("{summary}");
    assert!(
        summary.contains("\"dropped_samples\": 0"),
        "samples were dropped: {summary}"
    );
    assert_same(&off, &read_nav(&d.join("nav.csv")), "stream over TCP");
}

#[test]
fn a_base_link_that_drops_is_redialled_and_the_navigation_equals_offline_navigate() {
    use std::io::Write;
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    synth(d, "uav", UAV, 5, 300);
    synth(d, "base", BASE, 6, 300);
    let common = fixtures(d);
    let base_csv = d.join("base.csv");
    let out = Command::new(exe())
        .args(["track", &d.join("base.sigmf-meta").display().to_string()])
        .args(["--out", &base_csv.display().to_string()])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "track: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&base_csv).expect("base csv");
    let rows: Vec<String> = text.lines().skip(1).map(str::to_string).collect();
    let t_of = |r: &String| {
        r.split(',')
            .next()
            .and_then(|t| t.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    let t_mid = t_of(&rows[rows.len() / 2]);
    let t_end = rows.iter().map(t_of).fold(0.0, f64::max) + 1.0;
    // A base that sends the first half of its rows, drops the connection, and on the re-dial sends
    // its backlog (every row: the first half again) and ends.
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = l.local_addr().expect("addr");
    let hello = "{\"type\":\"hello\",\"version\":1,\"position\":[0,0,10],\"clock_m\":0}\n";
    let server = std::thread::spawn(move || {
        let (mut s, _) = l.accept().expect("accept");
        let mut first = hello.to_string();
        for r in rows.iter().filter(|r| t_of(r) < t_mid) {
            first += &(pr_json(r) + "\n");
        }
        first += &format!("{{\"type\":\"progress\",\"t_s\":{t_mid}}}\n");
        s.write_all(first.as_bytes()).expect("writes");
        drop(s);
        let (mut s, _) = l.accept().expect("accept the re-dial");
        let mut all = hello.to_string();
        for r in &rows {
            all += &(pr_json(r) + "\n");
        }
        all += &format!("{{\"type\":\"progress\",\"t_s\":{t_end}}}\n{{\"type\":\"end\"}}\n");
        s.write_all(all.as_bytes()).expect("writes");
        // Keep the connection open until the subscriber has read the end.
        let mut buf = [0u8; 16];
        let _ = std::io::Read::read(&mut s, &mut buf);
    });
    let off_out = Command::new(exe())
        .arg("navigate")
        .args(&common)
        .args(["--uav", &d.join("uav.sigmf-meta").display().to_string()])
        .args(["--base", &base_csv.display().to_string()])
        .args(["--base-position", "0,0,10"])
        .args(["--out", &d.join("nav_off.csv").display().to_string()])
        .output()
        .expect("runs");
    assert!(
        off_out.status.success(),
        "navigate: {}",
        String::from_utf8_lossy(&off_out.stderr)
    );
    let off = read_nav(&d.join("nav_off.csv"));
    let out = Command::new(exe())
        .args([
            "stream",
            "--source",
            &d.join("uav.sigmf-meta").display().to_string(),
        ])
        .args(&common)
        .args(["--base", &format!("tcp://{addr}")])
        .args(["--out", &d.join("nav.csv").display().to_string()])
        .output()
        .expect("runs");
    server.join().expect("base server");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stream: {err}");
    assert!(
        err.contains("re-dialling") && err.contains("re-connected"),
        "{err}"
    );
    let summary = std::fs::read_to_string(d.join("nav.summary.json")).expect("summary");
    assert!(summary.contains("\"base_redials\": 1"), "{summary}");
    assert!(
        summary.contains("\"duplicate_base\": 0"),
        "duplicates reached the navigator: {summary}"
    );
    assert_same(
        &off,
        &read_nav(&d.join("nav.csv")),
        "stream with a re-dialled base link",
    );
}
