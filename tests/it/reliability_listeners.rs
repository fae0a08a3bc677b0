//! Hostile peers on the TCP listeners (issue 9 item 9): `cellnav serve --listen` (the radio double)
//! and `cellnav base --listen` (the base link), each with a peer that sends garbage, one that sends
//! an oversize line (100 MB without a newline) and one that connects and then neither sends nor
//! reads. Each must be dropped with a log line, memory must stay bounded, and a well-behaved peer
//! served meanwhile must get every line on time.

use crate::common;
use crate::peers::{closed_within, peak_rss_kb};
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

/// Length of the base's stream, ms: the silent subscriber joins after 5 s (a backlog of lines to
/// hold) and must be seen and dropped before the end.
const CAPTURE_MS: u32 = 12_000;
/// The oversize line, bytes (issue 9 item 9).
const OVERSIZE: usize = 100_000_000;
/// Longest silence the good subscriber may see between lines, s: the base sends a line at least
/// every second (ALIVE_EVERY), and a subscriber blocking the others would cost 2 s (the write
/// timeout).
const MAX_SILENCE_S: f64 = 1.0;
/// Spread of the good subscriber's lateness (arrival minus the frame's time in the stream) after
/// the first 3 s, s: under the 2 s that one blocked subscriber would hold every other one back.
const MAX_LATE_SPREAD_S: f64 = 1.0;
/// Time allowed for a hostile peer to be dropped after it misbehaved, s: the 2 s write timeout
/// plus the time the kernel's buffers (~190 kB with the base's 32 KiB send buffer) take to fill at
/// the base's ~25 kB/s of lines for one cell.
const DROP_WITHIN_S: f64 = 7.0;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_cellnav")
}

/// A one-cell 1.92 Msps capture (cheap to track in real time beside the rest of the test).
fn synth(dir: &Path) {
    let out = Command::new(exe())
        .args(["synth", "--out", &dir.join("base").display().to_string()])
        .args(["--cell", "pci=101,n_rb=6,delay=3.5", "--rate", "1.92e6"])
        .args(["--snr-db", "20", "--seed", "3", "--freq", "1955e6"])
        .args(["--datetime", "2026-12-01T12:00:00Z"])
        .args(["--duration-ms", &CAPTURE_MS.to_string()])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "synth: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A process that prints `listening on ADDR` first: the child, ADDR, and its stderr as it comes.
struct Listener {
    child: Child,
    addr: String,
    err: Arc<Mutex<String>>,
    reader: Option<JoinHandle<()>>,
}

impl Listener {
    fn spawn(args: &[&str]) -> Listener {
        let mut child = Command::new(exe())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawns");
        let addr = common::listening_addr(&mut child);
        let err = Arc::new(Mutex::new(String::new()));
        let mut stderr = BufReader::new(child.stderr.take().expect("stderr"));
        let e = err.clone();
        let reader = thread::spawn(move || {
            let mut l = String::new();
            while stderr.read_line(&mut l).unwrap_or(0) > 0 {
                e.lock().expect("lock").push_str(&l);
                l.clear();
            }
        });
        Listener {
            child,
            addr,
            err,
            reader: Some(reader),
        }
    }

    fn log(&self) -> String {
        self.err.lock().expect("lock").clone()
    }

    /// Waits for the exit (at most `within`); returns the exit code and the whole stderr.
    fn wait(mut self, within: Duration) -> (Option<i32>, String) {
        let t = Instant::now();
        let code = loop {
            if let Some(s) = self.child.try_wait().expect("wait") {
                break s.code();
            }
            if t.elapsed() > within {
                let _ = self.child.kill();
                let _ = self.child.wait();
                break None;
            }
            thread::sleep(Duration::from_millis(50));
        };
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        (code, self.log())
    }
}

/// Sends garbage, then holds the connection open reading (and discarding) whatever comes, until the
/// peer closes it: returns when, from the garbage.
fn garbage_peer(addr: &str, garbage: &[u8]) -> JoinHandle<Option<f64>> {
    let mut s = TcpStream::connect(addr).expect("connects");
    let garbage = garbage.to_vec();
    thread::spawn(move || {
        let _ = s.write_all(&garbage);
        closed_within(s, Duration::from_secs_f64(DROP_WITHIN_S + 2.0))
    })
}

/// Writes an oversize line without a newline until the peer cuts it: bytes written and when.
fn oversize_peer(addr: &str) -> JoinHandle<(usize, Option<f64>)> {
    let mut s = TcpStream::connect(addr).expect("connects");
    thread::spawn(move || {
        let t = Instant::now();
        s.set_write_timeout(Some(Duration::from_secs_f64(DROP_WITHIN_S)))
            .expect("timeout");
        let block = vec![b'x'; 1 << 16];
        let mut sent = 0usize;
        while sent < OVERSIZE {
            match s.write(&block[..block.len().min(OVERSIZE - sent)]) {
                Ok(n) => sent += n,
                Err(_) => return (sent, Some(t.elapsed().as_secs_f64())),
            }
        }
        (sent, None)
    })
}

/// Connects, then neither sends nor reads: returns its address and how long after connecting the
/// listener logged its drop (polling the listener's log), if within `within`.
fn silent_peer(
    addr: &str,
    log: Arc<Mutex<String>>,
    within: Duration,
) -> (String, JoinHandle<Option<f64>>) {
    let s = TcpStream::connect(addr).expect("connects");
    let me = s.local_addr().expect("address").to_string();
    let line = format!("{me} dropped: took no byte");
    let h = thread::spawn(move || {
        let t = Instant::now();
        while t.elapsed() < within {
            if log.lock().expect("lock").contains(&line) {
                return Some(t.elapsed().as_secs_f64());
            }
            thread::sleep(Duration::from_millis(50));
        }
        drop(s);
        None
    });
    (me, h)
}

#[test]
fn hostile_peers_are_dropped_while_a_good_subscriber_gets_every_line_on_time() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    synth(d);
    let cap = d.join("base.sigmf-meta").display().to_string();
    // The radio double, with two hostile clients before the base.
    let serve = Listener::spawn(&[
        "serve",
        &cap,
        "--listen",
        "127.0.0.1:0",
        "--realtime",
        "--format",
        "sc16",
        "--clients",
        "3",
    ]);
    let serve_garbage = garbage_peer(&serve.addr, b"GET / HTTP/1.0\r\n\r\n");
    let serve_silent = TcpStream::connect(&serve.addr).expect("connects");
    let base = Listener::spawn(&[
        "base",
        "--source",
        &format!("tcp://{}", serve.addr),
        "--format",
        "sc16",
        "--rate",
        "1920000",
        "--freq",
        "1955e6",
        "--start-time",
        "2026-12-01T12:00:00Z",
        "--position",
        "0,0,10",
        "--listen",
        "127.0.0.1:0",
        "--linger",
        "3",
        "--buffer-ms",
        "500",
        "--quiet",
    ]);
    let rss_stop = Arc::new(AtomicBool::new(false));
    let rss = peak_rss_kb(base.child.id(), rss_stop.clone());
    let t0 = Instant::now();

    // The good subscriber: every line with its arrival time.
    let good = TcpStream::connect(&base.addr).expect("connects");
    let good = thread::spawn(move || {
        let mut lines = Vec::new();
        for l in BufReader::new(good).lines() {
            let Ok(l) = l else { break };
            let end = l.contains("\"end\"");
            lines.push((t0.elapsed().as_secs_f64(), l));
            if end {
                break;
            }
        }
        lines
    });
    thread::sleep(Duration::from_secs(1));
    let base_garbage = garbage_peer(&base.addr, b"{\"type\":\"resume\"}\n\x00\xff garbage");
    let base_oversize = oversize_peer(&base.addr);
    thread::sleep(Duration::from_secs(4));
    let (silent_addr, base_silent) = silent_peer(
        &base.addr,
        base.err.clone(),
        Duration::from_secs_f64(DROP_WITHIN_S),
    );

    let lines = good.join().expect("good subscriber");
    let (base_code, base_log) = base.wait(Duration::from_secs(30));
    rss_stop.store(true, Ordering::Relaxed);
    let peak_kb = rss.join().expect("rss");
    let (serve_code, serve_log) = serve.wait(Duration::from_secs(10));
    drop(serve_silent);
    let base_garbage = base_garbage.join().expect("peer");
    let (over_sent, over_cut) = base_oversize.join().expect("peer");
    let base_silent = base_silent.join().expect("peer");
    let serve_garbage = serve_garbage.join().expect("peer");

    // The good subscriber: the hello, every row the base made, the end, never silent for long.
    let rows: Vec<&(f64, String)> = lines.iter().filter(|l| l.1.contains("\"pr\"")).collect();
    let made: usize = base_log
        .lines()
        .rev()
        .find_map(|l| l.split("pseudoranges ").nth(1))
        .and_then(|v| v.split(',').next())
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(usize::MAX);
    let first_row = rows.first().map_or(f64::INFINITY, |r| r.0);
    let silence = lines
        .windows(2)
        .filter(|w| w[0].0 >= first_row)
        .map(|w| w[1].0 - w[0].0)
        .fold(0.0f64, f64::max);
    let t_data = |l: &str| -> f64 {
        serde_json::from_str::<serde_json::Value>(l)
            .ok()
            .and_then(|v| v["t_s"].as_f64())
            .map_or(f64::NAN, |t| t - 1_796_126_400.0)
    };
    let lateness: Vec<f64> = rows
        .iter()
        .map(|(at, l)| (at - t_data(l), t_data(l)))
        .filter(|&(_, t)| t > 3.0)
        .map(|(late, _)| late)
        .collect();
    let spread = lateness.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - lateness.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "good subscriber: {} lines, {} rows of {made} the base made, end line {}, longest silence \
         {silence:.2} s, lateness spread after 3 s {spread:.3} s",
        lines.len(),
        rows.len(),
        lines.last().is_some_and(|l| l.1.contains("\"end\"")),
    );
    println!(
        "base peers: garbage closed after {base_garbage:?} s; oversize line cut after {over_sent} \
         bytes at {over_cut:?} s; silent non-reader closed {base_silent:?} s after it joined; base \
         peak RSS {:.1} MB, exit {base_code:?}",
        peak_kb as f64 / 1024.0
    );
    println!(
        "serve peers: garbage closed after {serve_garbage:?} s; exit {serve_code:?}; log:\n{}",
        serve_log
            .lines()
            .filter(|l| l.contains("client"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    println!(
        "base log:\n{}",
        base_log
            .lines()
            .filter(|l| l.contains("subscriber"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert!(
        lines.first().is_some_and(|l| l.1.contains("\"hello\"")),
        "{:?}",
        lines.first()
    );
    assert!(lines.last().is_some_and(|l| l.1.contains("\"end\"")));
    assert!(rows.len() > 900, "{} rows", rows.len());
    assert_eq!(rows.len(), made, "the good subscriber missed rows");
    assert!(silence < MAX_SILENCE_S, "silent for {silence} s");
    assert!(spread < MAX_LATE_SPREAD_S, "lateness spread {spread} s");
    // Each hostile peer dropped, with a log line.
    assert!(
        base_garbage.is_some_and(|t| t < DROP_WITHIN_S),
        "garbage peer kept"
    );
    assert!(
        over_cut.is_some_and(|t| t < DROP_WITHIN_S),
        "oversize peer kept"
    );
    assert!(
        base_silent.is_some_and(|t| t < DROP_WITHIN_S),
        "silent peer {silent_addr} kept"
    );
    assert_eq!(
        base_log.matches("dropped: sent").count(),
        2,
        "garbage and oversize log lines:\n{base_log}"
    );
    // Memory bounded: the line was never held (the peer could only fill kernel buffers), and the
    // base's peak is under the line's size.
    assert!(over_sent < OVERSIZE / 10, "{over_sent} bytes taken");
    assert!(
        (peak_kb as usize) * 1024 < OVERSIZE,
        "peak RSS {peak_kb} kB"
    );
    assert_eq!(base_code, Some(0), "base:\n{base_log}");
    // The radio double: both hostile clients dropped with a log line, the base served in full.
    assert!(serve_garbage.is_some(), "serve kept the garbage client");
    assert!(
        serve_log.contains("a sample stream is one-way: dropped"),
        "{serve_log}"
    );
    assert!(serve_log.contains("took no byte for"), "{serve_log}");
    assert!(base_log.contains("end of stream"), "{base_log}");
    assert_eq!(serve_code, Some(0), "serve:\n{serve_log}");
}
