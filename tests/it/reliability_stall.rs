//! A stalled stage, a stalled sink and a panicking stage in a real `cellnav stream` process (issue 9
//! item 3), through its test hooks (`src/pipeline/test_hooks.rs`): with a tracker stalled for 3 s, or
//! the sink for 8 s, behind a live TCP source the source keeps up (it drops instead), the peak RSS
//! stays within the queues that `--buffer-ms` sets, and the pipeline recovers; a tracker that panics
//! ends the process with a message, exit 2, and the CSV written so far complete.

use crate::common;
use crate::peers::peak_rss_kb;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::Instant;

const FS: f64 = 1.92e6;
const DATETIME: &str = "2026-12-01T12:00:00Z";
const T0_S: f64 = 1_796_126_400.0;
/// The live stream, ms: acquisition, the stalls, and seconds after them to recover.
const STREAM_MS: u32 = 12_000;
/// How long the tracker stalls, ms, and after how many 4 ms chunks.
const TRACKER_STALL_MS: u64 = 3000;
const TRACKER_STALL_AT: u64 = 100;
/// How long the sink stalls, ms: beyond what its queue of 1024 results absorbs (~5 s of one cell's
/// rows and progress marks) and the sample queues after it, so that the stall reaches the source.
const SINK_STALL_MS: u64 = 8000;
/// `--buffer-ms` of the runs.
const BUFFER_MS: f64 = 500.0;
/// Queues that hold distinct samples: the source's, and the per-cell queues after acquisition
/// (their chunks are shared, but a tracker behind holds chunks the source queue no longer has).
const SAMPLE_QUEUES: f64 = 2.0;
/// Bytes a queued sample costs (Complex32).
const SAMPLE_BYTES: f64 = 8.0;
/// Allowance for what the bound does not count, MB: the sink queue (1024 small messages), the
/// navigation queue, the allocator's free lists.
const SLACK_MB: f64 = 16.0;
/// `--buffer-ms` of the panic run, and where in the stream its tracker panics, s (100 chunks of 4 ms).
const PANIC_BUFFER_MS: f64 = 200.0;
const PANIC_AT_S: f64 = 0.4;
/// How far behind real time the radio double may fall, s: a source held back by a stall would put
/// it as far behind as the stall lasted.
const MAX_SERVER_BEHIND_S: f64 = 1.0;

/// The hooks exist only in debug and test builds of the binary (`cargo test --release` has none).
fn hooks_compiled_in() -> bool {
    if cfg!(debug_assertions) {
        return true;
    }
    eprintln!("skipped: the pipeline's test hooks are compiled out of release builds");
    false
}

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_cellnav")
}

fn synth(dir: &Path, name: &str, cells: &[&str], rate: &str, ms: u32) {
    let mut cmd = Command::new(exe());
    cmd.args(["synth", "--out", &dir.join(name).display().to_string()]);
    for c in cells {
        cmd.args(["--cell", c]);
    }
    let out = cmd
        .args(["--rate", rate, "--snr-db", "20", "--seed", "3"])
        .args(["--freq", "1955e6", "--datetime", DATETIME])
        .args(["--duration-ms", &ms.to_string()])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "synth: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `cellnav serve --realtime` of `cap`: the child and its address.
fn serve(cap: &str) -> (Child, String) {
    let mut child = Command::new(exe())
        .args(["serve", cap, "--listen", "127.0.0.1:0", "--realtime"])
        .args(["--format", "sc16"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawns");
    let addr = common::listening_addr(&mut child);
    (child, addr)
}

/// What one live run did.
struct Live {
    peak_mb: f64,
    stderr: String,
    serve_log: String,
    code: Option<i32>,
    csv: String,
}

/// `cellnav stream` from a real-time TCP server, with the test hooks in `env`.
fn live_run(dir: &Path, tag: &str, env: &[(&str, String)]) -> Live {
    let cap = dir.join("live.sigmf-meta").display().to_string();
    let (mut srv, addr) = serve(&cap);
    let pr = dir.join(format!("pr_{tag}.csv"));
    let mut cmd = Command::new(exe());
    cmd.args(["stream", "--source", &format!("tcp://{addr}")])
        .args(["--format", "sc16", "--rate", "1920000", "--freq", "1955e6"])
        .args([
            "--start-time",
            DATETIME,
            "--buffer-ms",
            &BUFFER_MS.to_string(),
        ])
        .args(["--out-pr", &pr.display().to_string(), "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let child = cmd.spawn().expect("spawns");
    let stop = Arc::new(AtomicBool::new(false));
    let rss = peak_rss_kb(child.id(), stop.clone());
    let out = child.wait_with_output().expect("runs");
    stop.store(true, Ordering::Relaxed);
    let peak_kb = rss.join().expect("rss");
    let s = srv.wait_with_output_stderr();
    Live {
        peak_mb: peak_kb as f64 / 1024.0,
        stderr: String::from_utf8_lossy(&out.stderr).to_string(),
        serve_log: s,
        code: out.status.code(),
        csv: std::fs::read_to_string(&pr).unwrap_or_default(),
    }
}

trait WaitStderr {
    fn wait_with_output_stderr(&mut self) -> String;
}

impl WaitStderr for Child {
    fn wait_with_output_stderr(&mut self) -> String {
        let mut text = String::new();
        if let Some(e) = self.stderr.take() {
            for l in BufReader::new(e).lines().map_while(Result::ok) {
                text.push_str(&l);
                text.push('\n');
            }
        }
        let _ = self.wait();
        text
    }
}

/// A number after `key` in the last line of `text` that has it.
fn figure(text: &str, key: &str) -> Option<f64> {
    text.lines()
        .rev()
        .find_map(|l| l.split(key).nth(1))
        .and_then(|v| {
            v.trim_start()
                .split(|c: char| !(c.is_ascii_digit() || c == '.'))
                .next()
        })
        .and_then(|v| v.parse().ok())
}

#[test]
fn a_stalled_tracker_or_sink_keeps_the_source_on_time_and_memory_within_the_buffers() {
    if !hooks_compiled_in() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    synth(
        d,
        "live",
        &["pci=101,n_rb=6,delay=3.5"],
        "1.92e6",
        STREAM_MS,
    );
    // The three runs at once (each is light: one cell at 1.92 Msps), so that the test stays short.
    let (free, tracker, sink) = thread::scope(|s| {
        let free = s.spawn(|| live_run(d, "free", &[]));
        let tracker = s.spawn(|| {
            let v = format!("tracking:{TRACKER_STALL_AT}:{TRACKER_STALL_MS}");
            live_run(d, "tracker", &[("CELLNAV_TEST_STALL_STAGE", v)])
        });
        let sink = s.spawn(|| {
            live_run(
                d,
                "sink",
                &[("CELLNAV_TEST_SINK_STALL_MS", SINK_STALL_MS.to_string())],
            )
        });
        let j = |h: thread::ScopedJoinHandle<'_, Live>| h.join().expect("run");
        (j(free), j(tracker), j(sink))
    });
    let mb = |samples: f64| samples * SAMPLE_BYTES / 1048576.0;
    let buffer_mb = mb(SAMPLE_QUEUES * BUFFER_MS * 1e-3 * FS);
    let bound = free.peak_mb + buffer_mb + SLACK_MB;
    println!(
        "no stall: peak RSS {:.1} MB; bound for the stalls {bound:.1} MB = that + {buffer_mb:.1} MB of \
         queues ({SAMPLE_QUEUES} x {BUFFER_MS} ms x {FS} sps x {SAMPLE_BYTES} B) + {SLACK_MB} MB",
        free.peak_mb
    );
    assert_eq!(free.code, Some(0), "no stall: {}", free.stderr);
    for (what, r, stall_ms) in [
        ("stalled tracker", &tracker, TRACKER_STALL_MS),
        ("stalled sink", &sink, SINK_STALL_MS),
    ] {
        assert_eq!(r.code, Some(0), "{what}: {}", r.stderr);
        // What queues without a bound would have held by the end of the stall.
        let unbounded = free.peak_mb + mb(stall_ms as f64 * 1e-3 * FS);
        let dropped = figure(&r.stderr, "dropped ").unwrap_or(0.0);
        let behind_ms = figure(&r.serve_log, "at most ").unwrap_or(f64::INFINITY);
        let tail: Vec<Vec<&str>> = r
            .csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect())
            .filter(|f: &Vec<&str>| {
                f.len() == 9
                    && f[0].parse::<f64>().unwrap_or(0.0) - T0_S > STREAM_MS as f64 * 1e-3 - 1.5
            })
            .collect();
        let tail_locked = tail.iter().filter(|f| f[7] == "1").count();
        println!(
            "{what} ({stall_ms} ms): peak RSS {:.1} MB (bound {bound:.1} MB; unbounded queues would \
             reach {unbounded:.1} MB); dropped {dropped} samples ({:.2} s); server at most \
             {behind_ms} ms behind real time; locked on {tail_locked} of the last 150 frames",
            r.peak_mb,
            dropped / FS
        );
        assert!(bound < unbounded, "{what}: the bound cannot tell");
        assert!(r.peak_mb <= bound, "{what}: peak RSS {} MB", r.peak_mb);
        // The source never blocked: it dropped instead, and the server was never held back.
        assert!(
            dropped > 0.0,
            "{what}: nothing dropped: the stall did not reach the source"
        );
        assert!(
            behind_ms * 1e-3 < MAX_SERVER_BEHIND_S,
            "{what}: {}",
            r.serve_log
        );
        // Recovered: the cell locked again, on (nearly) every frame of the last 1.5 s.
        assert!(
            tail_locked >= 140,
            "{what}: {tail_locked} locked rows in the last 1.5 s"
        );
    }
}

#[test]
fn a_panicking_tracker_ends_the_process_with_a_message_and_the_csv_complete() {
    if !hooks_compiled_in() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    // Two cells, so that the other tracker would go on if a panic did not end the run.
    synth(
        d,
        "two",
        &["pci=101,n_rb=6,delay=3.5", "pci=222,n_rb=6,delay=40.25"],
        "1.92e6",
        3000,
    );
    let pr = d.join("pr.csv");
    let t = Instant::now();
    let out = Command::new(exe())
        .args([
            "stream",
            "--source",
            &d.join("two.sigmf-meta").display().to_string(),
        ])
        .args(["--out-pr", &pr.display().to_string(), "--quiet"])
        .args(["--buffer-ms", &PANIC_BUFFER_MS.to_string()])
        // 100 chunks of 4 ms: the first tracker dies 0.4 s into the stream.
        .env("CELLNAV_TEST_PANIC_STAGE", "tracking:100")
        .output()
        .expect("runs");
    let wall = t.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&out.stderr);
    let csv = std::fs::read_to_string(&pr).expect("the CSV");
    let lines: Vec<&str> = csv.lines().collect();
    let last_t = lines
        .iter()
        .skip(1)
        .filter_map(|l| l.split(',').next()?.parse::<f64>().ok())
        .fold(f64::NEG_INFINITY, f64::max)
        - T0_S;
    let message = err
        .lines()
        .find(|l| l.starts_with("error:"))
        .unwrap_or_default();
    println!(
        "panicking tracker: exit {:?} in {wall:.2} s, message {message:?}; CSV {} rows, the last at \
         {last_t:.2} s of 3 s",
        out.status.code(),
        lines.len().saturating_sub(1)
    );
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        message.contains("tracking") && message.contains("panicked"),
        "{err}"
    );
    // The CSV written so far is complete: the header, whole rows, a final newline.
    assert_eq!(
        lines.first().copied(),
        Some(cellnav::pipeline::sink::PR_HEADER)
    );
    assert!(csv.ends_with('\n'), "the CSV ends inside a row");
    assert!(lines.len() > 20, "{} lines", lines.len());
    for l in &lines[1..] {
        let f: Vec<&str> = l.split(',').collect();
        assert!(
            f.len() == 9 && f.iter().all(|v| v.parse::<f64>().is_ok()),
            "a broken row: {l:?}"
        );
    }
    // The run ended at the panic: the other cell tracked only what was queued for it (the source's
    // and its own queue, and the acquisition's window) and did not run on to the end.
    let limit = PANIC_AT_S + 2.0 * PANIC_BUFFER_MS * 1e-3 + 0.2 + 0.2;
    assert!(
        last_t < limit,
        "rows until {last_t} s (limit {limit}): the run went on"
    );
}
