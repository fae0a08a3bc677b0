//! Attacks on the base link (docs/security.md): a forged base (wrong key, altered fields, plain
//! lines), a replayed recording, repeated and reordered lines, stale lines, a flood, an oversize
//! line; the ramp attack through a relay; keys that differ or are on one side only; bad key
//! files. Every bad line must be refused and counted, and the navigation must equal the one without
//! the attacker's lines.
//!
//! Fixtures: a static UAV and a base, three towers, 6 PRB at 1.92 Msps, [`CAPTURE_MS`] long.

use crate::common;
use crate::peers::{closed_within, pr_json};
use cellnav::pipeline::base_auth::{self, LinkKey, NONCE_BYTES};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::thread::JoinHandle;

const C: f64 = 299_792_458.0;
const FS: f64 = 1.92e6;
const TOWERS: [(u16, [f64; 3]); 3] = [
    (17, [500.0, 0.0, 30.0]),
    (250, [0.0, 800.0, 30.0]),
    (300, [-600.0, -400.0, 40.0]),
];
/// Each tower's transmit offset, samples (unsynchronised towers: the base differences it away), so
/// that the three frame timings lie apart for the cell search.
const TX_OFFSET: [f64; 3] = [0.0, 40.25, 91.5];
const BASE: [f64; 3] = [0.0, 0.0, 10.0];
const UAV: [f64; 3] = [100.0, 50.0, 40.0];
const DATETIME: &str = "2026-12-01T12:00:00Z";
const T0_S: f64 = 1_796_126_400.0;
/// Length of the captures, ms (CELLNAV_RAMP_MS overrides it, for the 8 s ramp by hand).
const CAPTURE_MS: u32 = 2000;
/// The ramp: 2 m/s added to one tower's base pseudorange.
const RAMP_M_PER_S: f64 = 2.0;
const RAMP_PCI: u16 = 250;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_cellnav")
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn capture_ms() -> u32 {
    std::env::var("CELLNAV_RAMP_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(CAPTURE_MS)
}

fn run_ok(args: &[String]) -> Output {
    let out = Command::new(exe()).args(args).output().expect("runs");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn synth(dir: &Path, name: &str, pos: [f64; 3], seed: u32) {
    let mut args: Vec<String> = vec![
        "synth".into(),
        "--out".into(),
        dir.join(name).display().to_string(),
    ];
    for ((pci, t), off) in TOWERS.iter().zip(TX_OFFSET) {
        args.push("--cell".into());
        args.push(format!(
            "pci={pci},n_rb=6,delay={}",
            dist(pos, *t) / C * FS + off
        ));
    }
    for s in ["--rate", "1.92e6", "--snr-db", "20", "--freq", "1955e6"] {
        args.push(s.into());
    }
    args.extend([
        "--datetime".into(),
        DATETIME.into(),
        "--duration-ms".into(),
        capture_ms().to_string(),
        "--seed".into(),
        seed.to_string(),
    ]);
    run_ok(&args);
}

/// The shared fixtures: captures, GNSS, towers, keys, the base's rows.
struct Fix {
    _dir: tempfile::TempDir,
    d: PathBuf,
    common: Vec<String>,
    key: PathBuf,
    other_key: PathBuf,
    /// The base's `track` CSV rows (no header).
    rows: Vec<String>,
}

fn private_file(p: &Path, text: &[u8]) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::write(p, text).expect("write");
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o600)).expect("chmod");
}

fn fix() -> &'static Fix {
    static F: OnceLock<Fix> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let d = dir.path().to_path_buf();
        synth(&d, "uav", UAV, 5);
        synth(&d, "base", BASE, 6);
        // GNSS once a second (3 m / 5 m sigma), off the truth by a fixed pattern of up to 2 m: three
        // tower differences alone do not fix position and clock.
        let mut gnss = String::from("t_s,x_m,y_m,z_m,sigma_h_m,sigma_v_m\n");
        for k in 0..=capture_ms() / 1000 {
            let e = [[2.0, -2.0, 1.0], [-1.0, 1.5, -2.0], [0.5, 1.0, 2.0]][k as usize % 3];
            gnss += &format!(
                "{},{},{},{},3,5\n",
                T0_S + f64::from(k),
                UAV[0] + e[0],
                UAV[1] + e[1],
                UAV[2] + e[2]
            );
        }
        std::fs::write(d.join("gnss.csv"), gnss).expect("write");
        let mut towers = String::from("pci,x_m,y_m,z_m\n");
        for (pci, t) in TOWERS {
            towers += &format!("{pci},{},{},{}\n", t[0], t[1], t[2]);
        }
        std::fs::write(d.join("towers.csv"), towers).expect("write");
        let key = d.join("base.key");
        private_file(&key, b"0123456789abcdef0123456789abcdef\n");
        let other_key = d.join("other.key");
        private_file(&other_key, b"fedcba9876543210fedcba9876543210\n");
        run_ok(&[
            "track".into(),
            d.join("base.sigmf-meta").display().to_string(),
            "--out".into(),
            d.join("base.csv").display().to_string(),
        ]);
        let rows = std::fs::read_to_string(d.join("base.csv"))
            .expect("base csv")
            .lines()
            .skip(1)
            .map(str::to_string)
            .collect();
        let common = vec![
            "--gnss".into(),
            d.join("gnss.csv").display().to_string(),
            "--towers".into(),
            d.join("towers.csv").display().to_string(),
        ];
        Fix {
            _dir: dir,
            d,
            common,
            key,
            other_key,
            rows,
        }
    })
}

fn key_bytes(p: &Path) -> LinkKey {
    LinkKey::from_file(p).expect("key")
}

fn t_of(line: &str) -> Option<f64> {
    let v: serde_json::Value = serde_json::from_str(line).ok()?;
    v.get("t_s").and_then(serde_json::Value::as_f64)
}

/// The plain lines of an honest session with their times: hello, the rows, progress, end.
fn honest_lines() -> Vec<(String, Option<f64>)> {
    let f = fix();
    let mut out = vec![(
        "{\"type\":\"hello\",\"version\":1,\"position\":[0,0,10],\"clock_m\":0}".to_string(),
        None,
    )];
    let mut t_end = 0.0f64;
    for r in &f.rows {
        let l = pr_json(r);
        let t = t_of(&l);
        t_end = t_end.max(t.unwrap_or(0.0));
        out.push((l, t));
    }
    out.push((
        format!("{{\"type\":\"progress\",\"t_s\":{}}}", t_end + 1.0),
        Some(t_end + 1.0),
    ));
    out.push(("{\"type\":\"end\"}".into(), Some(t_end + 1.0)));
    out
}

/// Reads the subscribe line of a keyed UAV; its nonce.
fn read_subscribe(s: &TcpStream) -> [u8; NONCE_BYTES] {
    let mut line = String::new();
    BufReader::new(s.try_clone().expect("clone"))
        .read_line(&mut line)
        .expect("subscribe line");
    base_auth::parse_subscribe(&line).expect("a valid subscribe line")
}

/// A test base: serves one scripted connection per closure, in order; each gets the socket and the
/// UAV's nonce, and returns after writing its lines.
type Script = Box<dyn FnOnce(&mut TcpStream, [u8; NONCE_BYTES]) + Send>;

fn test_base(conns: Vec<Script>) -> (String, JoinHandle<()>) {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = l.local_addr().expect("addr").to_string();
    let h = std::thread::spawn(move || {
        for script in conns {
            let (mut s, _) = l.accept().expect("accept");
            s.write_all(b"{\"type\":\"auth_required\",\"version\":2}\n")
                .expect("writes");
            let nonce = read_subscribe(&s);
            script(&mut s, nonce);
            let _ = s.flush();
            // Hold the connection until the UAV is done with it.
            let _ = s.set_read_timeout(Some(std::time::Duration::from_secs(20)));
            let mut buf = [0u8; 64];
            let _ = s.read(&mut buf);
        }
    });
    (addr, h)
}

fn write_lines(s: &mut TcpStream, lines: &[String]) {
    let mut all = String::new();
    for l in lines {
        all += l;
        all.push('\n');
    }
    let _ = s.write_all(all.as_bytes());
}

/// An honest session sealed for `nonce`, without the lines at `skip` (indices of honest_lines).
fn sealed_session(key: &LinkKey, nonce: &[u8; NONCE_BYTES], skip: &[usize]) -> Vec<String> {
    honest_lines()
        .iter()
        .enumerate()
        .filter(|(i, _)| !skip.contains(i))
        .map(|(i, (l, t))| base_auth::seal(key, nonce, i as u64, *t, l))
        .collect()
}

/// Navigation rows of a CSV.
fn read_nav(p: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// A `stream` run of the UAV capture against `base` (tcp://...), with or without a key.
struct Run {
    nav: Vec<Vec<f64>>,
    summary: serde_json::Value,
    err: String,
    code: Option<i32>,
}

fn stream(tag: &str, base: &str, key: Option<&Path>) -> Run {
    let f = fix();
    let out_csv = f.d.join(format!("nav_{tag}.csv"));
    let mut args: Vec<String> = vec![
        "stream".into(),
        "--quiet".into(),
        "--source".into(),
        f.d.join("uav.sigmf-meta").display().to_string(),
        "--base".into(),
        base.into(),
        "--out".into(),
        out_csv.display().to_string(),
    ];
    args.extend(f.common.iter().cloned());
    if let Some(k) = key {
        args.extend(["--base-key-file".into(), k.display().to_string()]);
    }
    let out = Command::new(exe()).args(&args).output().expect("runs");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let summary = std::fs::read_to_string(f.d.join(format!("nav_{tag}.summary.json")))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or(serde_json::Value::Null);
    Run {
        nav: if out.status.success() {
            read_nav(&out_csv)
        } else {
            Vec::new()
        },
        summary,
        err,
        code: out.status.code(),
    }
}

impl Run {
    fn count(&self, name: &str) -> u64 {
        self.summary["pipeline"][name].as_u64().unwrap_or(u64::MAX)
    }
    fn ok(self, what: &str) -> Self {
        assert_eq!(self.code, Some(0), "{what}: {}", self.err);
        self
    }
}

/// The navigation of two runs is the same epoch by epoch (within 1 um).
fn assert_same_nav(a: &[Vec<f64>], b: &[Vec<f64>], what: &str) {
    assert!(a.len() > 20, "{what}: only {} epochs", a.len());
    assert_eq!(a.len(), b.len(), "{what}: epochs differ in number");
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        assert!(
            (x[0] - y[0]).abs() < 1e-6,
            "{what}: times {} vs {}",
            x[0],
            y[0]
        );
        worst = worst.max(dist([x[1], x[2], x[3]], [y[1], y[2], y[3]]));
        assert_eq!(x[12], y[12], "{what}: towers used differ at t {}", x[0]);
    }
    println!(
        "{what}: {} epochs, largest difference {worst:.2e} m",
        a.len()
    );
    assert!(worst < 1e-6, "{what}: positions differ by {worst} m");
}

/// The honest keyed session through the test base: the reference of the attacks.
fn reference() -> &'static Run {
    static R: OnceLock<Run> = OnceLock::new();
    R.get_or_init(|| {
        let key = key_bytes(&fix().key);
        let (addr, h) = test_base(vec![Box::new(move |s, n| {
            write_lines(s, &sealed_session(&key, &n, &[]))
        })]);
        let r = stream("reference", &format!("tcp://{addr}"), Some(&fix().key)).ok("reference");
        h.join().expect("test base");
        for c in [
            "base_auth_failed",
            "base_replayed",
            "base_stale",
            "base_missing",
        ] {
            assert_eq!(r.count(c), 0, "reference: {c}: {}", r.summary);
        }
        // The fixture reaches the navigator with every tower (the EKF's gate decides per epoch).
        let three = r.nav.iter().filter(|e| e[12] == 3.0).count();
        assert!(three > 0, "reference: no epoch uses the three towers");
        r
    })
}

#[test]
fn the_keyed_link_gives_the_navigation_of_the_base_file() {
    let f = fix();
    let r = reference();
    let mut args: Vec<String> = vec![
        "stream".into(),
        "--quiet".into(),
        "--source".into(),
        f.d.join("uav.sigmf-meta").display().to_string(),
        "--base".into(),
        f.d.join("base.csv").display().to_string(),
        "--base-position".into(),
        "0,0,10".into(),
        "--out".into(),
        f.d.join("nav_file.csv").display().to_string(),
    ];
    args.extend(f.common.iter().cloned());
    run_ok(&args);
    let file = read_nav(&f.d.join("nav_file.csv"));
    assert_same_nav(&file, &r.nav, "keyed link vs base file");
}

#[test]
fn forged_altered_and_plain_lines_are_refused_and_the_navigation_is_unchanged() {
    let key = key_bytes(&fix().key);
    let wrong = key_bytes(&fix().other_key);
    let injected = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let inj = injected.clone();
    let (addr, h) = test_base(vec![Box::new(move |s, n| {
        let honest = sealed_session(&key, &n, &[]);
        let plain = honest_lines();
        let mut out = Vec::new();
        for (i, l) in honest.iter().enumerate() {
            let is_pr = plain[i].0.contains("\"pr\"");
            if is_pr && i % 7 == 3 {
                // The next line, sealed with another key, its pseudorange moved by 30 m.
                let moved = plain[i]
                    .0
                    .replace("\"pseudorange_m\":", "\"pseudorange_m\":30+");
                let moved = moved.replace("30+-", "-").replace("30+", "");
                out.push(base_auth::seal(&wrong, &n, i as u64, plain[i].1, &moved));
                // The line itself with one digit of its pseudorange changed.
                let k = l.find("\"pseudorange_m\":").expect("field") + 17;
                let mut altered = l.clone().into_bytes();
                altered[k] = if altered[k] == b'9' { b'8' } else { b'9' };
                out.push(String::from_utf8(altered).expect("utf8"));
                // A plain (unauthenticated) copy.
                out.push(plain[i].0.clone());
                inj.fetch_add(3, std::sync::atomic::Ordering::Relaxed);
            }
            out.push(l.clone());
        }
        write_lines(s, &out);
    })]);
    let r = stream("forged", &format!("tcp://{addr}"), Some(&fix().key)).ok("forged");
    h.join().expect("test base");
    let n = injected.load(std::sync::atomic::Ordering::Relaxed);
    println!(
        "forged: {n} lines injected; summary {}",
        r.summary["pipeline"]
    );
    assert!(n > 30, "{n}");
    assert_eq!(r.count("base_auth_failed"), n, "{}", r.err);
    assert_eq!(r.count("base_replayed"), 0);
    assert_eq!(r.count("base_missing"), 0);
    assert!(r.err.contains("failed authentication"), "{}", r.err);
    // Rate-limited: far fewer log lines than refused lines.
    let logged = r.err.matches("failed authentication").count() as u64;
    assert!(logged < n / 5, "{logged} log lines for {n} refusals");
    assert_same_nav(&reference().nav, &r.nav, "with forged lines");
}

#[test]
fn replayed_repeated_reordered_and_stale_lines_are_refused() {
    let plain = honest_lines();
    let prs: Vec<usize> = (0..plain.len())
        .filter(|&i| plain[i].0.contains("\"pr\""))
        .collect();
    // Swapped pairs: (i, i+1) sent as i+1, i: the UAV refuses i (behind in sequence).
    let swaps: Vec<usize> = prs.iter().copied().filter(|i| i % 23 == 5).collect();
    let skip = swaps.clone();
    let key = key_bytes(&fix().key);
    // The reference: the same session without the lines the swaps cost.
    let key2 = key.clone();
    let (addr, h) = test_base(vec![Box::new(move |s, n| {
        write_lines(s, &sealed_session(&key2, &n, &skip))
    })]);
    let without = stream(
        "without_swapped",
        &format!("tcp://{addr}"),
        Some(&fix().key),
    )
    .ok("without swapped");
    h.join().expect("test base");
    let counts = std::sync::Arc::new(std::sync::Mutex::new((0u64, 0u64)));
    let c2 = counts.clone();
    let swaps2 = swaps.clone();
    let (addr, h) = test_base(vec![Box::new(move |s, n| {
        let plain = honest_lines();
        let honest = sealed_session(&key, &n, &[]);
        // A recording of another connection: the right key, another nonce.
        let recording = sealed_session(&key, &[0x5a; NONCE_BYTES], &[]);
        let (mut replayed, mut stale) = (0u64, 0u64);
        let mut out: Vec<String> = Vec::new();
        let mut seq = 0u64;
        let mut i = 0;
        while i < honest.len() {
            // Honest lines keep their own sequence numbers; the stale ones take the next free one.
            if swaps2.contains(&i) && i + 1 < honest.len() {
                out.push(honest[i + 1].clone());
                out.push(honest[i].clone());
                replayed += 1;
                i += 2;
                seq = i as u64;
                continue;
            }
            out.push(honest[i].clone());
            if plain[i].0.contains("\"pr\"") && i % 11 == 4 {
                out.push(recording[i].clone());
                out.push(honest[i - 2].clone());
                replayed += 2;
            }
            i += 1;
            seq = i as u64;
        }
        let _ = seq;
        // A stale line: authentic, next in sequence, 20 s old; the end follows it.
        let end = out.pop().expect("end");
        let t = T0_S - 20.0;
        let stale_row = "{\"type\":\"alive\"}";
        let last = honest.len() as u64 - 1;
        out.push(base_auth::seal(&key, &n, last + 1, Some(t), stale_row));
        stale += 1;
        // The end again, with the sequence after the stale line (the original end is a repeat now).
        let _ = end;
        out.push(base_auth::seal(
            &key,
            &n,
            last + 2,
            plain[plain.len() - 1].1,
            &plain[plain.len() - 1].0,
        ));
        *c2.lock().expect("lock") = (replayed, stale);
        write_lines(s, &out);
    })]);
    let r = stream("replayed", &format!("tcp://{addr}"), Some(&fix().key)).ok("replayed");
    h.join().expect("test base");
    let (replayed, stale) = *counts.lock().expect("lock");
    println!(
        "replayed: {replayed} replayed/repeated/reordered, {stale} stale; summary {}",
        r.summary["pipeline"]
    );
    assert!(replayed > 20, "{replayed}");
    assert_eq!(r.count("base_replayed"), replayed, "{}", r.err);
    assert_eq!(r.count("base_stale"), stale, "{}", r.err);
    assert_eq!(r.count("base_auth_failed"), 0);
    // Each swap costs one line (seen as missing), the stale line one, the end it displaced one.
    assert_eq!(r.count("base_missing"), swaps.len() as u64 + 2);
    assert_eq!(without.count("base_missing"), swaps.len() as u64);
    assert!(r.err.contains("another connection"), "{}", r.err);
    assert_same_nav(&without.nav, &r.nav, "with replayed lines");
}

#[test]
fn a_flood_and_an_oversize_line_cut_the_connection_and_the_link_recovers() {
    let key = key_bytes(&fix().key);
    let wrong = key_bytes(&fix().other_key);
    let k3 = key.clone();
    let (addr, h) = test_base(vec![
        Box::new(move |s, n| {
            // 40 MB of forged lines, as fast as the socket takes them.
            let l = base_auth::seal(&wrong, &n, 1, Some(T0_S), &honest_lines()[1].0) + "\n";
            let block = l.repeat(1 + (1 << 20) / l.len());
            for _ in 0..40 {
                if s.write_all(block.as_bytes()).is_err() {
                    break;
                }
            }
        }),
        Box::new(move |s, n| {
            let hello = base_auth::seal(&key, &n, 0, None, &honest_lines()[0].0) + "\n";
            let _ = s.write_all(hello.as_bytes());
            let _ = s.write_all(&vec![b'x'; 100_000]);
        }),
        Box::new(move |s, n| write_lines(s, &sealed_session(&k3, &n, &[]))),
    ]);
    let r = stream("flood", &format!("tcp://{addr}"), Some(&fix().key)).ok("flood");
    h.join().expect("test base");
    println!("flood: summary {}", r.summary["pipeline"]);
    assert_eq!(r.count("base_floods"), 1, "{}", r.err);
    assert_eq!(r.count("base_oversize"), 1, "{}", r.err);
    assert_eq!(r.count("base_redials"), 2);
    assert!(r.count("base_auth_failed") > 10_000);
    assert!(r.err.contains("a flood"), "{}", r.err);
    assert_same_nav(
        &reference().nav,
        &r.nav,
        "after a flood and an oversize line",
    );
}

/// Starts a process that prints `listening on ADDR` first; returns it and ADDR.
fn spawn_listener(args: &[String]) -> (Child, String) {
    let mut child = Command::new(exe())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawns");
    let addr = common::listening_addr(&mut child);
    (child, addr)
}

fn real_base(key: Option<&Path>) -> (Child, String) {
    let f = fix();
    let mut args: Vec<String> = vec![
        "base".into(),
        f.d.join("base.sigmf-meta").display().to_string(),
        "--position".into(),
        "0,0,10".into(),
        "--listen".into(),
        "127.0.0.1:0".into(),
        "--linger".into(),
        "600".into(),
        "--quiet".into(),
    ];
    if let Some(k) = key {
        args.extend(["--key-file".into(), k.display().to_string()]);
    }
    spawn_listener(&args)
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Relay {
    Honest,
    /// Adds the ramp to the attacked tower's pseudoranges (in place, digits rewritten).
    Ramp,
    /// Drops the lines the ramp would alter.
    Drop,
}

/// A relay between a base and one UAV: forwards both ways, rewriting the base's lines; returns the
/// lines it altered or dropped.
fn relay(base: String, mode: Relay) -> (String, JoinHandle<u64>) {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = l.local_addr().expect("addr").to_string();
    let h = std::thread::spawn(move || {
        let (uav, _) = l.accept().expect("accept");
        let up = TcpStream::connect(&base).expect("base");
        let (mut u_in, mut up_out) = (
            uav.try_clone().expect("clone"),
            up.try_clone().expect("clone"),
        );
        std::thread::spawn(move || {
            let _ = std::io::copy(&mut u_in, &mut up_out);
            // The UAV is gone: end the base side too, which ends the loop below.
            let _ = up_out.shutdown(std::net::Shutdown::Both);
        });
        let mut touched = 0u64;
        let mut uav = uav;
        let mut t_first: Option<f64> = None;
        for line in BufReader::new(up).lines() {
            let Ok(mut line) = line else { break };
            let pci_tag = format!("\"pci\":{RAMP_PCI},");
            if line.contains("\"type\":\"pr\"") && line.contains(&pci_tag) {
                let v: serde_json::Value = serde_json::from_str(&line).expect("json");
                let msg = if v.get("msg").is_some() {
                    &v["msg"]
                } else {
                    &v
                };
                let t = msg["t_s"].as_f64().expect("t_s");
                let t0 = *t_first.get_or_insert(t);
                let rho = msg["pseudorange_m"].as_f64().expect("rho");
                if t - t0 >= 0.2 {
                    touched += 1;
                    match mode {
                        Relay::Honest => {}
                        Relay::Drop => continue,
                        Relay::Ramp => {
                            let old = format!(
                                "\"pseudorange_m\":{}",
                                serde_json::to_string(&rho).expect("f64")
                            );
                            assert!(line.contains(&old), "{line} / {old}");
                            let new = rho + RAMP_M_PER_S * (t - t0 - 0.2);
                            line = line.replacen(
                                &old,
                                &format!(
                                    "\"pseudorange_m\":{}",
                                    serde_json::to_string(&new).expect("f64")
                                ),
                                1,
                            );
                        }
                    }
                }
            }
            if uav.write_all(format!("{line}\n").as_bytes()).is_err() {
                break;
            }
        }
        touched
    });
    (addr, h)
}

/// The attack: a relay adds a 2 m/s ramp to one tower's base pseudorange. Without a key it
/// moves the UAV; with one, every altered line is refused and the navigation equals the one
/// without those lines.
#[test]
fn the_ramp_attack_moves_an_unkeyed_uav_and_is_refused_with_a_key() {
    let f = fix();
    let (mut plain_base, plain_addr) = real_base(None);
    let (mut keyed_base, keyed_addr) = real_base(Some(&f.key));
    let through = |tag: &str, base: &str, mode: Relay, key: Option<&Path>| {
        let (addr, h) = relay(base.to_string(), mode);
        let r = stream(tag, &format!("tcp://{addr}"), key).ok(tag);
        (r, h.join().expect("relay"))
    };
    let (honest, _) = through("ramp_honest", &plain_addr, Relay::Honest, None);
    let (ramped, _) = through("ramp_unkeyed", &plain_addr, Relay::Ramp, None);
    let (keyed, altered) = through("ramp_keyed", &keyed_addr, Relay::Ramp, Some(&f.key));
    let (dropped, n_dropped) = through("ramp_dropped", &keyed_addr, Relay::Drop, Some(&f.key));
    let _ = plain_base.kill();
    let _ = keyed_base.kill();
    let _ = plain_base.wait();
    let _ = keyed_base.wait();
    // The error at the last epoch (the filter has converged from the GNSS fix by then).
    let err = |n: &[Vec<f64>]| n.last().map_or(f64::NAN, |e| dist([e[1], e[2], e[3]], UAV));
    let moved = honest
        .nav
        .iter()
        .zip(&ramped.nav)
        .map(|(a, b)| dist([a[1], a[2], a[3]], [b[1], b[2], b[3]]))
        .fold(0.0f64, f64::max);
    println!(
        "ramp over {} ms: honest final error {:.2} m; unkeyed: moved up to {moved:.2} m from the \
         honest solution (final error {:.2} m); keyed: {altered} lines altered, {} refused, \
         final error {:.2} m",
        capture_ms(),
        err(&honest.nav),
        err(&ramped.nav),
        keyed.count("base_auth_failed"),
        err(&keyed.nav)
    );
    assert!(altered > 50, "{altered}");
    assert!(moved > 1.0, "the ramp moved the unkeyed UAV only {moved} m");
    assert_eq!(ramped.count("base_auth_failed"), 0);
    assert_eq!(keyed.count("base_auth_failed"), altered, "{}", keyed.err);
    assert_eq!(n_dropped, altered);
    assert_same_nav(
        &dropped.nav,
        &keyed.nav,
        "ramp refused vs ramp lines dropped",
    );
}

#[test]
fn keys_that_differ_are_reported_within_a_second_and_every_line_fails() {
    let f = fix();
    let (mut base, addr) = real_base(Some(&f.key));
    let r = stream("wrong_key", &format!("tcp://{addr}"), Some(&f.other_key)).ok("wrong key");
    let _ = base.kill();
    let _ = base.wait();
    println!("wrong key: summary {}", r.summary["pipeline"]);
    assert!(
        r.err.contains("the keys of base and UAV differ"),
        "{}",
        r.err
    );
    // Every row the base made, and its hello, progress and end lines, failed.
    assert!(
        r.count("base_auth_failed") > f.rows.len() as u64,
        "{} of {} rows",
        r.count("base_auth_failed"),
        f.rows.len()
    );
    let towers_used: f64 = r.nav.iter().map(|e| e[12]).fold(0.0, f64::max);
    assert_eq!(towers_used, 0.0, "a base row was used");
}

#[test]
fn a_key_on_one_side_only_stops_the_uav_at_start_with_one_line() {
    let f = fix();
    // An unauthenticated base, a UAV with a key.
    let (mut base, addr) = real_base(None);
    let r = stream("uav_key_only", &format!("tcp://{addr}"), Some(&f.key));
    let _ = base.kill();
    let _ = base.wait();
    assert_eq!(r.code, Some(2), "{}", r.err);
    let last = r.err.lines().last().unwrap_or_default();
    assert!(last.starts_with("error: base link tcp://"), "{last}");
    assert!(last.contains("unauthenticated lines"), "{last}");
    // A keyed base, a UAV without a key.
    let (mut base, addr) = real_base(Some(&f.key));
    let r = stream("base_key_only", &format!("tcp://{addr}"), None);
    let _ = base.kill();
    let _ = base.wait();
    assert_eq!(r.code, Some(2), "{}", r.err);
    let last = r.err.lines().last().unwrap_or_default();
    assert!(last.contains("--base-key-file"), "{last}");
}

#[test]
fn missing_empty_short_and_world_readable_key_files_are_refused() {
    use std::os::unix::fs::PermissionsExt;
    let f = fix();
    let d = tempfile::tempdir().expect("tempdir");
    let empty = d.path().join("empty.key");
    private_file(&empty, b"");
    let short = d.path().join("short.key");
    private_file(&short, b"abc\n");
    let open = d.path().join("open.key");
    std::fs::write(&open, b"0123456789abcdef0123456789abcdef").expect("write");
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o644)).expect("chmod");
    let missing = d.path().join("missing.key");
    for (k, what) in [
        (&missing, "No such file"),
        (&empty, "empty"),
        (&short, "too short"),
        (&open, "world-readable"),
    ] {
        for cmd in ["base", "stream"] {
            let mut args: Vec<String> = match cmd {
                "base" => vec![
                    "base".into(),
                    f.d.join("base.sigmf-meta").display().to_string(),
                    "--position".into(),
                    "0,0,10".into(),
                    "--listen".into(),
                    "127.0.0.1:0".into(),
                    "--key-file".into(),
                ],
                _ => vec![
                    "stream".into(),
                    "--source".into(),
                    f.d.join("uav.sigmf-meta").display().to_string(),
                    "--base".into(),
                    "tcp://127.0.0.1:9".into(),
                    "--out".into(),
                    d.path().join("nav.csv").display().to_string(),
                    "--base-key-file".into(),
                ],
            };
            args.push(k.display().to_string());
            if cmd == "stream" {
                args.extend(f.common.iter().cloned());
            }
            let out = Command::new(exe()).args(&args).output().expect("runs");
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd} {what}: {err}");
            let last = err.lines().last().unwrap_or_default();
            assert!(
                last.starts_with("error: ") && last.contains(what) && last.contains("key"),
                "{cmd} {what}: {last}"
            );
        }
    }
}

/// The hostile-peer test on a keyed base: a peer that never subscribes, one that sends garbage
/// instead, one that sends an oversize subscribe line, one that sends more after subscribing; each
/// is dropped, while a good subscriber gets the whole session, every line authentic and in sequence.
#[test]
fn a_keyed_base_drops_hostile_subscribers_and_serves_a_good_one() {
    let f = fix();
    let key = key_bytes(&f.key);
    let (mut base, addr) = real_base(Some(&f.key));
    let within = std::time::Duration::from_secs(5);
    let silent = TcpStream::connect(&addr).expect("connects");
    let mut garbage = TcpStream::connect(&addr).expect("connects");
    garbage
        .write_all(b"{\"type\":\"resume\"}\n\x00\xff")
        .expect("writes");
    let mut oversize = TcpStream::connect(&addr).expect("connects");
    let _ = oversize.write_all(&vec![b'{'; 10_000]);
    let mut chatty = TcpStream::connect(&addr).expect("connects");
    let nonce = base_auth::new_nonce();
    chatty
        .write_all(format!("{}\nmore\n", base_auth::subscribe_line(&nonce)).as_bytes())
        .expect("writes");
    let good = TcpStream::connect(&addr).expect("connects");
    let mut r = BufReader::new(good.try_clone().expect("clone"));
    let mut first = String::new();
    r.read_line(&mut first).expect("reads");
    assert_eq!(first.trim(), "{\"type\":\"auth_required\",\"version\":2}");
    let nonce = base_auth::new_nonce();
    (&good)
        .write_all(format!("{}\n", base_auth::subscribe_line(&nonce)).as_bytes())
        .expect("writes");
    let mut guard = base_auth::ReplayGuard::new(nonce, base_auth::REPLAY_WINDOW_S);
    let (mut rows, mut seqs, mut ended) = (0usize, 0u64, false);
    let _ = good.set_read_timeout(Some(std::time::Duration::from_secs(10)));
    for line in r.lines() {
        let line = line.expect("reads");
        let s = base_auth::open(&key, &line).expect("every line authentic");
        let a = guard.check(&s, f64::NEG_INFINITY).expect("in sequence");
        assert_eq!(a.missing, 0, "a line is missing before {}", s.seq);
        seqs += 1;
        match s.msg {
            cellnav::pipeline::base_link::BaseLine::Pr { .. } => rows += 1,
            cellnav::pipeline::base_link::BaseLine::End => {
                ended = true;
                break;
            }
            _ => {}
        }
    }
    let closed: Vec<Option<f64>> = [silent, garbage, oversize, chatty]
        .into_iter()
        .map(|s| closed_within(s, within))
        .collect();
    let _ = base.kill();
    let _ = base.wait();
    println!(
        "keyed base: good subscriber {seqs} lines, {rows} rows; hostile closed after {closed:?} s"
    );
    assert!(ended, "no end line");
    assert_eq!(rows, f.rows.len(), "rows the base tracked vs rows received");
    for (c, what) in closed
        .iter()
        .zip(["silent", "garbage", "oversize", "chatty"])
    {
        assert!(
            c.is_some(),
            "the {what} peer was not dropped within {within:?}"
        );
    }
}
